"""The therapist's configuration on the ship (reference 7.3.1).

*Baselines and goals* (`scenes.configure_goals`): a table of every movement parameter. Pick one; Enter lets the
avatar demonstrate the movement and measures the patient imitating it from the bus (Enter keeps it as the
baseline, the goal following by the parameter's percentage; G keeps it as the goal, captured while the therapist
assists; R repeats); Left/Right nudge the goal by 2 %; G, P and M type the goal, the goal percentage and the
minimum difference. Every change lands in the profile's history.

*Clinical outcomes* (`scenes.configure_outcomes`): the study's instruments, typed with their date and pre- or
post-test, item by item or as the total.

*Haptic feedback* (`scenes.configure_haptics`): the strengths, the switches per game, the tactors' places on the
body, the speed calibration and a live plot.

*Tracking and measures* (`scenes.configure_tracking`): which movements the running rig measures now, and why not
where it cannot (a markerless rig's own reasons).

*Body pointer* (`scenes.configure_interaction`): how the patient chooses in the menus with a raised arm: the
technique, the arm and the dwell time.

*Mini-games* (`scenes.configure_settings`): each game's controls, generated from its typed parameters: Up/Down
picks a parameter, Left/Right changes it within its range, Enter saves, Esc goes back without saving.
"""
from __future__ import annotations

from game.avatar import Avatar
from game.hud import MIN_TEXT, WHITE, YELLOW
from scenes.base import Scene
from scenes.configure_goals import GoalsPanel
from scenes.configure_haptics import HapticsPanel
from scenes.configure_interaction import InteractionPanel
from scenes.configure_keys import TypedKeys
from scenes.configure_outcomes import OutcomesPanel
from scenes.configure_settings import SettingsPanel
from scenes.configure_tracking import TrackingPanel

BASELINES_ABOUT = ("Each movement's baseline, goal, goal percentage and minimum difference. Measure a baseline "
                   "with the patient imitating the avatar, or type a goal (G), a goal percentage (P) or a minimum "
                   "difference (M).")
OUTCOMES_ABOUT = ("The study's instruments: SUS, PDI, pain (VAS), the 6-minute walk, the CEGEQ subscales, "
                  "satisfaction and motivation. Typed with their date, as the pre- or the post-test, item by item "
                  "or as the total.")
HAPTICS_ABOUT = ("Vibration on the arm (and the vest): how strong each kind of feedback is, which games use it, "
                 "where each tactor sits on the body, the patient's speed calibration, and a live plot per limb.")
INTERACTION_ABOUT = ("Choosing in the menus without a mouse: the patient raises an arm in front of the body and "
                     "holds it on a button until the ring fills. The technique (virtual hand, Go-Go, Aperture, "
                     "HOMER or off), the pointing arm and the dwell time.")
TRACKING_ABOUT = ("Which movements this rig can measure now, and why not where it cannot: a camera that sees no "
                  "ankles cannot give the walking speed, one that sees no ears, eyes or nose no neck rotation. A "
                  "game that needs a measure the rig cannot deliver says so instead of giving numbers.")
CALIBRATION_ABOUT = ("Record the patient in a T-pose and moving each joint; the calibrated skeleton is kept with "
                     "the profile and drives the avatar.")


