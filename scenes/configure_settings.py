"""The Configure screen's settings of one mini-game, generated from its typed parameters (`game.parameters`).

What the game trains (its rationale) on top, then one row per setting: its label, its value and the range it may
take. Up/Down pick a setting, Left/Right change it within its range, Enter saves all of them into the profile
(logged in its history), Esc goes back without saving.
"""
from __future__ import annotations

from game.hud import GREY, HIGHLIGHT, WHITE, YELLOW, destroy_widgets
from game.parameters import resolve
from scenes.configure_goals import BAND, PANEL_TOP, ROW_BAND, fit_to_screen, move_row

ROW_TEXT = 0.075
HINTS = ("Up/Down setting    Left/Right change", "Enter save    Esc cancel without saving")


class SettingsPanel:
    def __init__(self, scene, game_id: str) -> None:
        services, hud = scene.services, scene.hud
        self.services = services
        self.game_id = game_id
        self.cls = services.minigames[game_id].cls
        self.values, notices = resolve(self.cls.parameters, services.settings.get(game_id), services.profile.values())
        for notice in notices:
            services.notices.post(notice)
        self.keys = list(self.cls.parameters)
        self.row = 0
        self.root = hud.root.attachNewNode("editor")
        a = fit_to_screen(self.root, services.aspect)
        left, right = -a + 0.13, a - 0.13
        width = right - left
        hud.panel(-a + 0.08, a - 0.08, -0.95, PANEL_TOP, parent=self.root)
        hud.text(self.cls.name, (left, 0.55), fg=YELLOW, align="left", parent=self.root)
        rationale = hud.text(self.cls.rationale, (left, 0.45), fg=GREY, align="left", scale=0.068,
                             wordwrap=width / 0.068, parent=self.root)
        # The settings start below the rationale, however many lines it wraps to, and share what is left.
        bounds = rationale.getTightBounds(self.root)
        top = min(0.3, bounds[0].z - 0.1) if bounds else 0.3
        step = min(0.1, (top + 0.7) / max(1, len(self.keys)))
        scale = min(ROW_TEXT, step * 0.78)
        value_x, range_x = left + 0.64 * width, left + 0.68 * width
        self.band = hud.panel(left - 0.02, right + 0.02, BAND[0] * scale / 0.08, BAND[1] * scale / 0.08,
                              colour=ROW_BAND, parent=self.root)
        self.ys = [top - step * i for i in range(len(self.keys))]
        self.cells = [(hud.text("", (left + 0.04, y), align="left", scale=scale, parent=self.root),
                       hud.text("", (value_x, y), align="right", scale=scale, parent=self.root),
                       hud.text("", (range_x, y), align="left", scale=scale, fg=GREY, parent=self.root))
                      for y in self.ys]
        for line, y in zip(HINTS, (-0.8, -0.89), strict=True):
            hud.text(line, (left, y), align="left", fg=GREY, scale=0.068, parent=self.root)
        self.paint()

    def paint(self) -> None:
        for i, key in enumerate(self.keys):
            parameter = self.cls.parameters[key]
            label, value, allowed = self.cells[i]
            label.setText(parameter.label)
            value.setText(parameter.format(self.values[key]))
            allowed.setText(f"{parameter.range[0]:g} to {parameter.range[1]:g}" if parameter.range else "")
            for text in (label, value):
                text["fg"] = HIGHLIGHT if i == self.row else WHITE
        if self.keys:
            self.band.setZ(self.ys[self.row])
        else:
            self.band.hide()

    def save(self) -> None:
        services = self.services
        old = services.settings.get(self.game_id, {})
        services.settings[self.game_id] = dict(self.values)
        services.profile.log(f"settings.{self.game_id}", old, dict(self.values), "set on the configuration screen")
        services.save_profile()
        services.session.event("configuration", game=self.game_id, old=old, new=self.values)
        services.notices.post(f"Saved the settings of {self.cls.name}")

    def update(self) -> bool:
        """Run one frame; False once Enter (saved) or Esc (not saved) has closed the panel."""
        controls = self.services.controls
        if self.keys:
            self.row = move_row(controls, self.row, len(self.keys))
            for action, direction in (("left", -1), ("right", 1)):
                if controls.consume(action):
                    key = self.keys[self.row]
                    self.values[key] = self.cls.parameters[key].step_value(self.values[key], direction)
                    self.services.audio.play("move")
            self.paint()
        if controls.consume("select"):
            self.save()
        elif not controls.consume("back"):
            return True
        destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
        self.root.removeNode()
        return False
