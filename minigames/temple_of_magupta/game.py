"""Temple of Magupta: the tunnel, the explorer, the speed indicators. Built only on the mini-game API.

Haptic feedback (``services.haptics``), augmentation of the tunnel's objects by collision: the falling stones and
the two walls are ``touchable``, so the body feels them where they meet it. A stone in the explorer's lane falls
on the head and shoulders as the explorer passes under it (and lands behind); a lane change refused at the edge
sways the explorer against the wall on that side. A hole in the floor gets the "miss" cue.
"""
from __future__ import annotations

import math

from direct.gui.DirectGui import DirectFrame

from game.minigame_api import Commands, MiniGame, Parameter

from .rules import LANES, ZONE_BAND, TempleRun, make_course, speed_zone

LANE_WIDTH_M = 1.2
SEGMENT_M = 6.0
HALF_WIDTH_M = 3.6
HEIGHT_M = 4.2
SHOW_AHEAD_M = 60.0          # items further than this are hidden (the torchlight does not reach)
DEBRIS_FALL_FROM_M = 10.0    # debris starts to fall when the explorer is this close
LANE_SHIFT_S = 0.5           # a lane change glides over half a second: nothing sudden on a treadmill
WALKING_RECORD_S = 1.0       # walking speed goes to the movement log every second
ZONE_COLOURS = {"red": (0.85, 0.2, 0.15, 1), "yellow": (0.95, 0.8, 0.15, 1), "green": (0.2, 0.8, 0.3, 1)}
STONE = [(0.45, 0.38, 0.3), (0.5, 0.42, 0.33)]
DEBRIS_TOP_M = HEIGHT_M - 0.9      # where a stone hangs before it falls
DEBRIS_HIT_M = 1.35                # its underside when it is over the explorer: on the head and shoulders ...
DEBRIS_GONE_M = -3.0               # ... and it lands behind, falling until the explorer is this far past it
WALL_SWAY_S = 0.6                  # a refused lane change sways the explorer against the wall and back ...
WALL_PRESS_M = 0.03                # ... pressing this far into it


