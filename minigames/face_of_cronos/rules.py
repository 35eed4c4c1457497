"""The rules of Face of Cronos, without rendering (reference 7.3.3.2, 7.3.4.2 and 7.5.1.4).

The patient chooses an arm by voice and reaches overhead. A reach starts when the wrist rises
:data:`REACH_START_ABOVE_REST_M` above its resting height and ends when it comes back down; its
height is the study's: the wrist's maximum where its vertical velocity crosses zero between the start
and the end (`game.minigame_api.reach_peaks`). It is known above the floor and, once the shoulder's
height is known, above the shoulder (see :class:`Shoulder`). A reach that gets to the arm's target height
reaches the next hold and earns an artifact. How far the climber rises follows the reach and that arm's
goal (each arm has its own baseline and goal, reference 7.5.2.4): a reach exactly at the goal climbs one
nominal step (face height / number of reaches), a lower one climbs less and must be made up by later,
higher ones (at most :data:`MAX_STEP_FACTOR` steps). After a reach, the time until that arm's trapezius
falls below the relaxation threshold is measured.

A spoken "left" or "right" is honoured on the frame it arrives, also in the middle of a reach: the reach
under way keeps the arm that was chosen when it began (:class:`ArmChoice`).

>>> climb_for_reach(1.9, rest_m=0.8, goal_m=1.9, step_m=0.5)
0.5
>>> round(climb_for_reach(1.35, rest_m=0.8, goal_m=1.9, step_m=0.5), 3)
0.25
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from game.minigame_api import REACH_START_ABOVE_REST_M, reach_peaks

MAX_STEP_FACTOR = 1.25
ARMS = ("left", "right")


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
    chosen_arm: str | None = None                 # the arm chosen by voice when this reach began
    peak_m: float = 0.0                           # the highest so far; at the end, the top where v = 0
    peak_s: float = 0.0
    peak_speed_m_s: float = 0.0
    path: list = field(default_factory=list)      # (t_s, x, y, z) of the wrist, from the last sample below
    end_s: float | None = None
    relax_s: float | None = None                  # None: not relaxed before the next reach
    shoulder_m: float | None = None               # the shoulder's height at the top, when known

    @property
    def movement_time_s(self) -> float:
        return self.peak_s - self.start_s

    @property
    def above_shoulder_m(self) -> float | None:
        return None if self.shoulder_m is None else self.peak_m - self.shoulder_m


class ReachTracker:
    """Finds reaches of one arm in its wrist height stream, and measures relaxation afterwards."""

    def __init__(self, arm: str, rest_m: float) -> None:
        self.arm = arm
        self.rest_m = rest_m
        self.current: Reach | None = None
        self.relaxing: Reach | None = None
        self._last: tuple[float, np.ndarray] | None = None

    @property
    def start_above_m(self) -> float:
        return self.rest_m + REACH_START_ABOVE_REST_M

    def update(self, t_s: float, height_m: float, position_m, emg_uv: float | None,
               relax_threshold_uv: float, chosen_arm: str | None = None) -> tuple[Reach | None, Reach | None]:
        """Returns (a reach that just ended, a reach whose relaxation was just measured)."""
        position = np.asarray(position_m if position_m is not None else (0.0, 0.0, height_m), dtype=float)
        position[2] = height_m
        speed = 0.0
        before = self._last
        if before is not None and t_s > before[0]:
            speed = float(np.linalg.norm(position - before[1]) / (t_s - before[0]))
        self._last = (t_s, position)
        ended = relaxed = None
        if self.current is None and height_m > self.start_above_m:
            self.current = Reach(self.arm, t_s, chosen_arm)
            if before is not None:                   # the reach starts from the last sample below
                self.current.path.append(self._row(*before))
            if self.relaxing is not None:            # a new reach before relaxing: not relaxed
                self.relaxing = None
        if self.current is not None:
            reach = self.current
            reach.path.append(self._row(t_s, position))
            reach.peak_speed_m_s = max(reach.peak_speed_m_s, speed)
            if height_m > reach.peak_m:
                reach.peak_m, reach.peak_s = height_m, t_s
            if height_m <= self.start_above_m:
                reach.end_s = t_s
                self._top(reach)
                ended, self.current, self.relaxing = reach, None, reach
        if self.relaxing is not None and self.relaxing is not ended and emg_uv is not None \
                and emg_uv < relax_threshold_uv:
            self.relaxing.relax_s = round(t_s - self.relaxing.end_s, 3)
            relaxed, self.relaxing = self.relaxing, None
        return ended, relaxed

    @staticmethod
    def _row(t_s: float, position: np.ndarray) -> tuple:
        return (round(t_s, 3), *[round(float(v), 4) for v in position])

    def _top(self, reach: Reach) -> None:
        """The study's top: where the wrist's vertical velocity crosses zero between the start and the end."""
        times, heights = [row[0] for row in reach.path], [row[3] for row in reach.path]
        # Rounded path times can tie at very high frame rates; keep the first of each.
        keep = [0] + [k for k in range(1, len(times)) if times[k] > times[k - 1]]
        peaks = reach_peaks([times[k] for k in keep], [heights[k] for k in keep], self.start_above_m)
        if peaks:
            top = max(peaks, key=lambda p: p.height_m)
            reach.peak_m, reach.peak_s = top.height_m, top.t_s


class Shoulder:
    """The shoulder's height, from the tracker's reach tops: on the frame it confirms a reach's top the rig
    publishes ``reach.<side>.peak_m`` and ``reach.<side>.above_shoulder_m``; their difference is the shoulder
    joint's height at that top (reference 4.3.3.1). A rig that publishes neither leaves it unknown (None).

    >>> shoulder = Shoulder()
    >>> shoulder.seen("left", peak_m=1.95, above_shoulder_m=0.5)
    1.45
    >>> shoulder.height_m("left"), shoulder.height_m("right")
    (1.45, None)
    """

    def __init__(self) -> None:
        self._heights: dict[str, list[float]] = {arm: [] for arm in ARMS}

    def seen(self, arm: str, peak_m: float, above_shoulder_m: float) -> float:
        height = round(float(peak_m) - float(above_shoulder_m), 4)
        self._heights[arm].append(height)
        return height

    def height_m(self, arm: str) -> float | None:
        """The median of that arm's shoulder heights seen so far (None before the first)."""
        heights = self._heights[arm]
        return float(np.median(heights)) if heights else None


