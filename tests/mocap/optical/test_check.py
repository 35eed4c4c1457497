"""python -m mocap.optical check: a camera turned after calibration is named with its error; an untouched rig
passes; bad input gets the fix."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.optical.__main__ import main
from mocap.optical.cameras import save_cameras
from mocap.optical.check import check_folder
from mocap.optical.frames import write_frame
from mocap.optical.simulate import render, ring_of_cameras

WIDTH, HEIGHT = 640, 512
FRAMES = 20


def turned(camera, degrees):
    """The camera turned about its own vertical image axis by ``degrees``, its centre kept."""
    R = Rotation.from_euler("y", degrees, degrees=True).as_matrix() @ camera.R
    return replace(camera, R=R, t=-R @ camera.centre_mm)


def markers(seed=0):
    """(FRAMES, 30, 3) mm: markers drifting in the middle of the volume in pairs 60-100 mm apart (a body's
    neighbours: a hidden marker's projection lands near its partner's blob)."""
    rng = np.random.default_rng(seed)
    start = rng.uniform([-1000, -1000, 300], [1000, 1000, 1700], (15, 3))
    offset = rng.normal(size=(15, 3))
    offset *= rng.uniform(60, 100, (15, 1)) / np.linalg.norm(offset, axis=1, keepdims=True)
    start = np.concatenate([start, start + offset])
    velocity = rng.normal(scale=8.0, size=(30, 3))
    return start[None] + np.arange(FRAMES)[:, None, None] * velocity[None]


def write_frames(root: Path, cameras, points, seed=0, hidden=1 / 3) -> Path:
    """Rendered frames, each camera missing a random ``hidden`` share of the markers (as a body hides them)."""
    rng = np.random.default_rng(seed)
    for f, frame in enumerate(points):
        for camera in cameras:
            seen = rng.random(len(frame)) >= hidden
            write_frame(root, camera.name, f, render(camera, frame[seen], rng=rng, centroid_noise_px=0.1))
    return root


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    root = tmp_path_factory.mktemp("check")
    truth = ring_of_cameras(4, WIDTH, HEIGHT, seed=1)
    calibration = {"method": "wand", "reprojection_px": {c.name: 0.12 for c in truth}}
    save_cameras(root / "cameras.yaml", truth, extra={"units": "mm", "calibration": calibration})
    points = markers()
    write_frames(root / "still", truth, points)
    bumped = list(truth)
    bumped[2] = turned(truth[2], 0.3)
    write_frames(root / "bumped", bumped, points, seed=1)
    return root


def test_a_turned_camera_is_named_with_its_error(lab, capsys) -> None:
    status = main(["check", str(lab / "cameras.yaml"), str(lab / "bumped")])
    result = json.loads(capsys.readouterr().out)
    assert status == 1
    assert result["bumped"] == ["cam3"] and not result["ok"]
    cam3 = result["cameras"]["cam3"]
    assert cam3["bumped"] and cam3["error_px"] > cam3["limit_px"] and cam3["calibration_px"] == 0.12
    # 0.3 degrees at f = 500 px is 2.6 px; the error against the other cameras is of that order
    assert 1.0 < cam3["error_px"] < 5.0
    for name in ("cam1", "cam2", "cam4"):
        assert not result["cameras"][name]["bumped"]
        assert result["cameras"][name]["error_px"] < result["cameras"][name]["limit_px"]
    assert result["baseline"] == "calibration.reprojection_px" and result["frames"] == FRAMES


def test_an_untouched_rig_passes(lab) -> None:
    result = check_folder(lab / "cameras.yaml", lab / "still")
    assert result["ok"] and result["bumped"] == []
    assert max(c["error_px"] for c in result["cameras"].values()) < 0.5
    assert result["points_seen_by_3"] >= 5 * FRAMES
    assert min(c["matched"] for c in result["cameras"].values()) >= 5 * FRAMES


def test_a_file_without_a_calibration_report_uses_the_default(lab, tmp_path) -> None:
    cameras = ring_of_cameras(4, WIDTH, HEIGHT, seed=1)
    save_cameras(tmp_path / "plain.yaml", cameras)
    result = check_folder(tmp_path / "plain.yaml", lab / "bumped")
    assert result["baseline"].startswith("default") and result["bumped"] == ["cam3"]


def test_frames_without_markers_are_refused_with_the_fix(lab, tmp_path, capsys) -> None:
    cameras = ring_of_cameras(4, WIDTH, HEIGHT, seed=1)
    write_frames(tmp_path / "empty", cameras, np.zeros((3, 0, 3)))
    status = main(["check", str(lab / "cameras.yaml"), str(tmp_path / "empty")])
    err = capsys.readouterr().err.strip().splitlines()
    # (the progress bar went before it)
    assert status == 2 and err[-1].startswith("check: ") and "fix:" in err[-1] and "three cameras" in err[-1]


def test_a_missing_camera_folder_is_named(lab, tmp_path, capsys) -> None:
    cameras = ring_of_cameras(4, WIDTH, HEIGHT, seed=1)
    write_frames(tmp_path / "frames", cameras[:3], markers()[:2])        # no cam4
    status = main(["check", str(lab / "cameras.yaml"), str(tmp_path / "frames")])
    err = capsys.readouterr().err
    assert status == 2 and "cam4" in err and "no such folder" in err and "fix:" in err
