"""Wand calibration: camera poses (and intrinsics when not given) from a two-marker wand waved through the volume.

The steps, as the low-cost open-source mocap rigs and the commercial ones do it:

1. **Observations.** Per frame and camera the two wand ends as blobs (`wand_observations` on a frame folder);
   a view with any other number of blobs is left out (a reflection or an end hidden: unsafe to guess).
2. **Start.** For every camera pair sharing frames, the essential matrix from normalised coordinates
   (``cv2.findEssentialMat``, RANSAC) and ``cv2.recoverPose``; which end is which is unknown, so both pairings of
   each frame go into RANSAC and the epipolar geometry picks. Scale per pair from the wand's length; the pairs
   are chained from a reference camera along the maximum spanning tree of shared frames.
3. **Bundle adjustment** (`mocap.optical.bundle`): poses (+ fx, fy, cx, cy, k1, k2 with ``solve_intrinsics``) and the
   wand's end points, the wand's length as a residual, a robust loss; the ends' pairing is re-decided from the
   first solution and the adjustment run again without the observations that still do not fit.
4. **World frame.** From an `LFrame` (markers on the floor at known positions) or a `StandingSubject` (the floor
   at its lowest markers); without an L-frame the vertical is the cameras' (mounted level: no roll).
5. **Report.** Mean reprojection error per camera, and the wand length from free triangulation (no length
   constraint): its SD is the calibration's honest accuracy figure.

>>> import numpy as np
>>> from mocap.optical.cameras import Camera
>>> from mocap.optical.simulate import ring_of_cameras, wand_motion
>>> truth = ring_of_cameras(4)                                # the true rig, to simulate what it sees
>>> ends = wand_motion(seconds=4.0, rate_hz=30.0, wand_mm=500.0)           # (frames, 2, 3) mm
>>> rng = np.random.default_rng(0)
>>> px = np.stack([[c.project(e) for c in truth] for e in ends])           # (frames, cameras, 2, 2)
>>> px = px + rng.normal(0, 0.2, px.shape)                   # 0.2 px centroid noise
>>> observations = WandObservation([c.name for c in truth], px)
>>> intrinsics = [Camera(c.name, c.width, c.height, c.K, c.dist, np.eye(3), np.zeros(3)) for c in truth]
>>> calibration = calibrate_wand(observations, intrinsics, wand_mm=500.0)
>>> max(calibration.reprojection_px.values()) < 0.3, abs(calibration.wand_length_mean_mm - 500) < 1
(True, True)
>>> error = centre_error_mm(calibration.cameras, truth)      # after aligning the solved frame with the true one
>>> bool(error.max() < 5)
True
>>> calibration.report()["world"], calibration.frames_used     # no floor given: z from the level cameras
('cameras_up', 120)

A camera knocked after calibration is named (its reprojection error against the others rises):

>>> from scipy.spatial.transform import Rotation
>>> knocked = list(truth)
>>> knocked[2] = Camera("cam3", 1280, 1024, truth[2].K, truth[2].dist,
...                     Rotation.from_euler("y", 0.5, degrees=True).as_matrix() @ truth[2].R, truth[2].t)
>>> knocked[2].t = -knocked[2].R @ truth[2].centre_mm          # turned 0.5° about its own centre
>>> later = WandObservation(observations.camera_names,
...                         np.stack([[c.project(e) for c in knocked] for e in ends]) + rng.normal(0, 0.2, px.shape))
>>> bumped_cameras(calibration.cameras, later, baseline_px=calibration.reprojection_px)
['cam3']
"""
from __future__ import annotations

import itertools
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import networkx as nx
import numpy as np
from scipy.spatial.transform import Rotation

from mocap.horn import align
from mocap.optical.bundle import BundleProblem, bundle_adjust
from mocap.optical.cameras import Camera

BACKGROUND_FRAMES = 30   # empty-room frames a reflection mask is built from
L_FRAME_FRAMES = 60      # frames of a still L-frame averaged (one second at 60 Hz)
MIN_FRAMES = 20          # frames a camera must see both ends in (and share with another camera) to be solved
# Frames kept for the adjustment (30 s at 60 Hz). The cameras' error falls as 1/sqrt(frames): the solution is
# the data's maximum-likelihood optimum (started at the true cameras the adjustment lands on the same ones), so
# every frame counts. Tuning seeds 0-2, 40 s at 30 Hz: 400 of 1200 frames put the worst centre 0.87 mm off on
# average, all 1200 0.56 mm, for twice the time (2 s a calibration).
MAX_FRAMES = 1800
RANSAC_PX = 1.5          # epipolar threshold of the start, px (centroids are good to ~0.2 px; the start is rough)
GATE_PX = 3.0            # an observation further than this from the first solution is left out of the second
FINAL_TOLERANCE = 1e-8   # the adjustment's ftol/xtol/gtol: tighter moves the cameras by hundredths of a mm
# What ``solve_intrinsics`` moves: OpenCV's fx and fy (f and the aspect fy / fx, as cv2.calibrateCamera solves
# them), the principal point, k1 and k2. The simulated cameras' fy differs from fx by up to 0.2 % (about 1 px at
# the image's edge); held at 1 that misfit was worth several millimetres of camera centre. Tuning seeds 0-9, 10 s
# from nominal intrinsics: worst centre 3.9-24.7 mm a seed without the aspect, 2.8-9.2 mm with it; p1 and p2 as
# well did no better (3.5-9.7 mm) for a third more time.
WAND_INTRINSICS = ("f", "cx", "cy", "k1", "k2", "aspect")
L_FRAME_TOLERANCE_MM = 10.0  # the L-frame's distances as triangulated may differ from its model's by this much
LENGTH_SPREAD_OK = 0.05  # a pair's start is trusted when its wand lengths agree this well (median deviation)
START_ROUNDS = 3         # resection-intersection rounds before the adjustment
START_SCALE_PX = 10.0     # the robust loss of the first adjustment: the chained start is some pixels off everywhere


class WandCalibrationError(ValueError):
    """Wand data that cannot give a calibration; the message names the camera or field and the fix."""


@dataclass
class WandObservation:
    """The wand's two ends as seen: ``centres_px`` (frames, cameras, 2, 2) DISTORTED px, in no particular end
    order per view, NaN where a camera did not see exactly the two ends.

    A three-marker wand (`order_three`) tells its ends apart: ``ordered`` True, the first end in every view the
    one at ``spacing_mm[0]`` from the middle marker, whose blobs are ``middle_px`` (frames, cameras, 2)."""
    camera_names: list[str]
    centres_px: np.ndarray
    frame_index: np.ndarray | None = None      # (frames,) the source frame numbers (default 0, 1, ...)
    ordered: bool = False
    middle_px: np.ndarray | None = None
    spacing_mm: tuple[float, ...] | None = None    # three-marker wand: (first end to middle, middle to last end)

    def __post_init__(self) -> None:
        self.centres_px = np.asarray(self.centres_px, dtype=float)
        if self.centres_px.ndim != 4 or self.centres_px.shape[1:] != (len(self.camera_names), 2, 2):
            raise WandCalibrationError(
                f"centres_px: shape {self.centres_px.shape}, expected (frames, {len(self.camera_names)}, 2, 2); "
                "fix: give per frame and camera the two ends' pixel coordinates (NaN when not seen)")
        if self.frame_index is None:
            self.frame_index = np.arange(len(self.centres_px))
        if self.middle_px is not None:
            self.middle_px = np.asarray(self.middle_px, dtype=float)
            if self.middle_px.shape != self.centres_px.shape[:2] + (2,) or self.spacing_mm is None \
                    or len(self.spacing_mm) != 2:
                raise WandCalibrationError(
                    f"middle_px: shape {self.middle_px.shape} (spacing_mm {self.spacing_mm}), expected "
                    f"{self.centres_px.shape[:2] + (2,)} with two spacings; fix: give the middle marker per frame "
                    "and camera, and the wand's two spacings (mm)")

    @property
    def seen(self) -> np.ndarray:
        """(frames, cameras) bool: the camera saw both ends."""
        return np.asarray(np.isfinite(self.centres_px).all(axis=(2, 3)))

    def counts(self) -> dict[str, int]:
        """Frames in which each camera saw both ends."""
        return {name: int(n) for name, n in zip(self.camera_names, self.seen.sum(axis=0), strict=True)}


