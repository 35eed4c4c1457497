"""Configure > Body pointer: how this patient chooses in the menus without a mouse (`game.body_pointer`).

Three rows: the technique (off, Virtual hand, Go-Go, Aperture, HOMER), the arm that points (right, left, either) and
the dwell time (how long the arm holds on a button to choose it). Up/Down pick a row, Left/Right change it, Enter
saves into the profile's ``interaction`` block (checked by `profiles.profile.interaction_settings` and logged in
its history), Esc goes back without saving. What each technique does is written under the rows.
"""
from __future__ import annotations

from typing import Any

from game.body_pointer import TECHNIQUE_LABELS
from game.hud import GREY, HIGHLIGHT, WHITE, YELLOW, destroy_widgets
from profiles.errors import ProfileError
from profiles.profile import INTERACTION_DWELL_RANGE_S, INTERACTION_HANDS, INTERACTION_TECHNIQUES, interaction_settings
from scenes.configure_goals import BAND, PANEL_TOP, ROW_BAND, fit_to_screen, move_row

ROW_TEXT = 0.075
ROW_STEP = 0.11
FIRST_ROW_Y = 0.3
DWELL_STEP_S = 0.1
HINTS = ("Up/Down setting    Left/Right change", "Enter save    Esc cancel without saving")
ROWS = (("technique", "Technique"), ("hand", "Pointing arm"), ("dwell_s", "Dwell time"))
HAND_LABELS = {"right": "right", "left": "left", "either": "either (the one raised)"}
ABOUT = {
    "off": "The menus take the keys and the mouse only.",
    "virtual_hand": "The cursor is where the hand is, on a plane an arm's length in front of the chest. The most "
                    "direct; needs the reach to cover the menu.",
    "gogo": "Like the virtual hand, but beyond two thirds of the arm's length the reach grows faster than the arm: "
            "for a patient whose reach is short.",
    "aperture": "A cone from the eyes through the hand picks the button: bring the hand nearer the face for a wider "
                "cone. Forgiving for unsteady hands.",
    "homer": "A ray along the straight arm picks the button, as a laser pointer would. Small arm movements go far.",
}
INTRO = ("Raise an arm in front of the body and hold it on a button: a band fills it and the button is chosen. Arms "
         "resting at the sides, or raised overhead or sideways in an exercise, never choose anything.")


class InteractionPanel:
    def __init__(self, scene) -> None:
        services, hud = scene.services, scene.hud
        self.services = services
        self.values: dict[str, Any] = dict(interaction_settings(getattr(services.profile, "interaction", None)))
        self.keys = [key for key, _ in ROWS]
        self.row = 0
        self.root = hud.root.attachNewNode("interaction")
        a = fit_to_screen(self.root, services.aspect)
        left, right = -a + 0.13, a - 0.13
        width = right - left
        hud.panel(-a + 0.08, a - 0.08, -0.95, PANEL_TOP, parent=self.root)
        hud.text("Body pointer", (left, 0.55), fg=YELLOW, align="left", parent=self.root)
        hud.text(INTRO, (left, 0.45), fg=GREY, align="left", scale=0.068, wordwrap=width / 0.068, parent=self.root)
        value_x = left + 0.45 * width
        self.band = hud.panel(left - 0.02, right + 0.02, BAND[0] * ROW_TEXT / 0.08, BAND[1] * ROW_TEXT / 0.08,
                              colour=ROW_BAND, parent=self.root)
        self.ys = [FIRST_ROW_Y - 0.1 - ROW_STEP * i for i in range(len(ROWS))]
        self.cells = [(hud.text(label, (left + 0.04, y), align="left", scale=ROW_TEXT, parent=self.root),
                       hud.text("", (value_x, y), align="left", scale=ROW_TEXT, parent=self.root))
                      for (_, label), y in zip(ROWS, self.ys, strict=True)]
        self.about = hud.text("", (left, self.ys[-1] - 0.16), align="left", scale=0.07, wordwrap=width / 0.07,
                              parent=self.root)
        for line, y in zip(HINTS, (-0.8, -0.89), strict=True):
            hud.text(line, (left, y), align="left", fg=GREY, scale=0.068, parent=self.root)
        self.paint()

    def shown(self, key: str) -> str:
        value = self.values[key]
        if key == "technique":
            return TECHNIQUE_LABELS[value]
        if key == "hand":
            return HAND_LABELS[value]
        return f"{value:.1f} s"

    def paint(self) -> None:
        for i, key in enumerate(self.keys):
            label, value = self.cells[i]
            value.setText(f"<  {self.shown(key)}  >" if i == self.row else self.shown(key))
            for text in (label, value):
                text["fg"] = HIGHLIGHT if i == self.row else WHITE
        self.band.setZ(self.ys[self.row])
        self.about.setText(ABOUT[self.values["technique"]])

    def change(self, key: str, direction: int) -> None:
        """One step of ``key`` (the choices wrap around; the dwell time stays within its range)."""
        if key == "dwell_s":
            low, high = INTERACTION_DWELL_RANGE_S
            self.values[key] = round(min(high, max(low, self.values[key] + direction * DWELL_STEP_S)), 2)
            return
        choices = INTERACTION_TECHNIQUES if key == "technique" else INTERACTION_HANDS
        self.values[key] = choices[(choices.index(self.values[key]) + direction) % len(choices)]

    def save(self) -> bool:
        services = self.services
        try:
            new = interaction_settings(self.values, "the Body pointer page")
        except ProfileError as error:           # cannot happen from the arrows; refuse rather than store it
            services.notices.post(str(error))
            return False
        old = dict(services.profile.interaction)
        if new == old:
            services.notices.post("The body pointer is unchanged")
            return True
        services.profile.interaction = new
        services.profile.log("interaction", old, dict(new), "set on the configuration screen")
        services.save_profile()
        services.session.event("configuration", setting="interaction", old=old, new=new)
        services.notices.post(f"Saved the body pointer: {TECHNIQUE_LABELS[new['technique']]}")
        return True

    def update(self) -> bool:
        """Run one frame; False once Enter (saved) or Esc (not saved) has closed the panel."""
        controls = self.services.controls
        self.row = move_row(controls, self.row, len(self.keys))
        for action, direction in (("left", -1), ("right", 1)):
            if controls.consume(action):
                self.change(self.keys[self.row], direction)
                self.services.audio.play("move")
        self.paint()
        if controls.consume("select"):
            if not self.save():
                return True
        elif not controls.consume("back"):
            return True
        destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
        self.root.removeNode()
        return False
