"""People across cells: which cell's person is which global person, with ids that survive hand-over.

Each cell numbers the people it tracks itself, and a person walking from one sensor's view into the next gets a
new number there (and a new one again when a sensor loses and re-acquires them). `Associator` keeps one global
track per person (where they stand on the floor, and how fast they move there) and, every frame:

1. keeps a cell's person on the global track it was on while it stays within ``break_gate_m`` of that track's
   prediction (the cell's own tracking is trusted: that is what makes ids stable while a cell follows someone);
2. places every other (new or broken) cell person by the Hungarian method (`scipy.optimize.linear_sum_assignment`)
   on floor distance to the tracks, cell by cell, a track taking at most one person of each cell, and only within
   ``gate_m`` (farther away it is somebody new); the tracks' reference positions are where the cells already
   placed them this frame, else their constant-velocity prediction, so a person entering the next sensor's view
   joins the track the previous sensor is still following (hand-over without an id change);
3. starts a new track for whoever is left; tracks nobody has seen for ``keep_s`` are forgotten first.

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX
>>> from mocap.markerless.pose import PersonPose, PoseMessage
>>> def at(x, y, cell_id):
...     p = PersonPose.empty(cell_id)
...     p.positions_m[INDEX["pelvis"]], p.confidence[INDEX["pelvis"]] = (x, y, 1.0), 1.0
...     return p
>>> a = Associator()
>>> [(g, [v.key for v in vs]) for g, vs in a.update(0.0, [PoseMessage("left", 0.0, 0, [at(0, 0, 1), at(3, 0, 2)])])]
[(1, [('left', 1)]), (2, [('left', 2)])]
>>> msgs = [PoseMessage("left", 0.1, 1, [at(0.1, 0, 1)]),
...         PoseMessage("right", 0.1, 1, [at(3.05, 0, 9), at(0.12, 0, 4)])]
>>> [(g, [v.key for v in vs]) for g, vs in a.update(0.1, msgs)]       # the right cell's 9 is global 2, its 4 is 1
[(1, [('left', 1), ('right', 4)]), (2, [('right', 9)])]
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from mocap.markerless.fusion.views import View, views_of
from mocap.markerless.pose import PoseMessage

MAX_PREDICT_S = 0.5          # a prediction further ahead than this is a guess: hold the last velocity no longer
VELOCITY_SMOOTHING = 0.3     # weight of the newest floor velocity (the torso sways; this keeps the walking speed)
MAX_SPEED_M_S = 3.0          # faster than a run on the floor: an association glitch, not a velocity


@dataclass
class Track:
    """One global person on the floor."""
    track_id: int
    centre_xy_m: np.ndarray
    velocity_xy_m_s: np.ndarray
    last_seen_s: float
    first_seen_s: float
    cells: set[tuple[str, int]] = field(default_factory=set)

    def predicted(self, time_s: float) -> np.ndarray:
        dt = float(np.clip(time_s - self.last_seen_s, 0.0, MAX_PREDICT_S))
        return np.asarray(self.centre_xy_m + self.velocity_xy_m_s * dt)


class Associator:
    """Global person ids for the people of several cells (see the module docstring)."""

    def __init__(self, gate_m: float = 0.7, break_gate_m: float = 1.0, keep_s: float = 1.0,
                 max_age_s: float | None = None) -> None:
        self.gate_m = gate_m
        self.break_gate_m = break_gate_m
        self.keep_s = keep_s
        self.max_age_s = max_age_s
        self.reset()

    def reset(self) -> None:
        self.tracks: dict[int, Track] = {}
        self._owner: dict[tuple[str, int], int] = {}
        self._next_id = 1

    def update(self, time_s: float, messages: Sequence[PoseMessage]) -> list[tuple[int, list[View]]]:
        """(global id, its views this frame) for every person seen now, by id."""
        return self.assign(time_s, views_of(messages, time_s, self.max_age_s), {m.cell for m in messages})

    def assign(self, time_s: float, views: Sequence[View], cells_reporting: set[str] | None = None
               ) -> list[tuple[int, list[View]]]:
        """As `update`, from views already extracted; ``cells_reporting``: cells whose message arrived (a person
        such a cell no longer reports has left it, and their cell id is released)."""
        for stale in [t for t, tr in self.tracks.items() if time_s - tr.last_seen_s > self.keep_s]:
            self._drop(stale)
        present = {v.key for v in views}
        reporting = cells_reporting if cells_reporting is not None else {v.cell for v in views}
        for key in [k for k in self._owner if k[0] in reporting and k not in present]:
            self._release(key)
        assigned: dict[int, list[View]] = {}
        pending: dict[str, list[View]] = {}
        for view in views:
            tid = self._owner.get(view.key)
            track = self.tracks.get(tid) if tid is not None else None
            if track is not None and np.hypot(*(view.centre_xy_m - track.predicted(time_s))) <= self.break_gate_m:
                assigned.setdefault(track.track_id, []).append(view)
            else:
                if tid is not None:
                    self._release(view.key)            # the cell's track jumped away: it now follows someone else
                pending.setdefault(view.cell, []).append(view)
        for cell in sorted(pending):
            self._place(time_s, cell, pending[cell], assigned)
        for tid, group in assigned.items():
            self._advance(self.tracks[tid], time_s, group)
        return sorted(assigned.items())

    # --- internals --------------------------------------------------------------------------------------------------

    def _reference(self, time_s: float, tid: int, assigned: dict[int, list[View]]) -> np.ndarray:
        group = assigned.get(tid)
        if group:
            return np.asarray(np.mean([v.centre_xy_m for v in group], axis=0))
        return self.tracks[tid].predicted(time_s)

    def _place(self, time_s: float, cell: str, views: list[View], assigned: dict[int, list[View]]) -> None:
        candidates = [tid for tid in self.tracks if not any(v.cell == cell for v in assigned.get(tid, []))]
        taken: set[int] = set()
        if candidates:
            refs = np.array([self._reference(time_s, tid, assigned) for tid in candidates])
            centres = np.array([v.centre_xy_m for v in views])
            cost = np.linalg.norm(centres[:, None, :] - refs[None, :, :], axis=2)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] <= self.gate_m:
                    tid = candidates[c]
                    assigned.setdefault(tid, []).append(views[r])
                    self._own(views[r].key, tid)
                    taken.add(r)
        for r, view in enumerate(views):
            if r in taken:
                continue
            tid = self._next_id
            self._next_id += 1
            self.tracks[tid] = Track(tid, view.centre_xy_m.copy(), np.zeros(2), time_s, time_s)
            assigned[tid] = [view]
            self._own(view.key, tid)

    def _advance(self, track: Track, time_s: float, group: list[View]) -> None:
        weights = np.array([float(v.confidence.sum()) for v in group])
        centre = np.asarray(weights @ np.array([v.centre_xy_m for v in group]) / max(float(weights.sum()), 1e-9))
        dt = time_s - track.last_seen_s
        if 1e-6 < dt <= MAX_PREDICT_S:
            velocity = (centre - track.centre_xy_m) / dt
            speed = float(np.hypot(*velocity))
            if speed > MAX_SPEED_M_S:
                velocity *= MAX_SPEED_M_S / speed
            track.velocity_xy_m_s = (1 - VELOCITY_SMOOTHING) * track.velocity_xy_m_s + VELOCITY_SMOOTHING * velocity
        elif dt > MAX_PREDICT_S:
            track.velocity_xy_m_s = np.zeros(2)
        track.centre_xy_m = centre
        track.last_seen_s = max(track.last_seen_s, time_s)

    def _own(self, key: tuple[str, int], tid: int) -> None:
        self._owner[key] = tid
        self.tracks[tid].cells.add(key)

    def _release(self, key: tuple[str, int]) -> None:
        tid = self._owner.pop(key, None)
        if tid is not None and tid in self.tracks:
            self.tracks[tid].cells.discard(key)

    def _drop(self, tid: int) -> None:
        for key in list(self.tracks[tid].cells):
            self._owner.pop(key, None)
        del self.tracks[tid]
