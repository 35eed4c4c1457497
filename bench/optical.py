"""The optical front end against the simulator's ground truth (issue 24's goals): cameras -> 2D -> 3D -> tracker.

Report seeds 100-104 (the helpers tuned on seeds 0-9): seed s is the camera ring ``ring_of_cameras(4, 1280, 1024,
seed=s)``, the wand waved through it and the subject watched by it. Measured, each beside a baseline timed in the
same run:

1. **3D points** — 4 cameras, 1280×1024, 0.2 px centroid noise, cameras from the simulated wand calibration: RMSE
   of the reconstructed points against the true markers (after the rigid transform that best maps the calibrated
   cameras' centres onto the true ones — a calibration's world is only as good as its floor — and as calibrated),
   ghosts (points more than `MATCH_MM` from every marker) as a share of the points, and the recall of markers seen
   by two or more cameras; frame by frame, and every frame in order with the predictions of the frames before
   (``SequentialReconstructor``, as the rig runs). Also with the true cameras, and the baseline: two-view
   nearest-epipolar matching and triangulation of every camera pair, duplicates merged (no third view, no global
   assignment).
2. **Wand calibration** — 10 s of a 500 mm wand at 30 Hz with 0.2 px noise, the floor from an L-frame: camera
   centres against the truth after a similarity alignment, mean reprojection error per camera, the wand length's
   SD; baseline: each camera's essential matrix to the first alone (RANSAC, recoverPose, scaled by the wand),
   no bundle adjustment.
3. **Time per frame**, 40 markers at 60 Hz, 4 cameras, rendered 1280×1024 images, pinned to one core: 2D (all four
   images in one batch, ``detect_blobs_many``) + 3D, median and p95, wall and CPU time of the thread (the numba
   kernels of `mocap.optical.kernels` compiled or loaded from the cache first, and that time reported); the
   skeleton tracker's own time per frame on the same points, and the ratio; the same 2D one image at a time
   (``detect_blobs``, as each camera's process runs it);
   the 2D baseline a plain full-image ``cv2.connectedComponentsWithStats`` with centroids.
4. **End to end**, the simulated cameras -> points -> skeleton tracker (true skeleton, as the tracking benchmark
   tracks): labelling F1 on the tracking benchmark's labelling trials (its seeds 100-104, 20 s, gym and free
   motion alternating), walking speed bias and SD of the last 10 strides on its walking trials (1-6 km/h, 30 s);
   the baseline the same trials as the tracking benchmark feeds them (SOMA corruption; LAB artefacts). One walk
   (2 km/h) also through six cameras: with four, the body hides a foot marker at the same phase of every slow
   stride, and the speed is biased by that, not by noise or calibration.

``MAGUPTA_OPTICAL_SEEDS`` sets how many report seeds (default 5); ``MAGUPTA_OPTICAL_WORKERS`` how many processes
run the end-to-end trials (default 2; the timing of goal 3 is always on one core, in this process).
"""
from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from typing import Any

import cv2
import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from bench.tracking import CLEAN, LAB, _exact, _marker_index, _recaptured, _round
from mocap.horn import align
from mocap.optical.blobs import BlobOptions, detect_blobs, detect_blobs_many
from mocap.optical.cameras import Camera
from mocap.optical.reconstruct import Reconstructor
from mocap.optical.simulate import ring_of_cameras, simulate_blobs, visible_centres, wand_motion
from mocap.optical.wand import centre_error_mm
from mocap.simulate.markers import soma_corruption
from mocap.simulate.score import LabelScore
from mocap.simulate.trial import GHOST, simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.track.model import TrackingModel
from mocap.track.session import TrackingSession
from mocap.track.tracker import Tracker

REPORT_SEEDS = (100, 101, 102, 103, 104)
NOISE_PX = 0.2
MATCH_MM = 10.0            # a reconstructed point this close to a true marker is that marker
WAND_S = 10.0
WIDTH, HEIGHT = 1280, 1024
WORKERS = 2                # the end-to-end trials run two at a time (``MAGUPTA_OPTICAL_WORKERS``)


def _bar(iterable: Any, desc: str, total: int | None = None) -> Any:
    return tqdm(iterable, desc=f"optical: {desc}", total=total, file=sys.stderr, leave=False)


@contextmanager
def one_core():
    """Pin the process to one CPU (and OpenCV to one thread) while timing; restored afterwards."""
    threads = cv2.getNumThreads()
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cv2.setNumThreads(1)
    if affinity:
        os.sched_setaffinity(0, {min(affinity)})
    try:
        yield
    finally:
        cv2.setNumThreads(threads)
        if affinity:
            os.sched_setaffinity(0, affinity)


