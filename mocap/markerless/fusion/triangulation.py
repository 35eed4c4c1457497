"""3D joints from the 2D keypoints of several calibrated RGB cameras (the Pose2Sim approach), weighted by confidence.

Per joint, over the cameras that saw it with at least ``min_confidence``:

1. the keypoints are undistorted (ideal pinhole pixels), so the projection is linear;
2. a direct linear transform, each camera's two rows scaled by its confidence, gives a first point (one batched
   SVD for all joints);
3. Gauss-Newton steps minimise the confidence-weighted squared reprojection error in pixels (the DLT's algebraic
   error weighs near cameras more than far ones);
4. a view whose reprojection error exceeds ``max_reprojection_px`` is dropped when three or more saw the joint (a
   keypoint on the wrong limb, another person's wrist), and the point refitted.

A joint seen by fewer than two cameras is not placed (NaN, confidence 0): one camera gives a ray, not a point.
The cameras are `mocap.optical.cameras.Camera` (millimetres, as the optical calibration writes them); the result
is in metres, lab axes.

>>> import numpy as np
>>> from mocap.optical.cameras import Camera, look_at
>>> K = np.array([[800.0, 0, 320], [0, 800, 240], [0, 0, 1]])
>>> cams = []
>>> for k, eye in enumerate(([3000.0, -2000, 1500], [3000.0, 2000, 1500], [-500.0, 3000, 2000])):
...     R, t = look_at(np.array(eye), np.array([0.0, 0, 1000]))
...     cams.append(Camera(f"c{k}", 640, 480, K, np.zeros(5), R, t))
>>> truth_m = np.array([[0.0, 0.0, 1.0], [0.2, -0.1, 1.5]])
>>> px = np.stack([c.project(truth_m * 1000) for c in cams])          # (cameras, joints, 2)
>>> px[2, 1] += 40                                                     # one wrong keypoint
>>> result = triangulate(cams, px, np.ones((3, 2)))
>>> bool(np.abs(result.positions_m - truth_m).max() < 1e-6), result.views.tolist()
(True, [3, 2])
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mocap.markerless.joints import from_names
from mocap.optical.cameras import Camera

GAUSS_NEWTON_STEPS = 5


@dataclass
class Triangulated:
    positions_m: np.ndarray       # (J, 3), NaN where fewer than two cameras saw the joint
    confidence: np.ndarray        # (J,), the mean confidence of the views used, less for a poor fit
    reprojection_px: np.ndarray   # (J,), rms over the views used
    views: np.ndarray             # (J,) int, cameras used


def keypoints_to_canonical(keypoints: Mapping[str, Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """{name: [x_px, y_px, confidence]} (COCO, MediaPipe or canonical names, as `detect_image` gives) ->
    canonical (J, 2) pixels, (J,) confidence. Derived joints (pelvis = mid-hips) are the mean of image points,
    which is the image of the 3D mean only approximately (fine at a body's scale and a few metres)."""
    named = {name: (float(v[0]), float(v[1]), 0.0, float(v[2])) for name, v in keypoints.items()}
    positions, confidence = from_names(named)
    return positions[:, :2], confidence


def triangulate(cameras: Sequence[Camera], keypoints_px: ArrayLike, confidence: ArrayLike,
                min_confidence: float = 0.2, max_reprojection_px: float = 15.0) -> Triangulated:
    """``keypoints_px`` (C, J, 2) distorted pixels (NaN: not seen), ``confidence`` (C, J) 0..1 -> `Triangulated`."""
    px = np.asarray(keypoints_px, dtype=float)
    conf = np.nan_to_num(np.asarray(confidence, dtype=float))
    n_cam, n_joint = conf.shape
    if px.shape != (n_cam, n_joint, 2) or len(cameras) != n_cam:
        raise ValueError(f"triangulate: expected {len(cameras)} cameras' keypoints as (cameras, joints, 2) and "
                         f"confidences (cameras, joints), got {px.shape} and {conf.shape}")
    ideal = np.stack([cam.undistort_px(px[k]) if np.isfinite(px[k]).any() else px[k]
                      for k, cam in enumerate(cameras)])
    proj = np.stack([np.asarray(cam.K @ np.hstack([cam.R, cam.t[:, None] / 1000.0])) for cam in cameras])
    use = (conf >= min_confidence) & np.isfinite(ideal).all(axis=2)
    weight = np.where(use, conf, 0.0)
    ideal = np.where(use[..., None], ideal, 0.0)
    point = _dlt(proj, ideal, weight)
    point = _refine(proj, ideal, weight, point)
    error = _reprojection(proj, ideal, point)                           # (C, J) px
    views = (weight > 0).sum(axis=0)
    bad = (weight > 0) & (error > max_reprojection_px) & (views >= 3)[None]
    if bad.any():
        # drop only each joint's worst view (one outlier is the common case; two would need their own consensus)
        worst = np.where(weight > 0, error, -1.0).argmax(axis=0)
        drop = np.zeros_like(bad)
        drop[worst, np.arange(n_joint)] = True
        drop &= bad
        weight = np.where(drop, 0.0, weight)
        point = _refine(proj, ideal, weight, np.where(drop.any(axis=0)[:, None], _dlt(proj, ideal, weight), point))
        error = _reprojection(proj, ideal, point)
    views = (weight > 0).sum(axis=0)
    placed = (views >= 2) & np.isfinite(point).all(axis=1)
    total = weight.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt((weight * error ** 2).sum(axis=0) / total)
        mean_conf = total / views
    fit = np.clip(1.0 - rms / (2 * max_reprojection_px), 0.25, 1.0)   # a loose fit is less certain
    point[~placed] = np.nan
    return Triangulated(point, np.where(placed, mean_conf * fit, 0.0), np.where(placed, rms, np.nan),
                        np.where(placed, views, 0).astype(int))


def _dlt(proj: np.ndarray, ideal: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(J, 3) from the weighted homogeneous system, all joints in one SVD."""
    u = ideal[..., 0][..., None]                                        # (C, J, 1)
    v = ideal[..., 1][..., None]
    p = proj[:, None]                                                   # (C, 1, 3, 4)
    rows_u = (u * p[..., 2, :] - p[..., 0, :]) * weight[..., None]      # (C, J, 4)
    rows_v = (v * p[..., 2, :] - p[..., 1, :]) * weight[..., None]
    a = np.concatenate([rows_u, rows_v], axis=0).transpose(1, 0, 2)     # (J, 2C, 4)
    _, _, vt = np.linalg.svd(a)
    h = vt[:, -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        point = h[:, :3] / h[:, 3:]
    return np.asarray(point)


def _project(proj: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    homog = np.concatenate([point, np.ones((len(point), 1))], axis=1)
    h = np.einsum("cik,jk->cji", proj, homog)                           # (C, J, 3)
    return h, h[..., :2] / h[..., 2:]


def _reprojection(proj: np.ndarray, ideal: np.ndarray, point: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        _, uv = _project(proj, np.nan_to_num(point))
        return np.asarray(np.linalg.norm(uv - ideal, axis=2))


def _refine(proj: np.ndarray, ideal: np.ndarray, weight: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Gauss-Newton on the weighted reprojection error, all joints at once (3 × 3 normal equations each)."""
    ok = np.isfinite(point).all(axis=1) & ((weight > 0).sum(axis=0) >= 2)
    x = np.where(ok[:, None], point, 0.0)
    used = weight > 0
    for _ in range(GAUSS_NEWTON_STEPS):
        with np.errstate(invalid="ignore", divide="ignore"):     # a camera not used may have the point in its plane
            h, uv = _project(proj, x)
            z = h[..., 2:]                                               # (C, J, 1)
            # d(uv)/dX = (P[:2, :3] z - h[:2] P[2, :3]) / z²
            jac = (proj[:, None, :2, :3] * z[..., None] - h[..., :2, None] * proj[:, None, None, 2, :3]) \
                / z[..., None] ** 2
        jac = np.where(used[..., None, None], jac, 0.0)
        residual = np.where(used[..., None], ideal - uv, 0.0)           # (C, J, 2)
        w = weight[..., None, None]
        jtj = np.einsum("cjai,cjak->jik", jac * w, jac)
        jtr = np.einsum("cjai,cja->ji", jac * weight[..., None, None], residual)
        jtj[~ok] = np.eye(3)
        jtr[~ok] = 0.0
        x = x + np.linalg.solve(jtj, jtr[..., None])[..., 0]
    return np.where(ok[:, None], x, point)

