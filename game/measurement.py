"""Measuring a baseline on the ship: which signal, how it is summarised, and how the avatar shows it.

The therapist picks a parameter; the avatar demonstrates; the patient imitates while the system
measures for :data:`MEASURE_S`; the therapist keeps the value as the baseline, repeats, or keeps it as
the goal (a value captured while the therapist physically assists the patient).

>>> m = Measurement("cervical_rotation_deg")
>>> for angle in (0, 20, -55, 30): m.add(angle)
>>> m.result()
55.0
"""
from __future__ import annotations

import numpy as np

MEASURE_S = 6.0
DEMO_S = 3.0

#: parameter -> (signals, summary, what the avatar shows, instruction)
HOW = {
    "walking_speed_kmh": (("gait.speed_kmh",), "mean", "walk", "Walk at a comfortable speed"),
    "reach_height_left_m": (("reach.left.height_m",), "max", "reach_left", "Reach up with the left arm"),
    "reach_height_right_m": (("reach.right.height_m",), "max", "reach_right", "Reach up with the right arm"),
    "cervical_flexion_deg": (("head.flexion_deg",), "max_abs", "nod", "Nod: chin down, then look up"),
    "cervical_rotation_deg": (("head.rotation_deg",), "max_abs", "turn", "Turn the head left and right"),
    "cervical_lateral_deg": (("head.lateral_deg",), "max_abs", "tilt", "Tilt the head to each shoulder"),
    "emg_rest_uv": (("emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv"), "rest", "rest",
                    "Sit still and let the shoulders relax"),
    "emg_relax_threshold_uv": (("emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv"), "relax_threshold",
                               "rest", "Sit still and let the shoulders relax"),
}
RELAX_FACTOR = 1.5   # the relaxation threshold sits this far above the rest level's 90th percentile


class Measurement:
    def __init__(self, parameter: str) -> None:
        if parameter not in HOW:
            raise KeyError(f"no measurement for {parameter!r}; known: {sorted(HOW)}")
        self.parameter = parameter
        self.signals, self.summary, self.demo, self.instruction = HOW[parameter]
        self.values: list[float] = []

    def add(self, *values: float | None) -> None:
        present = [float(v) for v in values if v is not None]
        if present:
            self.values.append(float(np.mean(present)))

    def result(self) -> float | None:
        if not self.values:
            return None
        v = np.asarray(self.values)
        if self.summary == "mean":
            return round(float(np.mean(v)), 2)
        if self.summary == "max":
            return round(float(np.max(v)), 3)
        if self.summary == "max_abs":
            return round(float(np.max(np.abs(v))), 1)
        if self.summary == "rest":
            return round(float(np.median(v)), 2)
        return round(float(np.percentile(v, 90) * RELAX_FACTOR), 2)


def demo_pose(demo: str, t_s: float) -> dict:
    """The avatar's demonstration of a movement at time ``t_s`` (local h, p, r per segment)."""
    s = np.sin(2 * np.pi * t_s / DEMO_S)
    up = max(0.0, np.sin(np.pi * (t_s % DEMO_S) / DEMO_S))
    poses = {
        "walk": {"thigh_l": (0, 25 * s, 0), "thigh_r": (0, -25 * s, 0), "upper_arm_l": (0, -20 * s, 0),
                 "upper_arm_r": (0, 20 * s, 0)},
        "reach_left": {"upper_arm_l": (0, 170 * up, 0)},
        "reach_right": {"upper_arm_r": (0, 170 * up, 0)},
        "nod": {"head": (0, 35 * s, 0)},
        "turn": {"head": (60 * s, 0, 0)},
        "tilt": {"head": (0, 0, 30 * s)},
        "rest": {},
    }
    return poses[demo]
