"""One person as one cell saw them: the unit the fusers and the association work on.

`views_of` flattens the latest messages of a node's cells into `View`s, cleaning what the wire may carry (a joint
with a position but confidence 0, a NaN position with a confidence, confidences outside 0..1), so that nothing
downstream has to ask again; a person with no joint seen is left out (it tells nothing about where anyone is).

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX, JOINTS
>>> from mocap.markerless.pose import PersonPose, PoseMessage
>>> person = PersonPose.empty(7)
>>> person.positions_m[INDEX["pelvis"]], person.confidence[INDEX["pelvis"]] = (1.0, 0.5, 0.9), 1.0
>>> [(v.cell, v.person_id, v.centre_xy_m.tolist()) for v in views_of([PoseMessage("k1", 0.0, 0, [person]),
...                                                                    PoseMessage("k2", 0.0, 0, [])])]
[('k1', 7, [1.0, 0.5])]
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PoseMessage

# The joints that say where a person stands: the torso moves least relative to the body's centre, so a cell that sees
# the torso places the person within centimetres even while the arms swing.
TORSO = np.array([INDEX[n] for n in ("pelvis", "spine_mid", "neck", "shoulder_l", "shoulder_r", "hip_l", "hip_r")])
N_JOINTS = len(JOINTS)


@dataclass
class View:
    """One person in one cell's latest message (arrays cleaned: NaN exactly where confidence is 0)."""
    cell: str
    person_id: int                    # the cell's own track id
    time_s: float
    positions_m: np.ndarray           # (J, 3)
    confidence: np.ndarray            # (J,)
    orientations_xyzw: np.ndarray | None
    centre_xy_m: np.ndarray           # (2,) where the person stands (floor plane)
    weight: float = 1.0               # sensors behind it (5.4.3.1's weight: a node's merge of two counts twice)

    @property
    def key(self) -> tuple[str, int]:
        return self.cell, self.person_id


def centre_xy(positions_m: np.ndarray, confidence: np.ndarray) -> np.ndarray | None:
    """The confidence-weighted floor position of the torso joints (of all seen joints without a torso); None: no
    joint seen."""
    w = confidence[TORSO]
    total = float(w.sum())
    if total > 0:
        return np.asarray(w @ np.where(w[:, None] > 0, positions_m[TORSO, :2], 0.0) / total)
    total = float(confidence.sum())
    if total > 0:
        return np.asarray(confidence @ np.where(confidence[:, None] > 0, positions_m[:, :2], 0.0) / total)
    return None


def clean(positions_m: np.ndarray, confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3), (J,) float copies with confidence in 0..1, 0 where the position is not finite, NaN where it is 0."""
    p = np.array(positions_m, dtype=float).reshape(N_JOINTS, 3)
    c = np.asarray(confidence, dtype=float).reshape(N_JOINTS)
    finite = np.isfinite(p.sum(axis=1))
    c = np.where(finite & (c > 0), np.minimum(c, 1.0), 0.0)        # NaN confidences compare False: 0
    p[c <= 0] = np.nan
    return p, c


def views_of(messages: Sequence[PoseMessage], now_s: float | None = None, max_age_s: float | None = None
             ) -> list[View]:
    """Every person of every message; with ``max_age_s``, messages older than that at ``now_s`` are left out.
    A node's message (with ``sources``) weighs as many sensors as its sources that see someone."""
    out: list[View] = []
    for message in messages:
        if max_age_s is not None and now_s is not None and now_s - message.time_s > max_age_s:
            continue
        weight = float(max(1, sum(1 for source in message.sources if source.people)))
        for person in message.people:
            p, c = clean(person.positions_m, person.confidence)
            centre = centre_xy(p, c)
            if centre is None:
                continue
            q = None
            if person.orientations_xyzw is not None:
                q = np.array(person.orientations_xyzw, dtype=float).reshape(N_JOINTS, 4)
            out.append(View(message.cell, int(person.person_id), float(message.time_s), p, c, q, centre, weight))
    return out
