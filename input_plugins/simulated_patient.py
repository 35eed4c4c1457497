"""A simulated patient: a virtual person on a treadmill, driven by keys or by an autopilot.

It publishes the same signals a real rig does (walking speed, wrist positions and reach heights, head
angles and their velocities, trapezius EMG envelopes, spoken commands and the whole pose), so the game
runs on a machine with no hardware. It can point, too: each arm has an azimuth as well as an elevation
(`set_targets`), and it publishes where its head and shoulders are (``head.pos_m``, ``shoulder.<side>.pos_m``),
which the menus' body pointer needs. As the skeleton tracker does (`mocap.parameters.movement`), it
publishes each reach's top, ``reach.<side>.peak_m`` and ``reach.<side>.above_shoulder_m``, on the frame
the top is confirmed: the shoulder's height is what Face of Cronos measures reaches against. The
default rig feeds it, as simulated marker clouds, through the real tracker instead.

>>> from input_plugins.bus import SignalBus
>>> from input_plugins.clock import SteppedClock
>>> clock = SteppedClock(); bus = SignalBus(clock)
>>> patient = SimulatedPatient(bus)
>>> patient.update(0.1, held={"reach_left"})
>>> bus.value("reach.left.height_m") > patient.body.rest_wrist_height_m
True
>>> patient.elevation_deg["right"], patient.azimuth_deg["right"] = 90.0, 90.0     # the right arm out to the side
>>> patient.publish(0.1)
>>> [round(v, 2) for v in bus.value("hand.right.pos_m")], bus.value("shoulder.right.pos_m")
([0.85, 0.0, 1.45], (0.2, 0.0, 1.45))
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Set
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mocap.parameters.reach import ReachDetector


class Publisher(Protocol):
    """Where the simulated patient publishes: the game's SignalBus, or the node that turns publishes into samples."""

    def publish(self, name: str, value: Any, unit: str | None = None, time_s: float | None = None) -> None: ...

    def value(self, name: str, default: Any = None) -> Any: ...

# Tunable constants -------------------------------------------------------------------------------
ARM_RAISE_DPS = 120.0        # how fast a held key lifts the simulated arm (deg/s)
ARM_LOWER_DPS = 160.0        # how fast it falls back when released (deg/s)
MAX_AZIMUTH_DEG = 90.0       # an arm swings from straight ahead to out to its side, or across the body as far
HEAD_DPS = 60.0              # head movement speed while a key is held (deg/s)
HEAD_RETURN_PER_S = 2.0      # head drifts back to neutral at this rate (1/s) when no key is held
SPEED_STEP_KMH_PER_S = 1.5   # treadmill speed change while a speed key is held
MAX_SPEED_KMH = 8.0
EMG_REST_UV = 6.0            # relaxed trapezius RMS; chronic-pain patients sit higher than healthy ones
EMG_PER_ELEVATION_UV = 0.45  # RMS added per degree of arm elevation
EMG_COCONTRACTION = 0.25     # fraction of one side's activation that spills into the other
EMG_RELAX_TAU_S = 1.2        # slow relaxation after a reach (time constant)

#: One-shot actions that become a spoken command on the bus.
SPOKEN = {"say_left": "left", "say_right": "right", "say_go": "go", "say_stop": "stop"}


@dataclass
class Body:
    """Anthropometry of the simulated person (metres)."""

    shoulder_height_m: float = 1.45
    shoulder_half_width_m: float = 0.20
    arm_length_m: float = 0.65
    head_above_shoulder_m: float = 0.17      # the eyes' height over the shoulders' (where a pointing ray starts)

    @property
    def rest_wrist_height_m(self) -> float:
        return self.shoulder_height_m - self.arm_length_m


