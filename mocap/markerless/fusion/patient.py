"""Which fused person is the patient: the one the therapist selected, else the one on the treadmill; sticky.

The avatar must follow one person. `PatientSelector.select(time_s, people)` returns that person's pose (or None):

- a therapist's choice (`choose`) wins while that person is seen;
- otherwise the current patient stays the patient while seen, wherever they step (sticky: a therapist walking
  through the view, even across the treadmill, never takes over);
- only when the patient has been gone for ``grace_s`` may someone else become the patient, and only someone who
  has stood in the treadmill ``region`` (x and y ranges on the floor, lab axes) for ``dwell_s``: the person
  closest to the region's centre; with ``anyone=True`` (a walk-through, no treadmill) and nobody in the region,
  the person seen longest (for at least ``dwell_s``).

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX
>>> from mocap.markerless.pose import PersonPose
>>> def at(pid, x, y):
...     p = PersonPose.empty(pid)
...     p.positions_m[INDEX["pelvis"]], p.confidence[INDEX["pelvis"]] = (x, y, 1.0), 1.0
...     return p
>>> chooser = PatientSelector(dwell_s=0.2)
>>> [getattr(chooser.select(k / 10, [at(1, 0.0, 0.1), at(2, 2.0, 1.0)]), "person_id", None) for k in range(4)]
[None, None, 1, 1]
>>> chooser.select(0.5, [at(1, 1.5, 0.1), at(2, 0.0, 0.0)]).person_id     # the bystander on the treadmill: still 1
1
>>> walk = PatientSelector(dwell_s=0.0, anyone=True)
>>> walk.select(0.0, [at(5, 3.0, 2.0)]).person_id, walk.select(0.1, [at(6, 2.5, 1.0), at(5, 3.1, 2.0)]).person_id
(5, 5)
>>> chooser.choose(2)
>>> chooser.select(0.6, [at(1, 1.5, 0.1), at(2, 0.0, 0.0)]).person_id
2
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mocap.markerless.fusion.views import centre_xy
from mocap.markerless.pose import PersonPose

TREADMILL_M = ((-0.9, 0.9), (-0.6, 0.6))      # x (forward) and y (left) ranges around the treadmill at the origin


class PatientSelector:
    """The patient among the fused people (see the module docstring)."""

    def __init__(self, region_m: tuple[tuple[float, float], tuple[float, float]] = TREADMILL_M,
                 dwell_s: float = 0.5, grace_s: float = 2.0, selected_id: int | None = None,
                 anyone: bool = False) -> None:
        self.region_m = region_m
        self.anyone = anyone
        self.dwell_s = dwell_s
        self.grace_s = grace_s
        self.selected_id = selected_id
        self.reset()

    def reset(self) -> None:
        self.patient_id: int | None = None
        self._last_seen_s = -np.inf
        self._in_region_since: dict[int, float] = {}
        self._first_seen_s: dict[int, float] = {}

    def choose(self, person_id: int | None) -> None:
        """The therapist's choice (None: back to automatic)."""
        self.selected_id = person_id
        if person_id is not None:
            self.patient_id = person_id

    def select(self, time_s: float, people: Sequence[PersonPose]) -> PersonPose | None:
        by_id = {p.person_id: p for p in people}
        inside: dict[int, float] = {}
        for pid, person in by_id.items():
            centre = centre_xy(np.nan_to_num(person.positions_m, nan=0.0) * person.seen()[:, None],
                               person.confidence * person.seen())
            if centre is None:
                continue
            (x0, x1), (y0, y1) = self.region_m
            if x0 <= centre[0] <= x1 and y0 <= centre[1] <= y1:
                inside[pid] = float(np.hypot(centre[0] - (x0 + x1) / 2, centre[1] - (y0 + y1) / 2))
        self._in_region_since = {pid: self._in_region_since.get(pid, time_s) for pid in inside}
        self._first_seen_s = {pid: self._first_seen_s.get(pid, time_s) for pid in by_id}
        if self.selected_id is not None and self.selected_id in by_id:
            return self._keep(time_s, by_id[self.selected_id])
        if self.patient_id is not None and self.patient_id in by_id:
            return self._keep(time_s, by_id[self.patient_id])
        if self.patient_id is not None and time_s - self._last_seen_s < self.grace_s:
            return None                                      # gone for a moment: nobody takes the avatar yet
        ready = [pid for pid in inside if time_s - self._in_region_since[pid] >= self.dwell_s - 1e-9]
        if not ready:
            if self.anyone and not inside:
                long_seen = [pid for pid, t in self._first_seen_s.items() if time_s - t >= self.dwell_s - 1e-9]
                if long_seen:
                    return self._keep(time_s, by_id[min(long_seen, key=lambda pid: self._first_seen_s[pid])])
            return None
        return self._keep(time_s, by_id[min(ready, key=lambda pid: inside[pid])])

    def _keep(self, time_s: float, person: PersonPose) -> PersonPose:
        self.patient_id = person.person_id
        self._last_seen_s = time_s
        return person