# --- 2. wand calibration ---------------------------------------------------------------------------------------------
def _wand_px(truth: list[Camera], seconds: float, seed: int) -> np.ndarray:
    from input_plugins.devices.optical.simulated import WAND_MM, WAND_RATE_HZ
    rng = np.random.default_rng(seed + 7)
    ends = wand_motion(seconds, WAND_RATE_HZ, wand_mm=WAND_MM, seed=seed)
    px = np.full((len(ends), len(truth), 2, 2), np.nan)
    for c, camera in enumerate(truth):
        seen = simulate_blobs(camera, ends.reshape(-1, 3), NOISE_PX, rng=rng).reshape(len(ends), 2, 2)
        both = np.isfinite(seen).all(axis=(1, 2))
        px[both, c] = seen[both]
    return px


def essential_baseline(truth: list[Camera], px: np.ndarray, wand_mm: float = 500.0) -> dict[str, Any]:
    """Each camera against the first from its essential matrix alone, scaled by the wand: no bundle adjustment.
    (It is given the ends in the same order in every view, which a real wand does not tell.)"""
    started = time.perf_counter()
    norm = [np.stack([c.normalised(px[:, i, e]) for e in range(2)], axis=1) for i, c in enumerate(truth)]
    centres = [np.zeros(3)]
    for c in range(1, len(truth)):
        both = np.isfinite(px[:, 0]).all(axis=(1, 2)) & np.isfinite(px[:, c]).all(axis=(1, 2))
        a, b = norm[0][both].reshape(-1, 2), norm[c][both].reshape(-1, 2)
        E, _ = cv2.findEssentialMat(a, b, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=2e-3)
        _, R, t, _ = cv2.recoverPose(E[:3], a, b, np.eye(3))
        P0, P1 = np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([R, t])
        X = cv2.triangulatePoints(P0, P1, a.T, b.T)
        X = (X[:3] / X[3]).T.reshape(-1, 2, 3)
        scale = wand_mm / np.median(np.linalg.norm(X[:, 0] - X[:, 1], axis=1))
        centres.append((-R.T @ t.ravel()) * scale)
    # The first camera's frame: compare centres after a similarity fit, as `centre_error_mm` does.
    solved = [Camera(c.name, c.width, c.height, c.K, c.dist, np.eye(3), -np.asarray(p)) for c, p in
              zip(truth, centres, strict=True)]
    error = centre_error_mm(solved, truth)
    return {"seconds": _round(time.perf_counter() - started, 3), "centre_error_mm_max": _round(error.max(), 2),
            "centre_error_mm_mean": _round(error.mean(), 2)}


def calibrations(seeds: tuple[int, ...], wand_s: float = WAND_S, width: int = WIDTH, height: int = HEIGHT
                 ) -> tuple[list[tuple[list[Camera], list[Camera]]], dict[str, Any]]:
    """Per seed the (true, wand-calibrated) cameras, and goal 2's figures."""
    from input_plugins.devices.optical.simulated import simulated_wand_calibration
    sets, rows, baselines = [], [], []
    for seed in _bar(seeds, "wand calibration"):
        truth = ring_of_cameras(4, width, height, seed=seed)
        started = time.perf_counter()
        cameras, report = simulated_wand_calibration(truth, wand_s, seed=seed)
        seconds = time.perf_counter() - started
        error = centre_error_mm(cameras, truth)
        reprojection = list(report["reprojection_px"].values())
        rows.append({"seed": seed, "centre_error_mm_max": _round(error.max(), 3),
                     "reprojection_px_mean": _round(np.mean(reprojection), 4),
                     "reprojection_px_max": _round(np.max(reprojection), 4),
                     "wand_length_sd_mm": _round(report.get("wand_length_sd_mm"), 3), "seconds": _round(seconds, 2)})
        baselines.append(essential_baseline(truth, _wand_px(truth, wand_s, seed)))
        sets.append((truth, cameras))
    summary = {"seeds": list(seeds), "wand_s": wand_s, "noise_px": NOISE_PX,
               "centre_error_mm_max": _round(max(r["centre_error_mm_max"] for r in rows), 3),
               "reprojection_px_max": _round(max(r["reprojection_px_max"] for r in rows), 4),
               "reprojection_px_mean": _round(np.mean([r["reprojection_px_mean"] for r in rows]), 4),
               "goal_centre_mm": 2.0, "goal_reprojection_px": 0.3, "per_seed": rows,
               "baseline_essential_matrix_only": {
                   "centre_error_mm_max": _round(max(b["centre_error_mm_max"] for b in baselines), 2),
                   "centre_error_mm_mean": _round(np.mean([b["centre_error_mm_mean"] for b in baselines]), 2)}}
    return sets, summary