class SimulatedPatient:
    """Turns held actions (or the autopilot) into body motion and publishes it on the bus."""

    def __init__(self, bus: Publisher, body: Body | None = None, seed: int = 7) -> None:
        self.bus = bus
        self.body = body or Body()
        self.rng = np.random.default_rng(seed)
        self.speed_kmh = 3.0
        self.elevation_deg = {"left": 0.0, "right": 0.0}   # 0 = arm hanging, 180 = straight overhead
        self.azimuth_deg = {"left": 0.0, "right": 0.0}     # 0 = raised straight ahead, +90 = out to the right
        self.head_deg = {"flexion": 0.0, "rotation": 0.0, "lateral": 0.0}
        self.emg_uv = {"left": EMG_REST_UV, "right": EMG_REST_UV}
        self.walk_phase = 0.0
        #: False simulates unplugged sensors: the body still moves, nothing reaches the bus
        self.connected = True
        self.time_s = 0.0
        self._reaches = {side: ReachDetector(side) for side in ("left", "right")}

    # --- stepping --------------------------------------------------------------------------------
    def update(self, dt_s: float, held: Set[str] = frozenset(), pressed: Iterable[str] = ()) -> None:
        """Advance the body by ``dt_s`` with the actions in ``held`` and one-shot ``pressed``."""
        if "speed_up" in held:
            self.speed_kmh = min(MAX_SPEED_KMH, self.speed_kmh + SPEED_STEP_KMH_PER_S * dt_s)
        if "speed_down" in held:
            self.speed_kmh = max(0.0, self.speed_kmh - SPEED_STEP_KMH_PER_S * dt_s)
        for side in ("left", "right"):
            rate = ARM_RAISE_DPS if f"reach_{side}" in held else -ARM_LOWER_DPS
            self.elevation_deg[side] = float(np.clip(self.elevation_deg[side] + rate * dt_s, 0.0, 175.0))
        self._move_head(dt_s, held)
        self._update_emg(dt_s)
        self.walk_phase = (self.walk_phase + dt_s * self.speed_kmh / 3.6 / 1.4) % 1.0
        for action in pressed:
            if action in SPOKEN:
                self.say(SPOKEN[action])
        self.publish(dt_s)

    def set_targets(self, dt_s: float, speed_kmh: float | None = None, elevation_deg: dict | None = None,
                    head_deg: dict | None = None, azimuth_deg: dict | None = None) -> None:
        """Move towards explicit targets (the autopilot's way of steering), then publish. An arm not named in
        ``azimuth_deg`` swings back to straight ahead."""
        if speed_kmh is not None:
            step = SPEED_STEP_KMH_PER_S * dt_s
            self.speed_kmh += float(np.clip(speed_kmh - self.speed_kmh, -step, step))
        for side, target in (elevation_deg or {}).items():
            rate = ARM_RAISE_DPS if target > self.elevation_deg[side] else ARM_LOWER_DPS
            delta = float(np.clip(target - self.elevation_deg[side], -rate * dt_s, rate * dt_s))
            self.elevation_deg[side] += delta
        for side in ("left", "right"):
            target = float(np.clip((azimuth_deg or {}).get(side, 0.0), -MAX_AZIMUTH_DEG, MAX_AZIMUTH_DEG))
            step = ARM_RAISE_DPS * dt_s
            self.azimuth_deg[side] += float(np.clip(target - self.azimuth_deg[side], -step, step))
        for axis, target in (head_deg or {}).items():
            delta = float(np.clip(target - self.head_deg[axis], -HEAD_DPS * dt_s, HEAD_DPS * dt_s))
            self.head_deg[axis] += delta
        self._update_emg(dt_s)
        self.walk_phase = (self.walk_phase + dt_s * self.speed_kmh / 3.6 / 1.4) % 1.0
        self.publish(dt_s)

    def say(self, word: str) -> None:
        if self.connected:
            self.bus.publish("speech.command", word)

    def _move_head(self, dt_s: float, held: Set[str]) -> None:
        keys = {"flexion": ("head_flex", "head_ext"), "rotation": ("head_rot_left", "head_rot_right"),
                "lateral": ("head_lat_left", "head_lat_right")}
        for axis, (plus, minus) in keys.items():
            direction = (plus in held) - (minus in held)
            if direction:
                self.head_deg[axis] = float(np.clip(self.head_deg[axis] + direction * HEAD_DPS * dt_s, -80, 80))
            else:
                self.head_deg[axis] *= math.exp(-HEAD_RETURN_PER_S * dt_s)

    def _update_emg(self, dt_s: float) -> None:
        drive = {s: EMG_REST_UV + EMG_PER_ELEVATION_UV * self.elevation_deg[s] for s in ("left", "right")}
        target = {
            "left": drive["left"] + EMG_COCONTRACTION * (drive["right"] - EMG_REST_UV),
            "right": drive["right"] + EMG_COCONTRACTION * (drive["left"] - EMG_REST_UV),
        }
        for side in ("left", "right"):
            # Activation rises quickly but relaxes slowly, as the study saw in chronic-pain patients.
            tau = 0.15 if target[side] > self.emg_uv[side] else EMG_RELAX_TAU_S
            self.emg_uv[side] += (target[side] - self.emg_uv[side]) * (1.0 - math.exp(-dt_s / tau))

    # --- publishing ------------------------------------------------------------------------------
    def shoulder_position_m(self, side: str) -> tuple[float, float, float]:
        """The shoulder joint (x right, y forward, z up; the patient stands at the origin facing +y)."""
        return (self.body.shoulder_half_width_m * (-1.0 if side == "left" else 1.0), 0.0, self.body.shoulder_height_m)

    def head_position_m(self) -> tuple[float, float, float]:
        """The head's centre, between the eyes, over the middle of the shoulders."""
        return (0.0, 0.0, self.body.shoulder_height_m + self.body.head_above_shoulder_m)

    def wrist_position_m(self, side: str) -> tuple[float, float, float]:
        """Wrist position of a straight arm raised by its elevation (0 hanging, 90 level, 180 overhead) and swung by
        its azimuth (0 forward-up in the sagittal plane, +90 out to the patient's right); x right, y forward, z up."""
        theta, phi = math.radians(self.elevation_deg[side]), math.radians(self.azimuth_deg[side])
        x0, _, z0 = self.shoulder_position_m(side)
        reach = self.body.arm_length_m * math.sin(theta)
        return (x0 + reach * math.sin(phi), reach * math.cos(phi), z0 - self.body.arm_length_m * math.cos(theta))

    def arm_angles_for(self, side: str, offset_m: tuple[float, float, float]) -> tuple[float, float]:
        """(elevation, azimuth) in degrees that put ``side``'s wrist at ``offset_m`` from its shoulder across and up
        (x, z; the depth is what the straight arm leaves, at least in front of the body). An offset beyond the
        arm's length is pointed at with the arm level in its direction.

        >>> from input_plugins.bus import SignalBus
        >>> patient = SimulatedPatient(SignalBus())
        >>> [round(a) for a in patient.arm_angles_for("right", (0.0, 0.5, 0.0))]      # level, straight ahead
        [90, 0]
        """
        length = self.body.arm_length_m
        across, up = offset_m[0] / length, offset_m[2] / length
        sideways = math.hypot(across, up)
        if sideways > 1.0:
            across, up = across / sideways, up / sideways
        forward = math.sqrt(max(0.0, 1.0 - across * across - up * up))
        elevation = math.degrees(math.acos(max(-1.0, min(1.0, -up))))
        azimuth = math.degrees(math.atan2(across, forward)) if (across or forward) else 0.0
        return elevation, float(np.clip(azimuth, -MAX_AZIMUTH_DEG, MAX_AZIMUTH_DEG))

    def pose(self) -> dict[str, tuple[float, float, float]]:
        """Local (h, p, r) rotations in degrees for the avatar's segments."""
        swing = 25.0 * math.sin(2 * math.pi * self.walk_phase) * min(1.0, self.speed_kmh / 4.0)
        head = self.head_deg
        return {
            "upper_arm_l": (-self.azimuth_deg["left"],
                            self.elevation_deg["left"] - swing * (self.elevation_deg["left"] < 10), 0.0),
            "upper_arm_r": (-self.azimuth_deg["right"],
                            self.elevation_deg["right"] + swing * (self.elevation_deg["right"] < 10), 0.0),
            "forearm_l": (0.0, 10.0, 0.0),
            "forearm_r": (0.0, 10.0, 0.0),
            "thigh_l": (0.0, swing, 0.0),
            "thigh_r": (0.0, -swing, 0.0),
            "shin_l": (0.0, -max(0.0, swing) * 1.2, 0.0),
            "shin_r": (0.0, -max(0.0, -swing) * 1.2, 0.0),
            "head": (head["rotation"], -head["flexion"], head["lateral"]),
        }

    def publish(self, dt_s: float) -> None:
        if not self.connected:
            return
        bus = self.bus
        noise = self.rng.normal
        self.time_s += dt_s
        bus.publish("gait.speed_kmh", max(0.0, self.speed_kmh + noise(0, 0.02)))
        bus.publish("head.pos_m", self.head_position_m())
        for side in ("left", "right"):
            pos = self.wrist_position_m(side)
            shoulder = self.shoulder_position_m(side)
            bus.publish(f"hand.{side}.pos_m", pos)
            bus.publish(f"shoulder.{side}.pos_m", shoulder)
            bus.publish(f"reach.{side}.height_m", pos[2])
            shoulder_mm = np.array(shoulder) * 1000
            reach = self._reaches[side].update(self.time_s, np.asarray(pos) * 1000, shoulder_mm)
            if reach is not None:
                bus.publish(f"reach.{side}.peak_m", reach.height_mm / 1000)
                bus.publish(f"reach.{side}.above_shoulder_m", reach.above_shoulder_mm / 1000)
            bus.publish(f"emg.trapezius_{side}.rms_uv", max(0.0, self.emg_uv[side] + noise(0, 0.4)))
        for axis, angle in self.head_deg.items():
            previous = bus.value(f"head.{axis}_deg", angle)
            bus.publish(f"head.{axis}_deg", angle)
            bus.publish(f"head.{axis}_dps", (angle - previous) / dt_s if dt_s > 0 else 0.0)
        bus.publish("pose", self.pose())
        # The whole state, for a simulated optical tracker to pose its own subject from (simulated_markers).
        bus.publish("body.state", {"speed_kmh": self.speed_kmh, "elevation_deg": dict(self.elevation_deg),
                                   "azimuth_deg": dict(self.azimuth_deg), "head_deg": dict(self.head_deg)})
