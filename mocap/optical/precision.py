"""How precisely a camera rig can place a point: the Cramér-Rao lower bound of triangulation.

With Gaussian centroid noise of ``noise_px`` per image axis, a camera that sees a point X adds ``Jᵀ J / σ²`` to
the Fisher information of X, J being the 2×3 Jacobian of its (distorted) pixel projection. No unbiased estimator
from those views does better than the inverse of the sum: ``E|X̂ − X|² ≥ trace(F⁻¹)``. The bound of a point is
``sqrt(trace(F⁻¹))`` (mm, the 3D RMS error), of a volume the RMS of its points' bounds. A least-squares
triangulation over every view that sees the point, in pixels, reaches it (it is the maximum-likelihood estimate);
a rig's geometry, not the estimator, then decides the error.

`best_placement` searches four-fold symmetric layouts of four cameras of one sensor (at the corners or the middles
of the sides, height, aim and focal length) for the lowest bound over a volume that every point of which at least
two cameras see.

>>> from mocap.optical.simulate import ring_of_cameras
>>> ring = ring_of_cameras(4, 1280, 1024, seed=0)
>>> bound = rig_bound(ring, noise_px=0.2, step_mm=500.0)
>>> bound.min_views, bound.covered, 1.0 < bound.rmse_mm < 1.5      # every camera sees the whole volume
(4, 1.0, True)
>>> one = error_bound_mm(fisher_information(ring[:1], np.array([[0.0, 0.0, 1000.0]]), 0.2))
>>> bool(np.isinf(one[0]))                                          # one view: depth unknown
True
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocap.optical.cameras import Camera, look_at

VOLUME_MM = (3000.0, 3000.0, 2000.0)     # the capture volume (as `mocap.optical.simulate.VOLUME_MM`)
VOLUME_CENTRE_MM = (0.0, 0.0, 1000.0)
STEP_MM = 250.0                          # the volume's grid: 13 × 13 × 9 points
JACOBIAN_STEP_MM = 0.05                  # central differences: the projection is smooth on this scale
MARGIN_SHARE = 0.04                      # a point counts as seen this share of the width inside the image edge


def projection_jacobian_px(camera: Camera, points_mm: np.ndarray, step_mm: float = JACOBIAN_STEP_MM) -> np.ndarray:
    """(n, 2, 3) d(pixel)/d(X) px/mm of ``camera.project`` (lens distortion included), by central differences.

    >>> import numpy as np
    >>> cam = Camera("c", 1000, 1000, np.array([[1000.0, 0, 500], [0, 1000, 500], [0, 0, 1]]), np.zeros(5),
    ...              np.eye(3), np.array([0.0, 0, 5000]))
    >>> projection_jacobian_px(cam, np.zeros((1, 3)))[0].round(4).tolist()     # f / z = 0.2 px per mm
    [[0.2, 0.0, 0.0], [0.0, 0.2, 0.0]]
    """
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    out = np.empty((len(points), 2, 3))
    for k in range(3):
        delta = np.zeros(3)
        delta[k] = step_mm
        out[:, :, k] = (camera.project(points + delta) - camera.project(points - delta)) / (2 * step_mm)
    return out


def seen_mask(cameras: Sequence[Camera], points_mm: np.ndarray, margin_px: float | None = None) -> np.ndarray:
    """(n, cameras) bool: the point is in front of the camera and ``margin_px`` (default `MARGIN_SHARE` of the
    width) inside its image. No occlusion: a volume's bound is of the empty volume."""
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    out = np.zeros((len(points), len(cameras)), dtype=bool)
    for c, cam in enumerate(cameras):
        margin = MARGIN_SHARE * cam.width if margin_px is None else margin_px
        out[:, c] = cam.in_view(cam.project(points), margin)
    return out


def fisher_information(cameras: Sequence[Camera], points_mm: np.ndarray, noise_px: float,
                       seen: np.ndarray | None = None) -> np.ndarray:
    """(n, 3, 3) per point the sum over the cameras that see it (``seen`` (n, cameras), default `seen_mask`) of
    ``Jᵀ J / noise_px²`` (1/mm²)."""
    if not noise_px > 0:
        raise ValueError(f"fisher_information: noise_px {noise_px!r}; fix: give the centroid noise's SD, > 0 px")
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    mask = seen_mask(cameras, points) if seen is None else np.asarray(seen, dtype=bool)
    info = np.zeros((len(points), 3, 3))
    for c, cam in enumerate(cameras):
        rows = np.flatnonzero(mask[:, c])
        if len(rows):
            J = projection_jacobian_px(cam, points[rows])
            info[rows] += np.einsum("nki,nkj->nij", J, J) / noise_px ** 2
    return info


