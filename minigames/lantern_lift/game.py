"""Lantern Lift, the scene and its feedback. Everything it uses comes from ``services``.

Haptic feedback, the example to copy: ``services.haptics`` is always there and does nothing without a device (or
with feedback switched off for the patient or this game), so a game just calls it. Here a hand on its way up is
guided towards the golden line (``guide`` every frame, ``stop_guiding`` once it is there or back down), crossing the
line gets the "range_reached" cue on the sleeve, each lantern lit the "success" cue.
"""
from __future__ import annotations

import math

from game.minigame_api import MiniGame, Parameter

from .rules import LiftCounter

ARTIFACT_BY_SIDE = {"left": "shell", "right": "coin"}   # the arm chosen decides what is found
LANTERN_SPACING_M = 3.0
FOREARM = {"left": "forearm_l", "right": "forearm_r"}   # the avatar's segments guided up
FOREARM_M = 0.27              # the elbow is this far below the wrist with the arm overhead
RISING_M = 1.2                # a wrist above this (and below the line) is on its way up: guide it
LIT = (1.0, 0.85, 0.3, 1)
UNLIT = (0.25, 0.25, 0.3, 1)


class LanternLift(MiniGame):
    name = "Lantern Lift"
    description = "Light every lantern on the lagoon pier by raising a hand above the golden line."
    rationale = ("Repeated overhead reaching with a full return between lifts, for shoulder mobility and "
                 "confidence in lifting the arms; either arm may be used.")
    signals = ("reach.left.height_m", "reach.right.height_m")
    site = "lagoon"
    haptics_hud_pos = (-1.2, 0.1)     # the tactors' figure, beside the left bar (clear of the hint and the lanterns)
    parameters = {
        "lanterns": Parameter(int, 6, "Lanterns to light", unit="lifts", range=(2, 20),
                              description="How many lifts make the game."),
        "target_height_m": Parameter(float, 1.85, "Height of the line", unit="m", range=(1.2, 2.5), step=0.05,
                                     default_from="goal.reach_height_m",
                                     description="The wrist must rise above this height."),
        "hold_s": Parameter(float, 0.3, "Hold above the line", unit="s", range=(0.0, 3.0), step=0.1),
        "time_limit_s": Parameter(int, 120, "Time limit", unit="s", range=(30, 900), step=10),
    }

    def start(self, services):
        super().start(services)
        p = services.params
        self.counter = LiftCounter(p["target_height_m"], p["hold_s"])
        self.lit = 0
        self.time_left_s = float(p["time_limit_s"])
        self.best_m = {"left": 0.0, "right": 0.0}
        self.above = {"left": False, "right": False}       # which hand is above the line (for the haptic cue)
        self._build_world()
        hud = services.hud
        hud.title(self.name)
        hud.panel(-1.75, 1.75, -0.98, -0.7)
        self.count_text = hud.text("", (-1.2, -0.86))
        self.time_text = hud.text("", (1.2, -0.86))
        self.hint = hud.text("Raise a hand above the golden line", (0, 0.6), scale=0.09)
        self.bars = {side: hud.bar((x, -0.55), (0.09, 1.0)) for side, x in (("left", -1.65), ("right", 1.56))}
        for bar in self.bars.values():
            bar.set_marker(self.counter.progress(p["target_height_m"]) * 0.99)
        hud.text("L", (-1.605, -0.66), scale=0.07)
        hud.text("R", (1.605, -0.66), scale=0.07)
        services.audio.play("start")

    def _build_world(self):
        s, world = self.services.shapes, self.services.world
        water = s.disc(300, (0.06, 0.25, 0.45))
        water.reparentTo(world)
        count = self.services.params["lanterns"]
        for i in range(count + 3):
            plank = s.box(3.2, 0.95, 0.15, (0.55, 0.38, 0.22) if i % 2 else (0.62, 0.43, 0.25))
            plank.reparentTo(world)
            plank.setPos(0, i * 1.0 * LANTERN_SPACING_M / 1.5, 0.0)
        self.lanterns = []
        for i in range(count):
            side = -1 if i % 2 == 0 else 1
            post = s.cylinder(0.08, 2.4, (0.3, 0.2, 0.12), segments=6)
            post.reparentTo(world)
            post.setPos(side * 1.9, 4 + i * LANTERN_SPACING_M, 0)
            lamp = s.sphere(0.35, (1, 1, 1), rings=5, segments=8)
            lamp.reparentTo(post)
            lamp.setZ(2.6)
            lamp.setColorScale(*UNLIT)
            lamp.setLightOff()
            self.lanterns.append(lamp)
        line = s.box(3.6, 0.05, 0.05, (1.0, 0.8, 0.1), centred_z=True)
        line.reparentTo(world)
        line.setPos(0, 1.2, self.services.params["target_height_m"])
        line.setLightOff()
        avatar = self.services.avatar
        avatar.root.setPos(0, 0, 0.08)
        self.services.camera.setPos(0, -4.6, 2.3)
        self.services.camera.lookAt(0, 3.0, 1.6)

    def update(self, dt_s):
        bus = self.services.bus
        heights = {side: bus.value(f"reach.{side}.height_m") for side in ("left", "right")}
        self.time_left_s -= dt_s
        for side, height in heights.items():
            if height is not None:
                self.best_m[side] = max(self.best_m[side], height)
                self.bars[side].set(self.counter.progress(height) * 0.99,
                                    (0.2, 0.8, 0.3, 1) if height >= self.counter.target_m else (0.9, 0.7, 0.2, 1))
        haptics = self.services.haptics
        for side, height in heights.items():
            above = height is not None and height >= self.counter.target_m
            if above and not self.above[side]:
                haptics.cue("range_reached")        # felt on the arm the moment the line is crossed
            self.above[side] = above
            if haptics.enabled and height is not None and RISING_M < height < self.counter.target_m:
                # Where the elbow is when the wrist is on the line: the avatar stands on the pier.
                avatar, world = self.services.avatar, self.services.world
                elbow = avatar.joint(FOREARM[side]).getPos(world)
                line_z = avatar.root.getZ(world) + self.counter.target_m - FOREARM_M
                haptics.guide(FOREARM[side], target_position_m=(elbow.x, elbow.y, line_z))
            else:
                haptics.stop_guiding(FOREARM[side])
        lift = self.counter.update(dt_s, heights)
        if lift:
            side, peak_m = lift
            lamp = self.lanterns[self.lit]
            lamp.setColorScale(*LIT)
            self.services.audio.play_at("lantern", lamp)
            self.services.rewards.collect(ARTIFACT_BY_SIDE[side], reason=f"{side} lift")
            self.services.haptics.cue("success")
            self.services.log.record("reach", arm=side, peak_height_m=peak_m, lantern=self.lit + 1)
            self.lit += 1
        for i, lamp in enumerate(self.lanterns[: self.lit]):
            lamp.setScale(1.0 + 0.08 * math.sin(self.time_left_s * 4 + i))
        total = len(self.lanterns)
        self.count_text.setText(f"Lanterns {self.lit} / {total}")
        minutes, seconds = divmod(max(0, int(math.ceil(self.time_left_s))), 60)
        self.time_text.setText(f"Time {minutes}:{seconds:02d}")
        if self.lit >= total:
            self.services.rewards.collect("jade", reason="all lanterns lit")
            self.finish(True, [f"All {total} lanterns are lit.",
                               f"Highest reach: left {self.best_m['left']:.2f} m, right {self.best_m['right']:.2f} m."])
        elif self.time_left_s <= 0:
            self.finish(False, [f"{self.lit} of {total} lanterns lit before the night fell."])

    def effort_fraction(self) -> float:
        return self.lit / max(1, len(self.lanterns))

    def measures(self):
        return {"lanterns_lit": self.lit, "best_left_m": round(self.best_m["left"], 3),
                "best_right_m": round(self.best_m["right"], 3)}
