"""Overhead reaches of one arm from its wrist point of interest (reference 4.3.3.1 and 7.5.1.4).

A reach starts at the wrist's lowest point before it rises at least 150 mm; its height is the wrist's maximum,
where the vertical velocity crosses zero (as the study defined it), refined between samples by a parabola through
the three around the top. It is reported above the floor and above the shoulder joint at that moment, with the
movement time, the wrist's peak speed and the smoothness (SPARC, log dimensionless jerk) of the way up.

>>> import numpy as np
>>> detector = ReachDetector("left")
>>> t = np.arange(0, 4, 1 / 60)
>>> z = 800 + 700 * np.sin(np.pi * np.clip(t - 0.5, 0, 2) / 2) ** 2      # one reach up to 1500 mm and back
>>> reaches = [r for time_s, h in zip(t, z) if (r := detector.update(time_s, np.array([0, 200, h]),
...                                                                    np.array([0, 200, 1400.0])))]
>>> len(reaches), round(reaches[0].height_mm), round(reaches[0].above_shoulder_mm)
(1, 1500, 100)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.parameters.smoothness import log_dimensionless_jerk, sparc

MIN_RISE_MM = 150.0        # smaller lifts are not reaches
HYSTERESIS_MM = 40.0       # the top counts once the wrist is this far below it


@dataclass
class Reach:
    side: str
    start_s: float
    peak_s: float
    height_mm: float            # wrist above the floor at the top
    above_shoulder_mm: float    # ... and above the shoulder joint
    movement_time_s: float      # from the lowest point to the top
    peak_speed_mm_s: float
    sparc: float
    log_dimensionless_jerk: float


class ReachDetector:
    """Feed the wrist (and shoulder) positions in mm, z up; returns a `Reach` on the frame its top is confirmed."""

    def __init__(self, side: str, floor_mm: float = 0.0, rate_hz: float = 60.0) -> None:
        self.side = side
        self.floor_mm = floor_mm
        self.rate_hz = rate_hz
        self._reset(None)

    def _reset(self, start: tuple[float, np.ndarray, float] | None) -> None:
        self._times: list[float] = []
        self._wrist: list[np.ndarray] = []
        self._shoulder: list[float] = []
        self._rising = False
        if start is not None:
            self._times, self._wrist, self._shoulder = [start[0]], [start[1]], [start[2]]

    def update(self, time_s: float, wrist_mm: np.ndarray | None, shoulder_mm: np.ndarray | None) -> Reach | None:
        if wrist_mm is None or not np.isfinite(wrist_mm).all() or (self._times and time_s <= self._times[-1]):
            return None
        shoulder_z = float(shoulder_mm[2]) if shoulder_mm is not None and np.isfinite(shoulder_mm).all() \
            else float("nan")
        self._times.append(time_s)
        self._wrist.append(np.asarray(wrist_mm, dtype=float))
        self._shoulder.append(shoulder_z)
        heights = np.array([w[2] for w in self._wrist])
        low = int(np.argmin(heights))
        if not self._rising:
            # Keep the history from the lowest point on: that is where the next reach starts.
            if low > 0:
                self._times, self._wrist, self._shoulder = (self._times[low:], self._wrist[low:],
                                                            self._shoulder[low:])
                heights = heights[low:]
            if heights[-1] - heights[0] >= MIN_RISE_MM:
                self._rising = True
            return None
        top = int(np.argmax(heights))
        if heights[-1] > heights[top] - HYSTERESIS_MM or top == len(heights) - 1:
            return None
        reach = self._measure(top, heights)
        self._reset((self._times[-1], self._wrist[-1], self._shoulder[-1]))
        return reach

    def _measure(self, top: int, heights: np.ndarray) -> Reach:
        times = np.array(self._times)
        # Where the vertical velocity crosses zero: the vertex of the parabola through the three top samples.
        peak_height, shift = float(heights[top]), 0.0
        if 0 < top < len(heights) - 1:
            a, b, c = heights[top - 1], heights[top], heights[top + 1]
            denominator = a - 2 * b + c
            if denominator < 0:
                shift = 0.5 * (a - c) / denominator
                peak_height = float(b - 0.25 * (a - c) * shift)
        peak_s = float(times[top] + shift * (times[1] - times[0] if len(times) > 1 else 0.0))
        wrist = np.array(self._wrist[:top + 1])
        dt = np.diff(times[:top + 1])
        speed = np.linalg.norm(np.diff(wrist, axis=0), axis=1) / np.where(dt > 0, dt, np.inf)
        step = float(np.median(dt)) if len(dt) else 0.0
        rate = 1.0 / step if step > 0 else self.rate_hz
        return Reach(self.side, float(times[0]), peak_s, peak_height - self.floor_mm,
                     peak_height - self._shoulder[top], peak_s - float(times[0]),
                     float(speed.max()) if len(speed) else 0.0, sparc(speed, rate),
                     log_dimensionless_jerk(speed, rate))
