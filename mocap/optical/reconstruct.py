"""3D points from the blobs of several calibrated cameras (reference 3.1.3, projective reconstruction).

A frame's blobs (distorted pixel centroids, one array per camera) become unlabelled 3D points in millimetres:

1. the centroids are undistorted once (ideal pinhole pixels), so epipolar geometry and the pinhole projection
   hold exactly;
2. for every camera pair, the symmetric epipolar distance between all blobs of one and all blobs of the other is
   one matrix; pairs within ``max_epipolar_px`` are *seeds*, triangulated together by a batched DLT;
3. each seed is projected into the other cameras and takes the nearest blob within ``max_reprojection_px`` there
   (the third view that tells a marker from a ghost: two markers on one epipolar line of a pair look alike to
   that pair, but not to a third camera);
4. every distinct blob tuple is refined by a batched Gauss-Newton least-squares fit over all its views; a view
   whose residual exceeds the gate is dropped and the point refitted;
5. candidates seen by three or more cameras are taken in order of their score (a log-likelihood ratio against
   "these blobs are clutter": views, less the squared residuals, less a point's cost; see `ReconstructOptions`),
   each blob used at most once; a candidate that shares a blob with a better one loses that view and competes
   again with what it keeps (three views or more);
6. a three-view point is traded for two two-view points when they explain its blobs and one blob more and
   score higher (a marker hidden in one camera by a limb, and a marker on that limb in front of it, make a
   three-view ghost from one marker's pair and the other's blob);
7. blobs still unused are paired only between two cameras, all camera pairs at once: a maximum-cardinality
   matching of least epipolar distance on the graph of free blobs and their seeds (per connected group: exact
   when small, else greedy grown by augmenting paths), so that two markers seen by different camera pairs, or
   on one epipolar line, are matched to their own partners rather than one ghost taking a blob of each; a
   pairing that a matching one step away replaces at less than ``ambiguity_px`` more is left out (no geometry
   decides it).

Frames in order (`SequentialReconstructor`, as a tracker does; `reconstruct_folder` by default): each point
found becomes a track, whose constant-velocity prediction for the next frame (``predicted_mm`` of
`Reconstructor.reconstruct`) does two things. A cheap first pass: every prediction takes, in the cameras that saw
its track last, the blob nearest its projection within the gate (a blob two predictions take goes to the
nearer), and all of them are triangulated in one batch; a point whose every view is within
``first_pass_reprojection_px``, within ``prediction_gate_mm`` of its prediction and, seen twice only, within
``two_view_support_px`` of its epipolar line, is kept. Steps 2-7 then run on the blobs left over only, where a
prediction left over wins an ambiguous two-view pairing (one it supports against one it does not; two supported
alternatives stay ambiguous). Last, a blob nobody used that lies within the gate of a first-pass point in a
camera it has no view in joins it: a marker the body hides from one camera cannot take there the blob of a
marker seen by two cameras only. A prediction makes no point the blobs do not support: the skeleton tracker,
not this, carries markers through gaps.

Measured (4 cameras of `mocap.optical.simulate.ring_of_cameras`, 1280×1024, `simulate_blobs` with 0.2 px noise,
seeds 0-9, 120 frames each): 40 markers anywhere in the volume: all found, no ghosts, RMSE 1.10 mm, which is the
Cramér-Rao bound of that rig (cameras 5-6 m away at f = 1000 px: 0.2 px is about 1 mm across each ray), about
2.3 ms a frame. A simulated subject (40 markers, body occlusion, 46 % of them seen by two cameras only): RMSE
1.50 mm, 1.1 % ghosts, 91 % of the markers seen by two or more cameras found, about 5.6 ms a frame; what is
missed are mostly two-view markers whose pairing another blob could have made as well (``ambiguity_px``: 0
gives 95 % found and 4.7 % ghosts). The same subject's frames in order through `SequentialReconstructor`:
99.1 % found, 0.72 % ghosts, RMSE 1.49 mm, at 0.87 of the time per frame of frames alone in the same run
(gym motion, seeds 0-9; free motion: 99.4 %, 0.44 %). On seeds 10-19, harder scenes (frames alone: 89.6 %
found, 2.3 % ghosts), 96.6 % and 2.7 %: a pairing of two markers seen by the same two cameras that a track
carries on while it fits, crossed, is the ghost that is left.

>>> import numpy as np
>>> from mocap.optical.simulate import ring_of_cameras
>>> cameras = ring_of_cameras(4, seed=0)
>>> truth = np.array([[0.0, 0.0, 1000.0], [400.0, -300.0, 1500.0], [-800.0, 600.0, 200.0]])
>>> reconstructor = Reconstructor(cameras)
>>> frame = reconstructor.reconstruct([camera.project(truth) for camera in cameras])
>>> len(frame.points_mm), frame.views.tolist()
(3, [4, 4, 4])
>>> order = np.argsort(frame.points_mm[:, 0])
>>> bool(np.abs(frame.points_mm[order] - truth[[2, 0, 1]]).max() < 1e-6)
True
>>> frame.blob_index[order].tolist()     # row per point, column per camera: which blob it came from
[[2, 2, 2, 2], [0, 0, 0, 0], [1, 1, 1, 1]]

`triangulate` is the same least-squares fit for points whose correspondences are known (NaN where a camera does
not see a point):

>>> px = np.stack([camera.project(truth) for camera in cameras], axis=1)     # (points, cameras, 2)
>>> px[0, 3] = np.nan
>>> points_mm, rms_px = triangulate(cameras, px)
>>> bool(np.abs(points_mm - truth).max() < 1e-6), bool(rms_px.max() < 1e-6)
(True, True)
"""
from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mocap.optical import kernels
from mocap.optical.cameras import Camera

_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-12)


@dataclass
class Reconstruction:
    """One frame's unlabelled 3D points and where each came from."""
    points_mm: np.ndarray        # (m, 3)
    reprojection_px: np.ndarray  # (m,) RMS over the views used (undistorted pixels)
    views: np.ndarray            # (m,) int, number of cameras used
    blob_index: np.ndarray       # (m, cameras) int, the blob of each camera, -1 where a camera did not contribute
    # (m,) int: the predicted point (row of ``predicted_mm``) each point was found as, -1 for none
    prediction: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.points_mm.shape[0])


@dataclass
class ReconstructOptions:
    """Gates of the reconstruction (pixels are undistorted pixels of the camera concerned)."""
    max_epipolar_px: float = 2.0        # a blob pair is a candidate when each lies this close to the other's line
    max_reprojection_px: float = 1.5    # every view of a point reprojects within this (and the RMS too)
    min_views: int = 2
    refine_iterations: int = 2          # Gauss-Newton steps after the DLT (one already gives the same RMSE)
    min_ray_angle_deg: float = 2.0      # a two-view point needs rays this far from parallel (else depth is noise)
    # Choosing among candidates that compete for blobs: a candidate's score is its log-likelihood ratio against
    # "these blobs are clutter": each view gains log(image area / (2 pi noise^2)) (a blob where the point
    # projects, rather than anywhere in the image), minus its squared residuals / (2 noise^2), minus a point's
    # cost of `point_penalty` such views (three coordinates of the point are bought with them), and each view
    # gains log(1 / clutter_per_image) more (how rare a blob that is no marker is). A reflection on an epipolar
    # line then does not win a view from a four-view point, and a three-view candidate with residuals well
    # above the noise loses to the two two-view points that explain its blobs and one more.
    centroid_noise_px: float = 0.25
    clutter_per_image: float = 0.05     # expected blobs per image that are no marker (reflections the mask missed)
    point_penalty: float = 1.5
    ambiguity_px: float = 0.5           # two-view pairings whose alternative costs less extra than this are dropped
    bounds_mm: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None   # (low, high) corner
    # Predictions (`Reconstructor.reconstruct`'s ``predicted_mm``, `SequentialReconstructor`): a predicted point
    # whose gate is at most ``prediction_gate_mm`` takes, in every camera, the blob nearest its projection within
    # that gate (one blob per prediction, by assignment); those with two views or more are triangulated in one
    # batch and kept when the fit passes the gates and lies within the gate of the prediction: the cheap first
    # pass. The full search then runs on the blobs left over, and a two-view pairing within the gate of a
    # prediction left over wins an ambiguous choice (``ambiguity_px``) against pairings no prediction supports.
    prediction_gate_mm: float = 12.0
    prediction_growth_mm: float = 10.0      # a track's gate grows by this per frame it went unseen
    max_prediction_gate_mm: float = 100.0
    new_track_gate_mm: float = 50.0         # the gate of a track seen once (no velocity yet): a frame's motion
    track_memory_frames: int = 30           # a track unseen this many frames is forgotten
    new_track_memory_frames: int = 10       # ... a track seen in one frame only, this many
    first_pass_min_views: int = 2
    first_pass_reprojection_px: float = 0.75
    first_pass_pair_check: bool = False     # see `Reconstructor._pairs_elsewhere`
    veto_px: float | None = 0.25            # see `Reconstructor._better_partner` (None: no veto)
    first_pass_drop_views: bool = False     # a predicted point with a view off the gate: searched (True: drop it)
    two_view_support_px: float = 0.7        # a prediction supports two-view pairings this close to their lines