@dataclass
class LFrame:
    """An L-frame on the floor: ``model_mm`` (k, 3) its markers where the world should have them (z = 0 on the
    floor), and ``centres_px`` the blobs of the still L-frame, unlabelled: per camera (n_i, 2) for one frame, or
    a list of such frames. Give a second's worth: the L-frame is small beside the volume, so its markers' noise
    tilts the whole world — one frame at 0.2 px put points across a 3 × 3 × 2 m volume 1–4 mm off (RMS), the
    frames' mean of the markers brings that down by the square root of their number."""
    model_mm: np.ndarray
    centres_px: Sequence[np.ndarray] | Sequence[Sequence[np.ndarray]]

    def frames(self) -> list[list[np.ndarray]]:
        """The blobs as a list of frames, each per camera (n_i, 2)."""
        items = list(self.centres_px)
        if items and all(isinstance(i, np.ndarray) and i.ndim == 2 for i in items):
            return [[np.asarray(i, dtype=float) for i in items]]
        return [[np.asarray(b, dtype=float).reshape(-1, 2) for b in frame] for frame in items]


@dataclass
class StandingSubject:
    """A subject standing upright: per frame, per camera the blobs (n_i, 2), unlabelled. The floor lies
    ``lowest_marker_mm`` below the lowest markers (feet markers sit some way above the floor), the origin under the
    markers' middle, x the first camera's view laid flat. The vertical comes from the cameras (mounted level, see
    `set_world`), not from the subject: on the simulator's randomly placed markers the "average up" of a standing
    subject (feet to the markers' middle, or the cloud's long axis) was 7–36° off, the layout not being
    symmetric and the arms of a T-pose spanning as much as the height."""
    centres_px: list[list[np.ndarray]]
    lowest_marker_mm: float = 0.0


@dataclass
class WandCalibration:
    """A solved calibration and how good it is."""
    cameras: list[Camera]
    reprojection_px: dict[str, float]        # mean per camera over the adjustment's observations
    wand_length_sd_mm: float                 # from free triangulation with the solved cameras
    wand_length_mean_mm: float
    frames_used: int
    observations_used: dict[str, int] = field(default_factory=dict)   # wand markers per camera in the adjustment
    frames_seen: dict[str, int] = field(default_factory=dict)         # frames each camera saw both ends in
    rms_px: float = float("nan")
    seconds: float = float("nan")
    world: str = "cameras_up"
    floor_fit_mm: float | None = None
    solve_intrinsics: bool = False

    def report(self) -> dict[str, Any]:
        """Plain values for the camera file's ``calibration:`` key and the command line's JSON."""
        out: dict[str, Any] = {
            "method": "wand",
            "reprojection_px": {k: round(v, 4) for k, v in self.reprojection_px.items()},
            "rms_px": round(self.rms_px, 4),
            "wand_length_mean_mm": round(self.wand_length_mean_mm, 3),
            "wand_length_sd_mm": round(self.wand_length_sd_mm, 3),
            "frames_used": self.frames_used,
            "observations_used": dict(self.observations_used),
            "frames_seen": dict(self.frames_seen),
            "solve_intrinsics": self.solve_intrinsics,
            "world": self.world,
            "seconds": round(self.seconds, 2),
        }
        if self.floor_fit_mm is not None:
            out["floor_fit_mm"] = round(self.floor_fit_mm, 3)
        return out


# --- the wand ---------------------------------------------------------------------------------------------------------

MIN_SPACING_CONTRAST = 0.1   # a three-marker wand's spacings must differ by this share of its length
COLLINEAR_PX = 1.5           # the middle blob may lie this far off the line of the ends (or 2 % of their distance)


def wand_spacing(wand_mm: float | Sequence[float] | str, where: str = "wand_mm") -> tuple[float, ...]:
    """The wand's spacings (mm): one length (two markers), or the first end to the middle marker and the middle
    to the last end (three markers, unequal so the ends are told apart). Refused with the fix otherwise.

    >>> wand_spacing(500), wand_spacing("150,350"), wand_spacing([150.0, 350.0])
    ((500.0,), (150.0, 350.0), (150.0, 350.0))
    """
    try:
        if isinstance(wand_mm, str):
            values = tuple(float(v) for v in wand_mm.split(","))
        else:
            values = tuple(float(v) for v in np.atleast_1d(np.asarray(wand_mm, dtype=float)))
    except ValueError:
        values = ()
    fix = ("fix: give the distance between the centres of a two-marker wand's markers in mm (e.g. 500), or a "
           "three-marker wand's two spacings from one end (e.g. 150,350: end, 150 mm to the middle marker, "
           "350 mm to the other end)")
    if len(values) not in (1, 2) or not all(np.isfinite(v) and v > 0 for v in values):
        raise WandCalibrationError(f"{where}: {wand_mm!r} is not a positive length or two; {fix}")
    if len(values) == 2 and abs(values[0] - values[1]) < MIN_SPACING_CONTRAST * sum(values):
        raise WandCalibrationError(
            f"{where}: spacings {values[0]:g} and {values[1]:g} mm are too alike to tell the wand's ends apart "
            f"(they must differ by {MIN_SPACING_CONTRAST:.0%} of the length); fix: move the middle marker off "
            "the centre, e.g. a third of the way along")
    return values


def order_three(centres_px: np.ndarray, spacing_mm: tuple[float, float]) -> np.ndarray | None:
    """Three blobs (3, 2) of a three-marker wand as (first end, middle, last end), or None when they are not
    one: not on a line, or the middle split too evenly to tell the ends apart. The image keeps the markers' order
    along the wand, and nearly their ratio: the first end is the one at ``spacing_mm[0]`` from the middle.

    >>> order_three(np.array([[100.0, 0], [0, 0], [30, 0]]), (150.0, 350.0)).tolist()
    [[0.0, 0.0], [30.0, 0.0], [100.0, 0.0]]
    >>> order_three(np.array([[100.0, 0], [0, 0], [30, 20]]), (150.0, 350.0)) is None    # off the line
    True
    """
    p = np.asarray(centres_px, dtype=float).reshape(3, 2)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    k = 3 - i - j
    length = d[i, j]
    if not length > 0:
        return None
    axis = (p[j] - p[i]) / length
    off = abs(float(axis[0] * (p[k, 1] - p[i, 1]) - axis[1] * (p[k, 0] - p[i, 0])))
    if off > max(COLLINEAR_PX, 0.02 * length):
        return None
    near_i = d[i, k] / length                        # where the middle lies, from end i
    short = min(spacing_mm) / sum(spacing_mm)         # ... and where it should, from the end nearer it
    if abs(min(near_i, 1 - near_i) - short) > abs(0.5 - short) / 2:
        return None                                   # too even (or too far off) to say which end is which
    near_end, far_end = (i, j) if near_i < 0.5 else (j, i)
    first, last = (near_end, far_end) if spacing_mm[0] <= spacing_mm[1] else (far_end, near_end)
    return p[[first, k, last]]


# --- observations ---------------------------------------------------------------------------------------------------

def wand_observations(frame_folder: Any, cameras: Sequence[Camera], options: Any = None,
                      progress: bool = True, spacing_mm: Sequence[float] | None = None) -> WandObservation:
    """The wand's ends in every frame of a `mocap.optical.frames.FrameFolder` (B's `detect_blobs`; ``options``
    its `BlobOptions`, one for all cameras or a list, one per camera — each with its reflection mask); a view
    keeps its two blobs only when it holds exactly two. ``spacing_mm`` of a three-marker wand (two spacings, see
    `wand_spacing`): a view keeps exactly three blobs that `order_three` orders, the ends in order."""
    from tqdm import tqdm

    from mocap.optical.blobs import BlobOptions, detect_blobs

    per_camera = list(options) if isinstance(options, list | tuple) else [options] * len(cameras)
    per_camera = [o if o is not None else BlobOptions() for o in per_camera]
    indices = list(frame_folder.indices)
    spacing = wand_spacing(spacing_mm) if spacing_mm is not None else (1.0,)
    three = len(spacing) == 2

    def ends(index: int) -> np.ndarray:
        found = np.full((len(cameras), 3 if three else 2, 2), np.nan)
        for c, image in enumerate(frame_folder.read(index)):
            centres = detect_blobs(image, per_camera[c]).centres_px
            if three and len(centres) == 3:
                markers = order_three(centres, (spacing[0], spacing[1]))
                if markers is not None:
                    found[c] = markers
            elif not three and len(centres) == 2:
                found[c] = centres
        return found

    out = np.full((len(indices), len(cameras), 3 if three else 2, 2), np.nan)
    # Decoding the PNGs is most of the work, and OpenCV lets go of the GIL for it: a few threads.
    with ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1))) as pool:
        bar = tqdm(total=len(indices), desc="wand frames", unit="frame", disable=not progress, leave=False)
        for k, found in enumerate(pool.map(ends, indices)):
            out[k] = found
            bar.update()
        bar.close()
    if three:
        return WandObservation([c.name for c in cameras], out[:, :, [0, 2]], np.asarray(indices), ordered=True,
                               middle_px=out[:, :, 1], spacing_mm=spacing)
    return WandObservation([c.name for c in cameras], out, np.asarray(indices))


