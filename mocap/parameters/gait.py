"""Walking speed on a treadmill from the heel points of interest (reference 4.3.3.1).

Each heel's position along the walking direction swings forward and back once a stride. Its maximum is the heel
strike and its minimum the toe-off; between them the foot stands on the belt and moves backwards with it, so the
belt speed is the slope of the heel's position over that stance. (The thesis took stride length over step time from
the extremes; the least-squares slope over the stance's middle uses every sample instead of two, which is what
gets 60 Hz data to the 0.1 km/h the game wants.)

Error detection keeps only regular steps: the stance must be seen without gaps, be a straight line (the foot did
not slip or get mislabelled), and last and travel within 25 % of the recent steps. The published speed is the mean
of the last few accepted steps of both feet.

>>> import numpy as np
>>> speed = WalkingSpeed(direction=(1, 0, 0))
>>> t = np.arange(0, 12, 1 / 60)
>>> def heel(phase):                     # stance 60 %: back at 1 m/s over 0.6 m; swing forward
...     u = np.mod(phase, 1.0)
...     return np.where(u < 0.6, 300 - 1000 * u, -300 + 600 * (0.5 - 0.5 * np.cos(np.pi * (u - 0.6) / 0.4)))
>>> for time_s, left, right in zip(t, heel(t), heel(t + 0.5)):
...     kmh = speed.update(time_s, {"left": np.array([left, 100, 0]), "right": np.array([right, -100, 0])})
>>> round(kmh, 2), speed.accepted > 10
(3.6, True)
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

HYSTERESIS_MM = 30.0        # an extreme counts once the heel has moved back this far from it
TRIM = 0.15                 # the first and last 15 % of a stance are left out of the slope (contact, push-off)
REGULAR = 0.25              # a step's duration and travel within 25 % of the recent median
MAX_GAP_S = 0.1             # a stance with a longer hole in it (occlusion) is not used
MIN_LINEARITY = 0.98        # R^2 of the heel's line over the stance
STEPS_AVERAGED = 6          # the speed is the mean of this many recent steps (three strides)


@dataclass
class Step:
    side: str
    strike_s: float             # heel strike: the heel's foremost point
    off_s: float                # toe-off: its rearmost point
    travel_mm: float
    speed_kmh: float
    accepted: bool
    reason: str = ""


@dataclass
class _Heel:
    rising: bool = True
    extreme_mm: float = -np.inf
    extreme_s: float = 0.0
    times: list[float] = field(default_factory=list)
    along: list[float] = field(default_factory=list)


class WalkingSpeed:
    """Feed heel positions (mm, lab frame) every frame; get the averaged walking speed in km/h (None until known)."""

    def __init__(self, direction: ArrayLike = (1.0, 0.0, 0.0), steps_averaged: int = STEPS_AVERAGED) -> None:
        unit = np.asarray(direction, dtype=float)
        self.direction = unit / np.linalg.norm(unit)
        self._heels: dict[str, _Heel] = {}
        self.steps: deque[Step] = deque(maxlen=64)
        self._recent: deque[Step] = deque(maxlen=steps_averaged)
        self.accepted = 0
        self.rejected: dict[str, int] = {}
        self.speed_kmh: float | None = None
        self.heel_strikes: list[tuple[str, float]] = []     # (side, time) since the last call, for EMG sync
        self._irregular_run = 0

    def update(self, time_s: float, heels: dict[str, np.ndarray | None]) -> float | None:
        self.heel_strikes = []
        for side, position in heels.items():
            heel = self._heels.setdefault(side, _Heel())
            if position is None or not np.isfinite(position).all():
                continue
            self._sample(side, heel, time_s, float(np.asarray(position) @ self.direction))
        return self.speed_kmh

    def _sample(self, side: str, heel: _Heel, time_s: float, along_mm: float) -> None:
        if heel.times and time_s <= heel.times[-1]:
            return                   # a repeated or out-of-order time stamp says nothing about speed
        heel.times.append(time_s)
        heel.along.append(along_mm)
        if heel.rising:
            if along_mm > heel.extreme_mm:
                heel.extreme_mm, heel.extreme_s = along_mm, time_s
            elif along_mm < heel.extreme_mm - HYSTERESIS_MM:
                # The foremost point was the heel strike; the stance starts there.
                self.heel_strikes.append((side, heel.extreme_s))
                keep = [k for k, t in enumerate(heel.times) if t >= heel.extreme_s]
                heel.times = [heel.times[k] for k in keep]
                heel.along = [heel.along[k] for k in keep]
                heel.rising, heel.extreme_mm, heel.extreme_s = False, along_mm, time_s
        else:
            if along_mm < heel.extreme_mm:
                heel.extreme_mm, heel.extreme_s = along_mm, time_s
            elif along_mm > heel.extreme_mm + HYSTERESIS_MM:
                times = np.array(heel.times)
                along = np.array(heel.along)
                stance = times <= heel.extreme_s
                self._step(side, times[stance], along[stance])
                heel.times, heel.along = [time_s], [along_mm]
                heel.rising, heel.extreme_mm, heel.extreme_s = True, along_mm, time_s

    def _step(self, side: str, times: np.ndarray, along: np.ndarray) -> None:
        duration = float(times[-1] - times[0]) if len(times) > 1 else 0.0
        travel = float(along[0] - along[-1]) if len(along) else 0.0
        step = Step(side, float(times[0]) if len(times) else 0.0, float(times[-1]) if len(times) else 0.0,
                    travel, float("nan"), False)
        reason = ""
        if len(times) < 8 or duration <= 0:
            reason = "too short"
        elif np.diff(times).max() > MAX_GAP_S:
            reason = "gap in the stance (occlusion)"
        else:
            inner = (times >= times[0] + TRIM * duration) & (times <= times[-1] - TRIM * duration)
            slope, intercept = np.polyfit(times[inner], along[inner], 1)
            fitted = slope * times[inner] + intercept
            spread = float(np.var(along[inner]))
            linearity = 1.0 - float(np.mean((along[inner] - fitted) ** 2)) / spread if spread > 0 else 0.0
            step.speed_kmh = float(-slope * 0.0036)
            if linearity < MIN_LINEARITY:
                reason = "not a straight stance (slipping or a tracking error)"
            elif not 0.1 <= step.speed_kmh <= 15.0:
                reason = "implausible speed"
            elif len(self._recent) >= 2:
                durations = np.median([s.off_s - s.strike_s for s in self._recent])
                travels = np.median([s.travel_mm for s in self._recent])
                if abs(duration - durations) > REGULAR * durations or abs(travel - travels) > REGULAR * travels:
                    reason = "irregular step"
        step.accepted = not reason
        step.reason = reason
        self.steps.append(step)
        self._irregular_run = self._irregular_run + 1 if reason == "irregular step" else 0
        if step.accepted:
            self.accepted += 1
            self._recent.append(step)
            self.speed_kmh = float(np.mean([s.speed_kmh for s in self._recent]))
        else:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            if self._irregular_run >= 3:
                # Three irregular steps in a row: the pace changed (a new belt speed); average afresh from here.
                self._recent.clear()
                self._irregular_run = 0