@dataclass
class _Candidates:
    blobs: np.ndarray      # (m, C) int, -1 missing
    points_mm: np.ndarray  # (m, 3)
    rms_px: np.ndarray     # (m,)
    views: np.ndarray      # (m,)
    sq_px2: np.ndarray     # (m,) sum of squared residuals over the views used


_NO_BOUND = np.zeros(3)
_SMALL_MATCHING = 12     # edges of a group up to which the matching is searched exhaustively


def _small_matching(edges: list[tuple[float, int, int]]) -> list[tuple[int, int]]:
    """Maximum-cardinality, least-cost matching of a few (cost, u, v) edges, sorted by cost, by exhaustive
    depth-first search (each edge taken, then left out; the first best found kept).

    The blobs used are one integer's bits, not a set: the search runs a few hundred steps a frame, and set
    updates and ``len`` calls were most of its time (a quarter of the 3D step's)."""
    count = len(edges)
    bit = {node: 1 << k for k, node in enumerate(sorted({n for _, u, v in edges for n in (u, v)}))}
    masks = [bit[u] | bit[v] for _, u, v in edges]
    costs = [cost for cost, _, _ in edges]
    best_count, best_total = 0, 0.0
    best_picked: tuple[int, ...] = ()
    picked: list[int] = []

    def search(i: int, used: int, taken: int, total: float) -> None:
        nonlocal best_count, best_total, best_picked
        if taken > best_count or (taken == best_count and total < best_total):
            best_count, best_total, best_picked = taken, total, tuple(picked)
        if i == count or taken + count - i < best_count:
            return
        mask = masks[i]
        if not used & mask:
            picked.append(i)
            search(i + 1, used | mask, taken + 1, total + costs[i])
            picked.pop()
        search(i + 1, used, taken, total)

    search(0, 0, 0, 0.0)
    return [(edges[i][1], edges[i][2]) for i in best_picked]


def _grow_matching(edges: list[tuple[float, int, int]], graph: dict[int, dict[int, tuple[float, int]]],
                   group: list[int]) -> list[tuple[int, int]]:
    """A large group: the greedy least-cost matching, then augmenting paths free-u, v=w, x-free (v-w matched)
    replaced by u-v, w-x while any is left: each adds a pair (the crossed-seed ghost and its two markers)."""
    mate: dict[int, int] = {}
    for _, u, v in edges:
        if u not in mate and v not in mate:
            mate[u], mate[v] = v, u
    grown = True
    while grown:
        grown = False
        for u in group:
            if u in mate:
                continue
            for v in sorted(graph[u], key=lambda n: graph[u][n][0]):
                w = mate.get(v)
                if w is None:
                    mate[u], mate[v] = v, u
                    grown = True
                    break
                free = [x for x in graph[w] if x not in mate and x != u]
                if free:
                    x = min(free, key=lambda n: graph[w][n][0])
                    mate[u], mate[v], mate[w], mate[x] = v, u, x, w
                    grown = True
                    break
    return [(u, v) for u, v in mate.items() if u < v]


def _concatenate(parts: Sequence[_Candidates], cameras: int) -> _Candidates:
    full = [p for p in parts if len(p.views)]
    if len(full) == 1:
        return _Candidates(*(getattr(full[0], f).copy() for f in ("blobs", "points_mm", "rms_px", "views", "sq_px2")))
    empty = _Candidates(np.zeros((0, cameras), dtype=np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=int),
                        np.zeros(0))
    if not full:
        return empty
    return _Candidates(*(np.concatenate([getattr(p, f) for p in full]) for f in
                         ("blobs", "points_mm", "rms_px", "views", "sq_px2")))