class ConfigureScene(Scene):
    name = "configure"
    background = (0.08, 0.12, 0.18, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        hud.title(f"Configure: {services.profile.alias} ({services.profile.patient})")
        items = [("baselines", "Baselines and goals"), ("outcomes", "Clinical outcomes"),
                 ("calibration", "Skeleton calibration")] + \
            [(g, e.cls.name) for g, e in services.minigames.items()] + \
            [("haptics", "Haptic feedback"), ("interaction", "Body pointer"), ("tracking", "Tracking and measures"),
             ("back", "Back to the ship")]
        left = -services.aspect + 0.08
        self.left_panel = hud.panel(left, left + 1.2, -0.95, 0.66)
        self.left_title = hud.text("Configure", (left + 0.6, 0.55), fg=YELLOW)
        # Rows as large as fit down to the panel's foot (-0.95), never below the smallest print.
        scale = max(MIN_TEXT, min(0.07, 1.33 / (1.96 * (len(items) - 1) + 0.79)))
        self.menu = hud.menu(items, pos=(left + 0.6, 0.4), width=1.1, scale=scale)
        # Beside the menu, what the highlighted entry is for.
        x0, x1 = left + 1.32, services.aspect - 0.08
        self.about_panel = hud.panel(x0, x1, -0.95, 0.66)
        self.about_title = hud.text("", (x0 + 0.05, 0.55), fg=YELLOW, align="left")
        self.about_text = hud.text("", (x0 + 0.05, 0.42), align="left", scale=0.07,
                                   wordwrap=(x1 - x0 - 0.1) / 0.07)
        self.about = {"baselines": ("Baselines and goals", BASELINES_ABOUT), "outcomes": ("Clinical outcomes",
                      OUTCOMES_ABOUT), "calibration": ("Skeleton calibration", CALIBRATION_ABOUT),
                      "haptics": ("Haptic feedback", HAPTICS_ABOUT),
                      "interaction": ("Body pointer", INTERACTION_ABOUT),
                      "tracking": ("Tracking and measures", TRACKING_ABOUT),
                      "back": ("Back to the ship", "")}
        for game_id, entry in services.minigames.items():
            self.about[game_id] = (entry.cls.name, f"{entry.cls.description}\n\n{entry.cls.rationale}")
        self.typed = TypedKeys()       # digits and the field letters; Enter and Esc come through the controls
        self.editor: SettingsPanel | None = None       # a mini-game's settings, while they are open
        self.editing: str | None = None                # ... and which game's
        self.baselines: GoalsPanel | None = None       # the baselines and goals table, while it is open
        self.outcomes: OutcomesPanel | None = None     # the clinical outcomes, while they are open
        self.haptics: HapticsPanel | None = None       # the haptic feedback, while it is open
        self.interaction: InteractionPanel | None = None   # the body pointer's settings, while they are open
        self.tracking: TrackingPanel | None = None         # the rig's measures, while they are open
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
        return self.editor.keys if self.editor is not None else []

    # --- the full-width panels -------------------------------------------------------------------------------------
    def _show_menu(self, on: bool) -> None:
        """The tables use the whole width: the menu steps aside while one is open."""
        for node in (self.left_panel, self.left_title, self.menu.root, self.about_panel, self.about_title,
                     self.about_text):
            node.show() if on else node.hide()

    def _paint_about(self) -> None:
        title, text = self.about[self.menu.keys[self.menu.index]]
        self.about_title.setText(title)
        self.about_text.setText(text)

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

    def open_editor(self, game_id: str) -> None:
        self._show_menu(False)
        self.editor = SettingsPanel(self, game_id)
        self.editing = game_id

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
        if self.haptics is not None:
            if not self.haptics.update(dt_s):
                self.haptics = None
                self._show_menu(True)
            return
        if self.interaction is not None:
            if not self.interaction.update():
                self.interaction = None
                self._show_menu(True)
            return
        if self.tracking is not None:
            if not self.tracking.update():
                self.tracking = None
                self._show_menu(True)
            return
        if self.editor is not None:
            if not self.editor.update():
                self.editor = self.editing = None
                self._show_menu(True)
            return
        choice = self.menu.update(controls)
        self._paint_about()
        if choice == "back" or controls.consume("back"):
            self.services.flow.go("Ship")
        elif choice == "baselines":
            self.open_baselines()
        elif choice == "outcomes":
            self.open_outcomes()
        elif choice == "calibration":
            self.services.flow.go("Calibration")
        elif choice == "haptics":
            self._show_menu(False)
            self.haptics = HapticsPanel(self)
        elif choice == "interaction":
            self._show_menu(False)
            self.interaction = InteractionPanel(self)
        elif choice == "tracking":
            self._show_menu(False)
            self.tracking = TrackingPanel(self)
        elif choice:
            self.open_editor(choice)

    def teardown(self):
        self.typed.close()
        self.menu.destroy()