def self_calibrations(seeds: tuple[int, ...], wand_s: float = WAND_S) -> tuple[list[tuple[list[Camera], list[Camera]]],
                                                                                dict[str, Any]]:
    """Goal 2 without intrinsics: the same wand as `calibrations`, K and dist solved with the poses from nominal
    intrinsics (a 65° lens, centred principal point, no distortion; `mocap.optical.wand.nominal_intrinsics`), as
    ``calibrate`` does without ``--intrinsics``. Per camera the recovered intrinsics against the simulator's."""
    from input_plugins.devices.optical.simulated import WAND_MM
    from mocap.optical.wand import NOMINAL_PRIOR_SD, WandObservation, calibrate_wand, nominal_intrinsics
    sets, rows, cameras_rows = [], [], []
    for seed in _bar(seeds, "wand calibration, intrinsics solved"):
        truth = ring_of_cameras(4, WIDTH, HEIGHT, seed=seed)
        px = _wand_px(truth, wand_s, seed)
        nominal = [nominal_intrinsics(c.name, c.width, c.height) for c in truth]
        started = time.perf_counter()
        result = calibrate_wand(WandObservation([c.name for c in truth], px), nominal, WAND_MM,
                                solve_intrinsics=True, intrinsics_prior_sd=dict(NOMINAL_PRIOR_SD))
        seconds = time.perf_counter() - started
        error = centre_error_mm(result.cameras, truth)
        for solved, start, true in zip(result.cameras, nominal, truth, strict=True):
            cameras_rows.append({
                "seed": seed, "camera": true.name,
                "f_px": [_round(solved.K[0, 0], 2), _round(true.K[0, 0], 2)],
                "cx_px": [_round(solved.K[0, 2], 2), _round(true.K[0, 2], 2)],
                "cy_px": [_round(solved.K[1, 2], 2), _round(true.K[1, 2], 2)],
                "k1": [_round(solved.dist[0], 4), _round(true.dist[0], 4)],
                "k2": [_round(solved.dist[1], 4), _round(true.dist[1], 4)],
                "start_f_error_px": _round(abs(start.K[0, 0] - true.K[0, 0]), 2)})
        rows.append({"seed": seed, "centre_error_mm_max": _round(error.max(), 2),
                     "reprojection_px_max": _round(max(result.reprojection_px.values()), 4),
                     "seconds": _round(seconds, 2)})
        sets.append((truth, result.cameras))

    def worst(key: str) -> float:
        return _round(max(abs(r[key][0] - r[key][1]) for r in cameras_rows), 4)
    summary = {"seeds": list(seeds), "wand_s": wand_s, "start": "65° lens, centred principal point, no distortion",
               "f_error_px_max": worst("f_px"), "cx_error_px_max": worst("cx_px"), "cy_error_px_max": worst("cy_px"),
               "k1_error_max": worst("k1"), "k2_error_max": worst("k2"),
               "f_error_px_median": _round(np.median([abs(r["f_px"][0] - r["f_px"][1]) for r in cameras_rows]), 2),
               "start_f_error_px_median": _round(np.median([r["start_f_error_px"] for r in cameras_rows]), 2),
               "centre_error_mm_max": _round(max(r["centre_error_mm_max"] for r in rows), 2),
               "centre_error_mm_per_seed": [r["centre_error_mm_max"] for r in rows],
               "reprojection_px_max": _round(max(r["reprojection_px_max"] for r in rows), 4),
               "per_camera": cameras_rows}
    return sets, summary


# --- 1. 3D points -------------------------------------------------------------------------------------------------
def _views(truth: list[Camera], markers: np.ndarray, capsules: Any, rng: np.random.Generator,
           noise_px: float = NOISE_PX) -> tuple[list[np.ndarray], np.ndarray]:
    """Per camera the shuffled noisy blobs, and per marker how many cameras see it."""
    views, seen_by = [], np.zeros(len(markers), dtype=int)
    for camera in truth:
        # As `simulate_blobs` does (its visibility, its noise), keeping the visibility for the recall.
        px, seen = visible_centres(camera, markers, capsules)
        seen_by += seen
        blobs = px[seen] + rng.normal(scale=noise_px, size=(int(seen.sum()), 2))
        views.append(blobs[rng.permutation(len(blobs))])
    return views, seen_by


def _score(points_mm: np.ndarray, markers: np.ndarray, wanted: np.ndarray, acc: dict[str, Any]) -> None:
    """Add one frame's errors, ghosts and recovered markers to ``acc``."""
    acc["points"] += len(points_mm)
    acc["wanted"] += int(wanted.sum())
    if not len(points_mm):
        return
    distance, nearest = cKDTree(markers).query(points_mm)
    close = distance < MATCH_MM
    # Each marker once: a second point on the same marker is a ghost too.
    order = np.argsort(distance)
    taken: set[int] = set()
    good = np.zeros(len(points_mm), dtype=bool)
    for k in order:
        if close[k] and int(nearest[k]) not in taken:
            taken.add(int(nearest[k]))
            good[k] = True
    acc["ghosts"] += int((~good).sum())
    acc["squared"].append(distance[good] ** 2)
    acc["recovered"] += len(taken & set(np.flatnonzero(wanted).tolist()))


