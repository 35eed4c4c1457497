"""The rules of the Three Wind Gods, without rendering (reference 7.3.3.3 and 7.3.4.3).

Each god owns one head movement and one pipe: flexion-extension (the low pipe), axial rotation (the
middle one), lateral flexion (the high one). A level plays a melody of pipes; the player reproduces it
with head movements, each carried through its configured arc (reference 7.3.3.3: the "Yes"-movement over
95 degrees; 7.5.1.4: the rotation "from left to right").

**A pipe sounds only for a movement carried from one side through neutral to the other.** The swing from
one extreme of the angle to the next must span the configured arc, and its two extremes must lie on
opposite sides of neutral, each at least a quarter of the arc from it (`game.minigame_api.through_neutral`,
the study's module `mocap.parameters.study`): for a 95 deg pipe, 50 deg left then 45 deg right sounds it,
a 50 deg turn to one side does not, nor does 100 deg to one side, nor 10 deg left then 90 deg right. An
extreme is confirmed once the head has come back from it by a tenth of the arc, so noise makes none.

A movement begins when one axis leaves neutral by more than :data:`START_FRACTION` of its half arc (the
head must have been near neutral first: a movement already under way when the player's turn begins is
not seen whole, so it is not measured) and ends when every axis has stayed within :data:`END_FRACTION`
of its half arc for :data:`SETTLE_S`, the moving axis drifting less than half that band meanwhile (still,
tracker noise aside); passing neutral on the way to the other side, even slowly, does not end it. Within
a movement every swing that qualifies sounds the pipe once, on the frame it reaches the arc, so "left,
right, left" plays two notes.

The measure of a game (the study's CROM) is the mean arc of every swing from one side through neutral to
the other, also those short of the pipe's arc: a patient's honest 110 deg under a 130 deg pipe is 110 deg,
not nothing. A wrong god's pipe is a mistake; after :data:`MISTAKES_PER_LEVEL` the
level is shown again from its start, and after as many replays it is passed over, so no one is stuck.

Smoothness is the log dimensionless jerk of each arc's angular speed (closer to zero is smoother); an arc
smoother than the threshold earns a bonus.

>>> melody(level=3, start_length=2, seed=1)
['flexion', 'flexion', 'rotation', 'flexion']
>>> detector = MovementDetector({"flexion": 95.0, "rotation": 120.0, "lateral": 60.0})
>>> import math
>>> sounded = [m.axis for k in range(450) for m in [detector.update(k / 60, {"rotation": 70 * math.sin(k / 60)})[0]]
...            if m is not None]
>>> sounded                                   # 70 left to 70 right, and back: two arcs of 140 deg
['rotation', 'rotation']
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from game.minigame_api import Arc, SwingTracker, crosses_neutral, through_neutral

AXES = ("flexion", "rotation", "lateral")
PIPES = {"flexion": "pipe_low", "rotation": "pipe_mid", "lateral": "pipe_high"}
START_FRACTION = 0.3       # of the half arc: leaving neutral this far starts a movement ...
END_FRACTION = 0.15        # ... and it ends back within this share of the half arc ...
SETTLE_S = 0.4             # ... for this long, moving less than half that band meanwhile ...
STILL_DRIFT_DEG = 3.0      # ... or than this, whichever is more (a degree of noise is not a movement)
MISTAKES_PER_LEVEL = 3


def melody(level: int, start_length: int, seed: int) -> list[str]:
    """The pipes of ``level`` (1-based): ``start_length`` notes at level 1, one more per level."""
    rng = np.random.default_rng(seed * 1000 + level)
    return [AXES[i] for i in rng.integers(0, len(AXES), start_length + level - 1)]


@dataclass
class Movement:
    """One head movement on one axis, from leaving neutral to resting there again."""

    axis: str
    start_s: float
    arc_deg: float                                   # the arc a swing must span to sound the pipe
    tracker: SwingTracker
    end_s: float | None = None
    low_deg: float = 0.0                             # both extremes of the whole movement
    high_deg: float = 0.0
    swings: list[Arc] = field(default_factory=list)  # every swing from one extreme to the next
    sounded_count: int = 0                           # swings that qualified (the pipe sounded)

    @property
    def sounded(self) -> bool:
        return self.sounded_count > 0

    @property
    def crossings(self) -> list[Arc]:
        """The swings from one side through neutral to the other (each side a quarter of the arc), whether or not
        they spanned the whole arc: the movements the study's mean arc is made of."""
        return [s for s in self.swings if crosses_neutral(s.from_deg, s.to_deg, self.arc_deg)]

    def reached(self, swing: Arc) -> bool:
        """Whether ``swing`` was carried through neutral by the whole arc (it sounded the pipe)."""
        return through_neutral(swing.from_deg, swing.to_deg, self.arc_deg)

    def records(self) -> list[Arc]:
        """What the session log keeps of this movement: every crossing, or else its largest swing."""
        return self.crossings or sorted(self.swings, key=lambda s: -s.arc_deg)[:1]

    def covered_deg(self, angle_deg: float) -> float:
        """How far the swing under way has carried the head: from its last extreme (or the start) to now."""
        swing = self.tracker.swing
        return abs(angle_deg - swing[0]) if swing is not None else abs(angle_deg)


