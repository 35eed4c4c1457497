"""Is the rig still calibrated? A camera bumped after calibration, found from the frames of a session.

`check_folder` reads a frames folder (a session, or a wand waved again) with the camera file's calibration and
reconstructs the markers (a bumped camera's blobs fail the reprojection gate, so the points come from the
others). Each camera is then judged against the OTHER cameras (`camera_errors_px`): every point that two or more
of them reconstructed is triangulated from their views alone and projected into it, and takes its nearest blob
within `SEARCH_PX`. Many of those are wrong: a marker the body hides from this camera takes a neighbour's blob.
So a similarity (shift, turn, scale: what a knock or a touched lens does to the image) is fitted to the pairs by
RANSAC (`cv2.estimateAffinePartial2D`, 1 px), and the camera's error is the median distance between projection
and blob over the pairs that fit it: about the centroid noise for a camera in place, the knock's displacement for
a moved one. (The median over all nearest blobs, without the fit, read 1.8-2.8 px on every camera of an
untouched rig watching a body.) A camera whose error is above ``factor`` × its calibration's mean reprojection
error (the camera file's ``calibration: reprojection_px``, which `python -m mocap.optical calibrate` writes;
0.3 px when the file has none) and above ``min_px`` is bumped. One at a time, as
`mocap.optical.wand.bumped_cameras` does: a moved camera drags nothing here (the points come from the
reconstruction's own views), but with four cameras or more the suspect is the camera without which the rest
agree best.

    python -m mocap.optical check CAMERAS.yaml FRAMES_DIR [--background DIR] [--max-frames N]

prints one JSON object: ``bumped`` (names), and per camera ``error_px`` (against the others), ``calibration_px``,
``limit_px``, ``ratio`` (error over calibration) and ``matched`` (pairs that fit); the exit status is 1 when a
camera is bumped.

Measured: `tests/mocap/optical/test_check.py` (4 cameras of 640×512 px, 20 frames of 30 markers, a third of them
hidden from each camera): a camera turned 0.3° about its own centre (about 2.6 px in its image) is named, the
others stay under their limits; an untouched rig passes. A simulated gym session (1280×1024, 120 frames, body
occlusion, calibrated from a three-marker wand): every camera at 0.30-0.34 px, none named.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mocap.optical.cameras import Camera

FACTOR = 3.0            # a camera is bumped above this many times its calibration's reprojection error ...
MIN_PX = 0.5            # ... and above this (a calibration's 0.1 px times three is centroid noise)
DEFAULT_BASELINE_PX = 0.3   # a camera file without a calibration report: the wand calibration's goal
MAX_FRAMES = 200        # frames read from the start: 200 of 40 markers is plenty
SEARCH_PX = 25.0        # a projection's nearest blob further than this is no match (a knock of about 2.5 deg)
RANSAC_PX = 1.0         # the similarity's inlier threshold
MIN_MATCHED = 10        # pairs a camera must have that fit the similarity, or it is not judged


def check_folder(cameras_path: Path | str, frames_dir: Path | str, background_dir: Path | str | None = None,
                 max_frames: int = MAX_FRAMES, factor: float = FACTOR, min_px: float = MIN_PX,
                 progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """The command line's check: camera file + frames folder -> which camera moved (see the module docstring).

    Raises `mocap.optical.cameras.CameraFileError` / `mocap.optical.frames.FrameFolderError` for bad input, and
    ValueError when the frames show too few markers to judge the cameras (the fix in the message)."""
    from mocap.optical.blobs import BlobOptions, detect_blobs_many, reflection_mask
    from mocap.optical.cameras import load_camera_file
    from mocap.optical.frames import FrameFolder
    from mocap.optical.reconstruct import SequentialReconstructor

    if max_frames < 1:
        raise ValueError(f"--max-frames: {max_frames}; fix: give at least 1 (default {MAX_FRAMES})")
    cameras, extra = load_camera_file(cameras_path)
    names = [c.name for c in cameras]
    baseline, source = _baseline(extra, names)
    folder = FrameFolder(frames_dir, cameras)
    options = [BlobOptions() for _ in cameras]
    if background_dir is not None:
        empty = FrameFolder(background_dir, cameras)
        shots = [empty.read(index) for index in list(empty.indices)[:30]]
        options = [BlobOptions(mask=reflection_mask([shot[c] for shot in shots])) for c in range(len(cameras))]
    indices = list(folder.indices)
    if len(indices) > max_frames:
        # A run of consecutive frames: the reconstruction's predictions need neighbours.
        indices = indices[:max_frames]
    sequence = SequentialReconstructor(cameras)
    blobs, frames = [], []
    for k, index in enumerate(indices):
        centres = [blobs.centres_px for blobs in detect_blobs_many(folder.read(index), options)]
        frames.append(sequence.reconstruct(centres, step=index - indices[k - 1] if k else 1))
        blobs.append(centres)
        if progress is not None:
            progress(k + 1, len(indices))
    views = _reconstruction_views(len(cameras), blobs, frames)
    judged = int(((np.isfinite(views[1][..., 0])).sum(axis=1) >= 3).sum())
    if judged < MIN_MATCHED:
        raise ValueError(f"{frames_dir}: {judged} markers seen by three cameras or more in {len(indices)} frames; "
                         "fix: record frames with markers (or a wand) in the middle of the volume, where three "
                         "cameras or more see them (a camera is judged against the triangulation of two others)")
    bumped: list[str] = []

    def limit(name: str) -> float:
        return max(factor * baseline[name], min_px)

    while len(names) - len(bumped) >= 3:
        errors = camera_errors_px(cameras, blobs, views, exclude=bumped)
        active = [n for n in errors if np.isfinite(errors[n]["error_px"])]
        if not active:
            break
        if len(active) >= 4:
            def rest(k: str) -> float:
                others = camera_errors_px(cameras, blobs, views, exclude=[*bumped, k])
                return float(np.nanmean([others[n]["error_px"] / limit(n) for n in others]))
            suspect = min(active, key=rest)
        else:
            suspect = max(active, key=lambda n: errors[n]["error_px"] / limit(n))
        if errors[suspect]["error_px"] <= limit(suspect):
            break
        bumped.append(suspect)
    errors = camera_errors_px(cameras, blobs, views, exclude=bumped)
    for name in bumped:         # a bumped camera's own error, against the cameras that still agree
        errors[name] = camera_errors_px(cameras, blobs, views, exclude=[b for b in bumped if b != name])[name]
    per_camera = {}
    for name in names:
        error = errors.get(name, {"error_px": np.nan, "matched": 0})
        per_camera[name] = {"error_px": _round(error["error_px"]), "calibration_px": round(baseline[name], 4),
                            "limit_px": round(limit(name), 4), "ratio": _round(error["error_px"] / baseline[name]),
                            "matched": int(error["matched"]), "bumped": name in bumped}
    return {"ok": not bumped, "bumped": bumped, "cameras": per_camera, "frames": len(indices),
            "points": int(len(views[0])), "points_seen_by_3": judged, "baseline": source,
            "factor": factor, "min_px": min_px}


def _reconstruction_views(count: int, blobs: list[list[np.ndarray]], frames: list[Any]
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Per reconstructed point its frame (m,) and its views' blobs (m, cameras, 2), NaN where the reconstruction
    did not use a camera."""
    rows, which = [], []
    for f, (centres, frame) in enumerate(zip(blobs, frames, strict=True)):
        index = np.asarray(frame.blob_index).reshape(-1, count)
        px = np.full((len(index), count, 2), np.nan)
        for c in range(count):
            used = index[:, c] >= 0
            px[used, c] = np.asarray(centres[c]).reshape(-1, 2)[index[used, c]]
        rows.append(px)
        which.append(np.full(len(index), f))
    if not rows:
        return np.zeros(0, dtype=int), np.zeros((0, count, 2))
    return np.concatenate(which), np.concatenate(rows)