def _squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 3), (k, 3) -> (n, k) squared distances, by one matrix product (no (n, k, 3) temporary)."""
    return np.maximum((a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2.0 * (a @ b.T), 0.0)


def _homogeneous(u: np.ndarray) -> np.ndarray:
    return np.hstack([u, np.ones((len(u), 1))])


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class Reconstructor:
    """Reconstructs frames for a fixed set of cameras (projection and fundamental matrices computed once)."""

    def __init__(self, cameras: Sequence[Camera], options: ReconstructOptions | None = None) -> None:
        if len(cameras) < 2:
            raise ValueError(f"reconstruction needs at least two cameras, got {len(cameras)}")
        self.cameras = list(cameras)
        self.options = options if options is not None else ReconstructOptions()
        count = len(self.cameras)
        self._P_px = np.stack([np.asarray(c.projection(), dtype=float) for c in self.cameras])   # (C, 3, 4)
        self._centres_mm = np.stack([np.asarray(c.centre_mm, dtype=float) for c in self.cameras])
        # The DLT works on normalised image coordinates and a world scaled to about unit size, which keeps its
        # 4x4 systems well conditioned; the refinement then works in pixels, the unit of the measurement noise.
        spread = float(np.linalg.norm(self._centres_mm - self._centres_mm.mean(axis=0), axis=1).mean())
        self._scale_mm = spread if spread > 0 else 1000.0
        self._P_norm = np.stack([np.hstack([np.asarray(c.R, dtype=float),
                                            np.asarray(c.t, dtype=float).reshape(3, 1) / self._scale_mm])
                                 for c in self.cameras])
        self._K_inv = np.stack([np.linalg.inv(np.asarray(c.K, dtype=float)) for c in self.cameras])
        # `_refine`'s matrices: X @ rows + offsets gives every camera's P0.X, P1.X, P2.X (columns by row, then
        # camera); the per-camera outer products of the normal equations, and the rows for the gradient.
        P0, P1, P2 = self._P_px[:, 0, :3], self._P_px[:, 1, :3], self._P_px[:, 2, :3]
        self._rows_px = np.concatenate([P0, P1, P2]).T                                  # (3, 3C)
        self._offsets_px = np.concatenate([self._P_px[:, 0, 3], self._P_px[:, 1, 3], self._P_px[:, 2, 3]])

        def outer(p: np.ndarray, q: np.ndarray) -> np.ndarray:
            return np.einsum("ci,cj->cij", p, q).reshape(-1, 9)
        self._normal_px = np.concatenate([outer(P0, P0) + outer(P1, P1), outer(P0, P2) + outer(P2, P0),
                                          outer(P1, P2) + outer(P2, P1), outer(P2, P2)])   # (4C, 9)
        self._gradient_px = np.concatenate([P0, P1, P2])                                 # (3C, 3)
        self._focal_px = np.array([0.5 * (float(c.K[0][0]) + float(c.K[1][1])) for c in self.cameras])
        area_px2 = float(np.mean([c.width * c.height for c in self.cameras]))
        w0 = float(np.log(area_px2 / (2 * np.pi * self.options.centroid_noise_px ** 2)))
        self._view_gain = w0 + float(np.log(1.0 / self.options.clutter_per_image))
        self._point_cost = self.options.point_penalty * w0
        self.pairs: list[tuple[int, int]] = [(i, j) for i in range(count) for j in range(i + 1, count)]
        self._F: dict[tuple[int, int], np.ndarray] = {}
        for i, j in self.pairs:
            Ri, Rj = np.asarray(self.cameras[i].R, dtype=float), np.asarray(self.cameras[j].R, dtype=float)
            ti, tj = np.asarray(self.cameras[i].t, dtype=float), np.asarray(self.cameras[j].t, dtype=float)
            R_ij = Rj @ Ri.T
            t_ij = tj - R_ij @ ti
            # u_j^T F u_i = 0 for undistorted pixels u_i in camera i and u_j in camera j
            self._F[(i, j)] = self._K_inv[j].T @ _skew(t_ij) @ R_ij @ self._K_inv[i]
        self._pair_i = np.array([i for i, _ in self.pairs], dtype=np.int64)
        self._pair_j = np.array([j for _, j in self.pairs], dtype=np.int64)
        self._F_stack = np.stack([self._F[pair] for pair in self.pairs]) if self.pairs else np.zeros((0, 3, 3))
        self._F_t = np.ascontiguousarray(np.swapaxes(self._F_stack, 1, 2))

    @property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """``options.bounds_mm`` as the kernels take it: low, high and whether there are bounds."""
        bounds = self.options.bounds_mm
        if bounds is None:
            return _NO_BOUND, _NO_BOUND, False
        return np.asarray(bounds[0], dtype=float), np.asarray(bounds[1], dtype=float), True

    # -- public ---------------------------------------------------------------------------------------------------

    def undistort(self, centres_px: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Distorted centroids per camera -> ideal pinhole pixels per camera."""
        if len(centres_px) != len(self.cameras):
            raise ValueError(f"got blobs for {len(centres_px)} cameras, the reconstructor has {len(self.cameras)}")
        out = []
        for camera, px in zip(self.cameras, centres_px, strict=True):
            px = np.asarray(px, dtype=float).reshape(-1, 2)
            if len(px):
                # cv2 iterated to convergence: the same ideal pixels as Camera.undistort_px (to ~1e-12 px) at a
                # few microseconds a camera, which the 2 ms budget of a frame needs.
                px = cv2.undistortPoints(px.reshape(-1, 1, 2), camera.K, camera.dist, P=camera.K,
                                         criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
            out.append(px)
        return out

    def epipolar_px(self, i: int, j: int, ui: np.ndarray, uj: np.ndarray) -> np.ndarray:
        """(n_i, n_j) symmetric epipolar distance (the larger of the two point-to-line distances, px).

        ``ui`` and ``uj`` are undistorted pixels of cameras ``i < j``.
        """
        return self._epipolar(i, j, _homogeneous(ui), _homogeneous(uj))

    def _epipolar(self, i: int, j: int, hi: np.ndarray, hj: np.ndarray) -> np.ndarray:
        F = self._F[(i, j)]
        lines_j = hi @ F.T                       # epipolar lines in j of the blobs of i
        lines_i = hj @ F                         # epipolar lines in i of the blobs of j
        algebraic = np.abs(lines_j @ hj.T)       # u_j^T F u_i
        dj = algebraic / np.maximum(np.hypot(lines_j[:, 0], lines_j[:, 1]), 1e-12)[:, None]
        di = algebraic / np.maximum(np.hypot(lines_i[:, 0], lines_i[:, 1]), 1e-12)[None, :]
        return np.maximum(di, dj)

    def reconstruct(self, centres_px: Sequence[np.ndarray], predicted_mm: np.ndarray | None = None,
                    predicted_gate_mm: float | np.ndarray | None = None,
                    predicted_views: np.ndarray | None = None) -> Reconstruction:
        """Blobs per camera ((n_i, 2) distorted pixels, in camera order) -> this frame's 3D points.

        ``predicted_mm``: (k, 3) points expected in this frame (e.g. from the frames before at constant velocity,
        as `SequentialReconstructor` predicts them), each within ``predicted_gate_mm`` (one value or (k,); default
        ``options.prediction_gate_mm``). They only choose among pairings the blobs support: a prediction with no
        blobs to match makes no point. ``prediction`` of the result says which prediction each point matched.
        ``predicted_views``: (k, C) bool, the cameras that saw each predicted point last: the first pass takes
        blobs in those only; a blob in another camera joins a point only if the full search left it unused (a
        marker the body hides from one camera must not take there the blob of a marker seen by two cameras only).
        """
        count = len(self.cameras)
        undistorted = self.undistort(centres_px)
        predicted = (np.zeros((0, 3)) if predicted_mm is None
                     else np.asarray(predicted_mm, dtype=float).reshape(-1, 3))
        gate = np.broadcast_to(np.asarray(self.options.prediction_gate_mm if predicted_gate_mm is None
                                          else predicted_gate_mm, dtype=float), (len(predicted),)).copy()
        finite = np.all(np.isfinite(predicted), axis=1) & np.isfinite(gate) & (gate > 0)
        rows = np.flatnonzero(finite)
        if not len(rows):
            chosen = self._search(undistorted)
            return self._result(chosen, np.full(len(chosen.views), -1, dtype=np.int64))
        table = self._table(undistorted)
        views = None if predicted_views is None else np.asarray(predicted_views, dtype=bool)[rows]
        first, first_rows = self._first_pass(table, undistorted, predicted[rows], gate[rows], views)
        first_match = rows[first_rows]
        used = [np.zeros(len(u), dtype=bool) for u in undistorted]
        for c in range(count):
            column = first.blobs[:, c]
            used[c][column[column >= 0]] = True
        free = [np.flatnonzero(~u) for u in used]
        left = np.setdiff1d(rows, first_match)
        rest = self._search([u[f] for u, f in zip(undistorted, free, strict=True)],
                            support=(predicted[left], gate[left]))
        blobs = rest.blobs.copy()
        for c in range(count):
            column = blobs[:, c]
            blobs[column >= 0, c] = free[c][column[column >= 0]]
        rest.blobs = blobs
        linked = self._link(rest.points_mm, predicted[left], gate[left])
        rest_match = np.where(linked >= 0, left[np.maximum(linked, 0)], -1) if len(left) else linked
        if views is not None and len(first.views):
            for c in range(count):
                column = rest.blobs[:, c]
                used[c][column[column >= 0]] = True
            first = self._late_views(table, first, used)
        return self._result(_concatenate([first, rest], count), np.concatenate([first_match, rest_match]))

    def _late_views(self, table: np.ndarray, points: _Candidates, used: list[np.ndarray]) -> _Candidates:
        """Blobs nobody used that lie within the first pass's reprojection gate of a point in a camera it has no
        view in: the point takes the nearest (refitted; kept when every view stays within the gate)."""
        count = len(self.cameras)
        gate = self.options.first_pass_reprojection_px
        h = points.points_mm @ self._rows_px + self._offsets_px
        z = h[:, 2 * count:]
        iz = 1.0 / np.where(z > 1e-9, z, 1e-9)
        pu, pv = h[:, :count] * iz, h[:, count:2 * count] * iz
        blobs = points.blobs.copy()
        grown = np.zeros(len(blobs), dtype=bool)
        for c, u in enumerate(used):
            if u.all():
                continue
            missing = np.flatnonzero((blobs[:, c] < 0) & (z[:, c] > 0))
            if not len(missing):
                continue
            free = np.flatnonzero(~u)
            du = pu[missing, c, None] - table[c, free, 0][None]
            dv = pv[missing, c, None] - table[c, free, 1][None]
            d2 = du * du + dv * dv
            nearest = np.argmin(d2, axis=1)
            close = d2[np.arange(len(missing)), nearest] <= gate * gate
            rows, picks = missing[close], free[nearest[close]]
            # a blob two points want stays free (neither is sure to own it)
            unique, counts = np.unique(picks, return_counts=True)
            once = np.isin(picks, unique[counts == 1])
            blobs[rows[once], c] = picks[once]
            grown[rows[once]] = True
        if not grown.any():
            return points
        fitted, ok = self._fit_all(table, blobs[grown], 2, start_mm=points.points_mm[grown], gate_px=gate,
                                   iterations=1)
        ok &= fitted.views == (blobs[grown] >= 0).sum(axis=1)      # every view kept, the new ones included
        rows = np.flatnonzero(grown)[ok]
        out = _Candidates(points.blobs.copy(), points.points_mm.copy(), points.rms_px.copy(), points.views.copy(),
                          points.sq_px2.copy())
        for name in ("blobs", "points_mm", "rms_px", "views", "sq_px2"):
            getattr(out, name)[rows] = getattr(fitted, name)[ok]
        return out

    def _result(self, chosen: _Candidates, prediction: np.ndarray) -> Reconstruction:
        return Reconstruction(points_mm=chosen.points_mm, reprojection_px=chosen.rms_px,
                              views=chosen.views.astype(int), blob_index=chosen.blobs.astype(int),
                              prediction=np.asarray(prediction, dtype=np.int64))

    def _table(self, undistorted: list[np.ndarray]) -> np.ndarray:
        """Padded (cameras, max blobs + 1, 2) table so a blob index gathers its pixel without Python loops."""
        table = np.full((len(self.cameras), max([len(u) for u in undistorted] + [0]) + 1, 2), np.nan)
        for c, u in enumerate(undistorted):
            table[c, :len(u)] = u
        return table

    def _first_pass(self, table: np.ndarray, undistorted: list[np.ndarray], predicted: np.ndarray,
                    gate_mm: np.ndarray, views: np.ndarray | None = None) -> tuple[_Candidates, np.ndarray]:
        """Predicted points with a tight gate take the blob nearest their projection in every camera (a blob two
        predictions take goes to the nearer), triangulated in one batch: the points that pass the gates and lie
        within the prediction's gate, and the row of the prediction of each."""
        count = len(self.cameras)
        least = max(2, self.options.min_views)
        nothing = (_concatenate([], count), np.zeros(0, dtype=np.int64))
        rows = np.flatnonzero(gate_mm <= self.options.prediction_gate_mm)
        if not len(rows) or table.shape[1] < 2:
            return nothing
        X = predicted[rows]
        nearest, best, gate2 = self._nearest_blobs(table, np.array([len(u) for u in undistorted]), X, gate_mm[rows],
                                                   None if views is None else views[rows])
        r, c = np.nonzero(best <= gate2)
        # one blob, one prediction: of the predictions that take the same blob, the nearest keeps it
        key = c * table.shape[1] + nearest[r, c]
        order = np.lexsort((best[r, c], key))
        first = np.ones(len(order), dtype=bool)
        first[1:] = key[order][1:] != key[order][:-1]
        r, c = r[order][first], c[order][first]
        blobs = np.full((len(rows), count), -1, dtype=np.int64)
        blobs[r, c] = nearest[r, c]
        least = max(least, self.options.first_pass_min_views)
        enough = np.flatnonzero((blobs >= 0).sum(axis=1) >= least)
        if not len(enough):
            return nothing
        fitted, ok = self._fit_all(table, blobs[enough], least, start_mm=X[enough],
                                   gate_px=self.options.first_pass_reprojection_px, iterations=1,
                                   drop_views=self.options.first_pass_drop_views)
        ok &= np.linalg.norm(fitted.points_mm - X[enough], axis=1) <= gate_mm[rows][enough]
        ok &= self._ray_angle_ok(fitted.points_mm, fitted.blobs >= 0)
        # two views: each residual is about half the pair's epipolar distance
        ok &= (fitted.views > 2) | (fitted.rms_px <= 0.5 * self.options.two_view_support_px)
        chosen, match = self._select(fitted, ok), rows[enough][ok]
        if self.options.first_pass_pair_check:
            keep = ~self._pairs_elsewhere(table, chosen)
            chosen, match = self._select(chosen, keep), match[keep]
        if self.options.veto_px is not None:
            keep = ~self._better_partner(table, chosen, self.options.veto_px)
            chosen, match = self._select(chosen, keep), match[keep]
        return chosen, match

    def _nearest_blobs(self, table: np.ndarray, sizes: np.ndarray, X: np.ndarray, gate_mm: np.ndarray,
                       views: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per predicted point (k, 3) and camera: the blob (of camera c's first ``sizes[c]``) nearest its
        projection, that squared distance and the squared gate in pixels (the 3D gate at the point's depth; 0
        behind the camera, -1 in a camera ``views`` (k, C) leaves out). Compiled
        (`mocap.optical.kernels.nearest_blobs`; `_nearest_blobs_arrays` is the reference)."""
        chosen = np.ones((len(X), len(self.cameras)), dtype=bool) if views is None else np.asarray(views, dtype=bool)
        nearest, best, gate2 = kernels.nearest_blobs(np.ascontiguousarray(X, dtype=float),
                                                     np.ascontiguousarray(gate_mm, dtype=float),
                                                     np.ascontiguousarray(chosen), table,
                                                     np.asarray(sizes, dtype=np.int64), self._P_px,
                                                     self._focal_px)
        return np.asarray(nearest), np.asarray(best), np.asarray(gate2)

    def _nearest_blobs_arrays(self, table: np.ndarray, X: np.ndarray, gate_mm: np.ndarray, views: np.ndarray | None
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_nearest_blobs` in numpy."""
        P = self._P_px
        h = np.einsum("cij,mj->mci", P[:, :, :3], X) + P[None, :, :, 3]
        in_front = h[..., 2] > 0
        depth = np.where(in_front, h[..., 2], 1.0)
        projected = h[..., :2] / depth[..., None]
        # the 3D gate as pixels at the prediction's depth in each camera
        gate2 = (self._focal_px[None, :] * gate_mm[:, None] / depth) ** 2 * in_front
        if views is not None:
            gate2 = np.where(views, gate2, -1.0)
        # (k, C, blobs) squared distances on the padded table (its NaN padding far away): one array operation
        # for all cameras instead of a loop over them
        blobs_px = np.nan_to_num(table, nan=1e9)
        du = projected[:, :, 0, None] - blobs_px[None, :, :, 0]
        dv = projected[:, :, 1, None] - blobs_px[None, :, :, 1]
        d2 = du * du + dv * dv
        nearest = np.argmin(d2, axis=2)                                          # (k, C)
        best = np.take_along_axis(d2, nearest[..., None], axis=2)[..., 0]
        return nearest, best, gate2

    def _better_partner(self, table: np.ndarray, points: _Candidates, veto_px: float) -> np.ndarray:
        """Two-view points one of whose blobs lies nearer the epipolar line of another blob of the other camera
        than of its partner by more than ``veto_px``: a prediction breaks near ties, it does not overrule the
        geometry (two markers crossed by their tracks stay crossed only while the crossing fits as well)."""
        out = np.zeros(len(points.views), dtype=bool)
        # no partner can beat a pair by veto_px when the pair is nearer its lines than that (for two views the
        # RMS residual is about half the epipolar distance, a little less: 1.8 keeps a margin)
        two = np.flatnonzero((points.views == 2) & (1.8 * points.rms_px > veto_px))
        if not len(two):
            return out
        homogeneous = [_homogeneous(table[c]) for c in range(len(self.cameras))]     # NaN padding: NaN distances
        # blobs of points seen three times or more are theirs: no partner for anybody else
        taken = np.zeros(table.shape[:2], dtype=bool)
        rows3, cams3 = np.nonzero(points.blobs[points.views >= 3] >= 0)
        taken[cams3, points.blobs[points.views >= 3][rows3, cams3]] = True
        for i, j in self.pairs:
            rows = two[(points.blobs[two, i] >= 0) & (points.blobs[two, j] >= 0)]
            if not len(rows):
                continue
            bi, bj = points.blobs[rows, i], points.blobs[rows, j]
            distance = self._epipolar(i, j, homogeneous[i], homogeneous[j])     # every blob against every blob
            distance = np.where(np.isnan(distance) | taken[i][:, None] | taken[j][None, :], np.inf, distance)
            own = distance[bi, bj]
            best = np.minimum(distance[bi].min(axis=1), distance[:, bj].min(axis=0))
            out[rows] = best < own - veto_px
        return out

    def _pairs_elsewhere(self, table: np.ndarray, points: _Candidates) -> np.ndarray:
        """Two-view points both of whose blobs pair, within ``two_view_support_px``, with blobs no point uses in
        a third camera: two pairs would explain two blobs more than this one (a ghost a track carries on while
        its two markers are seen by other cameras); the full search decides those."""
        count = len(self.cameras)
        out = np.zeros(len(points.views), dtype=bool)
        two = np.flatnonzero(points.views == 2)
        if not len(two):
            return out
        used = np.zeros(table.shape[:2], dtype=bool)
        rows, cams = np.nonzero(points.blobs >= 0)
        used[cams, points.blobs[rows, cams]] = True
        used[:, -1] = True                                        # the padding
        gate = self.options.two_view_support_px
        blobs = points.blobs[two]
        paired = np.zeros((len(two), count), dtype=bool)           # per point and its camera: a partner elsewhere
        for c in range(count):
            here = np.flatnonzero(blobs[:, c] >= 0)
            if not len(here):
                continue
            hc = _homogeneous(table[c, blobs[here, c]])
            for k in range(count):
                free = np.flatnonzero(~used[k])
                sub = here[blobs[here, k] < 0]
                if k == c or not len(free) or not len(sub):
                    continue
                hs = hc[np.searchsorted(here, sub)]
                hk = _homogeneous(table[k, free])
                distance = self._epipolar(c, k, hs, hk) if c < k else self._epipolar(k, c, hk, hs).T
                paired[sub, c] |= (distance <= gate).any(axis=1)
        out[two] = paired.sum(axis=1) >= 2
        return out

    @staticmethod
    def _link(points_mm: np.ndarray, predicted: np.ndarray, gate_mm: np.ndarray) -> np.ndarray:
        """Each point the prediction nearest it within its gate, each prediction at most once (nearest pairs
        first); -1 for none."""
        out = np.full(len(points_mm), -1, dtype=np.int64)
        if not len(points_mm) or not len(predicted):
            return out
        distance = _squared_distances(points_mm, predicted)
        a, b = np.nonzero(distance <= gate_mm[None, :] ** 2)
        taken: set[int] = set()
        for k in np.argsort(distance[a, b], kind="stable").tolist():
            if out[a[k]] < 0 and int(b[k]) not in taken:
                out[a[k]] = b[k]
                taken.add(int(b[k]))
        return out

    def _supported(self, points_mm: np.ndarray, support: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """Points within the gate of some prediction."""
        if support is None or not len(support[0]) or not len(points_mm):
            return np.zeros(len(points_mm), dtype=bool)
        predicted, gate = support
        return np.asarray((_squared_distances(points_mm, predicted) <= gate[None, :] ** 2).any(axis=1))

    def _search(self, undistorted: list[np.ndarray], support: tuple[np.ndarray, np.ndarray] | None = None
                ) -> _Candidates:
        """The full correspondence search on undistorted blobs (the module's steps 2-7); ``support``: (k, 3)
        predictions and their (k,) gates that win ambiguous two-view choices."""
        options = self.options
        count = len(self.cameras)
        sizes = [len(u) for u in undistorted]
        empty = _concatenate([], count)
        if sum(1 for n in sizes if n) < max(2, options.min_views):
            return empty
        table = self._table(undistorted)

        seeds, seed_cost = self._seeds(undistorted)
        if not len(seeds):
            return empty
        seed_px = self._gather(table, seeds)
        seed_mm = self._dlt(seed_px, seeds >= 0)
        seed_ok = self._valid(seed_mm, seeds >= 0)
        seeds, seed_cost, seed_mm = seeds[seed_ok], seed_cost[seed_ok], seed_mm[seed_ok]

        least = max(3, options.min_views)
        pools: list[_Candidates] = []
        if count > 2:
            multi = self._extend(seeds, seed_mm, undistorted)
            keep = np.nonzero((multi >= 0).sum(axis=1) >= least)[0]
            first = keep[self._unique(multi[keep])]
            pool = self._fit(table, multi[first], min_views=least, start_mm=seed_mm[first])
            pool = self._select(pool, self._unique(pool.blobs))      # dropping views can make two tuples equal
            pools.append(pool)
        used = [np.zeros(n, dtype=bool) for n in sizes]
        chosen = self._choose(pools[0], used, table) if pools else _concatenate([], count)
        if options.min_views <= 2:
            free = np.ones(len(seeds), dtype=bool)
            for c in range(count):
                if sizes[c]:
                    column = seeds[:, c]
                    free &= (column < 0) | ~used[c][np.maximum(column, 0)]
            if free.any():
                free[free] = self._ray_angle_ok(seed_mm[free], seeds[free] >= 0)
            if free.any():
                cost = seed_cost[free]
                # A pairing a prediction supports costs less than any it does not, by more than a gate and the
                # ambiguity margin: it wins the choice; two supported alternatives stay ambiguous.
                bonus = 2.0 * options.max_epipolar_px + options.ambiguity_px
                supported = self._supported(seed_mm[free], support) & (cost <= options.two_view_support_px)
                cost = cost - bonus * supported
                pairs = self._match_pairs(seeds[free], cost, sizes)
                if len(pairs):
                    two = self._fit(table, pairs, min_views=2)
                    chosen = _concatenate([chosen, two], count)
        return chosen

    # -- steps ----------------------------------------------------------------------------------------------------

    def _seeds(self, undistorted: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """All blob pairs of all camera pairs within the epipolar gate: (s, C) blob table and their distances.

        Every camera pair at once, on the padded table of all cameras' blobs (NaN rows compare false): one
        (pairs, blobs, blobs) array of symmetric epipolar distances instead of a loop of small matrices, whose
        per-call cost was most of this step's time. Seeds come pair by pair, in `pairs` order."""
        count = len(self.cameras)
        size = max(len(u) for u in undistorted)
        if size == 0:
            return np.zeros((0, count), dtype=np.int64), np.zeros(0)
        seeds, distance = kernels.epipolar_seeds(self._table(undistorted), np.array([len(u) for u in undistorted]),
                                                 self._pair_i, self._pair_j, self._F_stack,
                                                 float(self.options.max_epipolar_px))
        return np.asarray(seeds), np.asarray(distance)

    def _seeds_arrays(self, undistorted: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """`_seeds` in numpy: the reference the compiled kernel is tested against."""
        count = len(self.cameras)
        size = max(len(u) for u in undistorted)
        if size == 0:
            return np.zeros((0, count), dtype=np.int64), np.zeros(0)
        table = np.full((count, size, 3), np.nan)
        table[..., 2] = 1.0
        for c, u in enumerate(undistorted):
            table[c, :len(u), :2] = u
        hi, hj = table[self._pair_i], table[self._pair_j]                  # (P, n, 3)
        lines_j = hi @ self._F_t                                            # epipolar lines in j of i's blobs
        lines_i = hj @ self._F_stack                                        # ... in i of j's blobs
        algebraic = np.abs(lines_j @ np.swapaxes(hj, 1, 2))                 # (P, n_i, n_j): u_j^T F u_i
        dj = algebraic / np.maximum(np.hypot(lines_j[..., 0], lines_j[..., 1]), 1e-12)[:, :, None]
        di = algebraic / np.maximum(np.hypot(lines_i[..., 0], lines_i[..., 1]), 1e-12)[:, None, :]
        distance = np.maximum(di, dj)
        p, a, b = np.nonzero(distance <= self.options.max_epipolar_px)
        rows = np.full((len(p), count), -1, dtype=np.int64)
        index = np.arange(len(p))
        rows[index, self._pair_i[p]] = a
        rows[index, self._pair_j[p]] = b
        return rows, distance[p, a, b]

    def _gather(self, table: np.ndarray, blobs: np.ndarray) -> np.ndarray:
        """(m, C) blob indices -> (m, C, 2) undistorted pixels, NaN where -1."""
        index = np.where(blobs >= 0, blobs, table.shape[1] - 1)       # the padding row is NaN
        return table[np.arange(table.shape[0])[None, :], index]

    def _dlt(self, px: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Batched linear triangulation (compiled: `mocap.optical.kernels.dlt`; `_dlt_arrays` is the reference)."""
        return np.asarray(kernels.dlt(np.ascontiguousarray(px, dtype=float), np.ascontiguousarray(mask, dtype=bool),
                                      self._K_inv, self._P_norm, self._scale_mm))

    def _dlt_arrays(self, px: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Batched linear triangulation: (m, C, 2) undistorted px with a (m, C) mask -> (m, 3) mm.

        The DLT's equations ``(x P3 - P1) X = 0``, ``(y P3 - P2) X = 0`` with the point's last coordinate fixed at
        1 (our points are never at infinity), solved by their 3x3 normal equations: a batched solve is several
        times faster than a batched SVD or eigendecomposition of the 4x4 systems, and the Gauss-Newton
        refinement that follows removes the algebraic bias anyway.
        """
        m, count = mask.shape
        K_inv = self._K_inv
        u = np.where(mask[..., None], px, 0.0)
        # K is upper triangular: K^-1 applied to (u, v, 1) by hand, no einsum over a 3-vector.
        y = K_inv[None, :, 1, 1] * u[..., 1] + K_inv[None, :, 1, 2]
        x = K_inv[None, :, 0, 0] * u[..., 0] + K_inv[None, :, 0, 1] * u[..., 1] + K_inv[None, :, 0, 2]
        P = self._P_norm
        rows = np.empty((m, count, 2, 4))
        rows[:, :, 0] = x[..., None] * P[None, :, 2] - P[None, :, 0]
        rows[:, :, 1] = y[..., None] * P[None, :, 2] - P[None, :, 1]
        rows *= mask[..., None, None]
        A = rows.reshape(m, 2 * count, 4)
        At = np.swapaxes(A[:, :, :3], 1, 2)
        X = np.linalg.solve(At @ A[:, :, :3] + 1e-12 * np.eye(3), -(At @ A[:, :, 3:]))[..., 0]
        return np.asarray(X * self._scale_mm)

    def _refine(self, px: np.ndarray, mask: np.ndarray, X: np.ndarray,
                iterations: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Batched Gauss-Newton (compiled: `mocap.optical.kernels.refine`; `_refine_arrays` is the reference)."""
        steps = self.options.refine_iterations if iterations is None else iterations
        X, error = kernels.refine(np.ascontiguousarray(px, dtype=float), np.ascontiguousarray(mask, dtype=bool),
                                  np.ascontiguousarray(X, dtype=float), int(steps), self._P_px)
        return np.asarray(X), np.asarray(error)

    def _refine_arrays(self, px: np.ndarray, mask: np.ndarray, X: np.ndarray,
                       iterations: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Batched Gauss-Newton on the reprojection error in pixels -> points (m, 3) and residuals (m, C).

        The normal equations of all points come from two matrix products: with rows P0, P1, P2 of a camera's
        projection, u = P0.X / P2.X, the Jacobian's rows are (P0 - u P2) / z and (P1 - v P2) / z, so J^T J sums
        (P0 P0^T + P1 P1^T), (P0 P2^T + P2 P0^T), (P1 P2^T + P2 P1^T), P2 P2^T (precomputed per camera) with
        weights 1/z^2, -u/z^2, -v/z^2, (u^2 + v^2)/z^2 (numpy's broadcasting over small trailing axes costs
        more than the arithmetic at these sizes).
        """
        C = len(self.cameras)
        w = mask.astype(float)
        tu = np.where(mask, px[..., 0], 0.0)
        tv = np.where(mask, px[..., 1], 0.0)
        X = np.array(X, dtype=float, copy=True)
        for _ in range(self.options.refine_iterations if iterations is None else iterations):
            h = X @ self._rows_px + self._offsets_px
            z = h[:, 2 * C:]
            iz = 1.0 / np.where(np.abs(z) < 1e-9, 1e-9, z)
            u, v = h[:, :C] * iz, h[:, C:2 * C] * iz
            ru, rv = (u - tu) * w, (v - tv) * w
            a = w * iz * iz
            JTJ = (np.concatenate([a, -a * u, -a * v, a * (u * u + v * v)], axis=1) @ self._normal_px)
            JTr = np.concatenate([ru * iz, rv * iz, -(ru * u + rv * v) * iz], axis=1) @ self._gradient_px
            X -= np.linalg.solve(JTJ.reshape(-1, 3, 3) + 1e-9 * np.eye(3), JTr[..., None])[..., 0]
        h = X @ self._rows_px + self._offsets_px
        z = h[:, 2 * C:]
        zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
        error = np.hypot(h[:, :C] / zs - tu, h[:, C:2 * C] / zs - tv)
        error = np.where(mask & (z > 0), error, np.where(mask, np.inf, 0.0))
        return X, error

    def _valid(self, X: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """In front of every camera used (and inside the bounds when given); compiled (`_valid_arrays`)."""
        return np.asarray(kernels.valid(np.ascontiguousarray(X, dtype=float), np.ascontiguousarray(mask, dtype=bool),
                                        self._P_norm, self._scale_mm, *self._bounds))

    def _valid_arrays(self, X: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """In front of every camera used (and inside the bounds when given)."""
        depth = np.einsum("cij,mj->mci", self._P_norm[:, :, :3], X / self._scale_mm)[..., 2] + self._P_norm[:, 2, 3]
        ok = np.all((depth > 0) | ~mask, axis=1) & np.all(np.isfinite(X), axis=1)
        if self.options.bounds_mm is not None:
            low, high = (np.asarray(b, dtype=float) for b in self.options.bounds_mm)
            ok &= np.all((X >= low) & (X <= high), axis=1)
        return np.asarray(ok)

    def _ray_angle_ok(self, X: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Two-view points whose rays meet at a useful angle (more views are checked by their third camera)."""
        ok = np.ones(len(X), dtype=bool)
        two = np.flatnonzero(mask.sum(axis=1) == 2)
        if not len(two):
            return ok
        cams = np.nonzero(mask[two])[1].reshape(-1, 2)
        a = X[two] - self._centres_mm[cams[:, 0]]
        b = X[two] - self._centres_mm[cams[:, 1]]
        # sin >= sin(min) <=> (a.b)^2 <= cos(min)^2 |a|^2 |b|^2 (and no cross product: np.cross is slow here)
        ab = (a * b).sum(axis=1)
        cos2 = np.cos(np.radians(self.options.min_ray_angle_deg)) ** 2
        ok[two] = ab * ab <= cos2 * (a * a).sum(axis=1) * (b * b).sum(axis=1)
        return ok

    def _extend(self, seeds: np.ndarray, seed_mm: np.ndarray, undistorted: list[np.ndarray]) -> np.ndarray:
        """Each seed takes, in every other camera, the nearest blob within the reprojection gate (compiled:
        `mocap.optical.kernels.extend_seeds`; `_extend_arrays` is the reference)."""
        return np.asarray(kernels.extend_seeds(np.ascontiguousarray(seeds, dtype=np.int64),
                                               np.ascontiguousarray(seed_mm, dtype=float), self._table(undistorted),
                                               np.array([len(u) for u in undistorted]), self._P_px,
                                               float(self.options.max_reprojection_px)))

    def _extend_arrays(self, seeds: np.ndarray, seed_mm: np.ndarray, undistorted: list[np.ndarray]) -> np.ndarray:
        """`_extend` in numpy."""
        blobs = seeds.copy()
        P = self._P_px
        h = np.einsum("cij,mj->mci", P[:, :, :3], seed_mm) + P[None, :, :, 3]
        in_front = h[..., 2] > 0
        projected = h[..., :2] / np.where(in_front, h[..., 2], 1.0)[..., None]
        gate2 = self.options.max_reprojection_px ** 2
        for c, u in enumerate(undistorted):
            if not len(u):
                continue
            other = np.nonzero((seeds[:, c] < 0) & in_front[:, c])[0]
            if not len(other):
                continue
            p = projected[other, c]
            # |p - u|^2 as |p|^2 + |u|^2 - 2 p.u: one matrix product instead of an (m, n, 2) temporary
            d2 = (p * p).sum(axis=1)[:, None] + (u * u).sum(axis=1)[None, :] - 2.0 * (p @ u.T)
            nearest = np.argmin(d2, axis=1)
            close = d2[np.arange(len(nearest)), nearest] <= gate2
            blobs[other[close], c] = nearest[close]
        return blobs

    @staticmethod
    def _unique(blobs: np.ndarray) -> np.ndarray:
        """Indices of the first row of each distinct blob tuple, in order."""
        if len(blobs) < 2:
            return np.arange(len(blobs))
        base = int(blobs.max()) + 2
        if base ** blobs.shape[1] < 2 ** 62:
            # one integer per tuple: np.unique on a 1D array is much faster than on rows
            keys = ((blobs + 1) * base ** np.arange(blobs.shape[1], dtype=np.int64)).sum(axis=1)
            _, first = np.unique(keys, return_index=True)
        else:
            _, first = np.unique(blobs, axis=0, return_index=True)
        return np.sort(first)

    def _fit(self, table: np.ndarray, blobs: np.ndarray, min_views: int,
             start_mm: np.ndarray | None = None) -> _Candidates:
        """DLT (or the seeds' points as the start) + refinement of blob tuples; views outside the gate are dropped
        one at a time and the rest refitted."""
        fitted, ok = self._fit_all(table, blobs, min_views, start_mm)
        return self._select(fitted, ok)

    def _fit_all(self, table: np.ndarray, blobs: np.ndarray, min_views: int, start_mm: np.ndarray | None = None,
                 gate_px: float | None = None, iterations: int | None = None,
                 drop_views: bool = True) -> tuple[_Candidates, np.ndarray]:
        """`_fit` row for row: every row fitted, and which pass the gates (``gate_px``: the reprojection gate,
        ``max_reprojection_px`` unless given). ``iterations`` given: that many Gauss-Newton steps from
        ``start_mm``, and a row refitted without its worst view starts from its fit (a prediction a few mm off
        is well inside the region where one step converges), not from a DLT. ``drop_views`` false: a row with a
        view outside the gate fails whole."""
        count = len(self.cameras)
        gate = self.options.max_reprojection_px if gate_px is None else gate_px
        if not len(blobs):
            return _concatenate([], count), np.zeros(0, dtype=bool)
        steps = self.options.refine_iterations if iterations is None else iterations
        start = np.zeros((0, 3)) if start_mm is None else np.ascontiguousarray(start_mm, dtype=float)
        out, X, _, views, sq, rms, ok = kernels.fit_rows(
            np.ascontiguousarray(table, dtype=float), np.ascontiguousarray(blobs, dtype=np.int64), start,
            start_mm is not None, int(steps), iterations is None, float(gate), int(min_views), bool(drop_views),
            self._K_inv, self._P_norm, self._scale_mm, self._P_px, *self._bounds)
        return _Candidates(out, X, rms, views, sq), np.asarray(ok)

    def _fit_all_arrays(self, table: np.ndarray, blobs: np.ndarray, min_views: int,
                        start_mm: np.ndarray | None = None, gate_px: float | None = None,
                        iterations: int | None = None, drop_views: bool = True) -> tuple[_Candidates, np.ndarray]:
        """`_fit_all` in numpy (`_dlt_arrays`, `_refine_arrays`): the reference the compiled kernel is tested
        against."""
        count = len(self.cameras)
        gate = self.options.max_reprojection_px if gate_px is None else gate_px
        if not len(blobs):
            return _concatenate([], count), np.zeros(0, dtype=bool)
        blobs = blobs.copy()
        px = self._gather(table, blobs)
        mask = blobs >= 0
        start = self._dlt_arrays(px, mask) if start_mm is None else start_mm
        X, error = self._refine_arrays(px, mask, start, iterations)
        for _ in range(count if drop_views else 0):
            worst = np.argmax(np.where(mask, error, -1.0), axis=1)
            rows = np.arange(len(blobs))
            bad = (error[rows, worst] > gate) & (mask.sum(axis=1) > min_views)
            if not bad.any():
                break
            blobs[rows[bad], worst[bad]] = -1
            mask = blobs >= 0
            start = self._dlt_arrays(px[bad], mask[bad]) if iterations is None else X[bad]
            Xb, eb = self._refine_arrays(px[bad], mask[bad], start, iterations)
            X[bad], error[bad] = Xb, eb
        views = mask.sum(axis=1)
        sq = (np.where(mask, error, 0.0) ** 2).sum(axis=1)
        rms = np.sqrt(sq / np.maximum(views, 1))
        ok = ((views >= min_views) & np.all(~mask | (error <= gate), axis=1) & (rms <= gate)
              & self._valid_arrays(X, mask))
        return _Candidates(blobs, X, rms, views, sq), np.asarray(ok)

    @staticmethod
    def _select(candidates: _Candidates, keep: np.ndarray) -> _Candidates:
        return _Candidates(candidates.blobs[keep], candidates.points_mm[keep], candidates.rms_px[keep],
                           candidates.views[keep], candidates.sq_px2[keep])

    def _scores(self, pool: _Candidates) -> np.ndarray:
        """Log-likelihood ratio of each candidate against "its blobs are clutter" (see `ReconstructOptions`)."""
        sigma2 = self.options.centroid_noise_px ** 2
        return np.asarray(pool.views * self._view_gain - self._point_cost - 0.5 * pool.sq_px2 / sigma2)

    def _choose(self, pool: _Candidates, used: list[np.ndarray], table: np.ndarray) -> _Candidates:
        """Candidates, each blob at most once, by decreasing score; then trades that raise the total.

        A candidate that lost blobs to better ones competes again with what it has left (refitted, if it keeps
        two views or more). Then each three-view point is weighed against the pair of points that would explain
        its blobs and one blob more: its two-view remainder and a two-view point from its third blob and a blob
        nobody used (the ghost that a marker hidden in one camera makes with a marker in front of it).
        """
        taken: list[_Candidates] = []
        for _round in range(len(self.cameras)):
            if not len(pool.views):
                break
            score = self._scores(pool)
            positive = score > 0
            pool, score = self._select(pool, positive), score[positive]
            order = np.argsort(-score, kind="stable")
            keep: list[int] = []
            stripped: list[list[int]] = []
            for k, row in zip(order.tolist(), pool.blobs[order].tolist(), strict=True):
                clash = [c for c, b in enumerate(row) if b >= 0 and used[c][b]]
                if not clash:
                    keep.append(k)
                    for c, b in enumerate(row):
                        if b >= 0:
                            used[c][b] = True
                elif sum(1 for b in row if b >= 0) - len(clash) >= max(3, self.options.min_views):
                    # (a two-view remainder is a seed already in the pool, if its blobs belong together)
                    stripped.append([-1 if c in clash else b for c, b in enumerate(row)])
            taken.append(self._select(pool, np.asarray(sorted(keep), dtype=int)))
            if not stripped:
                break
            rest = np.asarray(stripped, dtype=np.int64)
            pool = self._fit(table, rest[self._unique(rest)], min_views=max(3, self.options.min_views))
        chosen = _concatenate(taken, len(self.cameras))
        if self.options.min_views <= 2 and len(chosen.views):
            chosen = self._trade_three_for_two(chosen, used, table)
        return chosen

    def _trade_three_for_two(self, chosen: _Candidates, used: list[np.ndarray], table: np.ndarray) -> _Candidates:
        """Replace a three-view point by two two-view points when they explain one more blob and score more."""
        # Only a three-view point whose residuals cost more than a point less a view can lose the trade (two
        # two-view points score two views more and one point cost more, less their own residuals).
        sigma2 = self.options.centroid_noise_px ** 2
        three = np.nonzero((chosen.views == 3)
                           & (0.5 * chosen.sq_px2 / sigma2 > self._point_cost - self._view_gain))[0]
        if not len(three):
            return chosen
        free_px = [table[c, :len(u)][~u] for c, u in enumerate(used)]
        free_index = [np.nonzero(~u)[0] for u in used]
        if not any(len(f) for f in free_index):
            return chosen
        proposals: list[tuple[int, int, int, int]] = []      # (chosen row, camera of the view, other camera, blob)
        count = len(self.cameras)
        for c in range(count):
            rows_c = three[chosen.blobs[three, c] >= 0]
            if not len(rows_c):
                continue
            hc = _homogeneous(table[c, chosen.blobs[rows_c, c]])
            for other in range(count):
                if other == c or not len(free_index[other]):
                    continue
                ho = _homogeneous(free_px[other])
                # (three-view rows seen by c) x (free blobs of the other camera)
                distance = self._epipolar(c, other, hc, ho) if c < other else self._epipolar(other, c, ho, hc).T
                for r, b in np.argwhere(distance <= self.options.max_epipolar_px).tolist():
                    proposals.append((int(rows_c[r]), c, other, int(free_index[other][b])))
        if not proposals:
            return chosen
        rows = np.full((2 * len(proposals), count), -1, dtype=np.int64)
        for p, (k, c, other, b) in enumerate(proposals):
            rows[2 * p] = chosen.blobs[k]
            rows[2 * p, c] = -1                                  # the remainder of the three-view point
            rows[2 * p + 1, c] = chosen.blobs[k, c]
            rows[2 * p + 1, other] = b                           # its third blob with a free blob
        fitted = self._fit_keep(table, rows)
        score = self._scores(fitted)
        old = self._scores(chosen)
        replaced: set[int] = set()
        extra: list[int] = []
        for p, (k, _c, other, b) in enumerate(proposals):
            a, e = 2 * p, 2 * p + 1
            if k in replaced or used[other][b] or not (np.isfinite(score[a]) and np.isfinite(score[e])):
                continue
            if score[a] > 0 and score[e] > 0 and score[a] + score[e] > old[k]:
                replaced.add(k)
                used[other][b] = True
                extra.extend([a, e])
        if not replaced:
            return chosen
        keep = np.asarray([k for k in range(len(chosen.views)) if k not in replaced], dtype=int)
        new = self._select(fitted, np.asarray(extra, dtype=int))
        old_kept = self._select(chosen, keep)
        return _concatenate([old_kept, new], len(self.cameras))

    def _fit_keep(self, table: np.ndarray, blobs: np.ndarray) -> _Candidates:
        """Like `_fit` for two-view rows, row for row: a row that fails the gates scores -inf instead of going."""
        px = self._gather(table, blobs)
        mask = blobs >= 0
        X, error = self._refine(px, mask, self._dlt(px, mask))
        views = mask.sum(axis=1)
        sq = (np.where(mask, error, 0.0) ** 2).sum(axis=1)
        rms = np.sqrt(sq / np.maximum(views, 1))
        ok = np.all(~mask | (error <= self.options.max_reprojection_px), axis=1) & self._valid(X, mask)
        ok &= self._ray_angle_ok(X, mask)
        return _Candidates(blobs, X, rms, views, np.where(ok, sq, np.inf))


    def _match_pairs(self, seeds: np.ndarray, cost: np.ndarray, sizes: list[int]) -> np.ndarray:
        """Two-view points from the free blobs: the most pairs, each blob once, then the lowest epipolar distances.

        Blobs are the nodes of a graph and seeds its edges, over all camera pairs at once; per connected group
        of blobs the choice is a maximum-cardinality matching of least total distance: exact for small groups
        (a depth-first search), for large ones the least-distance greedy matching grown by augmenting paths of
        three edges until none is left (`_grow_matching`). Marker A seen by cameras 1 and 2 and marker B seen by
        3 and 4 next to it give crossed seeds (A's blob in 1 with B's in 3) that may fit their lines better than
        A's own pair; the matching keeps the two true pairs, which explain four blobs, over one crossed pair,
        which explains two. A pair that a matching one step away (a blob re-paired with a free blob, or two
        pairs crossed) replaces at less than ``ambiguity_px`` extra distance is left out: when two markers seen
        by the same two cameras lie on one epipolar line, no geometry decides the pairing.
        """
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        cams = np.sort(np.argsort(seeds < 0, axis=1, kind="stable")[:, :2], axis=1)     # the two cameras of a seed
        rows = np.arange(len(seeds))
        a_nodes = seeds[rows, cams[:, 0]] + offsets[cams[:, 0]]
        b_nodes = seeds[rows, cams[:, 1]] + offsets[cams[:, 1]]
        # A seed whose two blobs have no other seed is a group of its own, matched as it is: most seeds are, and
        # they are taken in one array operation; the graph is built of the rest only (same groups, same order).
        degree = np.bincount(np.concatenate([a_nodes, b_nodes]), minlength=int(offsets[-1]))
        alone = (degree[a_nodes] == 1) & (degree[b_nodes] == 1)
        picked: list[int] = rows[alone].tolist()
        shared = ~alone
        graph: dict[int, dict[int, tuple[float, int]]] = {}
        for u, v, d, k in zip(a_nodes[shared].tolist(), b_nodes[shared].tolist(), cost[shared].tolist(),
                              rows[shared].tolist(), strict=True):
            graph.setdefault(u, {})[v] = (d, k)
            graph.setdefault(v, {})[u] = (d, k)
        seen: set[int] = set()
        for start in graph:
            if start in seen:
                continue
            group, stack = [], [start]
            seen.add(start)
            while stack:
                node = stack.pop()
                group.append(node)
                for other in graph[node]:
                    if other not in seen:
                        seen.add(other)
                        stack.append(other)
            edges = sorted({(graph[u][v][0], min(u, v), max(u, v)) for u in group for v in graph[u]})
            if len(edges) == 1:
                picked.append(graph[edges[0][1]][edges[0][2]][1])
                continue
            matching = (_small_matching(edges) if len(edges) <= _SMALL_MATCHING
                        else _grow_matching(edges, graph, group))
            picked.extend(self._unambiguous(matching, graph))
        return seeds[np.sort(np.asarray(picked, dtype=int))]

    def _unambiguous(self, matching: list[tuple[int, int]], graph: dict[int, dict[int, tuple[float, int]]]
                     ) -> list[int]:
        """The seeds of ``matching`` that no matching one step away, as many pairs, replaces at about the cost."""
        mate: dict[int, int] = {}
        for u, v in matching:
            mate[u], mate[v] = v, u
        margin = self.options.ambiguity_px
        out = []
        for u, v in matching:
            cost, seed = graph[u][v]
            ambiguous = False
            # u (or v) with a blob left unmatched, or u-v and another pair x-y crossed (u-y and x-v)
            for here, there in ((u, v), (v, u)):
                for other, (d, _) in graph[here].items():
                    if other == there:
                        continue
                    if other not in mate:
                        ambiguous |= d <= cost + margin
                    else:
                        partner = mate[other]
                        if partner in graph[there]:
                            ambiguous |= d + graph[there][partner][0] <= cost + graph[other][partner][0] + margin
            if not ambiguous:
                out.append(seed)
        return out


class SequentialReconstructor:
    """Frames in order -> 3D points, each frame's correspondences helped by the points of the frames before.

    It keeps a track per point: its last position and its velocity from the last two frames it was seen in, and
    hands `Reconstructor.reconstruct` each track's constant-velocity prediction, with a gate of
    ``prediction_gate_mm`` that grows by ``prediction_growth_mm`` a frame while the track goes unseen (a track
    seen once, with no velocity yet, has ``new_track_gate_mm``; one unseen ``track_memory_frames`` is
    forgotten, one seen in a single frame after ``new_track_memory_frames``). A marker seen by two cameras only,
    whose pairing another blob could make as well, is then paired as it was paired before. A track only chooses
    among pairings the blobs support: a marker no blobs show makes no point (the skeleton tracker, not this,
    carries markers through gaps).

    >>> import numpy as np
    >>> from mocap.optical.simulate import ring_of_cameras
    >>> cameras = ring_of_cameras(4, seed=0)
    >>> sequence = SequentialReconstructor(cameras)
    >>> for f in range(3):
    ...     truth = np.array([[0.0, 10.0 * f, 1000.0], [400.0, -300.0, 1500.0 + 5.0 * f]])
    ...     frame = sequence.reconstruct([camera.project(truth) for camera in cameras])
    >>> frame.prediction.tolist()                 # both points found as the tracks predicted them
    [0, 1]
    >>> bool(np.abs(sequence.predict()[0] - [[0.0, 30.0, 1000.0], [400.0, -300.0, 1515.0]]).max() < 1e-6)
    True
    """

    def __init__(self, cameras: Sequence[Camera] | Reconstructor, options: ReconstructOptions | None = None) -> None:
        self.reconstructor = (cameras if isinstance(cameras, Reconstructor)
                              else Reconstructor(cameras, options))
        self.options = self.reconstructor.options
        self.reset()

    def reset(self) -> None:
        """Forget every track (a cut in the recording)."""
        self._position_mm = np.zeros((0, 3))
        self._velocity_mm = np.zeros((0, 3))      # per frame
        self._unseen = np.zeros(0, dtype=np.int64)  # frames since the track was last seen
        self._seen = np.zeros(0, dtype=np.int64)    # frames it was seen in
        self._views = np.zeros((0, len(self.reconstructor.cameras)), dtype=bool)   # the cameras that saw it last

    @property
    def tracks(self) -> int:
        return len(self._seen)

    def predict(self, step: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Each track's position ``step`` frames after the last frame, and its gate (mm)."""
        o = self.options
        age = self._unseen + step
        predicted = self._position_mm + self._velocity_mm * age[:, None]
        gate = np.minimum(o.prediction_gate_mm + o.prediction_growth_mm * (age - 1), o.max_prediction_gate_mm)
        gate = np.where(self._seen >= 2, gate, np.maximum(gate, o.new_track_gate_mm))
        return predicted, gate.astype(float)

    def reconstruct(self, centres_px: Sequence[np.ndarray], step: int = 1) -> Reconstruction:
        """One frame's blobs (as `Reconstructor.reconstruct`), ``step`` frames after the previous call."""
        if step < 1:
            raise ValueError(f"step must be at least one frame, got {step}")
        predicted, gate = self.predict(step)
        frame = self.reconstructor.reconstruct(centres_px, predicted, gate, self._views)
        self._update(frame, predicted, gate, step)
        return frame

    def _update(self, frame: Reconstruction, predicted: np.ndarray, gate: np.ndarray, step: int) -> None:
        match = frame.prediction
        found = match >= 0
        k = match[found]
        age = (self._unseen[k] + step)[:, None]
        self._velocity_mm[k] = (frame.points_mm[found] - self._position_mm[k]) / age
        self._position_mm[k] = frame.points_mm[found]
        self._unseen += step
        self._unseen[k] = 0
        self._seen[k] += 1
        self._views[k] = frame.blob_index[found] >= 0
        # Forget tracks unseen too long, and unseen ones a point of this frame explains (a duplicate of a track
        # that was found again as a new one).
        keep = self._unseen <= np.where(self._seen >= 2, self.options.track_memory_frames,
                                        self.options.new_track_memory_frames)
        lost = np.flatnonzero(keep & (self._unseen > 0))
        if len(lost) and len(frame.points_mm):
            distance2 = _squared_distances(predicted[lost], frame.points_mm).min(axis=1)
            keep[lost[distance2 <= self.options.prediction_gate_mm ** 2]] = False
        new = frame.points_mm[~found]
        self._position_mm = np.concatenate([self._position_mm[keep], new])
        self._velocity_mm = np.concatenate([self._velocity_mm[keep], np.zeros_like(new)])
        self._unseen = np.concatenate([self._unseen[keep], np.zeros(len(new), dtype=np.int64)])
        self._seen = np.concatenate([self._seen[keep], np.ones(len(new), dtype=np.int64)])
        self._views = np.concatenate([self._views[keep], frame.blob_index[~found] >= 0])


def triangulate(cameras: Sequence[Camera], centres_px: np.ndarray,
                iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Points whose correspondences are known: (m, C, 2) distorted px, NaN where unseen -> (m, 3) mm, (m,) RMS px.

    DLT then Gauss-Newton over every view that sees the point; a point seen by fewer than two cameras is NaN.
    """
    reconstructor = Reconstructor(cameras, ReconstructOptions(refine_iterations=iterations))
    px = np.asarray(centres_px, dtype=float)
    if px.ndim != 3 or px.shape[1:] != (len(cameras), 2):
        raise ValueError(f"centres_px must be (points, {len(cameras)}, 2), got {px.shape}")
    mask = np.all(np.isfinite(px), axis=2)
    undistorted = np.full_like(px, np.nan)
    for c, camera in enumerate(cameras):
        if mask[:, c].any():
            undistorted[mask[:, c], c] = camera.undistort_px(px[mask[:, c], c])
    enough = mask.sum(axis=1) >= 2
    points = np.full((len(px), 3), np.nan)
    rms = np.full(len(px), np.nan)
    if enough.any():
        X, error = reconstructor._refine(undistorted[enough], mask[enough],
                                         reconstructor._dlt(undistorted[enough], mask[enough]))
        views = mask[enough].sum(axis=1)
        points[enough] = X
        rms[enough] = np.sqrt((np.where(mask[enough], error, 0.0) ** 2).sum(axis=1) / views)
    return points, rms


# -- folders of frames -> C3D -------------------------------------------------------------------------------------

@dataclass
class FolderResult:
    """What `reconstruct_folder` measured (its dict is the CLI's JSON)."""
    frames: int
    points_per_frame: float
    mean_reprojection_px: float
    ms_per_frame: float
    skipped_frames: int
    out: str
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"frames": self.frames, "points_per_frame": round(self.points_per_frame, 3),
                "mean_reprojection_px": (round(self.mean_reprojection_px, 4)
                                         if np.isfinite(self.mean_reprojection_px) else None),
                "ms_per_frame": round(self.ms_per_frame, 3), "skipped_frames": self.skipped_frames,
                "out": self.out, **self.extra}


def write_points_c3d(path: Path | str, frames: Sequence[np.ndarray], rate_hz: float) -> int:
    """Unlabelled points per frame -> a C3D with channels "P001"… (NaN-padded), written atomically.

    Returns the number of channels (the most points of any frame, at least one).
    """
    from mocap.io import write_c3d
    path = Path(path)
    channels = max([len(f) for f in frames] + [1])
    points = np.full((len(frames), channels, 3), np.nan)
    for k, frame in enumerate(frames):
        points[k, :len(frame)] = frame
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".c3d", dir=path.parent)
    os.close(handle)
    try:
        write_c3d(temporary, [f"P{k + 1:03d}" for k in range(channels)], points, rate_hz)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return channels


def reconstruct_folder(cameras_path: Path | str, frames_dir: Path | str, rate_hz: float, out_c3d: Path | str,
                       options: ReconstructOptions | None = None, background_dir: Path | str | None = None,
                       progress: Callable[[int, int], None] | None = None, track: bool = True) -> dict[str, Any]:
    """Camera file + folder of frames -> unlabelled points in a C3D; returns the CLI's summary dict.

    ``background_dir``: frames of the empty room in the same layout (``<camera>/<frame:06d>.png``, as
    `mocap.optical.simulate.write_simulation` writes them); static reflections there are masked before the blobs
    are found (`mocap.optical.blobs.reflection_mask`). ``track``: frames in order through a
    `SequentialReconstructor` (each frame helped by the points of the frames before; a frame missing from the
    folder counts as a frame gone by); otherwise every frame alone. Raises `CameraFileError` / `FrameFolderError` (their
    messages name the file, the field and the fix). ``ms_per_frame`` is the median of 2D (blobs) + 3D per frame,
    image decoding left out.
    """
    from mocap.optical.blobs import BlobOptions, detect_blobs_many, reflection_mask
    from mocap.optical.cameras import load_cameras
    from mocap.optical.frames import FrameFolder

    if not rate_hz > 0:
        raise ValueError(f"--rate: {rate_hz} Hz; fix: give the frame rate of the recording, e.g. --rate 60")
    cameras = load_cameras(cameras_path)
    folder = FrameFolder(frames_dir, cameras)
    blob_options = [BlobOptions() for _ in cameras]
    if background_dir is not None:
        empty = FrameFolder(background_dir, cameras)
        shots = [empty.read(index) for index in empty.indices]
        blob_options = [BlobOptions(mask=reflection_mask([shot[c] for shot in shots])) for c in range(len(cameras))]
    reconstructor = Reconstructor(cameras, options)
    sequence = SequentialReconstructor(reconstructor) if track else None
    indices = list(folder.indices)
    frames: list[np.ndarray] = []
    errors: list[np.ndarray] = []
    ms_2d: list[float] = []
    ms_3d: list[float] = []
    for k, index in enumerate(indices):
        images = folder.read(index)
        started = time.perf_counter()
        centres = [blobs.centres_px for blobs in detect_blobs_many(images, blob_options)]
        middle = time.perf_counter()
        if sequence is None:
            frame = reconstructor.reconstruct(centres)
        else:
            frame = sequence.reconstruct(centres, step=index - indices[k - 1] if k else 1)
        ended = time.perf_counter()
        ms_2d.append(1e3 * (middle - started))
        ms_3d.append(1e3 * (ended - middle))
        frames.append(frame.points_mm)
        errors.append(frame.reprojection_px)
        if progress is not None:
            progress(k + 1, len(indices))
    channels = write_points_c3d(out_c3d, frames, rate_hz)
    all_errors = np.concatenate(errors) if errors else np.zeros(0)
    total = np.asarray(ms_2d) + np.asarray(ms_3d)
    result = FolderResult(
        frames=len(frames),
        points_per_frame=float(np.mean([len(f) for f in frames])) if frames else 0.0,
        mean_reprojection_px=float(all_errors.mean()) if len(all_errors) else float("nan"),
        ms_per_frame=float(np.median(total)) if len(total) else 0.0,
        skipped_frames=int(folder.skipped),
        out=str(out_c3d),
        extra={"ms_per_frame_2d": round(float(np.median(ms_2d)), 3) if ms_2d else 0.0,
               "ms_per_frame_3d": round(float(np.median(ms_3d)), 3) if ms_3d else 0.0,
               "channels": channels, "cameras": [c.name for c in cameras], "tracked": track,
               "reflections_masked": background_dir is not None})
    return result.as_dict()