def _figures(acc: dict[str, Any]) -> dict[str, Any]:
    squared = np.concatenate(acc["squared"]) if acc["squared"] else np.zeros(0)
    error = np.sqrt(squared)
    return {"rmse_mm": _round(np.sqrt(squared.mean()) if len(squared) else np.nan, 4),
            "median_mm": _round(np.median(error) if len(error) else np.nan, 4),
            "p95_mm": _round(np.percentile(error, 95) if len(error) else np.nan, 4),
            "ghost_percent": _round(100 * acc["ghosts"] / max(1, acc["points"]), 3),
            "recall_seen_by_2": _round(acc["recovered"] / max(1, acc["wanted"]), 5),
            "points": acc["points"], "ms_per_frame_median": _round(np.median(acc["ms"]), 3) if acc["ms"] else None}


def _new() -> dict[str, Any]:
    return {"points": 0, "ghosts": 0, "wanted": 0, "recovered": 0, "squared": [], "ms": []}


def pairwise_baseline(cameras: list[Camera], views: list[np.ndarray], gate_px: float = 2.0) -> np.ndarray:
    """Every camera pair: each blob takes the other camera's blob nearest its epipolar line (within the gate),
    the pair is triangulated, points within `MATCH_MM` / 2 of each other merged. No third view, no assignment."""
    reconstructor = Reconstructor(cameras)
    undistorted = reconstructor.undistort(views)
    points = []
    for i, j in reconstructor.pairs:
        if not len(undistorted[i]) or not len(undistorted[j]):
            continue
        distance = reconstructor.epipolar_px(i, j, undistorted[i], undistorted[j])
        best = np.argmin(distance, axis=1)
        ok = distance[np.arange(len(best)), best] < gate_px
        if not ok.any():
            continue
        X = cv2.triangulatePoints(cameras[i].projection(), cameras[j].projection(),
                                  undistorted[i][ok].T.astype(float), undistorted[j][best[ok]].T.astype(float))
        points.append((X[:3] / X[3]).T)
    if not points:
        return np.zeros((0, 3))
    cloud = np.concatenate(points)
    groups = cKDTree(cloud).query_ball_point(cloud, MATCH_MM / 2)
    keep, used = [], np.zeros(len(cloud), dtype=bool)
    for k, group in enumerate(groups):
        if not used[k]:
            members = [g for g in group if not used[g]]
            used[members] = True
            keep.append(cloud[members].mean(axis=0))
    return np.array(keep)


def _rigid_to_truth(cameras: list[Camera], truth: list[Camera]) -> tuple[np.ndarray, np.ndarray]:
    """The rigid transform (R, t) taking the calibrated world onto the true one, fitted on the cameras' centres."""
    a = np.stack([c.centre_mm for c in cameras])
    b = np.stack([c.centre_mm for c in truth])
    R, t = align(a[None], b[None])
    return R[0], t[0]


def noise_floor(seed: int = 100, noises_px: tuple[float, ...] = (0.05, 0.1, 0.2), seconds: float = 2.0
                ) -> dict[str, Any]:
    """The 3D error against centroid noise with the TRUE cameras: how much of goal 1's RMSE the geometry alone
    sets (cameras about 5 m from the markers, f ≈ 1000 px: 0.2 px is about 1 mm across the ray in one view)."""
    from input_plugins.devices.optical.simulated import trial_markers_and_capsules
    truth = ring_of_cameras(4, WIDTH, HEIGHT, seed=seed)
    trial = simulate_trial(seed=seed, motion="free", seconds=seconds, markers=40)
    exact, capsules = trial_markers_and_capsules(trial)
    reconstructor = Reconstructor(truth)
    out = {}
    for noise in noises_px:
        acc, rng = _new(), np.random.default_rng(seed)
        for f in range(0, len(exact), 4):
            views, seen_by = _views(truth, exact[f], capsules[f], rng, noise)
            _score(reconstructor.reconstruct(views).points_mm, exact[f], seen_by >= 2, acc)
        figures = _figures(acc)
        out[f"{noise:g}_px"] = {k: figures[k] for k in ("rmse_mm", "median_mm", "ghost_percent")}
    distance = np.median([np.linalg.norm(c.centre_mm - exact[0], axis=1).mean() for c in truth])
    out["camera_distance_mm_median"] = _round(distance, 0)
    return out