def camera_errors_px(cameras: Sequence[Camera], blobs: list[list[np.ndarray]],
                     views: tuple[np.ndarray, np.ndarray], exclude: Sequence[str] = ()) -> dict[str, dict[str, float]]:
    """Per camera not in ``exclude``: ``error_px``, the median distance between the projections of points
    triangulated from the other cameras' views (leaving ``exclude`` out too) and their nearest blobs in this
    camera, over the pairs a RANSAC similarity fits (see the module docstring), NaN when fewer than
    `MIN_MATCHED` do; ``matched``, how many."""
    from mocap.optical.reconstruct import triangulate

    frame_of, px = views
    names = [c.name for c in cameras]
    out: dict[str, dict[str, float]] = {}
    for c, camera in enumerate(cameras):
        if camera.name in exclude:
            continue
        others = [k for k, n in enumerate(names) if k != c and n not in exclude]
        sub = np.full(px.shape, np.nan)
        sub[:, others] = px[:, others]
        enough = np.isfinite(sub[..., 0]).sum(axis=1) >= 2
        if enough.sum() < MIN_MATCHED:
            out[camera.name] = {"error_px": float("nan"), "matched": 0}
            continue
        points, _ = triangulate(cameras, sub[enough])
        projected = camera.project(points)
        nearest = np.full(projected.shape, np.nan)
        for f in np.unique(frame_of[enough]):
            rows = np.flatnonzero(frame_of[enough] == f)
            mine = np.asarray(blobs[f][c], dtype=float).reshape(-1, 2)
            if not len(mine):
                continue
            d = np.linalg.norm(projected[rows, None] - mine[None], axis=2)
            d = np.where(np.isfinite(d), d, np.inf)
            k = np.argmin(d, axis=1)
            close = d[np.arange(len(rows)), k] <= SEARCH_PX
            nearest[rows[close]] = mine[k[close]]
        ok = np.isfinite(nearest).all(axis=1) & np.isfinite(projected).all(axis=1)
        if ok.sum() < MIN_MATCHED:
            out[camera.name] = {"error_px": float("nan"), "matched": int(ok.sum())}
            continue
        p, q = projected[ok].astype(np.float32), nearest[ok].astype(np.float32)
        fit, inliers = cv2.estimateAffinePartial2D(p, q, method=cv2.RANSAC, ransacReprojThreshold=RANSAC_PX,
                                                   maxIters=2000, confidence=0.999)
        fitting = inliers.ravel().astype(bool) if fit is not None and inliers is not None else np.zeros(0, bool)
        if fitting.sum() < MIN_MATCHED:
            out[camera.name] = {"error_px": float("nan"), "matched": int(fitting.sum())}
            continue
        error = float(np.median(np.linalg.norm(q[fitting] - p[fitting], axis=1)))
        out[camera.name] = {"error_px": error, "matched": int(fitting.sum())}
    return out


def _baseline(extra: dict[str, Any], names: list[str]) -> tuple[dict[str, float], str]:
    """Each camera's calibration reprojection error (px) from the camera file's report, and where it came from."""
    report = extra.get("calibration")
    given = report.get("reprojection_px") if isinstance(report, dict) else None
    out: dict[str, float] = {}
    for name in names:
        value = given.get(name) if isinstance(given, dict) else None
        ok = isinstance(value, int | float) and np.isfinite(value) and value > 0
        out[name] = float(value) if ok else DEFAULT_BASELINE_PX      # type: ignore[arg-type]
    complete = isinstance(given, dict) and all(isinstance(given.get(n), int | float) for n in names)
    return out, "calibration.reprojection_px" if complete else f"default {DEFAULT_BASELINE_PX} px"


def _round(value: float | None, digits: int = 4) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), digits)