class MovementDetector:
    """Turns head angles into movements, one axis each, and says when a swing sounds its pipe."""

    def __init__(self, arcs_deg: dict[str, float]) -> None:
        for axis in AXES:
            if not arcs_deg.get(axis, 0) > 0:
                raise ValueError(f"the {axis} arc must be above 0 deg, not {arcs_deg.get(axis)!r}")
        self.arcs = dict(arcs_deg)
        self.current: Movement | None = None
        self._settling: tuple[float, float] | None = None   # (since when, angle then) back near neutral
        self._armed = False                                 # the head has been near neutral since the last one

    def disarm(self) -> None:
        """Not looking for a while (the gods play the melody): the next movement starts from neutral again."""
        self._armed = False

    def update(self, t_s: float, angles_deg: dict[str, float]) -> tuple[Movement | None, Movement | None]:
        """Returns (the movement whose swing just sounded its pipe, a movement that just ended)."""
        fractions = {a: abs(angles_deg.get(a, 0.0)) / (self.arcs[a] / 2) for a in AXES}
        reached = ended = None
        if self.current is None:
            axis = max(fractions, key=lambda a: fractions[a])
            if fractions[axis] <= START_FRACTION:
                self._armed = True
            elif self._armed:
                self._armed = False
                self.current = Movement(axis, t_s, self.arcs[axis], SwingTracker(self.arcs[axis]))
                self._settling = None
        movement = self.current
        if movement is None:
            return None, None
        angle = float(angles_deg.get(movement.axis, 0.0))
        movement.low_deg, movement.high_deg = min(movement.low_deg, angle), max(movement.high_deg, angle)
        qualified, done = movement.tracker.update(t_s, angle)
        if done is not None:
            movement.swings.append(done)
        if qualified:
            movement.sounded_count += 1
            reached = movement
        if not all(f < END_FRACTION for f in fractions.values()):
            self._settling = None
        elif self._settling is None:
            self._settling = (t_s, angle)
        elif t_s - self._settling[0] >= SETTLE_S:
            # Judged by the drift over the whole wait, not frame to frame: tracker noise is fast, a head crossing
            # neutral on its way to the other side drifts.
            if abs(angle - self._settling[1]) < max(STILL_DRIFT_DEG, END_FRACTION * self.arcs[movement.axis] / 4):
                last = movement.tracker.finish()
                if last is not None:
                    movement.swings.append(last)
                movement.end_s = t_s
                ended, self.current = movement, None
            else:
                self._settling = (t_s, angle)       # still on its way: wait again from here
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