def error_bound_mm(information: np.ndarray) -> np.ndarray:
    """(n,) ``sqrt(trace(F⁻¹))``: the least RMS 3D error (mm) of an unbiased estimate; inf where F is singular
    (fewer than two views, or views along one line)."""
    info = np.asarray(information, dtype=float).reshape(-1, 3, 3)
    out = np.full(len(info), np.inf)
    # A near-singular F (one view, or two along one ray) has a condition number of 1e15 or more.
    ok = np.linalg.cond(info) < 1e10
    if ok.any():
        out[ok] = np.sqrt(np.trace(np.linalg.inv(info[ok]), axis1=1, axis2=2))
    return out


def volume_points_mm(volume_mm: Sequence[float] = VOLUME_MM, centre_mm: Sequence[float] = VOLUME_CENTRE_MM,
                     step_mm: float = STEP_MM) -> np.ndarray:
    """(n, 3) a regular grid over the box, its faces included.

    >>> volume_points_mm(step_mm=1000.0).shape                      # 4 × 4 × 3
    (48, 3)
    """
    axes = [np.linspace(c - e / 2, c + e / 2, max(2, int(round(e / step_mm)) + 1))
            for c, e in zip(centre_mm, volume_mm, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@dataclass
class RigBound:
    """The bound over a volume's grid: the RMS, median, 95th percentile and worst of the points' bounds (mm, over
    the points seen by two cameras or more), the share of points so seen, and the fewest views of a point."""
    rmse_mm: float
    median_mm: float
    p95_mm: float
    max_mm: float
    covered: float
    min_views: int
    points: int
    params: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"rmse_mm": round(self.rmse_mm, 4), "median_mm": round(self.median_mm, 4),
                "p95_mm": round(self.p95_mm, 4), "max_mm": round(self.max_mm, 4), "covered": round(self.covered, 4),
                "min_views": self.min_views, "points": self.points, **self.params}


def rig_bound(cameras: Sequence[Camera], noise_px: float = 0.2, volume_mm: Sequence[float] = VOLUME_MM,
              centre_mm: Sequence[float] = VOLUME_CENTRE_MM, step_mm: float = STEP_MM,
              margin_px: float | None = None) -> RigBound:
    """The bound of the empty volume's grid (`volume_points_mm`) seen by ``cameras`` (`seen_mask`)."""
    points = volume_points_mm(volume_mm, centre_mm, step_mm)
    seen = seen_mask(cameras, points, margin_px)
    bound = error_bound_mm(fisher_information(cameras, points, noise_px, seen))
    finite = bound[np.isfinite(bound) & (seen.sum(axis=1) >= 2)]
    if not len(finite):
        return RigBound(np.inf, np.inf, np.inf, np.inf, 0.0, int(seen.sum(axis=1).min()), len(points))
    return RigBound(float(np.sqrt(np.mean(finite ** 2))), float(np.median(finite)),
                    float(np.percentile(finite, 95)), float(finite.max()), len(finite) / len(points),
                    int(seen.sum(axis=1).min()), len(points))


# --- the best placement of four cameras -----------------------------------------------------------------------------

def symmetric_rig(width: int, height: int, f_px: float, radius_mm: float, height_mm: float, aim_z_mm: float,
                  aim_offset_mm: float = 0.0, corners: bool = True, count: int = 4,
                  centre_mm: Sequence[float] = VOLUME_CENTRE_MM) -> list[Camera]:
    """``count`` ideal cameras (no distortion, centred principal point, level) evenly around the vertical through
    ``centre_mm``: the first at a corner of the volume's square (45°) or the middle of a side (0°), ``radius_mm``
    out and ``height_mm`` above the floor, each aimed at the point ``aim_offset_mm`` beyond the centre (away from
    the camera: > 0 aims past the middle at the far side) at height ``aim_z_mm``."""
    cx, cy, _ = (float(v) for v in centre_mm)
    K = np.array([[f_px, 0.0, (width - 1) / 2], [0.0, f_px, (height - 1) / 2], [0.0, 0.0, 1.0]])
    out = []
    for k in range(count):
        azimuth = (np.pi / 4 if corners else 0.0) + 2 * np.pi * k / count
        direction = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
        eye = np.array([cx, cy, height_mm]) + radius_mm * direction
        target = np.array([cx, cy, aim_z_mm]) - aim_offset_mm * direction
        R, t = look_at(eye, target)
        out.append(Camera(f"cam{k + 1}", width, height, K, np.zeros(5), R, t))
    return out


def _widest_f(make: Any, points: np.ndarray, min_views: int, low: float = 100.0, high: float = 20000.0
              ) -> float | None:
    """The longest focal length at which every point is seen by ``min_views`` cameras (coverage only shrinks as
    f grows, so bisection), None if even ``low`` does not cover."""
    def covers(f: float) -> bool:
        return bool((seen_mask(make(f), points).sum(axis=1) >= min_views).all())
    if not covers(low):
        return None
    if covers(high):
        return high
    for _ in range(30):
        middle = np.sqrt(low * high)
        low, high = (middle, high) if covers(middle) else (low, middle)
        if high / low < 1.001:
            break
    return low


def best_placement(width: int = 1280, height: int = 1024, noise_px: float = 0.2,
                   volume_mm: Sequence[float] = VOLUME_MM, centre_mm: Sequence[float] = VOLUME_CENTRE_MM,
                   min_views: int = 2, clearance_mm: float = 500.0, max_radius_mm: float = np.inf,
                   heights_mm: Sequence[float] | None = None,
                   radii_mm: Sequence[float] | None = None, aim_z_mm: Sequence[float] | None = None,
                   aim_offsets_mm: Sequence[float] = (0.0, 500.0, 1000.0, 1500.0), step_mm: float = 500.0,
                   final_step_mm: float = STEP_MM) -> tuple[list[Camera], RigBound, list[RigBound]]:
    """The four-fold symmetric layout of 4 cameras of ``width`` × ``height`` px with the lowest RMS bound over the
    volume, every grid point seen by at least ``min_views`` cameras with a finite bound (two opposite cameras see
    a point along one line: no depth).

    Searched: at the corners or the middles of the sides; ``radii_mm`` (horizontal distance from the volume's
    vertical axis; default from ``clearance_mm`` outside the volume to 5 m further), no further than
    ``max_radius_mm`` (the room); ``heights_mm`` (default 1.0-4.0 m); aim heights ``aim_z_mm`` and
    ``aim_offsets_mm`` (the aim point that far past the axis, away from the camera). For each, the longest focal
    length that still covers the volume (a longer lens is more precise wherever it still sees). Scored on a
    ``step_mm`` grid, the best five again on ``final_step_mm``. Returns the cameras, their bound, and every
    layout's bound (its ``params``), best first."""
    vx, vy, vz = (float(v) for v in volume_mm)
    cz = float(centre_mm[2])
    coarse = volume_points_mm(volume_mm, centre_mm, step_mm)
    heights = list(heights_mm) if heights_mm is not None else [cz + vz / 2 + d for d in (-1000, 0, 600, 1200, 2000)]
    aims = list(aim_z_mm) if aim_z_mm is not None else [cz - vz / 4, cz, cz + vz / 4]
    rows: list[RigBound] = []
    for corners in (True, False):
        inner = (np.hypot(vx, vy) if corners else vx) / 2 + clearance_mm      # just outside the volume
        radii = list(radii_mm) if radii_mm is not None else [inner + d for d in (0, 500, 1000, 2000, 3500, 5000)]
        for radius in radii:
            if radius < inner or radius > max_radius_mm:
                continue
            for h in heights:
                for aim in aims:
                    for offset in aim_offsets_mm:
                        def make(f: float, radius: float = radius, h: float = h, aim: float = aim,
                                 offset: float = offset, corners: bool = corners) -> list[Camera]:
                            return symmetric_rig(width, height, f, radius, h, aim, offset, corners,
                                                 centre_mm=centre_mm)
                        f = _widest_f(make, coarse, min_views)
                        if f is None:
                            continue
                        bound = rig_bound(make(f), noise_px, volume_mm, centre_mm, step_mm)
                        if bound.covered < 1.0:
                            continue          # two views of a point along one line (opposite cameras) say no depth
                        bound.params = {"layout": "corners" if corners else "sides", "radius_mm": radius,
                                        "height_mm": h, "aim_z_mm": aim, "aim_offset_mm": offset,
                                        "f_px": round(f, 1)}
                        rows.append(bound)
    if not rows:
        raise ValueError("best_placement: no layout covers the volume; fix: allow larger radii or heights")
    rows.sort(key=lambda b: b.rmse_mm)
    best: tuple[list[Camera], RigBound] | None = None
    for row in rows[:5]:
        p = row.params
        cams = symmetric_rig(width, height, p["f_px"], p["radius_mm"], p["height_mm"], p["aim_z_mm"],
                             p["aim_offset_mm"], p["layout"] == "corners", centre_mm=centre_mm)
        fine = rig_bound(cams, noise_px, volume_mm, centre_mm, final_step_mm)
        fine.params = dict(p)
        if fine.min_views >= min_views and fine.covered == 1.0 and (best is None or fine.rmse_mm < best[1].rmse_mm):
            best = (cams, fine)
    if best is None:
        cams = symmetric_rig(width, height, rows[0].params["f_px"], rows[0].params["radius_mm"],
                             rows[0].params["height_mm"], rows[0].params["aim_z_mm"], rows[0].params["aim_offset_mm"],
                             rows[0].params["layout"] == "corners", centre_mm=centre_mm)
        best = (cams, rows[0])
    return best[0], best[1], rows