def lane_x(index: int) -> float:
    return (index - LANES // 2) * LANE_WIDTH_M


def debris_z(ahead_m: float) -> float:
    """A stone's underside when the explorer is ``ahead_m`` before it: falling as under gravity (in distance),
    over the explorer's head and shoulders as the explorer passes under it, on the floor behind.

    >>> debris_z(DEBRIS_FALL_FROM_M) == DEBRIS_TOP_M, round(debris_z(0.0), 2), round(debris_z(DEBRIS_GONE_M), 2)
    (True, 1.35, 0.0)
    """
    fallen = max(0.0, DEBRIS_FALL_FROM_M - ahead_m)
    k = (DEBRIS_TOP_M - DEBRIS_HIT_M) / DEBRIS_FALL_FROM_M ** 2
    return max(0.0, DEBRIS_TOP_M - k * fallen ** 2)


class TempleOfMagupta(MiniGame):
    name = "Temple of Magupta"
    description = ("Walk through the collapsing tunnel to the room at its end. Your walking speed on the "
                   "treadmill drives the explorer; say \"left\" or \"right\" to change lane.")
    rationale = ("Physical reconditioning: voluntary walking faster than the patient's baseline, for long "
                 "enough to train. Lanes change by voice so the gait and the trapezius stay undisturbed.")
    signals = ("gait.speed_kmh",)
    site = "temple"
    haptics_hud_pos = (1.47, 0.05)    # the tactors' figure, at the right edge between the timer and the panels
    baseline_measures = {"mean_speed_kmh": "walking_speed_kmh"}
    parameters = {
        "baseline_kmh": Parameter(float, 3.5, "Baseline walking speed", unit="km/h", range=(0.5, 8.0), step=0.1,
                                  default_from="baseline.walking_speed_kmh",
                                  description="Yellow zone centre: the patient's comfortable speed."),
        "time_limit_s": Parameter(int, 180, "Time limit", unit="s", range=(60, 1200), step=15),
        "length_m": Parameter(int, 300, "Tunnel length", unit="m", range=(60, 2000), step=20),
        "max_speed_m_s": Parameter(float, 6.0, "Explorer's top speed", unit="m/s", range=(2.0, 12.0), step=0.5),
        "artifacts_per_100m": Parameter(float, 10.0, "Artifacts per 100 m", range=(0.0, 40.0), step=1.0),
        "obstacles_per_100m": Parameter(float, 5.0, "Holes and debris per 100 m", range=(0.0, 30.0), step=1.0),
        "seed": Parameter(int, 1, "Tunnel layout", range=(1, 999)),
    }

    @property
    def time_left_s(self):
        """The run's time left (the API's property: the station shows it); None before the run is built."""
        run = getattr(self, "run", None)
        return run.time_left_s if run is not None else None

    # --- start -----------------------------------------------------------------------------------
    def start(self, services):
        super().start(services)
        p = services.params
        types = list(services.rewards.types)
        course = make_course(p["length_m"], types[:3], p["artifacts_per_100m"], p["obstacles_per_100m"], p["seed"])
        self.run = TempleRun(course, p["length_m"], p["time_limit_s"], p["baseline_kmh"], p["max_speed_m_s"])
        self.lane_x_m = lane_x(self.run.lanes.index)
        self.commands = Commands(services)
        self.elapsed_s = self.record_timer_s = 0.0
        self.message_s = 0.0
        self.sway_m, self.sway_s = 0.0, WALL_SWAY_S
        self._build_tunnel()
        self._build_items()
        self._build_hud()
        services.audio.play("start")

    def _build_tunnel(self):
        s, world, length = self.services.shapes, self.services.world, self.services.params["length_m"]
        tunnel = world.attachNewNode("tunnel")
        walls = {side: world.attachNewNode(f"wall-{'left' if side < 0 else 'right'}") for side in (-1, 1)}
        for i in range(int(length // SEGMENT_M) + 4):
            y = i * SEGMENT_M
            colour = STONE[i % 2]
            floor = s.box(2 * HALF_WIDTH_M, SEGMENT_M, 0.2, colour)
            floor.reparentTo(tunnel)
            floor.setPos(0, y + SEGMENT_M / 2, -0.2)
            for side in (-1, 1):
                wall = s.box(0.4, SEGMENT_M, HEIGHT_M, STONE[(i + 1) % 2])
                wall.reparentTo(walls[side])
                wall.setPos(side * HALF_WIDTH_M, y + SEGMENT_M / 2, 0)
                if i % 2 == 0:
                    torch = s.sphere(0.18, (1.0, 0.6, 0.15), rings=4, segments=6)
                    torch.reparentTo(tunnel)
                    torch.setPos(side * (HALF_WIDTH_M - 0.3), y, 2.6)
                    torch.setLightOff()
            beam = s.box(2 * HALF_WIDTH_M, 0.5, 0.4, (0.35, 0.28, 0.22))
            beam.reparentTo(tunnel)
            beam.setPos(0, y, HEIGHT_M - 0.4)
            ceiling = s.box(2 * HALF_WIDTH_M, SEGMENT_M, 0.3, (0.3, 0.25, 0.2))
            ceiling.reparentTo(tunnel)
            ceiling.setPos(0, y + SEGMENT_M / 2, HEIGHT_M)
        tunnel.flattenStrong()
        for wall in walls.values():
            wall.flattenStrong()
            self.services.haptics.touchable(wall, intensity=0.8, name=wall.getName())
        room = world.attachNewNode("room")       # the bright room at the end: the goal in sight
        room.setPos(0, length + 2, 0)
        back = s.box(2 * HALF_WIDTH_M + 2, 0.5, HEIGHT_M + 2, (1.0, 0.85, 0.35))
        back.reparentTo(room)
        back.setPos(0, 8, -0.2)
        back.setLightOff()
        sun = s.cylinder(1.4, 0.2, (1.0, 0.5, 0.1), segments=16)
        sun.reparentTo(room)
        sun.setPos(0, 7.6, 2.3)
        sun.setP(90)
        sun.setLightOff()

    def _build_items(self):
        s, rewards = self.services.shapes, self.services.rewards
        self.item_nodes = {}
        self.debris = [item for item in self.run.course if item.kind == "debris"]
        for item in self.run.course:
            x, y = lane_x(item.lane), item.distance_m
            if item.kind == "hole":
                node = s.box(1.0, 1.4, 0.03, (0.02, 0.02, 0.02))
                node.setPos(x, y, 0.0)
            elif item.kind == "debris":
                node = s.box(0.9, 0.9, 0.8, (0.4, 0.36, 0.32))
                node.setPos(x, y, DEBRIS_TOP_M)
                node.setHpr(20, 10, 5)
                self.services.haptics.touchable(node, intensity=1.0, name="stone")
            else:
                node = s.octahedron(0.3, rewards.colour(item.kind))
                node.setPos(x, y, 0.9)
                node.setLightOff()
            node.reparentTo(self.services.world)
            node.hide()
            self.item_nodes[item] = node

    def _build_hud(self):
        hud, rewards = self.services.hud, self.services.rewards
        hud.title(self.name)
        self.time_text = hud.text("", (1.45, 0.62), scale=0.11)
        self.distance_text = hud.text("", (-1.35, 0.62), scale=0.08)
        self.message = hud.text("", (0, 0.4), scale=0.1, fg=(1, 0.85, 0.3, 1))
        hud.panel(-1.75, 0.2, -0.98, -0.56)
        hud.text("Explorer", (-1.68, -0.66), align="left", scale=0.068)
        hud.text("You", (-1.68, -0.86), align="left", scale=0.068)
        self.explorer_bar = hud.bar((-1.25, -0.68), (1.3, 0.07), vertical=False)
        # The patient's indicator: the three zones around the baseline, with a marker at the current speed.
        scale_w, self.scale_max = 1.3, 2.0          # the scale runs from 0 to twice the baseline
        self.scale = DirectFrame(parent=hud.root, frameColor=(0, 0, 0, 0), pos=(-1.25, 0, -0.88))
        bounds = [(0.0, 1 - ZONE_BAND, "red"), (1 - ZONE_BAND, 1 + ZONE_BAND, "yellow"),
                  (1 + ZONE_BAND, self.scale_max, "green")]
        for low, high, zone in bounds:
            DirectFrame(parent=self.scale, frameColor=ZONE_COLOURS[zone],
                        frameSize=(low / self.scale_max * scale_w, high / self.scale_max * scale_w, 0, 0.07))
        self.scale_width = scale_w
        self.you_marker = DirectFrame(parent=self.scale, frameColor=(1, 1, 1, 1), frameSize=(-0.012, 0.012, -0.03, 0.1))
        hud.panel(0.3, 1.75, -0.98, -0.56)
        self.counters = {}
        for i, kind in enumerate(list(rewards.types)[:3]):
            DirectFrame(parent=hud.root, frameColor=(*rewards.colour(kind), 1), frameSize=(-0.03, 0.03, -0.03, 0.03),
                        pos=(0.38, 0, -0.64 - i * 0.11))
            self.counters[kind] = hud.text("", (0.45, -0.665 - i * 0.11), align="left", scale=0.066)

    # --- frame -----------------------------------------------------------------------------------
    def update(self, dt_s):
        services, run = self.services, self.run
        bus = services.bus
        self._lane_commands()
        patient_kmh = float(bus.value("gait.speed_kmh", 0.0))
        for event in run.step(dt_s, patient_kmh):
            self._on_event(event)
        self.elapsed_s += dt_s
        self.record_timer_s += dt_s
        if self.record_timer_s >= WALKING_RECORD_S:
            self.record_timer_s = 0.0
            services.log.record("walking", t_s=round(self.elapsed_s, 2), speed_kmh=round(patient_kmh, 2),
                                zone=speed_zone(patient_kmh, run.baseline_kmh),
                                explorer_m_s=round(run.speed_m_s, 2), distance_m=round(run.distance_m, 1))
        self._animate(dt_s)
        self._paint_hud(patient_kmh, dt_s)
        if run.done:
            self._finish()

    def _lane_commands(self):
        for command in self.commands.poll():
            moved = self.run.lanes.move(command)
            self.services.audio.play("move" if moved else "refuse")
            if not moved and command in ("left", "right"):
                self._sway_to_wall(command)

    def _sway_to_wall(self, side):
        """The explorer sways against the wall on that side and back: the body meets the wall (a collision the
        haptics feel), however the patient holds the arms."""
        avatar, world = self.services.avatar, self.services.world
        bounds = avatar.root.getTightBounds(world)
        if bounds is None:
            return
        inner = HALF_WIDTH_M - 0.2                    # the wall's face
        if side == "left":
            self.sway_m = -(bounds[0].x + inner + WALL_PRESS_M)
        else:
            self.sway_m = inner - bounds[1].x + WALL_PRESS_M
        self.sway_s = 0.0

    def _on_event(self, event):
        services = self.services
        if event.kind == "artifact":
            services.rewards.collect(event.item.kind, reason="found in the tunnel")
            self.item_nodes[event.item].hide()
        elif event.kind == "collision":
            what = "A hole in the floor" if event.item.kind == "hole" else "Falling stones"
            self._say(f"{what}: 5 seconds lost")
            if event.item.kind == "hole":
                services.haptics.cue("miss")       # a stone is felt where it meets the body (collision)
            services.audio.play("warning")
            services.log.record("collision", obstacle=event.item.kind, distance_m=round(event.item.distance_m, 1))

    def _say(self, text):
        self.message.setText(text)
        self.message_s = 2.5

    def _animate(self, dt_s):
        run, services = self.run, self.services
        target = lane_x(run.lanes.index)
        self.lane_x_m += (target - self.lane_x_m) * min(1.0, dt_s / LANE_SHIFT_S * 3)
        avatar = services.avatar
        self.sway_s = min(WALL_SWAY_S, self.sway_s + dt_s)
        sway = self.sway_m * math.sin(math.pi * self.sway_s / WALL_SWAY_S)
        avatar.root.setPos(self.lane_x_m + sway, run.distance_m, 0.0)
        phase = run.distance_m / 1.4 * 2 * math.pi
        swing = 28 * math.sin(phase) * min(1.0, run.speed_m_s / 2.0)
        if not avatar.tracked:
            # No body pose on this rig: a walking figure. A tracked body is left as the patient moves it (its
            # calibrated rest pose is a T-pose, so these local swings would hold its arms out sideways).
            avatar.apply_pose({"thigh_l": (0, swing, 0), "thigh_r": (0, -swing, 0),
                               "upper_arm_l": (0, -swing * 0.8, 0), "upper_arm_r": (0, swing * 0.8, 0)})
        services.camera.setPos(self.lane_x_m * 0.5, run.distance_m - 5.5, 2.6)
        services.camera.lookAt(self.lane_x_m * 0.5, run.distance_m + 6.0, 1.2)
        for item in run.upcoming(SHOW_AHEAD_M):
            node = self.item_nodes[item]
            node.show()
            if item.kind not in ("hole", "debris"):
                node.setH(self.elapsed_s * 120)
        for item in self.debris:
            ahead = item.distance_m - run.distance_m
            if DEBRIS_GONE_M - 1.0 < ahead < DEBRIS_FALL_FROM_M:
                self.item_nodes[item].setZ(debris_z(ahead))

    def _paint_hud(self, patient_kmh, dt_s):
        run, rewards = self.run, self.services.rewards
        minutes, seconds = divmod(int(math.ceil(run.time_left_s)), 60)
        self.time_text.setText(f"{minutes}:{seconds:02d}")
        self.time_text["fg"] = (1, 0.4, 0.3, 1) if run.time_left_s < 20 else (1, 1, 1, 1)
        self.distance_text.setText(f"Room in {max(0, run.length_m - run.distance_m):.0f} m")
        self.explorer_bar.set(run.speed_m_s / run.max_speed_m_s,
                              ZONE_COLOURS[speed_zone(patient_kmh, run.baseline_kmh)])
        ratio = min(self.scale_max, patient_kmh / run.baseline_kmh)
        self.you_marker.setX(ratio / self.scale_max * self.scale_width)
        for kind, label in self.counters.items():
            label.setText(f"{rewards.label(kind)}: {rewards.total(kind)}  ({rewards.to_next_bonus(kind)} to a bonus)")
        if self.message_s > 0:
            self.message_s -= dt_s
            if self.message_s <= 0:
                self.message.setText("")

    def _finish(self):
        run, services = self.run, self.services
        if run.success:
            services.rewards.collect("mask", reason="reached the room")
            services.audio.play("bonus")
            self.finish(True, [f"You reached the room with {run.time_left_s:.0f} s to spare.",
                               f"Mean walking speed {run.mean_speed_kmh():.1f} km/h "
                               f"(baseline {run.baseline_kmh:.1f})."])
        else:
            self.finish(False, [f"The tunnel closed {run.length_m - run.distance_m:.0f} m before the room.",
                                "You keep everything you found."])

    def effort_fraction(self):
        total = sum(self.run.zone_time_s.values())
        return 0.0 if total == 0 else (self.run.zone_time_s["yellow"] + self.run.zone_time_s["green"]) / total

    def measures(self):
        run = self.run
        total = max(1e-9, sum(run.zone_time_s.values()))
        return {"mean_speed_kmh": round(run.mean_speed_kmh(), 2), "green_time_pct": round(
            100 * run.zone_time_s["green"] / total, 1), "collisions": run.collisions,
            "distance_m": round(run.distance_m, 1), "time_used_s": round(run.time_limit_s - run.time_left_s, 1)}