# --- geometry helpers -----------------------------------------------------------------------------------------------

def _normalised(cameras: Sequence[Camera], px: np.ndarray) -> np.ndarray:
    """(frames, cameras, 2, 2) distorted px -> ideal normalised coordinates (NaN kept)."""
    out = np.full(px.shape, np.nan)
    for c, cam in enumerate(cameras):
        flat = px[:, c].reshape(-1, 2)
        ok = np.isfinite(flat).all(axis=1)
        n = np.full(flat.shape, np.nan)
        if ok.any():
            n[ok] = cam.normalised(flat[ok])
        out[:, c] = n.reshape(-1, 2, 2)
    return out


def _triangulate(poses: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """DLT per point on normalised coordinates: ``poses`` (c, 3, 4) [R|t], ``nrm`` (n, c, 2) NaN where unseen;
    NaN for fewer than two views. Algebraic: a start (on the ring at 0.2 px, 0.2 mm from the reprojection
    optimum, against 1 mm of error from the noise); `_refine` finishes it."""
    n, c = nrm.shape[:2]
    seen = np.isfinite(nrm).all(axis=2)
    x = np.where(seen[..., None], nrm, 0.0)
    rows = np.concatenate([x[..., 0:1, None] * poses[None, :, 2:3, :] - poses[None, :, 0:1, :],
                           x[..., 1:2, None] * poses[None, :, 2:3, :] - poses[None, :, 1:2, :]], axis=2)
    rows = rows * seen[:, :, None, None]
    a = rows.reshape(n, 2 * c, 4)
    _, _, vt = np.linalg.svd(a)
    h = vt[:, -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        points = h[:, :3] / h[:, 3:4]
    points[seen.sum(axis=1) < 2] = np.nan
    return np.asarray(points)


def _refine(poses: np.ndarray, nrm: np.ndarray, points: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Gauss-Newton on the DLT's points (n, 3): the least-squares reprojection error in normalised coordinates
    over the views that see each point: three steps from the DLT land within ~0.02 mm of the pixel-space optimum
    (they weigh normalised rather than distorted-pixel error), where the DLT alone was 0.2 mm off."""
    seen = np.isfinite(nrm).all(axis=2)
    x_obs = np.where(seen[..., None], nrm, 0.0)
    w = seen.astype(float)[..., None]
    R, t = poses[:, :, :3], poses[:, :, 3]
    X = np.where(np.isfinite(points), points, 0.0)
    for _ in range(iterations):
        cam = np.einsum("cij,nj->nci", R, X) + t[None]
        z = np.where(np.abs(cam[..., 2]) > 1e-9, cam[..., 2], 1e-9)
        uv = cam[..., :2] / z[..., None]
        r = (uv - x_obs) * w                                              # (n, c, 2)
        J = (R[None, :, :2, :] - uv[..., None] * R[None, :, 2:3, :]) / z[..., None, None] * w[..., None]
        A = np.einsum("ncki,nckj->nij", J, J)
        g = np.einsum("ncki,nck->ni", J, r)
        ok = np.linalg.cond(A) < 1e12
        X[ok] -= np.linalg.solve(A[ok], g[ok][..., None])[..., 0]
    X[~np.isfinite(points).all(axis=1)] = np.nan
    return np.asarray(X)


def _poses(cameras: Sequence[Camera]) -> np.ndarray:
    return np.stack([np.hstack([c.R, c.t[:, None]]) for c in cameras])


def _sampson(E: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """First-order epipolar distance (normalised units) of correspondences a (n, 2) -> b (n, 2) under E."""
    ha = np.column_stack([a, np.ones(len(a))])
    hb = np.column_stack([b, np.ones(len(b))])
    ea = ha @ E.T
    eb = hb @ E
    num = np.einsum("ni,ni->n", hb, ea)
    den = ea[:, 0] ** 2 + ea[:, 1] ** 2 + eb[:, 0] ** 2 + eb[:, 1] ** 2
    return np.asarray(np.abs(num) / np.sqrt(np.maximum(den, 1e-300)))


def _essential(Ri: np.ndarray, ti: np.ndarray, Rj: np.ndarray, tj: np.ndarray) -> np.ndarray:
    R = Rj @ Ri.T
    t = tj - R @ ti
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    return np.asarray(tx @ R)


def _relative_pose(a: np.ndarray, b: np.ndarray, wand_mm: float, threshold: float
                   ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """Camera j's pose relative to camera i (x_j = R x_i + t, t in mm) from the wand's ends in shared frames
    (a, b: (frames, 2, 2) normalised), and the number of frames that agree; None if no geometry is found.

    Both pairings of each frame's ends go to RANSAC, so half the correspondences are wrong by design. The wand
    tells a wrong essential matrix from the right one: with the right one every frame's triangulated wand has the
    same length. Each candidate RANSAC returns is judged by the spread of the lengths, the best kept if they agree
    within a few percent. (A wand that kept one direction while a camera saw it is ambiguous even so: its ends
    swapped in one view look like another rigid geometry. The spanning tree prefers the pairs that saw more, and
    the resection after it repairs a poor start; `wand_motion` turns the wand, as an operator should.)"""
    p1 = np.concatenate([a[:, 0], a[:, 1], a[:, 0], a[:, 1]])
    p2 = np.concatenate([b[:, 0], b[:, 1], b[:, 1], b[:, 0]])     # both pairings: RANSAC sorts them out
    best: tuple[float, np.ndarray, np.ndarray, int] | None = None
    E_all, _ = cv2.findEssentialMat(p1, p2, np.eye(3), method=cv2.RANSAC, prob=0.9999, threshold=threshold,
                                    maxIters=5000)
    if E_all is None or E_all.shape[0] < 3:
        return None
    for k in range(E_all.shape[0] // 3):
        found = _pose_from_essential(E_all[3 * k:3 * k + 3], a, b, threshold)
        if found is not None and (best is None or found[0] < best[0]):
            best = found
    if best is None or best[0] > LENGTH_SPREAD_OK:
        return None
    spread, R, t_unit, agree = best
    return R, t_unit * wand_mm, agree


def _pose_from_essential(E: np.ndarray, a: np.ndarray, b: np.ndarray, threshold: float
                         ) -> tuple[float, np.ndarray, np.ndarray, int] | None:
    """(the lengths' relative spread, R, t scaled to a unit wand, frames agreeing) for one essential matrix."""
    straight = _sampson(E, a[:, 0], b[:, 0]) + _sampson(E, a[:, 1], b[:, 1])
    crossed = _sampson(E, a[:, 0], b[:, 1]) + _sampson(E, a[:, 1], b[:, 0])
    b_ordered = np.where((crossed < straight)[:, None, None], b[:, ::-1], b)
    good = np.minimum(straight, crossed) < 4 * threshold
    if good.sum() < 8:
        return None
    q1 = a[good].reshape(-1, 2)
    q2 = b_ordered[good].reshape(-1, 2)
    _, R, t, _ = cv2.recoverPose(E, q1, q2, np.eye(3))
    h = cv2.triangulatePoints(np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([R, t]), q1.T, q2.T)
    points = (h[:3] / h[3]).T.reshape(-1, 2, 3)
    in_j = points @ R.T + t.ravel()
    depth_ok = (points[..., 2] > 0).all(axis=1) & (in_j[..., 2] > 0).all(axis=1)
    lengths = np.linalg.norm(points[:, 0] - points[:, 1], axis=1)[depth_ok]
    if len(lengths) < 8:
        return None
    median = float(np.median(lengths))
    spread = float(np.median(np.abs(lengths - median))) / median
    agree = int((np.abs(lengths - median) < 3 * max(spread, 1e-3) * median).sum())
    return spread, np.asarray(R), np.asarray(t).ravel() / median, agree


def _order_ends(poses: np.ndarray, nrm: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
    """(frames, cameras, 2, 2) with each view's ends in one consistent order per frame.

    With ``points`` (frames, 2, 3) the order is the one nearer their reprojections; without, each view follows
    the frame's first camera by epipolar distance."""
    out = nrm.copy()
    seen = np.isfinite(nrm).all(axis=(2, 3))
    frames, n_cam = seen.shape
    if points is not None:
        for c in range(n_cam):
            cam = poses[c]
            x = points @ cam[:, :3].T + cam[:, 3]
            with np.errstate(invalid="ignore", divide="ignore"):
                proj = x[..., :2] / x[..., 2:3]
            straight = np.linalg.norm(nrm[:, c] - proj, axis=2).sum(axis=1)
            crossed = np.linalg.norm(nrm[:, c, ::-1] - proj, axis=2).sum(axis=1)
            swap = seen[:, c] & (crossed < straight)
            out[swap, c] = nrm[swap, c, ::-1]
        return out
    base = np.argmax(seen, axis=1)
    for b in range(n_cam):
        rows = base == b
        for c in range(n_cam):
            if c == b:
                continue
            sel = rows & seen[:, c]
            if not sel.any():
                continue
            E = _essential(poses[b, :, :3], poses[b, :, 3], poses[c, :, :3], poses[c, :, 3])
            a, o = nrm[sel, b], nrm[sel, c]
            straight = _sampson(E, a[:, 0], o[:, 0]) + _sampson(E, a[:, 1], o[:, 1])
            crossed = _sampson(E, a[:, 0], o[:, 1]) + _sampson(E, a[:, 1], o[:, 0])
            idx = np.flatnonzero(sel)[crossed < straight]
            out[idx, c] = nrm[idx, c, ::-1]
    return out


def _resect(poses: np.ndarray, reference: int, ordered: np.ndarray, points: np.ndarray, wand_mm: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Every camera but the reference re-posed by PnP against the points; all rescaled to the wand's length."""
    lengths = np.linalg.norm(points[:, 0] - points[:, 1], axis=1)
    scale = wand_mm / float(np.nanmedian(lengths))
    poses = poses.copy()
    poses[:, :, 3] *= scale
    points = points * scale
    for c in range(len(poses)):
        if c == reference:
            continue
        obs = ordered[:, c].reshape(-1, 2)
        world = points.reshape(-1, 3)
        ok = np.isfinite(obs).all(axis=1) & np.isfinite(world).all(axis=1)
        if ok.sum() < 6:
            continue
        rvec, _ = cv2.Rodrigues(poses[c, :, :3])
        found, rvec, tvec = cv2.solvePnP(world[ok], obs[ok], np.eye(3), None, rvec.copy(),
                                         poses[c, :, 3].reshape(3, 1).copy(), useExtrinsicGuess=True,
                                         flags=cv2.SOLVEPNP_ITERATIVE)
        if found:
            poses[c, :, :3] = cv2.Rodrigues(rvec)[0]
            poses[c, :, 3] = tvec.ravel()
    return poses, points


def _start_poses(nrm: np.ndarray, seen: np.ndarray, names: Sequence[str], wand_mm: float, threshold: float,
                 min_shared: int) -> tuple[np.ndarray, int]:
    """(cameras, 3, 4) poses in the reference camera's frame, chained along the best pairs; the reference."""
    n_cam = seen.shape[1]
    graph = nx.Graph()
    graph.add_nodes_from(range(n_cam))
    relative: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    rng = np.random.default_rng(0)
    for i, j in itertools.combinations(range(n_cam), 2):
        shared = np.flatnonzero(seen[:, i] & seen[:, j])
        if len(shared) < min_shared:
            continue
        if len(shared) > 600:      # RANSAC needs no more, and the cost grows with them
            shared = np.sort(rng.choice(shared, 600, replace=False))
        found = _relative_pose(nrm[shared, i], nrm[shared, j], wand_mm, threshold)
        if found is None or found[2] < min_shared:
            continue
        R, t, agree = found
        relative[(i, j)] = (R, t)
        relative[(j, i)] = (R.T, -R.T @ t)
        graph.add_edge(i, j, weight=agree)
    reference = max(range(n_cam), key=lambda c: (sum(d["weight"] for *_, d in graph.edges(c, data=True)), -c))
    reachable = nx.node_connected_component(graph, reference)
    alone = [names[c] for c in range(n_cam) if c not in reachable]
    if alone:
        raise WandCalibrationError(
            f"{', '.join(alone)}: shares too few wand frames with the other cameras (needs {min_shared} frames in "
            f"which it and another camera both see both ends, with consistent geometry); fix: wave the wand "
            f"through the part of the volume {'these cameras see' if len(alone) > 1 else 'this camera sees'} "
            "together with their neighbours, or check the camera's aim and threshold")
    tree = nx.maximum_spanning_tree(graph)
    poses = np.zeros((n_cam, 3, 4))
    poses[reference, :, :3] = np.eye(3)
    for parent, child in nx.bfs_edges(tree, reference):
        R, t = relative[(parent, child)]
        Rp, tp = poses[parent, :, :3], poses[parent, :, 3]
        poses[child, :, :3] = R @ Rp
        poses[child, :, 3] = R @ tp + t
    return poses, reference


# --- the calibration ------------------------------------------------------------------------------------------------

def calibrate_wand(observations: WandObservation, intrinsics: Sequence[Camera], wand_mm: float,
                   solve_intrinsics: bool = False, floor: LFrame | StandingSubject | None = None,
                   max_frames: int = MAX_FRAMES, min_frames: int = MIN_FRAMES,
                   intrinsics_solved: tuple[str, ...] = WAND_INTRINSICS,
                   intrinsics_prior_sd: dict[str, float] | None = None) -> WandCalibration:
    """Cameras (poses, and intrinsics if ``solve_intrinsics``) from wand observations; ``intrinsics`` give K and
    dist (the starting values when solving them) and are matched to the observations by name."""
    started = time.perf_counter()
    _check_wand_mm(wand_mm)
    by_name = {c.name: c for c in intrinsics}
    missing = [n for n in observations.camera_names if n not in by_name]
    if missing:
        raise WandCalibrationError(f"{', '.join(missing)}: not in the intrinsics; fix: give every camera of the "
                                   "wand frames an entry (K, dist) in the camera file")
    cams = [by_name[n] for n in observations.camera_names]
    names = observations.camera_names
    if observations.spacing_mm is not None and abs(sum(observations.spacing_mm) - wand_mm) > 1e-6 * wand_mm:
        raise WandCalibrationError(f"wand_mm: {wand_mm:g} mm, but the observations' wand has spacings "
                                   f"{observations.spacing_mm}; fix: give the spacings' sum as wand_mm")
    # A three-marker wand's ends come in order: nothing to pair.
    order = _keep_order if observations.ordered else _order_ends
    seen = observations.seen
    counts = seen.sum(axis=0)
    few = [f"{n} ({k})" for n, k in zip(names, counts, strict=True) if k < min_frames]
    if few:
        raise WandCalibrationError(
            f"{', '.join(few)}: sees both wand ends in too few frames (needs {min_frames}); fix: wave the wand "
            "through that camera's view, both markers visible, and check that its images show exactly two blobs "
            "(reflections: remove them or give frames of the empty room to mask them; the threshold low enough "
            "for both markers)")
    usable = _decimate(seen, max_frames, 3 * min_frames)
    px = observations.centres_px[usable]
    seen = seen[usable]
    nrm = _normalised(cams, px)
    focal = float(np.mean([c.K[0, 0] for c in cams]))
    poses, reference = _start_poses(nrm, seen, names, wand_mm, RANSAC_PX / focal, min_frames)

    ordered = order(poses, nrm)
    points = _triangulate(poses, ordered.transpose(0, 2, 1, 3).reshape(-1, len(cams), 2)).reshape(-1, 2, 3)
    # Resection and intersection by turns: each camera's pose from the points (PnP), the points from the poses,
    # the ends' pairing from the points (a wand along an epipolar line of the frame's first camera was paired by
    # luck), the scale from the wand. Cheap, and it leaves the adjustment a fraction of a pixel to do.
    for _ in range(START_ROUNDS):
        ordered = order(poses, nrm, points)
        points = _triangulate(poses, ordered.transpose(0, 2, 1, 3).reshape(-1, len(cams), 2)).reshape(-1, 2, 3)
        poses, points = _resect(poses, reference, ordered, points, wand_mm)
    ordered = order(poses, nrm, points)
    points = _triangulate(poses, ordered.transpose(0, 2, 1, 3).reshape(-1, len(cams), 2)).reshape(-1, 2, 3)
    problem = _problem(cams, poses, reference, px, _swaps(nrm, ordered), seen, points, wand_mm)
    problem = bundle_adjust(problem, solve_intrinsics=False, max_nfev=50, f_scale_px=START_SCALE_PX,
                            tolerance=1e-6, step_tolerance=1e-8)
    if solve_intrinsics:
        problem = bundle_adjust(problem, solve_intrinsics=True, max_nfev=50, intrinsics=intrinsics_solved,
                                prior_sd=intrinsics_prior_sd)
    # The pairing of ends again, from the solution; then without what still does not fit.
    solved_cams = _cameras_from(cams, problem)
    nrm = _normalised(solved_cams, px)
    ordered = order(_poses(solved_cams), nrm, problem.points_mm.reshape(-1, 2, 3))
    problem = _problem(solved_cams, _poses(solved_cams), reference, px, _swaps(nrm, ordered), seen,
                       problem.points_mm.reshape(-1, 2, 3), wand_mm)
    residual = np.linalg.norm(problem.residuals_px(), axis=1)
    keep = residual < GATE_PX
    # A frame left with one camera (the rest gated out) says nothing: out, with its length.
    frame = problem.pt // 2
    views = np.zeros(len(seen), dtype=int)
    np.add.at(views, frame[keep & (problem.pt % 2 == 0)], 1)
    keep &= views[frame] >= 2
    problem = replace(problem, cam=problem.cam[keep], pt=problem.pt[keep], px=problem.px[keep],
                      pairs=problem.pairs[views >= 2], lengths_mm=problem.lengths_mm[views >= 2])
    if observations.middle_px is not None and observations.spacing_mm is not None:
        problem = _with_middle(problem, observations.middle_px[usable], seen & (views >= 2)[:, None],
                               observations.spacing_mm)
    problem = bundle_adjust(problem, solve_intrinsics=solve_intrinsics, tolerance=FINAL_TOLERANCE,
                            intrinsics=intrinsics_solved, prior_sd=intrinsics_prior_sd)
    solved_cams = _cameras_from(cams, problem)

    residual = np.linalg.norm(problem.residuals_px(), axis=1)
    reprojection = {n: float(residual[problem.cam == c].mean()) if (problem.cam == c).any() else float("nan")
                    for c, n in enumerate(names)}
    used = {n: int((problem.cam == c).sum()) for c, n in enumerate(names)}
    lengths = wand_lengths_mm(solved_cams, WandObservation(list(names), px))
    lengths = lengths[np.isfinite(lengths)]

    world_cams, floor_fit = set_world(solved_cams, floor)
    return WandCalibration(
        cameras=world_cams, reprojection_px=reprojection,
        wand_length_sd_mm=float(np.std(lengths)), wand_length_mean_mm=float(np.mean(lengths)),
        frames_used=int(len(np.unique(problem.pt[problem.pt < 2 * len(seen)] // 2))), observations_used=used,
        frames_seen=observations.counts(), rms_px=problem.rms_px,
        seconds=time.perf_counter() - started,
        world="l_frame" if isinstance(floor, LFrame) else "standing_subject" if floor is not None else "cameras_up",
        floor_fit_mm=floor_fit, solve_intrinsics=solve_intrinsics)


def _keep_order(poses: np.ndarray, nrm: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
    """`_order_ends` for ends that come in order (a three-marker wand's): as they are."""
    return nrm


def _with_middle(problem: BundleProblem, middle_px: np.ndarray, seen: np.ndarray, spacing_mm: tuple[float, ...]
                 ) -> BundleProblem:
    """A three-marker wand's middle marker added to the problem: per frame a point (after the ends' 2 F),
    starting on the line of its ends at the first spacing, its views within `GATE_PX` of that start, and its
    distances to both ends as lengths."""
    frames = seen.shape[0]
    ends = problem.points_mm[:2 * frames].reshape(frames, 2, 3)
    share = spacing_mm[0] / sum(spacing_mm)
    middle = ends[:, 0] + share * (ends[:, 1] - ends[:, 0])
    f_idx, c_idx = np.nonzero(seen & np.isfinite(middle_px).all(axis=2))
    if not len(f_idx):
        return problem
    trial = replace(problem, cam=c_idx, pt=2 * frames + f_idx, px=middle_px[f_idx, c_idx],
                    points_mm=np.concatenate([problem.points_mm, middle]))
    near = np.linalg.norm(trial.residuals_px(), axis=1) < GATE_PX
    f_idx, c_idx = f_idx[near], c_idx[near]
    used = np.unique(f_idx)
    pairs = np.concatenate([np.stack([2 * used, 2 * frames + used], axis=1),
                            np.stack([2 * frames + used, 2 * used + 1], axis=1)])
    lengths = np.concatenate([np.full(len(used), spacing_mm[0]), np.full(len(used), spacing_mm[1])])
    return replace(problem, points_mm=np.concatenate([problem.points_mm, middle]),
                   cam=np.concatenate([problem.cam, c_idx]), pt=np.concatenate([problem.pt, 2 * frames + f_idx]),
                   px=np.concatenate([problem.px, middle_px[f_idx, c_idx]]),
                   pairs=np.concatenate([problem.pairs, pairs]), lengths_mm=np.concatenate([problem.lengths_mm,
                                                                                            lengths]))


def _decimate(seen: np.ndarray, max_frames: int, per_camera: int) -> np.ndarray:
    """Indices of at most about ``max_frames`` frames seen by two or more cameras, evenly spread, plus frames of any
    camera that would be left with fewer than ``per_camera`` (a camera at the edge of the rig sees the wand
    rarely, and an even spread would thin it out below what its pose needs)."""
    usable = np.flatnonzero(seen.sum(axis=1) >= 2)
    if len(usable) <= max_frames:
        return usable
    chosen = set(usable[np.linspace(0, len(usable) - 1, max_frames).round().astype(int)].tolist())
    for c in range(seen.shape[1]):
        own = usable[seen[usable, c]]
        want = min(len(own), per_camera)
        if sum(1 for f in own if f in chosen) < want:
            chosen.update(own[np.linspace(0, len(own) - 1, want).round().astype(int)].tolist())
    return np.array(sorted(chosen), dtype=int)


def _check_wand_mm(wand_mm: float) -> None:
    if not np.isfinite(wand_mm) or wand_mm <= 0:
        raise WandCalibrationError(f"wand_mm: {wand_mm!r} is not a positive length; fix: give the distance between "
                                   "the centres of the wand's two markers in mm (e.g. --wand-mm 500)")


def _swaps(nrm: np.ndarray, ordered: np.ndarray) -> np.ndarray:
    """(frames, cameras) bool: the view's ends were swapped to put them in the frame's order."""
    with np.errstate(invalid="ignore"):
        return np.asarray((np.abs(nrm - ordered) > 0).any(axis=(2, 3)))


def _problem(cams: Sequence[Camera], poses: np.ndarray, reference: int, px: np.ndarray, swap: np.ndarray,
             seen: np.ndarray, points: np.ndarray, wand_mm: float) -> BundleProblem:
    frames, n_cam = seen.shape
    obs_px = np.where(swap[..., None, None], px[:, :, ::-1], px)
    f_idx, c_idx = np.nonzero(seen)
    cam = np.repeat(c_idx, 2)
    pt = (2 * f_idx[:, None] + np.arange(2)).ravel()
    good = np.isfinite(points).all(axis=(1, 2))
    start = np.where(np.isfinite(points), points, 0.0).reshape(-1, 3)
    # Points that could not be triangulated start in front of the reference camera, a wand's length apart.
    start[np.repeat(~good, 2)] = np.tile([[0.0, 0.0, 3000.0], [wand_mm, 0.0, 3000.0]], (int((~good).sum()), 1))
    pairs = np.stack([np.arange(frames) * 2, np.arange(frames) * 2 + 1], axis=1)
    return BundleProblem(
        K=np.stack([c.K for c in cams]), dist=np.stack([c.dist[:5] for c in cams]),
        rotvec=Rotation.from_matrix(poses[:, :, :3]).as_rotvec(), t_mm=poses[:, :, 3].copy(),
        points_mm=start, cam=cam, pt=pt, px=obs_px[f_idx, c_idx].reshape(-1, 2), pairs=pairs,
        lengths_mm=np.full(frames, wand_mm), reference=reference)


def _cameras_from(cams: Sequence[Camera], problem: BundleProblem) -> list[Camera]:
    out = []
    for c, cam in enumerate(cams):
        dist = cam.dist.copy()
        dist[:5] = problem.dist[c]
        out.append(replace(cam, K=problem.K[c].copy(), dist=dist,
                           R=Rotation.from_rotvec(problem.rotvec[c]).as_matrix(), t=problem.t_mm[c].copy()))
    return out


def _moved(cam: Camera, world: tuple[np.ndarray, np.ndarray]) -> Camera:
    """The camera with the world moved: X_new = Rw X_old + tw."""
    Rw, tw = world
    R = cam.R @ Rw.T
    return replace(cam, R=R, t=cam.t - R @ tw)


def wand_lengths_mm(cameras: Sequence[Camera], observations: WandObservation) -> np.ndarray:
    """(frames,) the wand's length triangulated freely (DLT over every camera that saw both ends), NaN when
    fewer than two did."""
    nrm = _normalised(cameras, observations.centres_px)
    poses = _poses(cameras)
    if observations.ordered:
        flat = nrm.transpose(0, 2, 1, 3).reshape(-1, len(cameras), 2)
        points = _refine(poses, flat, _triangulate(poses, flat)).reshape(-1, 2, 3)
    elif len(cameras) <= MAX_PAIRING_CAMERAS:
        points = _best_pairing(poses, nrm)
    else:
        ordered = _order_ends(poses, nrm)
        points = _triangulate(poses, ordered.transpose(0, 2, 1, 3).reshape(-1, len(cameras), 2)).reshape(-1, 2, 3)
        ordered = _order_ends(poses, nrm, points)      # the epipolar start can mispair a wand along an epipolar line
        flat = ordered.transpose(0, 2, 1, 3).reshape(-1, len(cameras), 2)
        points = _refine(poses, flat, _triangulate(poses, flat)).reshape(-1, 2, 3)
    return np.asarray(np.linalg.norm(points[:, 0] - points[:, 1], axis=1))


MAX_PAIRING_CAMERAS = 8      # up to this many cameras every pairing of a frame's ends is tried (2^(c-1) of them)


def _best_pairing(poses: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """(frames, 2, 3) the wand's ends triangulated with, per frame, the pairing of its views' ends that reprojects
    best of all 2^(c-1) (the first camera's order fixed: swapping every view at once is the same pairing).
    Epipolar pairing from one camera, then by the points' reprojection, can settle on a wrong pairing when the
    wand lies along an epipolar line: seed 9 of the tuning set had two such frames 22 and 28 mm short, which
    took the free length's SD from 0.9 to 2.2 mm with the TRUE cameras."""
    frames, n_cam = nrm.shape[:2]
    seen = np.isfinite(nrm).all(axis=(2, 3))
    best_error = np.full(frames, np.inf)
    best = np.full((frames, 2, 3), np.nan)
    for pattern in itertools.product((False, True), repeat=n_cam - 1):
        swap = np.array((False, *pattern))
        trial = np.where(swap[None, :, None, None], nrm[:, :, ::-1], nrm)
        flat = trial.transpose(0, 2, 1, 3).reshape(-1, n_cam, 2)
        points = _refine(poses, flat, _triangulate(poses, flat)).reshape(frames, 2, 3)
        x = np.einsum("cij,fej->feci", poses[:, :, :3], points) + poses[None, None, :, :, 3]
        with np.errstate(invalid="ignore", divide="ignore"):
            proj = x[..., :2] / x[..., 2:3]                                  # (frames, 2 ends, cameras, 2)
        residual = np.linalg.norm(proj - trial.transpose(0, 2, 1, 3), axis=3)     # (frames, 2, cameras)
        error = np.where(seen[:, None, :], residual, 0.0).sum(axis=(1, 2))
        error = np.where(np.isfinite(points).all(axis=(1, 2)) & np.isfinite(error), error, np.inf)
        better = error < best_error
        best_error[better] = error[better]
        best[better] = points[better]
    return best


# --- the world frame ------------------------------------------------------------------------------------------------

def set_world(cameras: Sequence[Camera], floor: LFrame | StandingSubject | None = None
              ) -> tuple[list[Camera], float | None]:
    """The cameras moved into the world that ``floor`` defines (z up, the floor at z = 0; see `LFrame`,
    `StandingSubject`; None: z square to the image rows of cameras mounted level, the origin where their optical
    axes meet), and for an
    L-frame the RMS (mm) of its markers' fit. Use it to re-level a calibrated rig without waving the wand again."""
    world, fit = _world_frame(cameras, floor)
    return [_moved(c, world) for c in cameras], fit


def _world_frame(cams: Sequence[Camera], floor: LFrame | StandingSubject | None
                 ) -> tuple[tuple[np.ndarray, np.ndarray], float | None]:
    if isinstance(floor, LFrame):
        return _world_from_l_frame(cams, floor)
    up = _cameras_up(cams)
    if isinstance(floor, StandingSubject):
        clouds = [triangulate_unlabelled(cams, frame) for frame in floor.centres_px]
        cloud = np.concatenate([c for c in clouds if len(c)]) if any(len(c) for c in clouds) else np.zeros((0, 3))
        if len(cloud) < 10:
            raise WandCalibrationError(f"floor: the standing subject gave {len(cloud)} markers seen by two cameras "
                                       "(needs 10); fix: give frames of the subject standing in the volume")
        vertical = up
        heights = cloud @ vertical
        floor_height = float(np.percentile(heights, 2)) - floor.lowest_marker_mm
        centre = cloud.mean(axis=0)
        origin = centre - (centre @ vertical - floor_height) * vertical
        return _frame(vertical, cams[0].R[2], origin), None
    return _frame(up, cams[0].R[2], _axes_meet(cams)), None


def _cameras_up(cams: Sequence[Camera]) -> np.ndarray:
    """The vertical in the solution's frame, from how cameras are mounted: level (no roll), so every camera's
    image rows (its x axis) are horizontal and the vertical is the direction square to them all, whatever each
    camera's tilt; the sign from the cameras' image-up (−v), and that mean alone when the rows are all parallel
    (cameras side by side on one wall)."""
    mean_up = -np.mean([c.R[1] for c in cams], axis=0)
    mean_up /= np.linalg.norm(mean_up)
    rows = np.stack([c.R[0] for c in cams])
    _, sv, vt = np.linalg.svd(rows)
    if len(cams) < 2 or sv[1] < 0.2 * sv[0]:
        return np.asarray(mean_up)
    up = vt[-1]
    return np.asarray(up if up @ mean_up > 0 else -up)


def _axes_meet(cams: Sequence[Camera]) -> np.ndarray:
    """The point nearest every optical axis (least squares): the middle of the volume the cameras watch."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for c in cams:
        d = c.R[2]
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ c.centre_mm
    return np.asarray(np.linalg.lstsq(a, b, rcond=None)[0])


def _frame(up: np.ndarray, forward: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Rw, tw) of a world with z along ``up``, x along ``forward`` laid flat, its origin at ``origin``."""
    z = up / np.linalg.norm(up)
    x = forward - (forward @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    Rw = np.stack([x, y, z])
    return Rw, -Rw @ origin


def _world_from_l_frame(cams: Sequence[Camera], floor: LFrame) -> tuple[tuple[np.ndarray, np.ndarray], float]:
    model = np.asarray(floor.model_mm, dtype=float)
    model_d = np.linalg.norm(model[:, None] - model[None], axis=2)
    matched = []
    found_counts = []
    for frame in floor.frames():
        found = triangulate_unlabelled(cams, frame)
        found_counts.append(len(found))
        if len(found) < len(model):
            continue
        best: tuple[float, tuple[int, ...]] = (np.inf, ())
        for choice in itertools.permutations(range(len(found)), len(model)):
            p = found[list(choice)]
            err = float(np.abs(np.linalg.norm(p[:, None] - p[None], axis=2) - model_d).max())
            if err < best[0]:
                best = (err, choice)
        if best[0] < L_FRAME_TOLERANCE_MM:
            matched.append(found[list(best[1])])
    if not matched:
        raise WandCalibrationError(
            f"floor: the L-frame's {len(model)} markers were not found (points seen by two cameras per frame: "
            f"{', '.join(map(str, found_counts[:5]))}{' ...' if len(found_counts) > 5 else ''}, none matching its "
            f"distances within {L_FRAME_TOLERANCE_MM:g} mm); fix: give frames in which at least two cameras see every "
            "L-frame marker and nothing else bright, and the L-frame's true marker positions")
    seen = np.mean(matched, axis=0)             # a still L-frame: the frames' noise averages out
    R, t = align(model[None], seen[None])            # seen = R model + t
    fit = float(np.sqrt(np.mean(np.sum((seen - (model @ R[0].T + t[0])) ** 2, axis=1))))
    return (R[0].T, -R[0].T @ t[0]), fit


def triangulate_unlabelled(cams: Sequence[Camera], centres_px: Sequence[np.ndarray], gate_px: float = 2.0
                           ) -> np.ndarray:
    """Points (n, 3) mm from unlabelled blobs per camera: pairs matched by epipolar distance, each candidate
    confirmed in the other views, the best used first, each blob at most once. For still scenes with few markers
    (an L-frame, a standing subject); `mocap.optical.reconstruct` is the fast one for tracking."""
    poses = _poses(cams)
    nrm = [c.normalised(np.asarray(b, dtype=float).reshape(-1, 2)) if len(b) else np.zeros((0, 2))
           for c, b in zip(cams, centres_px, strict=True)]
    focal = np.array([c.K[0, 0] for c in cams])
    candidates: list[tuple[int, float, np.ndarray, list[tuple[int, int]]]] = []
    for i, j in itertools.combinations(range(len(cams)), 2):
        if not len(nrm[i]) or not len(nrm[j]):
            continue
        E = _essential(poses[i, :, :3], poses[i, :, 3], poses[j, :, :3], poses[j, :, 3])
        a = np.repeat(nrm[i], len(nrm[j]), axis=0)
        b = np.tile(nrm[j], (len(nrm[i]), 1))
        close = _sampson(E, a, b) * focal[[i, j]].mean() < gate_px
        for k in np.flatnonzero(close):
            ia, jb = divmod(int(k), len(nrm[j]))
            views = {i: ia, j: jb}
            point = _triangulate_views(poses, nrm, views)
            for c in range(len(cams)):
                if c in views or not len(nrm[c]):
                    continue
                x = poses[c, :, :3] @ point + poses[c, :, 3]
                if x[2] <= 0:
                    continue
                d = np.linalg.norm(nrm[c] - x[:2] / x[2], axis=1) * focal[c]
                if d.min() < gate_px:
                    views[c] = int(d.argmin())
            point = _triangulate_views(poses, nrm, views)
            error = np.mean([np.linalg.norm(nrm[c][b] - _pinhole(poses[c], point)) * focal[c]
                             for c, b in views.items()])
            if error < gate_px:
                candidates.append((len(views), float(error), point, sorted(views.items())))
    candidates.sort(key=lambda item: (-item[0], item[1]))
    used: set[tuple[int, int]] = set()
    points = []
    for _, _, point, views_list in candidates:
        if any(v in used for v in views_list):
            continue
        used.update(views_list)
        points.append(point)
    return np.asarray(points).reshape(-1, 3)


def _pinhole(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    x = pose[:, :3] @ point + pose[:, 3]
    return np.asarray(x[:2] / x[2])


def _triangulate_views(poses: np.ndarray, nrm: Sequence[np.ndarray], views: dict[int, int]) -> np.ndarray:
    obs = np.full((1, len(poses), 2), np.nan)
    for c, b in views.items():
        obs[0, c] = nrm[c][b]
    return _refine(poses, obs, _triangulate(poses, obs))[0]


# --- after calibration ----------------------------------------------------------------------------------------------

@dataclass
class MarkerObservation:
    """Markers matched across cameras: ``centres_px`` (points, cameras, 2) DISTORTED px, NaN where a camera did
    not see the point — e.g. from tracking (`marker_observations`), to check the cameras during a session."""
    camera_names: list[str]
    centres_px: np.ndarray

    def __post_init__(self) -> None:
        self.centres_px = np.asarray(self.centres_px, dtype=float)
        if self.centres_px.ndim != 3 or self.centres_px.shape[1:] != (len(self.camera_names), 2):
            raise WandCalibrationError(
                f"centres_px: shape {self.centres_px.shape}, expected (points, {len(self.camera_names)}, 2); "
                "fix: give per point and camera the blob's pixel coordinates (NaN when not seen)")


def marker_observations(cameras: Sequence[Camera], frames: Sequence[Sequence[np.ndarray]],
                        reconstructions: Sequence[Any], search_px: float = 25.0) -> MarkerObservation:
    """Blobs matched across cameras from tracking: per frame the cameras' blobs (n_i, 2) and the frame's
    `mocap.optical.reconstruct.Reconstruction`. A camera the reconstruction left out of a point (a bumped camera's
    blobs fail its reprojection gate) gets the blob nearest the point's projection, if within ``search_px`` and
    twice as near as the next: the error it shows is what names a bumped camera."""
    rows = []
    for blobs_per_camera, rec in zip(frames, reconstructions, strict=True):
        index = np.asarray(rec.blob_index)
        points = np.asarray(rec.points_mm, dtype=float).reshape(-1, 3)
        out = np.full((len(points), len(cameras), 2), np.nan)
        for c, cam in enumerate(cameras):
            blobs_c = np.asarray(blobs_per_camera[c], dtype=float).reshape(-1, 2)
            used = index[:, c] >= 0
            out[used, c] = blobs_c[index[used, c]]
            missing = np.flatnonzero(~used)
            if len(missing) and len(blobs_c):
                d = np.linalg.norm(cam.project(points[missing])[:, None] - blobs_c[None], axis=2)
                d = np.where(np.isfinite(d), d, np.inf)
                order = np.sort(d, axis=1)
                nearest = d.argmin(axis=1)
                second = order[:, 1] if len(blobs_c) > 1 else np.full(len(missing), np.inf)
                take = (order[:, 0] < search_px) & (second > 2 * order[:, 0])
                out[missing[take], c] = blobs_c[nearest[take]]
        rows.append(out)
    data = np.concatenate(rows) if rows else np.zeros((0, len(cameras), 2))
    return MarkerObservation([c.name for c in cameras], data)


def camera_errors_px(cameras: Sequence[Camera], observations: WandObservation | MarkerObservation,
                     exclude: Sequence[str] = ()) -> dict[str, float]:
    """Per camera the median distance (px) between what it saw (wand ends, or markers) and their triangulation
    from the OTHER cameras (leaving ``exclude`` out as well): a camera that moved disagrees with the rest however
    its pose pulls. The median: a wand lying along the epipolar line of the only two other cameras cannot be
    paired end to end, and those few frames say nothing about the camera."""
    names = observations.camera_names
    by_name = {c.name: c for c in cameras}
    cams = [by_name[n] for n in names]
    poses = _poses(cams)
    out: dict[str, float] = {}
    if isinstance(observations, MarkerObservation):
        seen = observations.centres_px
        nrm_points = np.full(seen.shape, np.nan)
        for c, cam in enumerate(cams):
            ok = np.isfinite(seen[:, c]).all(axis=1)
            if ok.any():
                nrm_points[ok, c] = cam.normalised(seen[ok, c])
        for c, name in enumerate(names):
            if name in exclude:
                continue
            sub = nrm_points.copy()
            sub[:, [k for k, n in enumerate(names) if k == c or n in exclude]] = np.nan
            points = _refine(poses, sub, _triangulate(poses, sub))
            ok = np.isfinite(points).all(axis=1) & np.isfinite(seen[:, c]).all(axis=1)
            out[name] = float(np.median(np.linalg.norm(cams[c].project(points[ok]) - seen[ok, c], axis=1))) \
                if ok.any() else float("nan")
        return out
    nrm = _normalised(cams, observations.centres_px)
    for c, name in enumerate(names):
        if name in exclude:
            continue
        others = [k for k, n in enumerate(names) if k != c and n not in exclude]
        sub = nrm.copy()
        sub[:, [k for k in range(len(names)) if k not in others]] = np.nan
        ordered = _order_ends(poses, sub)
        points = _triangulate(poses, ordered.transpose(0, 2, 1, 3).reshape(-1, len(cams), 2)).reshape(-1, 2, 3)
        ordered = _order_ends(poses, sub, points)
        flat = ordered.transpose(0, 2, 1, 3).reshape(-1, len(cams), 2)
        points = _refine(poses, flat, _triangulate(poses, flat)).reshape(-1, 2, 3)
        ok = np.isfinite(points).all(axis=(1, 2)) & observations.seen[:, c]
        if not ok.any():
            out[name] = float("nan")
            continue
        proj = np.stack([cams[c].project(points[ok, e]) for e in range(2)], axis=1)
        seen_px = observations.centres_px[ok, c]
        straight = np.linalg.norm(seen_px - proj, axis=2).mean(axis=1)
        crossed = np.linalg.norm(seen_px[:, ::-1] - proj, axis=2).mean(axis=1)
        out[name] = float(np.nanmedian(np.minimum(straight, crossed)))
    return out


def bumped_cameras(cameras: Sequence[Camera], observations: WandObservation | MarkerObservation,
                   factor: float = 3.0, baseline_px: dict[str, float] | float | None = None,
                   min_px: float = 0.5) -> list[str]:
    """Names of cameras whose reprojection error against the others rose above ``factor`` × their calibration's
    (``baseline_px``: the report's ``reprojection_px`` — a camera file's ``calibration:`` key keeps it — or one
    figure; default 0.3 px), and above ``min_px``.
    ``observations``: a wand waved again, or markers from tracking (`marker_observations`).

    One at a time: a moved camera drags the others' triangulations, so the suspect is the camera without which
    the rest agree best; it is named if its own error (against that agreeing rest) is too high, then left out,
    and the rest are judged again."""
    names = observations.camera_names
    if baseline_px is None:
        baseline_px = 0.3
    base = baseline_px if isinstance(baseline_px, dict) else dict.fromkeys(names, float(baseline_px))

    def limit(name: str) -> float:
        return max(factor * base.get(name, 0.3), min_px)

    bumped: list[str] = []
    while len(names) - len(bumped) >= 3:
        errors = camera_errors_px(cameras, observations, exclude=bumped)
        active = [n for n in errors if np.isfinite(errors[n])]
        if not active:
            break
        if len(active) >= 4:
            def rest(k: str) -> float:
                others = camera_errors_px(cameras, observations, exclude=[*bumped, k])
                return float(np.nanmean([others[n] / limit(n) for n in others]))
            suspect = min(active, key=rest)
        else:
            suspect = max(active, key=lambda n: errors[n] / limit(n))
        if errors[suspect] <= limit(suspect):
            break
        bumped.append(suspect)
    return bumped


def centre_error_mm(solved: Sequence[Camera], truth: Sequence[Camera]) -> np.ndarray:
    """Per camera the distance (mm) between solved and true optical centres after the best similarity transform
    of one frame onto the other (a calibration without a floor is free in position, rotation; scale from the wand
    is checked by this too, as the similarity's scale is not applied)."""
    a = np.stack([c.centre_mm for c in solved])
    b = np.stack([c.centre_mm for c in truth])
    R, t = align(a[None], b[None])
    return np.asarray(np.linalg.norm(a @ R[0].T + t[0] - b, axis=1))


# --- intrinsics without a camera file ------------------------------------------------------------------------------

NOMINAL_FOV_DEG = 65.0      # the horizontal field of view the focal length starts from (a PS3 Eye's wide setting)
# The soft prior of a calibration from nominal intrinsics: k2 only. On 10 s of simulated wand (seeds 0-1) k2 ran
# off to 0.1-1.0 (truth within ±0.05) with k1 pulled along: the wand seldom reaches the image's corners, where k2
# shows. Held at 0 with SD 0.05 the other parameters came out as with k2 left out, and k2 stays plausible.
NOMINAL_PRIOR_SD = {"k2": 0.05}


def nominal_intrinsics(name: str, width: int, height: int, fov_deg: float = NOMINAL_FOV_DEG) -> Camera:
    """A camera with the focal length of a ``fov_deg`` lens across ``width`` (square pixels), the principal point
    at the image's centre, no distortion, and no pose (R = I, t = 0): the start of a calibration of intrinsics.

    >>> cam = nominal_intrinsics("cam1", 1280, 1024)
    >>> round(float(cam.K[0, 0]), 1), float(cam.K[0, 2]), float(cam.K[1, 2]), cam.dist.tolist()
    (1004.6, 639.5, 511.5, [0.0, 0.0, 0.0, 0.0, 0.0])
    """
    if not (np.isfinite(fov_deg) and 10.0 <= fov_deg <= 150.0):
        raise WandCalibrationError(f"--fov-deg: {fov_deg!r}; fix: give the lens' horizontal field of view in "
                                   "degrees, between 10 and 150 (e.g. 65 for a PS3 Eye's wide setting)")
    f = (width / 2) / np.tan(np.radians(fov_deg) / 2)
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(name, width, height, K, np.zeros(5), np.eye(3), np.zeros(3))


def intrinsics_summary(camera: Camera) -> dict[str, float]:
    """f (px, fx), fy (px), cx, cy (px), k1, k2 of a camera, rounded for a report."""
    return {"f_px": round(float(camera.K[0, 0]), 2), "fy_px": round(float(camera.K[1, 1]), 2),
            "cx_px": round(float(camera.K[0, 2]), 2),
            "cy_px": round(float(camera.K[1, 2]), 2), "k1": round(float(camera.dist[0]), 5),
            "k2": round(float(camera.dist[1]), 5)}


def _cameras_from_folder(wand_dir: Path, fov_deg: float) -> list[Camera]:
    """One nominal camera per sub-folder of ``wand_dir`` that holds frames, sized by its first frame."""
    from mocap.optical.frames import FrameFolder, FrameFolderError

    if not wand_dir.is_dir():
        raise FrameFolderError(wand_dir, "no such folder", "give the folder that holds one sub-folder per camera "
                               "(DIR/<camera name>/<frame:06d>.png)")
    names = sorted(p.name for p in wand_dir.iterdir() if p.is_dir() and any(p.glob("[0-9]*.png")))
    if len(names) < 2:
        raise FrameFolderError(wand_dir, f"{len(names)} camera folder(s) with frames",
                               "record each camera's wand frames into DIR/<camera name>/<frame:06d>.png (two "
                               "cameras or more), or give --intrinsics CAMERAS.yaml to name them")
    folder = FrameFolder(wand_dir, names)
    first = folder.read(folder.indices[0]) if folder.indices else []
    if not first:
        raise FrameFolderError(wand_dir, "no frame that every camera has",
                               "record the same frame numbers in every camera's folder")
    return [nominal_intrinsics(name, image.shape[1], image.shape[0], fov_deg)
            for name, image in zip(names, first, strict=True)]


# --- the command line's work ----------------------------------------------------------------------------------------

def calibrate_folder(wand_dir: Path | str, wand_mm: float | Sequence[float] | str, intrinsics_path: Path | str | None,
                     out_path: Path | str,
                     solve_intrinsics: bool = False, floor_dir: Path | str | None = None,
                     background_dir: Path | str | None = None, progress: bool = True,
                     fov_deg: float = NOMINAL_FOV_DEG) -> dict[str, Any]:
    """Calibrate from a folder of wand frames (``WAND_DIR/<camera>/<frame:06d>.png``) and write the camera file
    atomically, the report under its ``calibration:`` key; returns the report with ``out`` and ``cameras``.

    ``floor_dir``: a folder of frames of the still L-frame (same layout; up to `L_FRAME_FRAMES` of them, their
    mean; the L-frame of `mocap.optical.simulate.l_frame_points_mm`) to put the floor at z = 0 and the axes.
    ``background_dir``: frames of the empty room (same layout), whose bright spots (reflections) are masked in
    the wand's and the L-frame's frames (`mocap.optical.blobs.reflection_mask`). ``intrinsics_path`` None: the
    cameras are the folder's sub-folders (sorted by name), their sizes those of their first frames, and K and dist
    are solved from the wand (`nominal_intrinsics` of ``fov_deg`` the start, k2 held by a prior); the report's
    ``intrinsics`` gives what was found."""
    from mocap.optical.blobs import BlobOptions, detect_blobs, reflection_mask
    from mocap.optical.cameras import load_camera_file, save_cameras
    from mocap.optical.frames import FrameFolder
    from mocap.optical.simulate import l_frame_points_mm

    try:
        spacing = wand_spacing(wand_mm)
    except WandCalibrationError as exc:
        raise WandCalibrationError(f"{wand_dir}: {exc}") from None
    prior: dict[str, float] | None = None
    if intrinsics_path is None:
        cams, extra = _cameras_from_folder(Path(wand_dir), fov_deg), {"units": "mm"}
        solve_intrinsics, prior = True, dict(NOMINAL_PRIOR_SD)
    else:
        cams, extra = load_camera_file(intrinsics_path)
    folder = FrameFolder(wand_dir, cams)
    options = [BlobOptions()] * len(cams)
    if background_dir is not None:
        empty = FrameFolder(background_dir, cams)
        images = [empty.read(index) for index in list(empty.indices)[:BACKGROUND_FRAMES]]
        options = [BlobOptions(mask=reflection_mask([frame[c] for frame in images])) for c in range(len(cams))]
    observations = wand_observations(folder, cams, options, progress=progress,
                                     spacing_mm=spacing if len(spacing) == 2 else None)
    floor: LFrame | None = None
    if floor_dir is not None:
        l_folder = FrameFolder(floor_dir, cams)
        floor = LFrame(l_frame_points_mm(), [
            [detect_blobs(image, o).centres_px for image, o in zip(l_folder.read(index), options, strict=True)]
            for index in list(l_folder.indices)[:L_FRAME_FRAMES]])
    try:
        calibration = calibrate_wand(observations, cams, sum(spacing), solve_intrinsics=solve_intrinsics,
                                     floor=floor, intrinsics_prior_sd=prior)
    except WandCalibrationError as exc:
        raise WandCalibrationError(f"{wand_dir}: {exc}") from None
    report = calibration.report()
    report["wand_mm"] = spacing[0] if len(spacing) == 1 else list(spacing)
    report["intrinsics_from"] = (str(intrinsics_path) if intrinsics_path is not None
                                 else f"the wand (start: a {fov_deg:g} deg lens)")
    if solve_intrinsics:
        report["intrinsics"] = {c.name: intrinsics_summary(c) for c in calibration.cameras}
    kept = {k: v for k, v in extra.items() if k not in ("calibration", "extrinsics", "cameras")}
    save_cameras(out_path, calibration.cameras, extra={**kept, "calibration": report})
    return {**report, "cameras": len(calibration.cameras), "out": str(out_path)}