class ArmChoice:
    """The arm chosen by voice: each "left" or "right" is honoured on the frame it arrives.

    >>> choice = ArmChoice()
    >>> choice.update(2.0, ["left"]), choice.arm, choice.update(2.1, ["left"]), choice.update(2.2, ["right"])
    (True, 'left', False, True)
    >>> choice.changes
    [(2.0, 'left'), (2.2, 'right')]
    """

    def __init__(self) -> None:
        self.arm: str | None = None
        self.changes: list[tuple[float, str]] = []

    def update(self, t_s: float, commands: list[str]) -> bool:
        """Apply this frame's commands; True when the arm changed."""
        changed = False
        for command in commands:
            if command in ARMS and command != self.arm:
                self.arm = command
                self.changes.append((t_s, command))
                changed = True
        return changed


@dataclass
class Climb:
    """The climb: each arm's reaches measured against that arm's goal."""

    face_height_m: float
    reaches_allowed: int
    goals_m: dict[str, float]                 # per arm
    rest_m: float
    climbed_m: float = 0.0
    reaches_used: int = 0
    holds: int = 0

    def __post_init__(self) -> None:
        missing = [arm for arm in ARMS if arm not in self.goals_m]
        if missing:
            raise ValueError(f"the climb needs a goal height for each arm; missing: {missing}")

    @property
    def step_m(self) -> float:
        return self.face_height_m / self.reaches_allowed

    @property
    def at_top(self) -> bool:
        return self.climbed_m >= self.face_height_m - 1e-9

    @property
    def over(self) -> bool:
        return self.at_top or self.reaches_used >= self.reaches_allowed

    def add(self, arm: str, peak_m: float, target_m: float) -> tuple[float, bool]:
        """Count one reach of ``arm``; returns (metres climbed, whether it reached the hold)."""
        self.reaches_used += 1
        climbed = climb_for_reach(peak_m, self.rest_m, self.goals_m[arm], self.step_m)
        self.climbed_m = min(self.face_height_m, self.climbed_m + climbed)
        reached = peak_m >= target_m
        self.holds += reached
        return climbed, reached

    @property
    def remaining_m(self) -> float:
        return max(0.0, self.face_height_m - self.climbed_m)

    def needed_per_reach_m(self, arm: str) -> float:
        """The reach height the remaining reaches of ``arm`` need on average to get to the top."""
        left = self.reaches_allowed - self.reaches_used
        if left <= 0:
            return float("inf")
        factor = self.remaining_m / (left * self.step_m)
        return self.rest_m + factor * (self.goals_m[arm] - self.rest_m)
