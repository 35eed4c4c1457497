"""Formula 4.2: how well the rigid skeleton, posed segment by segment from the root, fits the captured markers.

The root is aligned with Horn's method to its markers (and the joint centres seen on it); every child then turns
about its proximal joint, placed by its parent, to fit its own markers. The error is the mean over frames of the
mean squared marker distance (mm²); the thesis's calibrations were typically below 100. A segment is scored in a
frame only where the chain above it was seen well enough to pose it (the root by three points, every segment
between by two beside its joint): where a forearm was hidden, the hand's error would measure the guess, not the
skeleton.

>>> import numpy as np
>>> shape = [np.array([[0, 0, 0], [100, 0, 0], [0, 80, 0.0]]), np.array([[0, 0, -50.0], [30, 0, -150]])]
>>> pivot_own, pivot_parent = [None, np.zeros(3)], [None, np.array([0, 0, 0.0])]
>>> observed = [np.tile(shape[0], (5, 1, 1)), np.tile(shape[1], (5, 1, 1))]
>>> round(fit_error([-1, 0], shape, pivot_own, pivot_parent, observed)[0], 6)
0.0
"""
from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from mocap.horn import align, align_about

SPREAD_MM = 20.0     # the seen points must lie this far (RMS) off every line through the pivot to fix a rotation


def fit_error(parent: list[int], shape: list[np.ndarray], pivot_own: list[np.ndarray | None],
              pivot_parent: list[np.ndarray | None], observed: list[np.ndarray],
              extra_shape: list[np.ndarray] | None = None, extra_observed: list[np.ndarray] | None = None
              ) -> FitError:
    """The error (mm²), the error per segment, the frames used and each marker's median distance from its model
    position (mm), for segments in parent-first order.

    ``shape[s]`` are the markers of segment s in its reference-pose coordinates, ``pivot_own[s]`` its proximal
    joint in the same coordinates and ``pivot_parent[s]`` that joint in the parent's coordinates;
    ``observed[s]`` is (frames, markers, 3) with NaN where unseen. ``extra_*`` are further points (joint centres)
    that steer the fit but do not count in the error.
    """
    frames = observed[0].shape[0]
    segments = len(parent)
    rotation = [np.tile(np.eye(3), (frames, 1, 1)) for _ in range(segments)]
    translation = [np.zeros((frames, 3)) for _ in range(segments)]
    fitted = np.zeros(frames, dtype=bool)
    # Per segment and frame: its rotation is fixed by what was seen (three points, or two beside its joint). A
    # segment posed from a parent that was not is scored nowhere that frame: its error would be the guess's.
    determined = [np.zeros(frames, dtype=bool) for _ in range(segments)]
    scored = [np.zeros(frames, dtype=bool) for _ in range(segments)]
    squared = [np.full(observed[s].shape[:2], np.nan) for s in range(segments)]
    for s in range(segments):
        model = shape[s]
        seen = observed[s]
        if extra_shape is not None and extra_observed is not None and len(extra_shape[s]):
            model = np.vstack([model, extra_shape[s]])
            seen = np.concatenate([seen, extra_observed[s]], axis=1)
        known = np.isfinite(model[:, 0])
        model = np.nan_to_num(model)
        present = np.isfinite(seen[:, :, 0]) & known
        weights = present.astype(float)
        if parent[s] < 0:
            fitted = present.sum(axis=1) >= 3
            determined[s] = scored[s] = fitted & _spread(model[None] - _weighted_mean(model, weights)[:, None], weights)
            r, t = align(np.broadcast_to(model, (frames,) + model.shape), np.nan_to_num(seen), weights)
            rotation[s], translation[s] = r, t
        else:
            p = parent[s]
            own, in_parent = pivot_own[s], pivot_parent[s]
            if own is None or in_parent is None or not (np.isfinite(in_parent).all() and np.isfinite(own).all()):
                return _failed(observed)                     # a joint the rigid model could not place
            pivot = np.einsum("fij,j->fi", rotation[p], in_parent) + translation[p]
            relative_model = np.broadcast_to(model - own, (frames,) + model.shape)
            relative_seen = np.nan_to_num(seen - pivot[:, None])
            r = align_about(relative_model, relative_seen, weights)
            # No marker of this segment in a frame: it keeps its parent's orientation there.
            none = present.sum(axis=1) == 0
            r[none] = rotation[p][none]
            rotation[s] = r
            scored[s] = determined[p]
            determined[s] = determined[p] & _spread(model - own, weights)
            translation[s] = pivot - np.einsum("fij,j->fi", r, own)
        placed = np.einsum("fij,mj->fmi", rotation[s], shape[s]) + translation[s][:, None]
        squared[s] = ((placed - observed[s]) ** 2).sum(axis=2)
        squared[s][~scored[s]] = np.nan
    per_frame = np.concatenate(squared, axis=1)[fitted]
    if len(per_frame) == 0:
        return _failed(observed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # a segment or marker never scored: NaN, as meant
        error = float(np.nanmean(np.nanmean(per_frame, axis=1)))
        per_segment = [float(np.nanmean(sq[fitted])) if np.isfinite(sq[fitted]).any() else np.nan for sq in squared]
        marker_mm = [np.sqrt(np.nanmedian(sq[fitted], axis=0)) for sq in squared]
    return FitError(error, per_segment, int(fitted.sum()), marker_mm)


class FitError(NamedTuple):
    error_mm2: float
    per_segment_mm2: list[float]
    frames: int
    marker_mm: list[np.ndarray]     # per segment, each marker's median distance from the fitted model (mm)


def _failed(observed: list[np.ndarray]) -> FitError:
    return FitError(np.inf, [np.inf] * len(observed), 0, [np.full(o.shape[1], np.inf) for o in observed])


def _weighted_mean(model: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(frames, 3): the mean of each frame's seen model points."""
    count = np.maximum(weights.sum(axis=1, keepdims=True), 1.0)
    return (weights @ model) / count


def _spread(relative: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per frame: do the seen points (model coordinates about the pivot; (m, 3), or (frames, m, 3)) fix a
    rotation? Their second principal extent must reach SPREAD_MM: points in line with the pivot leave the turn
    about that line to chance."""
    relative = np.broadcast_to(relative, weights.shape + (3,)) if relative.ndim == 2 else relative
    weighted = relative * weights[:, :, None]
    scatter = np.einsum("fmi,fmj->fij", weighted, relative)
    second = np.linalg.eigvalsh(scatter)[:, 1]
    return np.sqrt(np.maximum(second, 0.0)) >= SPREAD_MM
