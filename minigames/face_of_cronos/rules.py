"""The rules of Face of Cronos, without rendering (reference 7.3.3.2 and 7.3.4.2).

The patient chooses an arm by voice and reaches overhead. A reach starts when the wrist rises
:data:`REACH_START_ABOVE_REST_M` above its resting height and ends when it comes back down; its
height is the wrist's maximum, where its vertical velocity crosses zero. A reach that gets to the
target height reaches the next hold and earns an artifact. How far the climber rises follows the
reach: a reach exactly at the goal climbs one nominal step (face height / number of reaches), a lower
one climbs less and must be made up by later, higher ones (at most :data:`MAX_STEP_FACTOR` steps).
After a reach, the time until that arm's trapezius falls below the relaxation threshold is measured.

>>> climb_for_reach(1.9, rest_m=0.8, goal_m=1.9, step_m=0.5)
0.5
>>> round(climb_for_reach(1.35, rest_m=0.8, goal_m=1.9, step_m=0.5), 3)
0.25
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REACH_START_ABOVE_REST_M = 0.25
MAX_STEP_FACTOR = 1.25


def climb_for_reach(peak_m: float, rest_m: float, goal_m: float, step_m: float) -> float:
    """Metres climbed by a reach peaking at ``peak_m``."""
    if goal_m <= rest_m:
        raise ValueError("the goal height must be above the resting wrist height")
    factor = (peak_m - rest_m) / (goal_m - rest_m)
    return step_m * float(np.clip(factor, 0.0, MAX_STEP_FACTOR))


@dataclass
class Reach:
    arm: str
    start_s: float
    peak_m: float = 0.0
    peak_s: float = 0.0
    peak_speed_m_s: float = 0.0
    path: list = field(default_factory=list)      # (t_s, x, y, z) of the wrist
    end_s: float | None = None
    relax_s: float | None = None                  # None: not relaxed before the next reach

    @property
    def movement_time_s(self) -> float:
        return self.peak_s - self.start_s


class ReachTracker:
    """Finds reaches of one arm in its wrist height stream, and measures relaxation afterwards."""

    def __init__(self, arm: str, rest_m: float) -> None:
        self.arm = arm
        self.rest_m = rest_m
        self.current: Reach | None = None
        self.relaxing: Reach | None = None
        self._last: tuple[float, np.ndarray] | None = None

    def update(self, t_s: float, height_m: float, position_m, emg_uv: float | None,
               relax_threshold_uv: float) -> tuple[Reach | None, Reach | None]:
        """Returns (a reach that just ended, a reach whose relaxation was just measured)."""
        position = np.asarray(position_m if position_m is not None else (0.0, 0.0, height_m), dtype=float)
        speed = 0.0
        if self._last is not None and t_s > self._last[0]:
            speed = float(np.linalg.norm(position - self._last[1]) / (t_s - self._last[0]))
        self._last = (t_s, position)
        ended = relaxed = None
        if self.current is None:
            if height_m > self.rest_m + REACH_START_ABOVE_REST_M:
                self.current = Reach(self.arm, t_s)
                if self.relaxing is not None:          # a new reach before relaxing: not relaxed
                    self.relaxing = None
        if self.current is not None:
            reach = self.current
            reach.path.append((round(t_s, 3), *[round(float(v), 4) for v in position]))
            reach.peak_speed_m_s = max(reach.peak_speed_m_s, speed)
            if height_m > reach.peak_m:
                reach.peak_m, reach.peak_s = height_m, t_s
            if height_m < self.rest_m + REACH_START_ABOVE_REST_M:
                reach.end_s = t_s
                ended, self.current, self.relaxing = reach, None, reach
        if self.relaxing is not None and self.relaxing is not ended and emg_uv is not None \
                and emg_uv < relax_threshold_uv:
            self.relaxing.relax_s = round(t_s - self.relaxing.end_s, 3)
            relaxed, self.relaxing = self.relaxing, None
        return ended, relaxed


@dataclass
class Climb:
    face_height_m: float
    reaches_allowed: int
    goal_m: float
    rest_m: float
    climbed_m: float = 0.0
    reaches_used: int = 0
    holds: int = 0

    @property
    def step_m(self) -> float:
        return self.face_height_m / self.reaches_allowed

    @property
    def at_top(self) -> bool:
        return self.climbed_m >= self.face_height_m - 1e-9

    @property
    def over(self) -> bool:
        return self.at_top or self.reaches_used >= self.reaches_allowed

    def add(self, peak_m: float, target_m: float) -> tuple[float, bool]:
        """Count one reach; returns (metres climbed, whether it reached the hold)."""
        self.reaches_used += 1
        climbed = climb_for_reach(peak_m, self.rest_m, self.goal_m, self.step_m)
        self.climbed_m = min(self.face_height_m, self.climbed_m + climbed)
        reached = peak_m >= target_m
        self.holds += reached
        return climbed, reached

    @property
    def remaining_m(self) -> float:
        return max(0.0, self.face_height_m - self.climbed_m)

    def needed_per_reach_m(self) -> float:
        """The reach height the remaining reaches need on average to get to the top."""
        left = self.reaches_allowed - self.reaches_used
        if left <= 0:
            return float("inf")
        factor = self.remaining_m / (left * self.step_m)
        return self.rest_m + factor * (self.goal_m - self.rest_m)
