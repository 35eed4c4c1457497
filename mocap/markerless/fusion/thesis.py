"""The thesis's merge (reference 5.4.3.2 b), the baseline: per joint, the most confident positions, averaged.

Per joint, the cells' positions are sorted by confidence. If one cell alone has the highest confidence, its
position is the answer; otherwise the positions of that confidence are added one by one, each by linear
interpolation between the combined position and the new one with the new one's share of the weight (the number
of sensors behind it: 1 for a cell), which is the weighted mean. Rotations are combined in the same way with
slerp. Lower confidences take no part while a higher one exists ("only transformations with a confidence of 1
were useful"); the merged joint keeps the highest confidence. Nothing is remembered between frames except the
people's global ids (`Associator`).

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX
>>> from mocap.markerless.pose import PersonPose, PoseMessage
>>> def cell(name, x, conf):
...     p = PersonPose.empty(1)
...     p.positions_m[INDEX["pelvis"]], p.confidence[INDEX["pelvis"]] = (x, 0.0, 1.0), conf
...     return PoseMessage(name, 0.0, 0, [p])
>>> [person] = ThesisFuser().update(0.0, [cell("a", 1.00, 1.0), cell("b", 1.10, 1.0), cell("c", 1.50, 0.5)])
>>> person.person_id, person.positions_m[INDEX["pelvis"]].round(3).tolist(), float(person.confidence[INDEX["pelvis"]])
(1, [1.05, 0.0, 1.0], 1.0)
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mocap.markerless.fusion.association import Associator
from mocap.markerless.fusion.quaternions import slerp
from mocap.markerless.fusion.views import View
from mocap.markerless.pose import PersonPose, PoseMessage

TIE = 1e-6        # confidences within this are "the same" (NiTE's are 0, 0.5 and 1)


class ThesisFuser:
    """``people = fuser.update(time_s, messages)``: one merged `PersonPose` per global person seen now."""

    def __init__(self, rate_hz: float = 30.0, associator: Associator | None = None) -> None:
        self.rate_hz = rate_hz
        self.associator = associator or Associator()

    def reset(self) -> None:
        self.associator.reset()

    def update(self, time_s: float, messages: Sequence[PoseMessage]) -> list[PersonPose]:
        return [merge(gid, views) for gid, views in self.associator.update(time_s, messages)]


def merge(person_id: int, views: Sequence[View], weights: Sequence[float] | None = None) -> PersonPose:
    """The thesis's per-joint merge of one person's views (``weights``: sensors behind each view, default the
    views' own: 1 for a cell, its sources seeing someone for a node)."""
    positions = np.stack([v.positions_m for v in views])            # (V, J, 3)
    confidence = np.stack([v.confidence for v in views])           # (V, J)
    w_view = np.array([v.weight for v in views]) if weights is None else np.asarray(weights, dtype=float)
    best = confidence.max(axis=0)
    top = (confidence >= best - TIE) & (confidence > 0)
    w = top * w_view[:, None]
    total = w.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        merged = np.einsum("vj,vjk->jk", w, np.nan_to_num(positions)) / total[:, None]
    merged[total <= 0] = np.nan
    out = PersonPose(person_id, merged, np.where(total > 0, best, 0.0))
    if any(v.orientations_xyzw is not None for v in views):
        out.orientations_xyzw = _merge_rotations(views, w)
    return out


def _merge_rotations(views: Sequence[View], w: np.ndarray) -> np.ndarray:
    """Slerp the views' rotations in one by one with their share of the weight (the thesis's incremental mean)."""
    n = w.shape[1]
    combined = np.full((n, 4), np.nan)
    combined_w = np.zeros(n)
    for k, view in enumerate(views):
        if view.orientations_xyzw is None:
            continue
        q = view.orientations_xyzw
        use = (w[k] > 0) & np.isfinite(q).all(axis=1)
        if not use.any():
            continue
        share = np.where(use, w[k] / np.maximum(combined_w + w[k], 1e-12), 0.0)
        mixed = slerp(combined, np.where(use[:, None], q, np.nan), share)
        combined = np.where(use[:, None], mixed, combined)
        combined_w = combined_w + np.where(use, w[k], 0.0)
    return combined
