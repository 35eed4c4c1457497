"""The therapist's configuration on the ship (reference 7.3.1).

*Baselines and goals* (`scenes.configure_goals`): a table of every movement parameter. Pick one; Enter lets the
avatar demonstrate the movement and measures the patient imitating it from the bus (Enter keeps it as the
baseline, the goal following by the parameter's percentage; G keeps it as the goal, captured while the therapist
assists; R repeats); Left/Right nudge the goal by 2 %; G, P and M type the goal, the goal percentage and the
minimum difference. Every change lands in the profile's history.

*Clinical outcomes* (`scenes.configure_outcomes`): the study's instruments, typed with their date and pre- or
post-test, item by item or as the total.

*Mini-games*: each game's controls, generated from its typed parameters: Up/Down picks a parameter,
Left/Right changes it within its range, Enter saves, Esc goes back without saving.
"""
from __future__ import annotations

from game.avatar import Avatar
from game.hud import BODY_TEXT, GREY, HIGHLIGHT, WHITE, YELLOW
from game.parameters import resolve
from scenes.base import Scene
from scenes.configure_goals import GOAL_STEP_PERCENT, GoalsPanel, move_row
from scenes.configure_keys import TypedKeys
from scenes.configure_outcomes import OutcomesPanel

__all__ = ["ConfigureScene", "GOAL_STEP_PERCENT", "move_row"]


def fit_width(text, scale: float, left: float, right: float, relative_to) -> None:
    """Set left-aligned ``text`` (placed at x = ``left``) at ``scale``, or smaller if it would reach past ``right``
    (a long setting on a narrow screen)."""
    text.setTextScale(scale)
    bounds = text.getTightBounds(relative_to)
    if bounds and bounds[1].x > right:
        text.setTextScale(scale * (right - left) / (bounds[1].x - left))


