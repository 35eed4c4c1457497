"""The patient's own progress, on the ship: plain words and pictures, first session against now.

Each measured movement gets two bars (where the patient started, where they are now) against the goal
line, and one sentence. Esc returns to the ship.
"""
from __future__ import annotations

from direct.gui.DirectGui import DirectFrame

from game.hud import GREEN, GREY, WHITE, YELLOW
from game.units import quantity
from profiles.parameters import PARAMETERS
from scenes.base import Scene

SHOWN = ["walking_speed_kmh", "reach_height_left_m", "reach_height_right_m", "cervical_flexion_deg",
         "cervical_rotation_deg", "cervical_lateral_deg"]
WORDS = {"walking_speed_kmh": "You walk {delta} faster than at the start",
         "reach_height_left_m": "Your left hand reaches {cm:.0f} cm higher",
         "reach_height_right_m": "Your right hand reaches {cm:.0f} cm higher",
         "cervical_flexion_deg": "You nod {delta} further",
         "cervical_rotation_deg": "You turn your head {delta} further",
         "cervical_lateral_deg": "You tilt your head {delta} further"}
ROW_TOP, ROW_HEIGHT = 0.6, 0.24       # six rows from under the title bar down to the key line
SMALL = 0.066
LABEL_TEXT = 0.07
VALUES_WIDTH = 0.55                   # room for "start 151°" / "now 4.35 km/h"
WORDS_WIDTH = 0.95                    # the sentence's column: about 30 characters a line


def sentence(name: str, start: float, now: float) -> str:
    """One plain sentence about a parameter's progress.

    >>> sentence("cervical_rotation_deg", 118.0, 151.0), sentence("walking_speed_kmh", 3.1, 3.1)
    ('You turn your head 33° further', 'Keep going: every session counts')
    """
    delta = now - start
    if delta <= 0:
        return "Keep going: every session counts"
    return WORDS[name].format(delta=quantity(delta, PARAMETERS[name].unit, 2), cm=delta * 100)


class ProgressScene(Scene):
    name = "progress"
    background = (0.08, 0.14, 0.22, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        profile = services.profile
        hud.title(f"Your progress, {profile.alias}")
        first = profile.first_baselines()
        rows = [n for n in SHOWN if n in profile.baselines]
        if not rows:
            hud.text("Nothing measured yet: your therapist measures your starting point in Configure.",
                     (0, 0.2), wordwrap=24, fg=GREY)
        # Columns from the left: the parameter, its two bars with the goal line, the two values, the sentence.
        label_x = -services.aspect + 0.08
        labels = [hud.text(PARAMETERS[name].label, (label_x, ROW_TOP - i * ROW_HEIGHT - 0.07), align="left",
                           scale=LABEL_TEXT) for i, name in enumerate(rows[:6])]
        bar_x = label_x + max((label.textNode.getWidth() * LABEL_TEXT for label in labels), default=0.0) + 0.08
        bar_width = max(0.35, services.aspect - 0.08 - bar_x - 0.08 - VALUES_WIDTH - WORDS_WIDTH)
        values_x = bar_x + bar_width + 0.08
        words_x = values_x + VALUES_WIDTH
        words_wrap = (services.aspect - 0.08 - words_x) / SMALL
        for i, name in enumerate(rows[:6]):
            p = PARAMETERS[name]
            y = ROW_TOP - i * ROW_HEIGHT
            start, now, goal = first.get(name, profile.baselines[name]), profile.baselines[name], profile.goal(name)
            scale = max(start, now, goal) * 1.1 or 1.0
            for j, (value, colour, label) in enumerate(((start, GREY, "start"), (now, GREEN, "now"))):
                bar = DirectFrame(parent=hud.root, frameColor=colour, frameSize=(0, bar_width * value / scale, 0, 0.07),
                                  pos=(bar_x, 0, y - 0.02 - j * 0.09))
                bar.setTransparency(True)
                hud.text(f"{label} {quantity(value, p.unit)}", (values_x, y - j * 0.09 - 0.005), align="left",
                         scale=SMALL, fg=WHITE)
            DirectFrame(parent=hud.root, frameColor=YELLOW, frameSize=(-0.006, 0.006, -0.12, 0.09),
                        pos=(bar_x + bar_width * goal / scale, 0, y - 0.02))
            words = sentence(name, start, now) + (": goal reached!" if now >= goal else "")
            hud.text(words, (words_x, y - 0.02), align="left", scale=SMALL,
                     fg=YELLOW if now > start else GREY, wordwrap=words_wrap)
        hud.text("yellow line: your goal      Esc: back to the ship", (0, -0.92), fg=GREY, scale=SMALL)

    def update(self, dt_s):
        super().update(dt_s)
        if self.services.controls.consume("back") or self.services.controls.consume("select"):
            self.services.flow.go("Ship")