def reconstruction_accuracy(sets: list[tuple[list[Camera], list[Camera]]], seeds: tuple[int, ...],
                            seconds: float = 10.0, every: int = 2) -> dict[str, Any]:
    """Goal 1 on each seed's subject (a free motion), every ``every``-th frame."""
    from input_plugins.devices.optical.simulated import trial_markers_and_capsules
    from mocap.optical.reconstruct import SequentialReconstructor
    calibrated, raw, true_cams, baseline, sequential = _new(), _new(), _new(), _new(), _new()
    for (truth, cameras), seed in _bar(list(zip(sets, seeds, strict=True)), "3D points"):
        trial = simulate_trial(seed=seed, motion="free", seconds=seconds, markers=40)
        exact, capsules = trial_markers_and_capsules(trial)
        rng = np.random.default_rng(seed)
        R, t = _rigid_to_truth(cameras, truth)
        ours, ideal = Reconstructor(cameras), Reconstructor(truth)
        for f in range(0, len(exact), every):
            views, seen_by = _views(truth, exact[f], capsules[f], rng)
            wanted = seen_by >= 2
            started = time.perf_counter()
            points = ours.reconstruct(views).points_mm
            calibrated["ms"].append((time.perf_counter() - started) * 1000)
            _score(points @ R.T + t, exact[f], wanted, calibrated)
            _score(points, exact[f], wanted, raw)
            _score(ideal.reconstruct(views).points_mm, exact[f], wanted, true_cams)
            started = time.perf_counter()
            plain = pairwise_baseline(cameras, views)
            baseline["ms"].append((time.perf_counter() - started) * 1000)
            _score(plain @ R.T + t, exact[f], wanted, baseline)
        # Every frame in order through the predicting reconstruction, as the rig's node runs it.
        rng, sequence = np.random.default_rng(seed + 50), SequentialReconstructor(cameras)
        for f in range(len(exact)):
            views, seen_by = _views(truth, exact[f], capsules[f], rng)
            started = time.perf_counter()
            points = sequence.reconstruct(views).points_mm
            sequential["ms"].append((time.perf_counter() - started) * 1000)
            _score(points @ R.T + t, exact[f], seen_by >= 2, sequential)
    size = f"{sets[0][0][0].width}×{sets[0][0][0].height}"
    return {"seeds": list(seeds), "markers": 40, "noise_px": NOISE_PX, "cameras": f"4 × {size}, wand-calibrated",
            "calibrated_aligned": _figures(calibrated), "calibrated_aligned_sequential": _figures(sequential),
            "calibrated_as_is": _figures(raw),
            "true_cameras": _figures(true_cams), "baseline_pairwise_nearest_epipolar": _figures(baseline),
            "goals": {"rmse_mm": 0.5, "ghost_percent": 1.0, "recall_seen_by_2": 0.99}}


# --- 3. time per frame ----------------------------------------------------------------------------------------------
def components_baseline(image: np.ndarray, threshold: int = 60) -> np.ndarray:
    """Full-image threshold + ``cv2.connectedComponentsWithStats``: the plain 2D, centroids unweighted."""
    _, binary = cv2.threshold(image, threshold, 255, cv2.THRESH_BINARY)
    count, _, stats, centroids = cv2.connectedComponentsWithStats(binary, connectivity=8)
    keep = (stats[1:, cv2.CC_STAT_AREA] >= 3) & (stats[1:, cv2.CC_STAT_AREA] <= 2000)
    return np.asarray(centroids[1:][keep])


