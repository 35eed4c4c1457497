"""python -m mocap.optical: simulate, calibrate and reconstruct a small session; bad input gets file, field, fix."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mocap.io import read_points
from mocap.optical.__main__ import main
from mocap.optical.frames import write_frame

WIDTH, HEIGHT = 640, 512


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mocap.optical", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("lab")
    done = run_cli("simulate", "--cameras", "4", "--out", str(out), "--seconds", "1", "--rate", "30",
                   "--width", str(WIDTH), "--height", str(HEIGHT), "--lframe-frames", "10")
    assert done.returncode == 0, done.stderr
    return out, json.loads(done.stdout)


def one_line_error(stderr: str, *words: str) -> None:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_simulate_writes_a_session_and_says_so(session) -> None:
    out, summary = session
    assert summary["frames"] == 30 and summary["camera_count"] == 4 and summary["width"] == WIDTH
    assert summary["l_frame_frames"] == 10 and len(list((out / "lframe" / "cam1").iterdir())) == 10
    for name in ("cameras.yaml", "intrinsics.yaml", "truth.npz", "frames", "wand", "background", "lframe"):
        assert (out / name).exists(), name


def test_calibrate_then_reconstruct_from_the_command_line(session, tmp_path) -> None:
    out, _ = session
    calibrated = tmp_path / "calibrated.yaml"
    done = run_cli("calibrate", str(out / "wand"), "--wand-mm", "500", "--intrinsics", str(out / "intrinsics.yaml"),
                   "--out", str(calibrated), "--floor", str(out / "lframe"), "--background", str(out / "background"))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert set(report["reprojection_px"]) == {"cam1", "cam2", "cam3", "cam4"}
    assert max(report["reprojection_px"].values()) < 0.5 and calibrated.exists()

    points = tmp_path / "points.c3d"
    done = run_cli("reconstruct", str(calibrated), str(out / "frames"), "--rate", "30", "--out", str(points),
                   "--background", str(out / "background"))
    assert done.returncode == 0, done.stderr
    assert "reconstruct" in done.stderr                       # the progress bar went to stderr
    summary = json.loads(done.stdout)
    assert {"frames", "points_per_frame", "mean_reprojection_px", "ms_per_frame", "skipped_frames",
            "out"} <= set(summary)
    assert summary["frames"] == 30 and summary["skipped_frames"] == 0 and summary["out"] == str(points)
    assert summary["points_per_frame"] > 25 and summary["mean_reprojection_px"] < 0.5
    data = read_points(points)
    assert data.points_mm.shape[:2] == (30, summary["channels"]) and data.labels[0] == "P001"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]       # the C3D's temporary file is gone


def test_reconstructed_points_lie_on_the_simulated_markers(session, tmp_path, capsys) -> None:
    out, _ = session
    points = tmp_path / "points.c3d"
    truth = np.load(out / "truth.npz")["points_mm"]
    near = {}
    for flags in ([], ["--no-tracking"]):
        assert main(["reconstruct", str(out / "cameras.yaml"), str(out / "frames"), "--rate", "30", "--out",
                     str(points), "--background", str(out / "background"), *flags]) == 0
        assert json.loads(capsys.readouterr().out)["tracked"] == (not flags)
        found = read_points(points).points_mm
        distances = []
        for f in range(len(truth)):
            got = found[f][np.isfinite(found[f]).all(axis=1)]
            distances.append(np.linalg.norm(got[:, None] - truth[f][None], axis=2).min(axis=1))
        near[bool(flags)] = np.concatenate(distances)
    for distance in near.values():
        # 640x512 images: 0.2 px is ~2 mm across a ray; rendered blobs, merged and hidden ones included
        assert np.median(distance) < 4.0 and np.mean(distance < 10.0) > 0.8
    # frames in order (the default) find at least about as many markers as frames alone
    assert (near[False] < 10.0).sum() >= 0.98 * (near[True] < 10.0).sum()


def test_a_camera_file_with_a_non_rotation_is_refused_with_file_field_and_fix(session, tmp_path) -> None:
    out, _ = session
    doc = yaml.safe_load((out / "cameras.yaml").read_text())
    doc["cameras"][1]["R"][0] = [-v for v in doc["cameras"][1]["R"][0]]        # det -1
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    done = run_cli("reconstruct", str(bad), str(out / "frames"), "--rate", "30", "--out", str(tmp_path / "p.c3d"))
    assert done.returncode == 2 and done.stdout == ""
    one_line_error(done.stderr, str(bad), "cameras[1].R", "not a rotation", "fix:")
    assert not (tmp_path / "p.c3d").exists()


def test_a_camera_missing_from_the_frames_folder_is_named(session, tmp_path, capsys) -> None:
    out, _ = session
    frames = tmp_path / "frames"
    frames.mkdir()
    for name in ("cam1", "cam2", "cam4"):                  # cam3 was not recorded
        (frames / name).symlink_to(out / "frames" / name, target_is_directory=True)
    assert main(["reconstruct", str(out / "cameras.yaml"), str(frames), "--rate", "30",
                 "--out", str(tmp_path / "p.c3d")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    one_line_error(captured.err, str(frames / "cam3"), "camera 'cam3'", "no such folder", "fix:")
    assert not (tmp_path / "p.c3d").exists()


def test_frames_of_another_size_are_refused(session, tmp_path, capsys) -> None:
    out, _ = session
    frames = tmp_path / "frames"
    for name in ("cam1", "cam2", "cam3", "cam4"):
        size = (HEIGHT // 2, WIDTH // 2) if name == "cam2" else (HEIGHT, WIDTH)
        write_frame(frames, name, 0, np.zeros(size, dtype=np.uint8))
    assert main(["reconstruct", str(out / "cameras.yaml"), str(frames), "--rate", "30",
                 "--out", str(tmp_path / "p.c3d")]) == 2
    one_line_error(capsys.readouterr().err, str(frames / "cam2" / "000000.png"), f"expected {WIDTH}×{HEIGHT}",
                   "fix:")


def test_other_bad_input_exits_2_with_one_line(session, tmp_path, capsys) -> None:
    out, _ = session
    assert main(["reconstruct", str(tmp_path / "none.yaml"), str(out / "frames"), "--rate", "30",
                 "--out", str(tmp_path / "p.c3d")]) == 2
    one_line_error(capsys.readouterr().err, "none.yaml", "no such file", "fix:")
    assert main(["calibrate", str(out / "wand"), "--wand-mm", "-5", "--intrinsics", str(out / "intrinsics.yaml"),
                 "--out", str(tmp_path / "c.yaml")]) == 2
    one_line_error(capsys.readouterr().err, "calibrate:", str(out / "wand"))
    with pytest.raises(SystemExit) as exit_:
        main(["reconstruct", str(out / "cameras.yaml"), str(out / "frames"), "--rate", "0", "--out", "p.c3d"])
    assert exit_.value.code == 2
    assert "--rate" in capsys.readouterr().err


def test_simulate_help_says_how_big_a_run_gets(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "GB" in text and "default 2" in text


def test_a_three_marker_wand_with_even_spacings_is_refused(tmp_path, capsys) -> None:
    (tmp_path / "wand" / "cam1").mkdir(parents=True)
    status = main(["calibrate", str(tmp_path / "wand"), "--wand-mm", "250,250", "--out", str(tmp_path / "c.yaml")])
    one_line_error(capsys.readouterr().err, "calibrate:", "too alike", "fix:")
    assert status == 2 and not (tmp_path / "c.yaml").exists()


def test_calibrate_without_intrinsics_needs_camera_folders(tmp_path, capsys) -> None:
    (tmp_path / "wand").mkdir()
    status = main(["calibrate", str(tmp_path / "wand"), "--wand-mm", "500", "--out", str(tmp_path / "c.yaml")])
    one_line_error(capsys.readouterr().err, "calibrate:", "0 camera folder(s)", "--intrinsics")
    assert status == 2
