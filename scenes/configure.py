"""The therapist's configuration on the ship: each mini-game's controls, generated from its typed parameters.

Choose a game, then Up/Down picks a parameter, Left/Right changes it within its range, Enter saves,
Esc goes back without saving. Values are stored per patient (``minigame_settings.yaml``).
Measuring baselines and goals with the avatar's demonstration comes with the profiles issue.
"""
from __future__ import annotations

from game.hud import GREY, HIGHLIGHT, WHITE, YELLOW
from game.parameters import resolve
from scenes.base import Scene


class ConfigureScene(Scene):
    name = "configure"
    background = (0.08, 0.12, 0.18, 1)

    def setup(self, **_):
        app, hud = self.app, self.hud
        hud.title(f"Configure: patient {app.options.patient}")
        items = [(g, e.cls.name) for g, e in app.minigames.items()] + [("back", "Back to the ship")]
        left = -app.aspect + 0.08
        hud.panel(left, left + 1.2, -0.95, 0.66)
        hud.text("Mini-games", (left + 0.6, 0.55), fg=YELLOW)
        self.menu = hud.menu(items, pos=(left + 0.6, 0.4), width=1.1, scale=0.07)
        self.editor = None
        self.editing = None

    def open_editor(self, game_id: str) -> None:
        app = self.app
        cls = app.minigames[game_id].cls
        self.editing = game_id
        self.values, notices = resolve(cls.parameters, app.settings.get(game_id), app.patient_values)
        for notice in notices:
            app.notices.post(notice)
        self.keys = list(cls.parameters)
        self.row = 0
        self.editor = self.hud.root.attachNewNode("editor")
        x0 = -app.aspect + 1.4
        self.hud.panel(x0, app.aspect - 0.08, -0.95, 0.66, parent=self.editor)
        self.hud.text(cls.name, (x0 + 0.05, 0.55), fg=YELLOW, align="left", parent=self.editor)
        self.hud.text(cls.rationale, (x0 + 0.05, 0.45), fg=GREY, align="left", scale=0.066,
                      wordwrap=(app.aspect - x0) / 0.068, parent=self.editor)
        self.rows = []
        y = 0.2
        for key in self.keys:
            label = self.hud.text("", (x0 + 0.05, y), align="left", parent=self.editor)
            self.rows.append(label)
            y -= 0.11
        self.hint = self.hud.text("Up/Down choose   Left/Right change   Enter save   Esc cancel",
                                  (x0 + 0.05, -0.86), align="left", fg=GREY, scale=0.066, parent=self.editor)
        self._paint()

    def _paint(self) -> None:
        cls = self.app.minigames[self.editing].cls
        for i, key in enumerate(self.keys):
            parameter = cls.parameters[key]
            low_high = f"  ({parameter.range[0]:g}..{parameter.range[1]:g})" if parameter.range else ""
            marker = "> " if i == self.row else "   "
            self.rows[i].setText(f"{marker}{parameter.label}: {parameter.format(self.values[key])}{low_high}")
            self.rows[i]["fg"] = HIGHLIGHT if i == self.row else WHITE

    def close_editor(self, save: bool) -> None:
        app = self.app
        if save:
            old = app.settings.get(self.editing, {})
            app.settings[self.editing] = dict(self.values)
            app.profile.log(f"settings.{self.editing}", old, dict(self.values), "set on the configuration screen")
            app.save_settings()
            app.session.event("configuration", game=self.editing, old=old, new=self.values)
            app.notices.post(f"Saved the settings of {app.minigames[self.editing].cls.name}")
        self.editor.removeNode()
        self.editor = self.editing = None

    def update(self, dt_s):
        super().update(dt_s)
        controls = self.app.controls
        if self.editor is not None:
            cls = self.app.minigames[self.editing].cls
            if self.keys:
                if controls.consume("up"):
                    self.row = (self.row - 1) % len(self.keys)
                if controls.consume("down"):
                    self.row = (self.row + 1) % len(self.keys)
                for action, direction in (("left", -1), ("right", 1)):
                    if controls.consume(action):
                        key = self.keys[self.row]
                        self.values[key] = cls.parameters[key].step_value(self.values[key], direction)
                        self.app.audio.play("move")
                self._paint()
            if controls.consume("select"):
                self.close_editor(save=True)
            elif controls.consume("back"):
                self.close_editor(save=False)
            return
        choice = self.menu.update(controls)
        if choice == "back" or controls.consume("back"):
            self.app.flow.go("Ship")
        elif choice:
            self.open_editor(choice)

    def teardown(self):
        self.menu.destroy()
