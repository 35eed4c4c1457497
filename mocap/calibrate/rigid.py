"""Rigid bodies from noisy, gappy points: the shape of a segment (reference 3.2.1.4) and its pose in each frame.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> shape = np.array([[0, 0, 0], [80, 0, 0], [0, 60, 0], [0, 0, 40]], float)
>>> turns = Rotation.random(50, random_state=1)
>>> seen = np.stack([turns.apply(p) for p in shape], axis=1) + 500.0
>>> seen[3, 1] = np.nan                                   # an occluded marker
>>> estimate = rigid_shape(seen)
>>> d = np.linalg.norm(estimate[:, None] - estimate[None], axis=2)
>>> bool(np.allclose(d, np.linalg.norm(shape[:, None] - shape[None], axis=2), atol=1e-6))
True
"""
from __future__ import annotations

import numpy as np

from mocap.horn import align

ALIAS_MM = 3.0     # two tracks this close in mean distance to two shared points are one marker


def rigid_shape(points_mm: np.ndarray, reference_frame: int | None = None, iterations: int = 3) -> np.ndarray:
    """Average shape (points, 3) of a rigid set seen in (frames, points, 3), in the pose of ``reference_frame``.

    Every frame with three or more of the points is aligned to the current estimate with Horn's method on the
    points it has, and the aligned positions are averaged; a point missing at the reference frame is placed from
    the frame that shows it with the most points already placed. NaN for a point never seen.
    """
    present = np.isfinite(points_mm[:, :, 0])
    count = present.sum(axis=1)
    usable = np.flatnonzero(count >= min(3, points_mm.shape[1]))
    if len(usable) == 0:
        return np.full(points_mm.shape[1:], np.nan)
    if reference_frame is None or count[reference_frame] < min(3, points_mm.shape[1]):
        reference_frame = int(usable[np.argmax(count[usable])]) if reference_frame is None else int(
            usable[np.argmin(np.abs(usable - reference_frame))])
    shape = points_mm[reference_frame].copy()
    # Points unseen at the reference are placed one at a time, each from the frame that shows it with the most
    # points already placed: a track of the segment seen only later (a marker back from an occlusion, under a new
    # track) must be carried over by three points, or its place is a guess that every later fit inherits.
    table = None
    while True:
        known = np.isfinite(shape[:, 0])
        missing = np.flatnonzero(~known & present.any(axis=0))
        if len(missing) == 0:
            break
        # (frames, missing): 1 + the placed points seen with it, 0 where it is not seen
        support = (1 + present[:, known].sum(axis=1))[:, None] * present[:, missing]
        frame, column = np.unravel_index(np.argmax(support), support.shape)
        p = missing[column]
        alias = None
        if support[frame, column] < 4:
            table = table if table is not None else _mean_distances(points_mm, present)
            alias = _same_marker(table, p, np.flatnonzero(known))
        placed = shape[alias] if alias is not None else _place(points_mm[frame], shape, p)
        # Degenerate points (two tracks of one marker, in one place) can leave Horn's fit undefined.
        shape[p] = placed if np.isfinite(placed).all() else points_mm[frame, p]
    for _ in range(iterations):
        known = np.isfinite(shape[:, 0])
        frames = usable[(present[usable][:, known]).sum(axis=1) >= 3] if known.sum() >= 3 else usable
        weights = (present[frames] & known).astype(float)
        model = np.nan_to_num(np.broadcast_to(shape, (len(frames),) + shape.shape))
        seen = np.nan_to_num(points_mm[frames])
        rotation, translation = align(seen, model, weights)      # frame -> reference pose
        moved = np.einsum("nij,npj->npi", rotation, seen) + translation[:, None]
        w = present[frames].astype(float)
        total = w.sum(axis=0)
        new = (moved * w[:, :, None]).sum(axis=0) / np.maximum(total, 1)[:, None]
        shape = np.where(total[:, None] > 0, new, np.nan)
    return shape


def _same_marker(table: tuple[np.ndarray, np.ndarray], p: int, known: np.ndarray) -> int | None:
    """A placed column that never shares a frame with ``p`` and keeps the same mean distance (within
    `ALIAS_MM`) from at least two columns seen with both: one marker under two tracks, before and after an
    occlusion. Two points fix a place only up to a turn about their line, so this beats placing ``p`` from them.
    ``table`` is (frames shared, mean distance) for every pair of columns (`_mean_distances`)."""
    shared, mean = table
    best, best_gap = None, ALIAS_MM
    for q in known:
        if shared[p, q] > 0:
            continue
        common = known[(known != q) & (shared[p, known] >= 10) & (shared[q, known] >= 10)]
        if len(common) >= 2:
            gap = float(np.max(np.abs(mean[p, common] - mean[q, common])))
            if gap < best_gap:
                best, best_gap = int(q), gap
    return best


def _mean_distances(points_mm: np.ndarray, present: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames shared and mean distance over them, for every pair of columns."""
    n = points_mm.shape[1]
    shared = np.zeros((n, n), dtype=int)
    mean = np.full((n, n), np.nan)
    for i in range(n):
        d = np.linalg.norm(points_mm[:, i:i + 1] - points_mm, axis=2)
        both = present[:, i:i + 1] & present
        shared[i] = both.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean[i] = np.where(both, d, 0.0).sum(axis=0) / shared[i]
    return shared, mean


def _place(frame_points: np.ndarray, shape: np.ndarray, p: int) -> np.ndarray:
    """Put point ``p`` into the reference pose using the points this frame shares with the shape."""
    common = np.isfinite(frame_points[:, 0]) & np.isfinite(shape[:, 0])
    if common.sum() < 3:
        return frame_points[p] - np.nanmean(frame_points[common], axis=0) + np.nanmean(shape[common], axis=0) \
            if common.any() else frame_points[p]
    rotation, translation = align(frame_points[common][None], shape[common][None])
    return rotation[0] @ frame_points[p] + translation[0]


def poses(points_mm: np.ndarray, shape: np.ndarray, minimum: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame pose mapping the shape onto the frame: (rotations (F,3,3), translations (F,3), valid (F,))."""
    present = np.isfinite(points_mm[:, :, 0]) & np.isfinite(shape[:, 0])[None]
    valid = present.sum(axis=1) >= minimum
    rotation = np.tile(np.eye(3), (len(points_mm), 1, 1))
    translation = np.zeros((len(points_mm), 3))
    if valid.any():
        frames = np.flatnonzero(valid)
        r, t = align(np.nan_to_num(np.broadcast_to(shape, (len(frames),) + shape.shape)),
                     np.nan_to_num(points_mm[frames]), present[frames].astype(float))
        rotation[frames], translation[frames] = r, t
    return rotation, translation, valid