def time_per_frame(frames: int = 120, seed: int = 100, width: int = WIDTH, height: int = HEIGHT,
                   cameras: list[Camera] | None = None) -> dict[str, Any]:
    """Goal 3: rendered images of a 40-marker walk, 2D + 3D per frame on one core, beside the tracker's time."""
    from input_plugins.devices.optical.simulated import trial_markers_and_capsules
    from mocap.optical.simulate import render, static_reflections
    truth = ring_of_cameras(4, width, height, seed=seed)
    cameras = cameras or truth
    trial = simulate_trial(seed=seed, motion="walk", seconds=frames / 60 + 1.0, speed_kmh=4.0, markers=40)
    exact, capsules = trial_markers_and_capsules(trial)
    rng = np.random.default_rng(seed)
    reflections = [static_reflections(c, 2, rng=rng) for c in truth]
    images = [[render(c, exact[f], occluders=capsules[f], reflections=r, rng=rng) for c, r in zip(truth, reflections,
                                                                                                 strict=True)]
              for f in _bar(range(frames), "rendering", frames)]
    from mocap.optical.blobs import reflection_mask
    masks = [reflection_mask([render(c, np.zeros((0, 3)), reflections=r, rng=rng) for _ in range(5)])
             for c, r in zip(truth, reflections, strict=True)]
    options = [BlobOptions(mask=m) for m in masks]
    reconstructor = Reconstructor(cameras)
    R, t = _rigid_to_truth(cameras, truth)
    tracker = Tracker(TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout)))
    from mocap.optical import kernels
    compile_s = kernels.warm_up()               # compiled (or loaded from numba's cache) before the first frame
    ms_2d, ms_3d, ms_base, ms_track, ms_single, acc = [], [], [], [], [], _new()
    cpu_2d: list[float] = []
    cpu_3d: list[float] = []
    cpu_track: list[float] = []
    with one_core():
        for f in _bar(range(frames), "2D + 3D, one core", frames):
            started, cpu_started = time.perf_counter(), time.thread_time()
            views = [b.centres_px for b in detect_blobs_many(images[f], options)]
            middle, cpu_middle = time.perf_counter(), time.thread_time()
            points = reconstructor.reconstruct(views).points_mm
            done, cpu_done = time.perf_counter(), time.thread_time()
            ms_2d.append((middle - started) * 1000)
            ms_3d.append((done - middle) * 1000)
            cpu_2d.append((cpu_middle - cpu_started) * 1000)
            cpu_3d.append((cpu_done - cpu_middle) * 1000)
            started = time.perf_counter()
            for image in images[f]:
                components_baseline(image)
            ms_base.append((time.perf_counter() - started) * 1000)
            started = time.perf_counter()          # the same 2D an image at a time (as each camera process does)
            for image, o in zip(images[f], options, strict=True):
                detect_blobs(image, o)
            ms_single.append((time.perf_counter() - started) * 1000)
            started, cpu_started = time.perf_counter(), time.thread_time()
            tracker.step(points)
            ms_track.append((time.perf_counter() - started) * 1000)
            cpu_track.append((time.thread_time() - cpu_started) * 1000)
            seen_by = sum(visible_centres(c, exact[f], capsules[f])[1].astype(int) for c in truth)
            _score(points @ R.T + t, exact[f], seen_by >= 2, acc)
    total = np.array(ms_2d) + np.array(ms_3d)
    tracker_ms = float(np.median(ms_track))
    return {"frames": frames, "markers": 40, "cameras": f"4 × {width}×{height}, rendered", "one_core": True,
            "ms_2d_four_images_median": _round(np.median(ms_2d), 3), "ms_3d_median": _round(np.median(ms_3d), 3),
            "ms_2d_plus_3d_median": _round(np.median(total), 3),
            "ms_2d_plus_3d_p99": _round(np.percentile(total, 99), 3),
            "ms_per_image_2d_median": _round(np.median(ms_2d) / 4, 3),
            "tracker_ms_median": _round(tracker_ms, 3),
            "optical_over_tracker_median": _round(np.median(total) / tracker_ms, 3),
            "baseline_connected_components_ms_four_images_median": _round(np.median(ms_base), 3),
            "baseline_over_ours_2d": _round(np.median(ms_base) / np.median(ms_2d), 2),
            "ms_2d_one_image_at_a_time_median": _round(np.median(ms_single), 3),
            # CPU time of the thread (time.thread_time): on a busy machine wall time adds the time the process
            # waited for a core; this does not (cache and memory contention still count).
            "cpu_ms_2d_median": _round(np.median(cpu_2d), 3), "cpu_ms_3d_median": _round(np.median(cpu_3d), 3),
            "cpu_ms_2d_plus_3d_median": _round(np.median(np.array(cpu_2d) + np.array(cpu_3d)), 3),
            "cpu_ms_2d_p95": _round(np.percentile(cpu_2d, 95), 3),
            "cpu_ms_3d_p95": _round(np.percentile(cpu_3d, 95), 3),
            "cpu_ms_2d_plus_3d_p95": _round(np.percentile(np.array(cpu_2d) + np.array(cpu_3d), 95), 3),
            "cpu_tracker_ms_median": _round(np.median(cpu_track), 3),
            "kernels_warm_up_cpu_s": _round(compile_s, 2),
            "cpu_optical_over_tracker_median": _round(np.median(np.array(cpu_2d) + np.array(cpu_3d))
                                                      / np.median(cpu_track), 3),
            "rendered_images_3d": _figures(acc), "goal_ms": 4.0}


