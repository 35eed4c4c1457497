"""Bundle adjustment of camera poses (and optionally intrinsics) with points and known point-to-point lengths.

The wand calibration's solver, kept apart from the wand so its arithmetic can be tested on its own. Cameras are
parameter arrays here, not :class:`~mocap.optical.cameras.Camera` objects: ``K`` (c, 3, 3), ``dist`` (c, 5) in
OpenCV's order (k1 k2 p1 p2 k3), ``rotvec`` (c, 3) and ``t_mm`` (c, 3) taking world points into each camera.

The gauge: the reference camera's pose stays where it is (the frame of the solution), and the lengths fix the
scale, so nothing else needs pinning. Observations are DISTORTED pixels, as the blobs are seen.

>>> import numpy as np
>>> K = np.array([[[1000.0, 0, 640], [0, 1000, 512], [0, 0, 1]]] * 2)
>>> dist = np.zeros((2, 5))
>>> rotvec = np.array([[0.0, 0, 0], [0, -0.3, 0]])
>>> t_mm = np.array([[0.0, 0, 0], [1000, 0, 100]])
>>> points = np.random.default_rng(0).uniform([-300, -300, 2500], [300, 300, 3500], (40, 3))
>>> cam = np.repeat([0, 1], 40); pt = np.tile(np.arange(40), 2)
>>> px = project(K[cam], dist[cam], rotvec[cam], t_mm[cam], points[pt])
>>> length = np.array([np.linalg.norm(points[0] - points[1])])     # points 0 and 1: a known distance apart
>>> start = BundleProblem(K, dist, rotvec + [[0, 0, 0], [0.01, 0, 0]], t_mm + [[0, 0, 0], [20, 0, 0]],
...                       points + 5.0, cam, pt, px, np.array([[0, 1]]), length)
>>> solved = bundle_adjust(start)
>>> bool(np.abs(solved.t_mm - t_mm).max() < 1e-3), bool(solved.rms_px < 1e-6)
(True, True)
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

# Intrinsic parameters that can be solved per camera: f (fx, and fy keeping the starting aspect), the principal
# point, the radial and tangential distortion, and the aspect fy / fx (fy on its own). Solved in this order, so
# "aspect" comes after "f" whatever order they are asked in.
INTRINSIC_NAMES = ("f", "cx", "cy", "k1", "k2", "p1", "p2", "aspect")
DEFAULT_INTRINSICS = ("f", "cx", "cy", "k1", "k2")
# How tightly the lengths hold, as a residual (length error / this). A wand is rigid to far better, but on 20 s
# of simulated wand a tighter figure moved the cameras by under 0.01 mm and cost five times the solver's time (the
# stiff residuals make the trust region crawl); 1 mm is about the free triangulation's own spread.
LENGTH_SD_MM = 1.0


@dataclass
class BundleProblem:
    """Everything the solver moves (cameras, points) and everything it fits (observations, lengths).

    ``cam`` and ``pt`` (m,) index the camera and the point of each observation ``px`` (m, 2); ``pairs`` (w, 2)
    index points whose distance should be ``lengths_mm`` (w,) (the wand's two ends in one frame).
    """

    K: np.ndarray
    dist: np.ndarray
    rotvec: np.ndarray
    t_mm: np.ndarray
    points_mm: np.ndarray
    cam: np.ndarray
    pt: np.ndarray
    px: np.ndarray
    pairs: np.ndarray
    lengths_mm: np.ndarray
    reference: int = 0
    rms_px: float = float("nan")
    iterations: int = 0

    def residuals_px(self) -> np.ndarray:
        """(m, 2) projected minus observed, px."""
        c = self.cam
        return project(self.K[c], self.dist[c], self.rotvec[c], self.t_mm[c], self.points_mm[self.pt]) - self.px


def project(K: np.ndarray, dist: np.ndarray, rotvec: np.ndarray, t_mm: np.ndarray, points_mm: np.ndarray
            ) -> np.ndarray:
    """Pixels (m, 2) of points (m, 3) through per-row cameras, with OpenCV's distortion (cv2.projectPoints)."""
    x = Rotation.from_rotvec(rotvec).apply(points_mm) + t_mm
    z = x[:, 2]
    xn = x[:, 0] / z
    yn = x[:, 1] / z
    k1, k2, p1, p2, k3 = dist.T
    r2 = xn * xn + yn * yn
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
    u = K[:, 0, 0] * xd + K[:, 0, 1] * yd + K[:, 0, 2]
    v = K[:, 1, 1] * yd + K[:, 1, 2]
    return np.stack([u, v], axis=1)


def _get_intrinsic(name: str, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    return {"f": K[:, 0, 0], "cx": K[:, 0, 2], "cy": K[:, 1, 2], "k1": dist[:, 0], "k2": dist[:, 1],
            "p1": dist[:, 2], "p2": dist[:, 3], "aspect": K[:, 1, 1] / K[:, 0, 0]}[name]


def _set_intrinsic(name: str, K: np.ndarray, dist: np.ndarray, value: np.ndarray, aspect: np.ndarray) -> None:
    if name == "f":
        K[:, 0, 0] = value
        K[:, 1, 1] = value * aspect
    elif name == "aspect":          # fy / fx, set after f (`INTRINSIC_NAMES`' order)
        K[:, 1, 1] = K[:, 0, 0] * value
    elif name in ("cx", "cy"):
        K[:, 1 if name == "cy" else 0, 2] = value
    else:
        dist[:, {"k1": 0, "k2": 1, "p1": 2, "p2": 3}[name]] = value


def bundle_adjust(problem: BundleProblem, solve_intrinsics: bool = False, length_sd_mm: float | None = None,
                  loss: str = "soft_l1", f_scale_px: float = 1.0, max_nfev: int | None = None,
                  tolerance: float = 1e-10, step_tolerance: float = 1e-12,
                  intrinsics: tuple[str, ...] = DEFAULT_INTRINSICS,
                  prior_sd: dict[str, float] | None = None) -> BundleProblem:
    """The problem with cameras and points moved to minimise reprojection error under the length constraints.

    ``intrinsics``: which of `INTRINSIC_NAMES` move with ``solve_intrinsics``. ``length_sd_mm``: how tightly the
    lengths hold (default `LENGTH_SD_MM`). ``loss``/``f_scale_px``: the robust
    loss of scipy's least_squares, so a swapped or stray observation pulls little. The sparse Jacobian structure
    (each observation touches one camera and one point) keeps a thousand frames cheap; ``x_scale='jac'``
    balances radians, millimetres and pixels. ``step_tolerance``: LSMR's, for each step; its default (1e-6)
    leaves steps so rough on this ill-conditioned problem that the solver takes thousands of them, 1e-12 tens.
    ``prior_sd``: per free intrinsic (a name of ``intrinsics``) the SD of a soft prior at its starting value, a
    residual (value - start) / SD per camera: a parameter the data pin loosely (k2, when the wand rarely reaches
    the image's corners) stays near its start instead of wandering off with another.
    """
    if length_sd_mm is None:
        length_sd_mm = LENGTH_SD_MM
    n_cam = len(problem.K)
    moving = [c for c in range(n_cam) if c != problem.reference]
    slot = -np.ones(n_cam, dtype=int)
    slot[moving] = np.arange(len(moving))
    n_pose = 6 * len(moving)
    unknown = [n for n in intrinsics if n not in INTRINSIC_NAMES]
    if unknown:
        raise ValueError(f"bundle_adjust: intrinsics: {unknown[0]!r} unknown; fix: choose from {INTRINSIC_NAMES}")
    free = tuple(n for n in INTRINSIC_NAMES if n in intrinsics) if solve_intrinsics else ()
    n_free = len(free)
    n_intr = n_free * n_cam
    aspect = problem.K[:, 1, 1] / problem.K[:, 0, 0]
    priors = [(k, float(sd)) for k, name in enumerate(free) for key, sd in (prior_sd or {}).items() if key == name]
    bad = [key for key, sd in (prior_sd or {}).items() if not (np.isfinite(sd) and sd > 0)]
    if bad:
        raise ValueError(f"bundle_adjust: prior_sd[{bad[0]!r}]: not a positive SD; fix: give a positive number")

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        rotvec = problem.rotvec.copy()
        t_mm = problem.t_mm.copy()
        pose = x[:n_pose].reshape(-1, 6)
        rotvec[moving] = pose[:, :3]
        t_mm[moving] = pose[:, 3:]
        K = problem.K.copy()
        dist = problem.dist.copy()
        if free:
            intr = x[n_pose:n_pose + n_intr].reshape(-1, n_free)
            for k, name in enumerate(free):
                _set_intrinsic(name, K, dist, intr[:, k], aspect)
        points = x[n_pose + n_intr:].reshape(-1, 3)
        return K, dist, rotvec, t_mm, points

    cam, pt, pairs = problem.cam, problem.pt, problem.pairs

    def fun(x: np.ndarray) -> np.ndarray:
        K, dist, rotvec, t_mm, points = unpack(x)
        reproj = project(K[cam], dist[cam], rotvec[cam], t_mm[cam], points[pt]) - problem.px
        lengths = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        parts = [reproj.ravel(), (lengths - problem.lengths_mm) / length_sd_mm]
        if priors:
            intr = x[n_pose:n_pose + n_intr].reshape(-1, n_free)
            parts.extend((intr[:, k] - intr0[:, k]) / sd for k, sd in priors)
        return np.concatenate(parts)

    x0 = [np.concatenate([problem.rotvec[moving], problem.t_mm[moving]], axis=1).ravel()]
    if free:
        x0.append(np.stack([_get_intrinsic(n, problem.K, problem.dist) for n in free], axis=1).ravel())
    x0.append(problem.points_mm.ravel())
    start = np.concatenate(x0)
    intr0 = start[n_pose:n_pose + n_intr].reshape(-1, n_free) if free else np.zeros((n_cam, 0))

    m = len(cam)
    sparsity = lil_matrix((2 * m + len(pairs) + n_cam * len(priors), len(start)), dtype=np.int8)
    rows = np.arange(m)
    for k in range(3):
        sparsity[2 * rows, n_pose + n_intr + 3 * pt + k] = 1
        sparsity[2 * rows + 1, n_pose + n_intr + 3 * pt + k] = 1
        sparsity[2 * m + np.arange(len(pairs)), n_pose + n_intr + 3 * pairs[:, 0] + k] = 1
        sparsity[2 * m + np.arange(len(pairs)), n_pose + n_intr + 3 * pairs[:, 1] + k] = 1
    seen = slot[cam] >= 0
    for k in range(6):
        sparsity[2 * rows[seen], 6 * slot[cam[seen]] + k] = 1
        sparsity[2 * rows[seen] + 1, 6 * slot[cam[seen]] + k] = 1
    for k in range(n_free):
        sparsity[2 * rows, n_pose + n_free * cam + k] = 1
        sparsity[2 * rows + 1, n_pose + n_free * cam + k] = 1
    for p, (k, _) in enumerate(priors):
        sparsity[2 * m + len(pairs) + n_cam * p + np.arange(n_cam), n_pose + n_free * np.arange(n_cam) + k] = 1

    result = least_squares(fun, start, jac_sparsity=sparsity.tocsr(), method="trf", loss=loss, f_scale=f_scale_px,
                           x_scale="jac", xtol=tolerance, ftol=tolerance, gtol=tolerance, max_nfev=max_nfev,
                           tr_solver="lsmr", tr_options={"atol": step_tolerance, "btol": step_tolerance})
    K, dist, rotvec, t_mm, points = unpack(result.x)
    solved = replace(problem, K=K, dist=dist, rotvec=rotvec, t_mm=t_mm, points_mm=points, iterations=result.nfev)
    solved.rms_px = float(np.sqrt(np.mean(np.sum(solved.residuals_px() ** 2, axis=1)))) if m else float("nan")
    return solved