class ConfigureScene(Scene):
    name = "configure"
    background = (0.08, 0.12, 0.18, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        hud.title(f"Configure: {services.profile.alias} ({services.profile.patient})")
        items = [("baselines", "Baselines and goals"), ("outcomes", "Clinical outcomes"),
                 ("calibration", "Skeleton calibration")] + \
            [(g, e.cls.name) for g, e in services.minigames.items()] + [("back", "Back to the ship")]
        left = -services.aspect + 0.08
        self.left_panel = hud.panel(left, left + 1.2, -0.95, 0.66)
        self.left_title = hud.text("Configure", (left + 0.6, 0.55), fg=YELLOW)
        self.menu = hud.menu(items, pos=(left + 0.6, 0.4), width=1.1, scale=0.07)
        self.typed = TypedKeys()       # digits and the field letters; Enter and Esc come through the controls
        self.editor = None
        self.editing = None
        self.editor_keys: list[str] = []
        self.baselines: GoalsPanel | None = None       # the baselines and goals table, while it is open
        self.outcomes: OutcomesPanel | None = None     # the clinical outcomes, while they are open
        self.add_lights()
        self.avatar = Avatar(self.world, services.skeleton)
        self.avatar.root.setPos(0.0, 4.5, -0.9)
        self.avatar.root.setH(180)     # facing the patient, as a demonstrator does
        self.avatar.root.hide()
        services.camera.setPos(0, -1.0, 0.9)
        services.camera.lookAt(0, 4.5, 0.2)
        # While a movement is measured the lists step aside: the avatar and one line of text remain.
        self.measure_layer = hud.root.attachNewNode("measure")
        hud.panel(-services.aspect + 0.08, services.aspect - 0.08, -0.95, -0.55, parent=self.measure_layer)
        self.measure_big = hud.text("", (0, -0.67), scale=0.085, fg=WHITE, parent=self.measure_layer)
        self.measure_layer.hide()

    # --- what the autoplay and the tests read ----------------------------------------------------------------------
    @property
    def measuring(self):
        """The baseline being measured (a `game.measurement.Measurement`), or None."""
        return self.baselines.measuring if self.baselines is not None else None

    @property
    def measure_s(self) -> float:
        return self.baselines.measure_s if self.baselines is not None else 0.0

    @property
    def keys(self) -> list[str]:
        """The rows of what is open: the movement parameters, the instruments, or the mini-game's settings."""
        if self.baselines is not None:
            return self.baselines.keys
        if self.outcomes is not None:
            return self.outcomes.keys
        return self.editor_keys

    # --- the full-width panels -------------------------------------------------------------------------------------
    def _show_menu(self, on: bool) -> None:
        """The baselines and outcomes tables use the whole width: the menu steps aside while they are open."""
        for node in (self.left_panel, self.left_title, self.menu.root):
            node.show() if on else node.hide()

    def show_measuring(self, on: bool) -> None:
        """While the patient is measured only the avatar and one line of text remain on screen."""
        if self.baselines is not None:
            self.baselines.root.hide() if on else self.baselines.root.show()
        self.measure_layer.show() if on else self.measure_layer.hide()
        self.avatar.root.show() if on else self.avatar.root.hide()

    def open_baselines(self) -> None:
        self._show_menu(False)
        self.baselines = GoalsPanel(self)

    def open_outcomes(self) -> None:
        self._show_menu(False)
        self.outcomes = OutcomesPanel(self)

    # --- a mini-game's settings ------------------------------------------------------------------------------------
    def open_editor(self, game_id: str) -> None:
        services, hud = self.services, self.hud
        cls = services.minigames[game_id].cls
        self.editing = game_id
        self.values, notices = resolve(cls.parameters, services.settings.get(game_id), services.profile.values())
        for notice in notices:
            services.notices.post(notice)
        self.editor_keys = list(cls.parameters)
        self.row = 0
        self.editor = hud.root.attachNewNode("editor")
        x0 = -services.aspect + 1.4
        hud.panel(x0, services.aspect - 0.08, -0.95, 0.66, parent=self.editor)
        hud.text(cls.name, (x0 + 0.05, 0.55), fg=YELLOW, align="left", parent=self.editor)
        rationale = hud.text(cls.rationale, (x0 + 0.05, 0.45), fg=GREY, align="left", scale=0.066,
                             wordwrap=(services.aspect - 0.13 - x0) / 0.066, parent=self.editor)
        # The settings start below the rationale, however many lines it wraps to.
        bounds = rationale.getTightBounds()
        y = min(0.2, bounds[0].z - 0.1) if bounds else 0.2
        step = min(0.11, (y + 0.74) / max(1, len(self.editor_keys)))
        self.rows = []
        for _ in self.editor_keys:
            self.rows.append(hud.text("", (x0 + 0.05, y), align="left", scale=min(0.075, step * 0.7),
                                      parent=self.editor))
            y -= step
        for line, hint_y in (("Up/Down choose   Left/Right change", -0.8), ("Enter save   Esc cancel", -0.89)):
            hud.text(line, (x0 + 0.05, hint_y), align="left", fg=GREY, scale=0.066, parent=self.editor)
        self.row_span = (x0 + 0.05, services.aspect - 0.13)
        self.row_scale = self.rows[0].getTextScale()[0] if self.rows else BODY_TEXT
        self._paint()

    def _paint(self) -> None:
        cls = self.services.minigames[self.editing].cls
        for i, key in enumerate(self.editor_keys):
            parameter = cls.parameters[key]
            low_high = f"  ({parameter.range[0]:g}..{parameter.range[1]:g})" if parameter.range else ""
            marker = "> " if i == self.row else "   "
            self.rows[i].setText(f"{marker}{parameter.label}: {parameter.format(self.values[key])}{low_high}")
            self.rows[i]["fg"] = HIGHLIGHT if i == self.row else WHITE
            fit_width(self.rows[i], self.row_scale, *self.row_span, self.hud.root)

    def close_editor(self, save: bool) -> None:
        services = self.services
        if save:
            old = services.settings.get(self.editing, {})
            services.settings[self.editing] = dict(self.values)
            services.profile.log(f"settings.{self.editing}", old, dict(self.values), "set on the configuration screen")
            services.save_profile()
            services.session.event("configuration", game=self.editing, old=old, new=self.values)
            services.notices.post(f"Saved the settings of {services.minigames[self.editing].cls.name}")
        self.editor.removeNode()
        self.editor = self.editing = None
        self.editor_keys = []

    def _update_editor(self) -> None:
        controls = self.services.controls
        cls = self.services.minigames[self.editing].cls
        if self.editor_keys:
            self.row = move_row(controls, self.row, len(self.editor_keys))
            for action, direction in (("left", -1), ("right", 1)):
                if controls.consume(action):
                    key = self.editor_keys[self.row]
                    self.values[key] = cls.parameters[key].step_value(self.values[key], direction)
                    self.services.audio.play("move")
            self._paint()
        if controls.consume("select"):
            self.close_editor(save=True)
        elif controls.consume("back"):
            self.close_editor(save=False)

    # --- the frame -------------------------------------------------------------------------------------------------
    def update(self, dt_s):
        super().update(dt_s)
        controls = self.services.controls
        typed = self.typed.take()        # read every frame, so a key typed elsewhere never lands in a field later
        if self.baselines is not None:
            if not self.baselines.update(dt_s, typed):
                self.baselines = None
                self._show_menu(True)
            return
        if self.outcomes is not None:
            if not self.outcomes.update(dt_s, typed):
                self.outcomes = None
                self._show_menu(True)
            return
        if self.editor is not None:
            self._update_editor()
            return
        choice = self.menu.update(controls)
        if choice == "back" or controls.consume("back"):
            self.services.flow.go("Ship")
        elif choice == "baselines":
            self.open_baselines()
        elif choice == "outcomes":
            self.open_outcomes()
        elif choice == "calibration":
            self.services.flow.go("Calibration")
        elif choice:
            self.open_editor(choice)

    def teardown(self):
        self.typed.close()
        self.menu.destroy()