# --- 4. end to end ----------------------------------------------------------------------------------------------
def _optical_points(trial: Any, truth: list[Camera], cameras: list[Camera], rng: np.random.Generator
                    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The trial through the cameras: per frame the points (n, 3) and each point's true marker (or GHOST)."""
    from input_plugins.devices.optical.simulated import trial_markers_and_capsules
    from mocap.optical.reconstruct import SequentialReconstructor
    exact, capsules = trial_markers_and_capsules(trial)
    reconstructor = SequentialReconstructor(cameras)       # as optical_reconstruction runs in the rig
    R, t = _rigid_to_truth(cameras, truth)
    points, identity = [], []
    for f in range(len(exact)):
        views, _ = _views(truth, exact[f], capsules[f], rng)
        cloud = reconstructor.reconstruct(views).points_mm
        who = np.full(len(cloud), GHOST)
        if len(cloud):
            distance, nearest = cKDTree(exact[f]).query(cloud @ R.T + t)
            who = np.where(distance < MATCH_MM, nearest, GHOST)
        points.append(cloud)
        identity.append(who)
    return points, identity


def _padded(points: list[np.ndarray]) -> np.ndarray:
    width = max(1, max(len(p) for p in points))
    out = np.full((len(points), width, 3), np.nan)
    for f, p in enumerate(points):
        out[f, :len(p)] = p
    return out


def _pool(fn: Any, jobs: list[Any], desc: str) -> list[Any]:
    """``fn`` over ``jobs`` in `WORKERS` processes (the trials are independent; timing is not measured here)."""
    workers = min(len(jobs), max(1, int(os.environ.get("MAGUPTA_OPTICAL_WORKERS", str(WORKERS)))))
    if workers <= 1:
        return [fn(job) for job in _bar(jobs, desc)]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(_bar(pool.map(fn, jobs), desc, len(jobs)))


_COUNTS = ("true_positive", "false_positive", "false_negative", "swaps", "marker_frames")


def _labelling_trial(job: tuple[list[Camera], list[Camera], int, float]) -> dict[str, Any]:
    truth, cameras, seed, seconds = job
    subject = seed - 100                       # the tracking benchmark's subject k is seed 100 + k
    trial = simulate_trial(seed=100 + subject, motion="free" if subject % 2 else "gym", seconds=seconds,
                           artefacts=CLEAN)
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    index = _marker_index(model, trial)
    points, identity = _optical_points(trial, truth, cameras, np.random.default_rng(seed))
    optical, direct, ms_optical, ms_direct = LabelScore(), LabelScore(), [], []
    tracker, padded = Tracker(model), _padded(points)
    for f in range(len(padded)):
        started = time.perf_counter()
        frame = tracker.step(padded[f])
        ms_optical.append((time.perf_counter() - started) * 1000)
        who = np.full(padded.shape[1], -2)
        who[:len(identity[f])] = identity[f]
        optical.add(frame.labels, who, index)
    # The tracking benchmark's own input for the same subject.
    markers, ghosts = soma_corruption(_exact(trial), trial.rate_hz, np.random.default_rng(subject))
    trial = _recaptured(trial, markers, ghosts, subject)
    tracker = Tracker(model)
    for f, cloud in enumerate(trial.points_mm):
        started = time.perf_counter()
        frame = tracker.step(cloud)
        ms_direct.append((time.perf_counter() - started) * 1000)
        direct.add(frame.labels, trial.identity[f], index)
    return {"optical": {k: getattr(optical, k) for k in _COUNTS}, "direct": {k: getattr(direct, k) for k in _COUNTS},
            "ms_optical": ms_optical, "ms_direct": ms_direct}


def _label_figures(rows: list[dict[str, Any]], which: str, ms_key: str) -> dict[str, Any]:
    score = LabelScore(**{k: sum(r[which][k] for r in rows) for k in _COUNTS})
    return {"f1": _round(score.f1), "precision": _round(score.precision), "recall": _round(score.recall),
            "marker_frames": score.marker_frames,
            "tracker_ms_median": _round(np.median(np.concatenate([r[ms_key] for r in rows])), 3)}


def end_to_end_labelling(sets: list[tuple[list[Camera], list[Camera]]], seeds: tuple[int, ...],
                         seconds: float = 20.0) -> dict[str, Any]:
    """Labelling F1 through the cameras on the tracking benchmark's labelling trials; its own corruption beside."""
    jobs = [(truth, cameras, seed, seconds) for (truth, cameras), seed in zip(sets, seeds, strict=True)]
    rows = _pool(_labelling_trial, jobs, "labelling")
    return {"trials": len(seeds), "seconds": seconds,
            "through_cameras": _label_figures(rows, "optical", "ms_optical"),
            "baseline_tracking_benchmark_input": _label_figures(rows, "direct", "ms_direct"), "goal_f1": 0.99}


def _strides(session: TrackingSession) -> np.ndarray:
    gait = session.parameters.gait
    steps = [s.speed_kmh for s in gait.steps if s.accepted][-20:]
    return np.array(steps[: len(steps) // 2 * 2]).reshape(-1, 2).mean(axis=1) if len(steps) >= 2 else np.zeros(0)


def _walking_trial(job: tuple[list[Camera], list[Camera], float, float]) -> dict[str, Any]:
    truth, cameras, speed, seconds = job
    trial = simulate_trial(seed=500 + int(speed), motion="walk", seconds=seconds, speed_kmh=speed, artefacts=LAB)
    skeleton = truth_skeleton(trial.body, trial.layout)
    points, _ = _optical_points(trial, truth, cameras, np.random.default_rng(int(speed)))
    session = TrackingSession(skeleton)
    for k, cloud in enumerate(points):
        session.feed(k / trial.rate_hz, cloud)
    strides = _strides(session)
    direct = TrackingSession(skeleton)
    for k, cloud in enumerate(trial.points_mm):
        direct.feed(k / trial.rate_hz, cloud)
    base = _strides(direct)
    return {"strides": len(strides), "bias_kmh": _round(np.mean(strides) - speed if len(strides) else np.nan),
            "sd_kmh": _round(np.std(strides) if len(strides) else np.nan),
            "baseline_bias_kmh": _round(np.mean(base) - speed if len(base) else np.nan),
            "baseline_sd_kmh": _round(np.std(base) if len(base) else np.nan)}


def end_to_end_walking(sets: list[tuple[list[Camera], list[Camera]]], speeds: tuple[float, ...] = (1, 2, 3, 4, 5, 6),
                       seconds: float = 30.0) -> dict[str, Any]:
    """Walking speed through the cameras on the tracking benchmark's walking trials; its own input beside."""
    jobs = [(*sets[int(speed) % len(sets)], float(speed), seconds) for speed in speeds]
    rows = _pool(_walking_trial, jobs, "walking")
    out: dict[str, Any] = {f"{speed:g}_kmh": row for speed, row in zip(speeds, rows, strict=True)}
    optical_bias = [abs(r["bias_kmh"]) for r in rows if r["bias_kmh"] is not None]
    direct_bias = [abs(r["baseline_bias_kmh"]) for r in rows if r["baseline_bias_kmh"] is not None]
    out["worst_abs_bias_kmh"] = _round(max(optical_bias) if optical_bias else np.nan)
    out["worst_sd_kmh"] = _round(max((r["sd_kmh"] for r in rows if r["sd_kmh"] is not None), default=np.nan))
    out["baseline_worst_abs_bias_kmh"] = _round(max(direct_bias) if direct_bias else np.nan)
    out["goal_bias_kmh"] = 0.05
    return out


def precision_bound(seeds: tuple[int, ...], seconds: float = 10.0, every: int = 2) -> dict[str, Any]:
    """The Cramér-Rao bound of goal 1 (`mocap.optical.precision`): the ring's empty volume, and the benchmark's own
    markers with the views that see them (the body hides some), for the same subjects and frames as goal 1. No
    estimator does better on average; the goal's 0.5 mm is compared with it."""
    from input_plugins.devices.optical.simulated import trial_markers_and_capsules
    from mocap.optical.precision import error_bound_mm, fisher_information, rig_bound
    squared, empty = [], []
    for seed in _bar(seeds, "error bound"):
        ring = ring_of_cameras(4, WIDTH, HEIGHT, seed=seed)
        empty.append(rig_bound(ring, NOISE_PX).rmse_mm)
        trial = simulate_trial(seed=seed, motion="free", seconds=seconds, markers=40)
        exact, capsules = trial_markers_and_capsules(trial)
        for f in range(0, len(exact), every):
            seen = np.stack([visible_centres(c, exact[f], capsules[f])[1] for c in ring], axis=1)
            bound = error_bound_mm(fisher_information(ring, exact[f], NOISE_PX, seen))
            squared.append(bound[np.isfinite(bound)] ** 2)
    return {"empty_volume_rmse_mm": _round(float(np.mean(empty)), 4),
            "markers_rmse_mm": _round(float(np.sqrt(np.mean(np.concatenate(squared)))), 4), "noise_px": NOISE_PX}


def walking_six_cameras(speed: float = 2.0, seconds: float = 30.0, seed: int = 100) -> dict[str, Any]:
    """One walking trial through six wand-calibrated cameras: what two more cameras do where four leave a foot
    hidden at the same phase of every stride."""
    from input_plugins.devices.optical.simulated import simulated_wand_calibration
    truth = ring_of_cameras(6, WIDTH, HEIGHT, seed=seed)
    cameras, _ = simulated_wand_calibration(truth, WAND_S, seed=seed)
    return {"cameras": 6, "speed_kmh": speed, **_walking_trial((truth, cameras, speed, seconds))}


def run() -> dict[str, Any]:
    seeds = REPORT_SEEDS[: int(os.environ.get("MAGUPTA_OPTICAL_SEEDS", str(len(REPORT_SEEDS))))]
    started = time.perf_counter()
    sets, wand = calibrations(seeds)
    result = {
        "report_seeds": list(seeds), "tuning_seeds": "0-9 (the helpers'; not reported here)",
        "points_3d": reconstruction_accuracy(sets, seeds),
        "points_3d_noise_floor_true_cameras": noise_floor(),
        "wand_calibration": wand,
        "wand_calibration_20s": calibrations(seeds, wand_s=2 * WAND_S)[1],
        "points_3d_error_bound": precision_bound(seeds),
        "wand_calibration_intrinsics_solved": None,
        "time_per_frame": time_per_frame(cameras=sets[0][1]),
        "end_to_end": {"labelling": end_to_end_labelling(sets, seeds), "walking_speed": end_to_end_walking(sets),
                       "walking_six_cameras": walking_six_cameras()},
    }
    self_sets, self_summary = self_calibrations(seeds)
    self_summary["points_3d"] = reconstruction_accuracy(self_sets, seeds, seconds=4.0)["calibrated_aligned"]
    result["wand_calibration_intrinsics_solved"] = self_summary
    result["seconds"] = _round(time.perf_counter() - started, 1)
    return result


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
