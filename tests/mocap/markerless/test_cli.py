"""python -m mocap.markerless detect|fuse|align on files written from the synthetic walk-through."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.markerless.__main__ import main
from mocap.markerless.csv_io import read_long_csv, write_long_csv
from mocap.markerless.joints import JOINTS

from .fusion.synthetic import Sensor, Walker

ROOT = Path(__file__).resolve().parents[3]
IMAGES = ROOT.parent / "shared" / "data" / "images"


def cells_on_their_own_clocks(tmp_path, seed=1, duration_s=9.0):
    """Three sensors of the walk-through, each sampling at 30 Hz at its own phase; the truth at 120 Hz."""
    sensors = [Sensor(f"k{k}", (x, 3.0, 1.3), -np.pi / 2, seed=seed * 10 + k) for k, x in enumerate((-2.5, 0.0, 2.5))]
    walker = Walker((-4.5, 0.0), 0.0, 1.0, 0.0, duration_s)
    paths = []
    for k, sensor in enumerate(sensors):
        times, positions, confidence = [], [], []
        for i in range(int(duration_s * 30)):
            t = i / 30 + k / 90
            message = sensor.observe(t, {1: walker.joints(t)})
            if message.people:
                times.append(t)
                positions.append(message.people[0].positions_m)
                confidence.append(message.people[0].confidence)
        path = tmp_path / f"{sensor.name}.csv"
        write_long_csv(path, times, np.array(positions), np.array(confidence))
        paths.append(path)
    return paths, walker


def fused_error(path, walker):
    fused = read_long_csv(path)
    positions, confidence = fused.people[0]
    truth = np.array([walker.joints(t) for t in fused.times_s])
    return float(np.nanmean(np.linalg.norm(positions - truth, axis=2)))


def test_fuse_cells_whose_times_do_not_line_up(tmp_path, capsys):
    paths, walker = cells_on_their_own_clocks(tmp_path)
    errors = {}
    for method in ("thesis", "best"):
        out = tmp_path / f"fused_{method}.csv"
        assert main(["fuse", *map(str, paths), "--out", str(out), "--method", method]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["method"] == method and summary["people"] == 1 and summary["frames"] > 250
        assert summary["rate_hz"] == pytest.approx(30.0, abs=0.01) and len(summary["cells"]) == 3
        assert summary["merge_ms_per_frame"] > 0
        errors[method] = fused_error(out, walker)
    singles = []
    for path in paths:
        cell = read_long_csv(path)
        truth = np.array([walker.joints(t) for t in cell.times_s])
        singles.append(float(np.nanmean(np.linalg.norm(cell.people[0][0] - truth, axis=2))))
    # measured (seed 1): single 0.100-0.105 m, thesis 0.087 m, best 0.084 m
    assert errors["best"] < errors["thesis"] < min(singles)


def test_fuse_an_empty_cell_and_a_cell_with_one_joint(tmp_path, capsys):
    empty = tmp_path / "empty.csv"
    empty.write_text("time_s,joint,x_m,y_m,z_m,confidence\n")
    one = tmp_path / "one.csv"
    one.write_text("time_s,joint,x_m,y_m,z_m,confidence\n" + "".join(
        f"{k / 30:.4f},left_wrist,{k / 100:.3f},0,1,1\n" for k in range(10)))
    out = tmp_path / "fused.csv"
    assert main(["fuse", str(empty), str(one), "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["people"] == 1 and summary["joints_fused"] == {"1": 1}
    assert main(["fuse", str(empty), "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 0


def test_fuse_a_bad_file_exits_2_naming_file_line_and_fix(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,joint,x_m,y_m,z_m,confidence\n0.0,pelvis,0,0,1,high\n")
    assert main(["fuse", str(bad), "--out", str(tmp_path / "o.csv")]) == 2
    error = capsys.readouterr().err
    assert str(bad) in error and "line 2" in error and "fix:" in error


def test_align_reports_the_transform_from_b_to_a(tmp_path, capsys):
    paths, _ = cells_on_their_own_clocks(tmp_path, seed=2)
    turn = Rotation.from_euler("z", -30, degrees=True)
    shift = np.array([2.5, 0.0, 0.0])
    b = read_long_csv(paths[1])
    positions, confidence = b.people[0]
    own = turn.inv().apply((positions - shift).reshape(-1, 3)).reshape(positions.shape)
    write_long_csv(tmp_path / "b_own.csv", b.times_s, own, confidence)
    assert main(["align", str(paths[0]), str(tmp_path / "b_own.csv")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= {"rotation", "translation_m", "rms_m"}
    assert np.degrees((Rotation.from_matrix(result["rotation"]) * turn.inv()).magnitude()) < 3.0
    # the synthetic sensors' own extrinsic errors (1 cm, 0.5° each, 0.5° being 2.6 cm at 3 m) are part of what align
    # measures here, from a straight walk; the accuracy itself is test_extrinsics's (measured: 14.5 cm)
    assert np.linalg.norm(np.array(result["translation_m"]) - shift) < 0.2
    lonely = tmp_path / "lonely.csv"
    lonely.write_text("time_s,joint,x_m,y_m,z_m,confidence\n100,pelvis,0,0,1,1\n")
    assert main(["align", str(paths[0]), str(lonely)]) == 2
    assert "fix:" in capsys.readouterr().err


def test_detect_without_an_image_or_mediapipe_says_how_to_fix(tmp_path, capsys):
    code = main(["detect", str(tmp_path / "none.jpg")])
    assert code == 2 and "fix:" in capsys.readouterr().err


@pytest.mark.skipif(not IMAGES.is_dir(), reason="../shared/data/images is not here (the shared data set)")
def test_detect_an_image_gives_coco_keypoints(tmp_path):
    pytest.importorskip("mediapipe", reason="mediapipe is not installed (see the README)")
    image = IMAGES / "mediapipe_samples_pose_test_image.jpg"
    out = tmp_path / "pose.json"
    done = subprocess.run([sys.executable, "-m", "mocap.markerless", "detect", str(image), "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["width"] > 0 and result["people"]
    assert {"nose", "left_eye", "right_ankle"} <= set(result["people"][0]["keypoints"])


def test_fuse_from_the_command_line_json_on_stdout_progress_on_stderr(tmp_path):
    path = tmp_path / "c.csv"
    rows = np.full((20, len(JOINTS), 3), np.nan)
    conf = np.zeros((20, len(JOINTS)))
    rows[:, 0] = [[k / 30, 0, 1] for k in range(20)]
    conf[:, 0] = 1
    write_long_csv(path, np.arange(20) / 30, rows, conf)
    done = subprocess.run([sys.executable, "-m", "mocap.markerless", "fuse", str(path),
                           "--out", str(tmp_path / "f.csv")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["frames"] == 20


def test_detect_a_file_that_is_no_image_exits_2(tmp_path, capsys):
    pytest.importorskip("cv2", reason="OpenCV is not installed")
    fake = tmp_path / "fake.jpg"
    fake.write_text("not an image")
    assert main(["detect", str(fake)]) == 2
    error = capsys.readouterr().err
    assert str(fake) in error and "fix:" in error
