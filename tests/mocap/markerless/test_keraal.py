"""KERAAL's RTK trial from the Kinect, the optical system and BlazePose (../shared/data/kinect): time-aligned,
placed in the optical lab, and the game's measures compared; the file readers' errors; the sync and fits on
synthetic data."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.markerless.keraal import (
    MEASURES,
    POINTS,
    VICON_ROW_VALUES,
    KeraalError,
    compare_folder,
    find_sync,
    fit_points,
    format_table,
    keraal_files,
    main,
    read_blazepose_json,
    read_vicon_file,
)

KINECT = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "kinect"
needs_data = pytest.mark.skipif(len(keraal_files(KINECT)) < 3, reason=f"the shared KERAAL files are absent ({KINECT})")


@pytest.fixture(scope="module")
def comparison():
    return compare_folder(KINECT, "RTK", "P1T1")


@needs_data
def test_the_three_systems_are_aligned_in_time(comparison):
    summary = comparison.summary()
    vicon, blazepose = summary["sync"]["vicon"], summary["sync"]["blazepose"]
    assert 58.0 < vicon["rate_hz"] < 62.0                      # the optical system's rate, not stored: found (~60)
    assert abs(vicon["offset_s"]) < 0.2 and vicon["correlation"] > 0.7
    assert blazepose["rate_hz"] == pytest.approx(30.0, abs=0.6)  # the video's frames
    assert abs(blazepose["offset_s"]) < 0.2 and blazepose["correlation"] > 0.8
    assert summary["frames"] >= 180 and summary["duration_s"] > 6.0


@needs_data
def test_the_kinect_is_placed_in_the_optical_lab(comparison):
    placement = comparison.kinect_placement()
    # In front of the seated subject (who faces +x), looking back at them, about 3 m away and tilted down a little.
    x, y, z = placement["position_m"]
    assert 2.5 < x < 4.5 and abs(y) < 0.6 and 1.0 < z < 2.0
    assert abs(abs(placement["yaw_deg"]) - 180.0) < 15.0
    assert -20.0 < placement["pitch_deg"] < 0.0
    rows = {(r["measure"], r["system"]): r for r in comparison.table()}
    # Points the Kinect tracks well stay within about 10 cm of the ART targets once their constant offset is out.
    for point in ("head", "hips", "thigh_l", "thigh_r", "hand_r"):
        assert rows[(f"position.{point}_m", "kinect")]["rms_about_mean"] < 0.1, point


@needs_data
def test_the_game_measures_are_compared(comparison):
    table = comparison.table()
    measure_rows = [r for r in table if not r["measure"].startswith("position.")]
    assert {(r["measure"], r["system"]) for r in measure_rows} == \
        {(m, s) for m, _ in MEASURES for s in ("kinect", "blazepose")}
    assert {r["measure"] for r in table if r["measure"].startswith("position.")} == {f"position.{p}_m" for p in POINTS}
    rows = {(r["measure"], r["system"]): r for r in measure_rows}
    # The reach game's number: the peak hand height, the Kinect within 3 cm of the optical system.
    for side in ("l", "r"):
        row = rows[(f"hand_{side}.height_m", "kinect")]
        assert abs(row["peak_system"] - row["peak_reference"]) < 0.03
        assert 1.1 < row["peak_reference"] < 1.4                        # hands raised above the seated head
    assert rows[("hand_r.height_m", "kinect")]["r"] > 0.95
    # The exercise is a trunk rotation: every system sees it (strong correlation), the Kinect under-reads its range.
    for system in ("kinect", "blazepose"):
        assert rows[("trunk.rotation_deg", system)]["r"] > 0.9
    rotation = rows[("trunk.rotation_deg", "kinect")]
    assert rotation["range_reference"] > 80.0 and rotation["range_system"] < rotation["range_reference"]
    # No head rotation from a Kinect: said, not made up.
    head = rows[("head.rotation_deg", "kinect")]
    assert head["rms"] is None and "no orientation" in head["note"]
    assert rows[("head.rotation_deg", "blazepose")]["rms"] is not None
    assert "left arm/forearm targets swapped" in comparison.notes["vicon_target_check"]
    markdown = format_table(table)
    assert markdown.count("\n") == len(measure_rows) + 1 and "| trunk.rotation_deg | kinect |" in markdown
    json.dumps(table)


@needs_data
def test_command_line_prints_json(capsys, monkeypatch, comparison):
    import mocap.markerless.keraal as keraal
    monkeypatch.setattr(keraal, "compare_folder", lambda folder, exercise, trial: comparison)   # computed once
    assert main([str(KINECT), "--markdown"]) == 0
    assert "| hand_l.height_m | kinect |" in capsys.readouterr().out
    assert main([str(KINECT), "--exercise", "RTK"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["trial"] == "RTK-P1T1" and len(out["table"]) == 2 * (len(MEASURES) + len(POINTS))


def test_missing_files_are_named(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert "no kinect or vicon file for RTK P1T1; fix" in capsys.readouterr().err
    with pytest.raises(KeraalError, match="none.txt: no such file"):
        read_vicon_file(tmp_path / "none.txt")
    bad = tmp_path / "vicon.txt"
    bad.write_text(" ".join(["1"] * VICON_ROW_VALUES) + "\n1 2 3\n")
    with pytest.raises(KeraalError, match=rf"vicon.txt: line 2: 3 numbers, a KERAAL Vicon row has {VICON_ROW_VALUES}"):
        read_vicon_file(bad)
    notjson = tmp_path / "bp.json"
    notjson.write_text("{")
    with pytest.raises(KeraalError, match="bp.json: not JSON"):
        read_blazepose_json(notjson)
    notjson.write_text('{"frames": {}}')
    with pytest.raises(KeraalError, match="field 'positions': missing or empty"):
        read_blazepose_json(notjson)


def test_blazepose_missing_landmarks_and_lost_vicon_targets_are_nan(tmp_path):
    bp = tmp_path / "bp.json"
    bp.write_text(json.dumps({"positions": {"2.0": {"Nose": [0.5, 0.4, -0.1], "Left_ear": [0.5, None, 0.0]},
                                            "1.0": {"Nose": [0.5, 0.4, -0.1]}}}))
    recording = read_blazepose_json(bp)
    assert recording.frames.tolist() == [1.0, 2.0]
    assert np.isfinite(recording.landmarks[1, 0]).all() and np.isnan(recording.landmarks[1, 7]).any()
    row = np.ones((17, 7))
    row[3] = 0.0                                                  # a lost target: zeros
    vicon = tmp_path / "v.txt"
    vicon.write_text(" ".join(map(str, row.ravel())) + "\n")
    read = read_vicon_file(vicon)
    assert np.isnan(read.positions_m[0, 3]).all() and np.isfinite(read.positions_m[0, 2]).all()
    assert np.allclose(np.linalg.norm(read.orientations_xyzw[0, 2]), 1.0)


def test_sync_finds_rate_and_offset():
    t = np.arange(0, 6, 1 / 30)
    rng = np.random.default_rng(3)
    wave = np.cumsum(rng.normal(size=(len(t) * 4, 2)), axis=0)        # a random walk: no periodic ambiguity

    def signal(times):
        return np.column_stack([np.interp(times, np.arange(len(wave)) / 120.0, wave[:, c]) for c in range(2)])

    reference = signal(t + 1.0)
    frames = np.arange(int(6 * 100))
    other = signal(frames / 100.0 + 0.7)                               # 100 Hz, its frame 0 0.3 s before ours
    sync = find_sync(t, reference, frames, other, np.arange(80.0, 120.0, 2.0), np.arange(-1.0, 1.0, 1 / 30))
    assert sync.rate_hz == pytest.approx(100.0, abs=0.5) and sync.offset_s == pytest.approx(-0.3, abs=0.02)


def test_fits_recover_rigid_and_similarity_transforms_despite_outliers():
    rng = np.random.default_rng(5)
    own = rng.normal(size=(300, 3))
    turn = Rotation.from_euler("zyx", [170.0, -9.0, 2.0], degrees=True).as_matrix()
    lab = own @ turn.T + [3.5, 0.1, 1.6] + rng.normal(0, 0.005, own.shape)
    lab[:20] += rng.normal(0, 1.0, (20, 3))                           # tracking failures
    own[5] = np.nan
    rigid = fit_points(own, lab)
    assert np.allclose(rigid.rotation, turn, atol=0.01) and np.allclose(rigid.translation_m, [3.5, 0.1, 1.6], atol=0.01)
    similar = fit_points(own / 1.6, lab, scale=True)
    assert similar.scale == pytest.approx(1.6, rel=0.01)
    with pytest.raises(KeraalError, match="at least 3 needed"):
        fit_points(own[:2], lab[:2])
