"""Is the rig still calibrated? A camera bumped after calibration, found from the frames of a session.

`check_folder` reads a frames folder (a session, or a wand waved again) with the camera file's calibration,
reconstructs the markers (the bumped camera's blobs fail the reprojection gate, so the points come from the
others), matches each point's blobs in every camera (`mocap.optical.wand.marker_observations`: a camera the
reconstruction left out gets the blob nearest the point's projection), and judges every camera by the median
distance between what it saw and the triangulation of the OTHER cameras (`mocap.optical.wand.camera_errors_px`).
A camera whose error is above ``factor`` × its calibration's mean reprojection error (the camera file's
``calibration: reprojection_px``, which `python -m mocap.optical calibrate` writes; 0.3 px when the file has
none) and above ``min_px`` is named (`mocap.optical.wand.bumped_cameras`: one at a time, the suspect being the
camera without which the rest agree best).

    python -m mocap.optical check CAMERAS.yaml FRAMES_DIR [--background DIR] [--max-frames N]

prints one JSON object: ``bumped`` (names), and per camera ``error_px`` (against the others), ``calibration_px``,
``limit_px`` and ``ratio`` (error over calibration); the command's exit status is 1 when a camera is bumped.

Measured (`tests/mocap/optical/test_check.py`, 4 cameras of 640×512 px, 20 frames of 30 markers): a camera
turned 0.3° about its own centre (about 2.6 px in its image) is named, the others stay under their limits.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

FACTOR = 3.0            # a camera is bumped above this many times its calibration's reprojection error ...
MIN_PX = 0.5            # ... and above this (a calibration's 0.1 px times three is centroid noise)
DEFAULT_BASELINE_PX = 0.3   # a camera file without a calibration report: the wand calibration's goal
MAX_FRAMES = 200        # frames read (evenly spread over the folder): 200 of 40 markers is plenty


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
    from mocap.optical.wand import bumped_cameras, camera_errors_px, marker_observations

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
    observations = marker_observations(cameras, blobs, frames)
    views = np.isfinite(observations.centres_px).all(axis=2).sum(axis=1)
    judged = int((views >= 3).sum())
    if judged < 10:
        raise ValueError(f"{frames_dir}: {judged} markers seen by three cameras or more in {len(indices)} frames; "
                         "fix: record frames with markers (or a wand) in the middle of the volume, where three "
                         "cameras or more see them (a camera is judged against the triangulation of two others)")
    bumped = bumped_cameras(cameras, observations, factor=factor, baseline_px=baseline, min_px=min_px)
    errors = camera_errors_px(cameras, observations, exclude=bumped)
    for name in bumped:         # a bumped camera's own error, against the cameras that still agree
        errors[name] = camera_errors_px(cameras, observations, exclude=[b for b in bumped if b != name])[name]
    per_camera = {}
    for name in names:
        limit = max(factor * baseline[name], min_px)
        per_camera[name] = {"error_px": _round(errors.get(name)), "calibration_px": round(baseline[name], 4),
                            "limit_px": round(limit, 4), "ratio": _round(errors.get(name, np.nan) / baseline[name]),
                            "bumped": name in bumped}
    return {"ok": not bumped, "bumped": bumped, "cameras": per_camera, "frames": len(indices),
            "points": int(len(views)), "points_seen_by_3": judged, "baseline": source,
            "factor": factor, "min_px": min_px}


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
