"""The patient's own progress, on the ship: plain words and pictures, first session against now.

Each measured movement gets two bars (where the patient started, where they are now) against the goal
line, and one sentence. Esc returns to the ship.
"""
from __future__ import annotations

from direct.gui.DirectGui import DirectFrame

from game.hud import GREEN, GREY, WHITE, YELLOW
from profiles.parameters import PARAMETERS
from scenes.base import Scene

SHOWN = ["walking_speed_kmh", "reach_height_left_m", "reach_height_right_m", "cervical_flexion_deg",
         "cervical_rotation_deg", "cervical_lateral_deg"]
WORDS = {"walking_speed_kmh": "You walk {delta:.1f} km/h faster than at the start",
         "reach_height_left_m": "Your left hand reaches {cm:.0f} cm higher",
         "reach_height_right_m": "Your right hand reaches {cm:.0f} cm higher",
         "cervical_flexion_deg": "You nod {delta:.0f} degrees further",
         "cervical_rotation_deg": "You turn your head {delta:.0f} degrees further",
         "cervical_lateral_deg": "You tilt your head {delta:.0f} degrees further"}


def sentence(name: str, start: float, now: float) -> str:
    delta = now - start
    if delta <= 0:
        return "Keep going: every session counts"
    return WORDS[name].format(delta=delta, cm=delta * 100)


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
        top, height = 0.6, 0.24
        for i, name in enumerate(rows[:6]):
            p = PARAMETERS[name]
            y = top - i * height
            start, now, goal = first.get(name, profile.baselines[name]), profile.baselines[name], profile.goal(name)
            scale = max(start, now, goal) * 1.1 or 1.0
            hud.text(p.label, (-1.7, y - 0.07), align="left", scale=0.07)
            width = 0.8
            for j, (value, colour, label) in enumerate(((start, GREY, "start"), (now, GREEN, "now"))):
                bar = DirectFrame(parent=hud.root, frameColor=colour,
                                  frameSize=(0, width * value / scale, 0, 0.07), pos=(-0.75, 0, y - 0.02 - j * 0.09))
                bar.setTransparency(True)
                hud.text(f"{label} {value:g} {p.unit}", (-0.7 + width * value / scale, y - j * 0.09 - 0.005),
                         align="left", scale=0.066, fg=WHITE)
            DirectFrame(parent=hud.root, frameColor=YELLOW, frameSize=(-0.006, 0.006, -0.12, 0.09),
                        pos=(-0.75 + width * goal / scale, 0, y - 0.02))
            words = sentence(name, start, now) + (": goal reached!" if now >= goal else "")
            hud.text(words, (0.72, y - 0.02), align="left", scale=0.066,
                     fg=YELLOW if now > start else GREY, wordwrap=15)
        hud.text("yellow line: your goal      Esc: back to the ship", (0, -0.92), fg=GREY, scale=0.066)

    def update(self, dt_s):
        super().update(dt_s)
        if self.services.controls.consume("back") or self.services.controls.consume("select"):
            self.services.flow.go("Ship")
