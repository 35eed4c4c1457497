"""Measuring a baseline on the ship: which signal, how it is summarised, and how the avatar shows it.

The therapist picks a parameter; the avatar demonstrates; the patient imitates while the system
measures for :data:`MEASURE_S`; the therapist keeps the value as the baseline, repeats, or keeps it as
the goal (a value captured while the therapist physically assists the patient).

Each value is the study's measure (reference 7.5.1.4, computed by `mocap.parameters.study`, as the
mini-games compute theirs): walking speed as the mean over the time measured; a reach as the mean of
each reach's top, where the wrist's vertical velocity crosses zero (a reach counts once the arm is down
again); the neck as the mean arc of the swings carried from one side through neutral to the other (at
least :data:`MIN_ARC_DEG`, each side a quarter of that). A swing still under way when the time is up is
left out, unless it is the only one (the patient ended turned to the other side and held it).

>>> m = Measurement("cervical_rotation_deg")
>>> for angle in (0, 30, 60, 30, 0, -30, -60, -30, 0): m.add(angle)      # left 60, through neutral, right 60
>>> m.result()
120.0
>>> m = Measurement("cervical_rotation_deg")
>>> for angle in (0, 20, 55, 30, 0): m.add(angle)                         # one side only: no arc
>>> m.result() is None
True
"""
from __future__ import annotations

import numpy as np

from mocap.parameters.study import REACH_START_ABOVE_REST_M, SwingTracker, crosses_neutral, mean_over_time, reach_peaks

MEASURE_S = 6.0
DEMO_S = 3.0
MIN_ARC_DEG = 30.0    # the smallest swing from side to side a neck baseline is made of

#: parameter -> (signals, summary, what the avatar shows, instruction)
HOW = {
    "walking_speed_kmh": (("gait.speed_kmh",), "mean", "walk", "Walk at a comfortable speed"),
    "reach_height_left_m": (("reach.left.height_m",), "reach", "reach_left",
                            "Reach up with the left arm, then lower it"),
    "reach_height_right_m": (("reach.right.height_m",), "reach", "reach_right",
                             "Reach up with the right arm, then lower it"),
    "cervical_flexion_deg": (("head.flexion_deg",), "arc", "nod", "Nod: chin down, then look up"),
    "cervical_rotation_deg": (("head.rotation_deg",), "arc", "turn", "Turn the head from left to right"),
    "cervical_lateral_deg": (("head.lateral_deg",), "arc", "tilt", "Tilt the head from shoulder to shoulder"),
    "emg_rest_uv": (("emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv"), "rest", "rest",
                    "Sit still and let the shoulders relax"),
    "emg_relax_threshold_uv": (("emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv"), "relax_threshold",
                               "rest", "Sit still and let the shoulders relax"),
}
RELAX_FACTOR = 1.5   # the relaxation threshold sits this far above the rest level's 90th percentile


def mean_arc_deg(times_s: list[float], angles_deg: list[float], min_arc_deg: float = MIN_ARC_DEG) -> float | None:
    """The mean arc of the swings from one side through neutral to the other, as the Wind Gods measure it."""
    tracker = SwingTracker(min_arc_deg)
    done = [arc for t, a in zip(times_s, angles_deg, strict=True) if (arc := tracker.update(t, a)[1])]
    last = tracker.finish()
    if last is not None and not [s for s in done if crosses_neutral(s.from_deg, s.to_deg, min_arc_deg)]:
        done.append(last)          # still under way at the end, but the only one: the patient ended turned and held
    arcs = [s.arc_deg for s in done if crosses_neutral(s.from_deg, s.to_deg, min_arc_deg) and s.arc_deg >= min_arc_deg]
    return float(np.mean(arcs)) if arcs else None


class Measurement:
    def __init__(self, parameter: str) -> None:
        if parameter not in HOW:
            raise KeyError(f"no measurement for {parameter!r}; known: {sorted(HOW)}")
        self.parameter = parameter
        self.signals, self.summary, self.demo, self.instruction = HOW[parameter]
        self.values: list[float] = []
        self.times_s: list[float] = []

    def add(self, *values: float | None, time_s: float | None = None) -> None:
        """One frame's values of :attr:`signals` (the mean of those present). ``time_s``, the game time, weights
        the walking speed by time; without it each frame counts the same (heights and arcs do not depend on it)."""
        present = [float(v) for v in values if v is not None]
        if present:
            when = float(len(self.values)) if time_s is None else float(time_s)
            if self.times_s and when <= self.times_s[-1]:
                return                                  # the same frame again: counted once
            self.values.append(float(np.mean(present)))
            self.times_s.append(when)

    def result(self) -> float | None:
        if not self.values:
            return None
        v = np.asarray(self.values)
        if self.summary == "mean":
            mean = mean_over_time(self.times_s, self.values)
            return None if mean is None else round(mean, 2)
        if self.summary == "reach":
            peaks = reach_peaks(self.times_s, self.values, float(v.min()) + REACH_START_ABOVE_REST_M)
            return round(float(np.mean([p.height_m for p in peaks])), 3) if peaks else None
        if self.summary == "arc":
            arc = mean_arc_deg(self.times_s, self.values)
            return None if arc is None else round(arc, 1)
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
