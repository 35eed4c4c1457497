"""The rules of the Three Wind Gods, without rendering (reference 7.3.3.3 and 7.3.4.3).

Each god owns one head movement and one pipe: flexion-extension (the low pipe), axial rotation (the
middle one), lateral flexion (the high one). A level plays a melody of pipes; the player reproduces it
with head movements, each carried through its configured range. A movement begins when one axis leaves
neutral by more than :data:`START_FRACTION` of its range and ends when every axis is back within
:data:`END_FRACTION`; it "sounds" the moment it reaches its range. A wrong god's pipe is a mistake;
after :data:`MISTAKES_PER_LEVEL` the level is shown again from its start, and after as many
replays it is passed over, so no one is stuck (losing should be rare).

Smoothness is the log dimensionless jerk of the movement's angle (Hogan and Sternad; closer to zero
is smoother); a movement smoother than the threshold earns a bonus.

>>> melody(level=3, start_length=2, seed=1)
['flexion', 'flexion', 'rotation', 'flexion']
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

AXES = ("flexion", "rotation", "lateral")
PIPES = {"flexion": "pipe_low", "rotation": "pipe_mid", "lateral": "pipe_high"}
START_FRACTION = 0.3
END_FRACTION = 0.15
MISTAKES_PER_LEVEL = 3


def melody(level: int, start_length: int, seed: int) -> list[str]:
    """The pipes of ``level`` (1-based): ``start_length`` notes at level 1, one more per level."""
    rng = np.random.default_rng(seed * 1000 + level)
    return [AXES[i] for i in rng.integers(0, len(AXES), start_length + level - 1)]


def log_dimensionless_jerk(t_s: np.ndarray, angle_deg: np.ndarray) -> float:
    """Log dimensionless jerk of a movement: -ln(T^3 / v_peak^2 * integral of jerk^2 dt)."""
    t, x = np.asarray(t_s, dtype=float), np.asarray(angle_deg, dtype=float)
    if len(t) < 5 or t[-1] <= t[0]:
        return float("-inf")
    velocity = np.gradient(x, t)
    jerk = np.gradient(np.gradient(velocity, t), t)
    duration = t[-1] - t[0]
    peak = np.max(np.abs(velocity))
    if peak == 0:
        return float("-inf")
    integral = float(np.sum(0.5 * (jerk[1:] ** 2 + jerk[:-1] ** 2) * np.diff(t)))
    return float(-np.log(duration ** 3 / peak ** 2 * integral)) if integral > 0 else 0.0


@dataclass
class Movement:
    axis: str
    start_s: float
    times: list = field(default_factory=list)
    angles: list = field(default_factory=list)
    peak_deg: float = 0.0
    peak_dps: float = 0.0
    sounded: bool = False

    def smoothness(self) -> float:
        return log_dimensionless_jerk(np.array(self.times), np.array(self.angles))


class MovementDetector:
    """Turns head angles into discrete movements on one axis each."""

    def __init__(self, ranges_deg: dict[str, float]) -> None:
        self.ranges = ranges_deg
        self.current: Movement | None = None
        self._last: tuple[float, dict] | None = None

    def update(self, t_s: float, angles_deg: dict[str, float]) -> tuple[Movement | None, Movement | None]:
        """Returns (a movement that just reached its range, a movement that just ended)."""
        fractions = {a: abs(angles_deg.get(a, 0.0)) / self.ranges[a] for a in AXES}
        reached = ended = None
        if self.current is None:
            axis = max(fractions, key=fractions.get)
            if fractions[axis] > START_FRACTION:
                self.current = Movement(axis, t_s)
        if self.current is not None:
            movement = self.current
            angle = angles_deg.get(movement.axis, 0.0)
            if self._last is not None and t_s > self._last[0]:
                movement.peak_dps = max(movement.peak_dps,
                                        abs(angle - self._last[1].get(movement.axis, 0.0)) / (t_s - self._last[0]))
            movement.times.append(t_s)
            movement.angles.append(angle)
            movement.peak_deg = max(movement.peak_deg, abs(angle))
            if not movement.sounded and movement.peak_deg >= self.ranges[movement.axis]:
                movement.sounded = True
                reached = movement
            if all(f < END_FRACTION for f in fractions.values()):
                ended, self.current = movement, None
        self._last = (t_s, dict(angles_deg))
        return reached, ended


@dataclass
class Level:
    number: int
    notes: list
    position: int = 0
    mistakes: int = 0
    replays: int = 0

    @property
    def expected(self) -> str | None:
        return self.notes[self.position] if self.position < len(self.notes) else None

    @property
    def complete(self) -> bool:
        return self.position >= len(self.notes)

    def play(self, axis: str) -> str:
        """Apply a movement that reached its range: 'correct', 'mistake', 'replay' or 'passed over'."""
        if axis == self.expected:
            self.position += 1
            return "correct"
        self.mistakes += 1
        if self.mistakes < MISTAKES_PER_LEVEL:
            return "mistake"
        self.mistakes, self.position = 0, 0
        self.replays += 1
        if self.replays >= MISTAKES_PER_LEVEL:
            self.position = len(self.notes)
            return "passed over"
        return "replay"
