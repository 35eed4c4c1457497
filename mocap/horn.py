"""Closed-form rigid alignment (Horn 1987, via the SVD form of Arun/Kabsch), batched over many frames.

`scipy.spatial.transform.Rotation.align_vectors` solves one problem; calibration and tracking solve thousands per
trial, so this does them in one numpy call.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> model = np.array([[0, 0, 0], [100, 0, 0], [0, 50, 0], [0, 0, 30]], float)
>>> turn = Rotation.from_euler("z", 30, degrees=True)
>>> seen = turn.apply(model) + [10, 20, 30]
>>> rotation, translation = align(model[None], seen[None])
>>> np.allclose(rotation[0] @ model.T + translation[0][:, None], seen.T)
True
"""
from __future__ import annotations

import numpy as np


def align(model: np.ndarray, observed: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (n, 3, 3) and translations (n, 3) with observed ≈ R @ model + t, for (n, points, 3) arrays.

    ``weights`` (n, points) of 0 leave a point out (e.g. occluded); at least three non-collinear points are needed
    for a unique answer, fewer give one of the equally good rotations.
    """
    model = np.asarray(model, dtype=float)
    observed = np.asarray(observed, dtype=float)
    if weights is None:
        weights = np.ones(model.shape[:2])
    w = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    model_centre = np.einsum("np,npk->nk", w, model)
    observed_centre = np.einsum("np,npk->nk", w, observed)
    a = model - model_centre[:, None]
    b = observed - observed_centre[:, None]
    covariance = np.einsum("np,npi,npj->nij", w, b, a)
    u, _, vt = np.linalg.svd(covariance)
    d = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u[:, :, 2] *= d[:, None]                      # no reflections: a mirror image is not a pose
    rotation = u @ vt
    translation = observed_centre - np.einsum("nij,nj->ni", rotation, model_centre)
    return rotation, translation


def align_about(model: np.ndarray, observed: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Rotations only, for vectors already relative to a fixed pivot (a joint centre); (n, points, 3) arrays."""
    if weights is None:
        weights = np.ones(model.shape[:2])
    covariance = np.einsum("np,npi,npj->nij", weights, observed, model)
    u, _, vt = np.linalg.svd(covariance)
    d = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u[:, :, 2] *= d[:, None]
    return u @ vt


def transform(rotation: np.ndarray, translation: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply (n, 3, 3), (n, 3) to (n, points, 3)."""
    return np.einsum("nij,npj->npi", rotation, points) + translation[:, None, :]
