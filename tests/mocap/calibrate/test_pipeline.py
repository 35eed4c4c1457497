"""Calibration end to end: a skeleton from a clean gym motion, and refusals that say what to record instead."""
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mocap.__main__ import main
from mocap.calibrate.naming import spoken
from mocap.calibrate.pipeline import CalibrationOptions, calibrate
from mocap.io import PointData, read_points, write_c3d
from mocap.poi import JOINT_POIS
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.skeleton import load_skeleton

CLEAN = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0, ghosts_per_s=0.0)


@pytest.fixture(scope="module")
def clean_trial():
    return simulate_trial(seed=1, seconds=8.0, artefacts=CLEAN)


@pytest.fixture(scope="module")
def clean_result(clean_trial):
    return calibrate(PointData(Path("clean.c3d"), clean_trial.rate_hz, [], clean_trial.points_mm))


def test_clean_gym_motion_gives_fifteen_pure_segments(clean_trial, clean_result):
    assert clean_result.ok, clean_result.problems
    assert len(clean_result.skeleton.segments) == 15
    assert len(clean_result.marker_names) == 36
    fragments = clean_result.fragments
    truth_segment = {}
    for f, m in enumerate(clean_result.fragment_marker):
        if m >= 0:
            channel = fragments.source_channel[:, f]
            frames = np.flatnonzero(channel >= 0)
            ids = Counter(clean_trial.identity[frames, channel[frames]]).most_common(1)[0][0]
            truth_segment.setdefault(m, set()).add(int(clean_trial.layout.segment_index[ids]))
    index = 0
    for segment in clean_result.skeleton.segments:
        parts = set()
        for _ in segment.markers:
            parts |= truth_segment[index]
            index += 1
        assert len(parts) == 1, segment.name


def test_error_of_formula_4_2_is_below_the_threshold(clean_result):
    assert 0 < clean_result.error_mm2 < 250
    assert clean_result.skeleton.calibration["error_mm2"] == pytest.approx(clean_result.error_mm2, abs=1e-3)


def test_joint_report_names_both_initialisers(clean_result):
    assert len(clean_result.joints) == 14
    for joint in clean_result.joints:
        assert {"local_cost", "closed_form", "closed_form_cost", "initialiser"} <= set(joint)
        if joint["initialiser"] in ("SCoRE", "sphere fit"):      # a rigid closed form is kept as it is
            assert joint["cost"] == joint["closed_form_cost"]
        else:                                                     # formula 3.4 refines the better start
            assert joint["cost"] <= min(joint["local_cost"], joint["closed_form_cost"] or np.inf) + 1e-6


def test_labelled_points_carry_every_marker_and_joint(clean_result):
    names, points = clean_result.labelled_points()
    assert len([n for n in names if n.startswith("JOINT:")]) == 14
    assert points.shape[1] == len(names) and points.shape[0] == 480


def test_a_still_subject_is_refused_with_what_to_record():
    still = simulate_trial(seed=2, motion="head", seconds=3.0, artefacts=CLEAN)
    still.points_mm[:] = still.points_mm[:1]          # nobody moves: every frame is the first
    result = calibrate(PointData(Path("still.c3d"), 60.0, [], still.points_mm))
    assert not result.ok and result.skeleton is None
    assert "no joint moved" in result.problems[0] and "gym motion" in result.problems[0]
    assert result.lacked_motion == list(JOINT_POIS)


def test_joints_the_patient_kept_still_are_named_in_the_refusal():
    trial = simulate_trial(seed=1, seconds=8.0, artefacts=CLEAN, still_joints=("knee_l", "elbow_r"))
    result = calibrate(PointData(Path("guarded.c3d"), trial.rate_hz, [], trial.points_mm))
    assert not result.ok
    assert sorted(result.summary()["lacked_motion"]) == ["elbow_r", "knee_l"]
    told = " ".join(result.problems)
    assert "the left shank could not be told from the thigh: the left knee barely moved" in told
    assert "the right forearm could not be told from the upper arm: the right elbow barely moved" in told
    assert "move the right elbow and the left knee through their range on their own" in told


def test_a_short_trial_and_too_few_markers_are_refused():
    short = simulate_trial(seed=3, seconds=1.0, artefacts=CLEAN)
    assert "at least 2 s" in calibrate(PointData(Path("s.c3d"), 60.0, [], short.points_mm)).problems[0]
    sparse = simulate_trial(seed=3, seconds=3.0, artefacts=CLEAN).points_mm[:, :3]
    assert "markers are visible" in calibrate(PointData(Path("t.c3d"), 60.0, [], sparse)).problems[0]


def test_cli_writes_skeleton_and_labelled_c3d(tmp_path, capsys, clean_trial):
    trial_path = tmp_path / "gym.c3d"
    write_c3d(trial_path, [f"M{c}" for c in range(clean_trial.points_mm.shape[1])], clean_trial.points_mm, 60.0)
    code = main(["calibrate", str(trial_path), "--out", str(tmp_path / "sk.yaml"),
                 "--labelled", str(tmp_path / "lab.c3d")])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["ok"] and report["chosen_trial"] == str(trial_path)
    assert {"error_mm2", "segments", "markers", "unused_marker_sets", "seconds"} <= set(report)
    skeleton = load_skeleton(tmp_path / "sk.yaml")
    labelled = read_points(tmp_path / "lab.c3d")
    assert labelled.frames == 480
    assert labelled.labels[:len(skeleton.marker_names)] == skeleton.marker_names


def test_cli_refuses_a_file_that_is_not_a_trial(tmp_path, capsys):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello")
    assert main(["calibrate", str(bad), "--out", str(tmp_path / "sk.yaml")]) == 2
    assert "C3D or TRC" in json.loads(capsys.readouterr().out)["error"]
    assert not (tmp_path / "sk.yaml").exists()


def test_real_static_trial_is_refused_naming_its_markers(shared_data, tmp_path, capsys):
    path = shared_data / "mocap" / "pycgm_Test_Static_trial.c3d"
    assert main(["calibrate", str(path), "--out", str(tmp_path / "sk.yaml")]) == 1
    report = json.loads(capsys.readouterr().out)
    assert "no joint moved" in report["problems"][0] and "LFHD" in report["problems"][0]
    assert any("26 channels the file declares to be model outputs" in w for w in report["warnings"])
    assert not (tmp_path / "sk.yaml").exists()


def test_use_labels_takes_the_files_markers_and_names(tmp_path, capsys, clean_trial):
    path = tmp_path / "labelled.c3d"
    write_c3d(path, clean_trial.layout.names, clean_trial.markers_mm, 60.0)
    assert main(["calibrate", str(path), "--out", str(tmp_path / "sk.yaml"), "--use-labels"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["markers"] == 36
    skeleton = load_skeleton(tmp_path / "sk.yaml")
    assert sorted(skeleton.marker_names) == sorted(clean_trial.layout.names)
    # Every segment holds the markers of one body part, named as in the file.
    for segment in skeleton.segments:
        assert len({name.rsplit("_", 1)[0] for name in (m.name for m in segment.markers)}) == 1, segment.name


def test_one_unreadable_trial_does_not_stop_the_others(tmp_path, capsys, clean_trial):
    good = tmp_path / "gym.c3d"
    write_c3d(good, [f"M{c}" for c in range(clean_trial.points_mm.shape[1])], clean_trial.points_mm, 60.0)
    bad = tmp_path / "broken.c3d"
    bad.write_text("not a c3d")
    assert main(["calibrate", str(bad), str(good), "--out", str(tmp_path / "sk.yaml")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["chosen_trial"] == str(good) and "broken.c3d" in report["unreadable"][0]


def test_a_body_in_two_large_parts_is_refused_not_cut():
    from mocap.calibrate.topology import largest_connected
    frag = np.full((100, 4, 3), 1.0)
    segments = [[[0]], [[1]], [[2]], [[3]]]
    costs = np.full((4, 4), np.inf)
    costs[0, 1] = costs[1, 0] = costs[2, 3] = costs[3, 2] = 1.0       # two halves, never joined
    kept, _, parts = largest_connected(frag, segments, costs)
    assert kept is None and len(parts) == 2
    frag[50:, 3] = np.nan                                            # a small stray joins nothing: pooled
    costs[2, 3] = costs[3, 2] = np.inf
    costs[1, 2] = costs[2, 1] = 1.0
    kept, kept_costs, stray = largest_connected(frag, segments, costs)
    assert len(kept) == 3 and stray == [[3]] and kept_costs.shape == (3, 3)


# Each seed exercises one kind of trouble (docs/mocap/decisions.md tells what each once showed); two run by
# default, the others with the slow cases.
SLOW = pytest.mark.slow


@pytest.mark.parametrize("seed", [
    pytest.param(12, marks=SLOW),   # a hand marker seen briefly while the wrist hardly moves: rigid with the forearm
    pytest.param(5, marks=SLOW),    # a foot in three pieces, one of whose tracks runs onto a reflection at its end
    17,                             # a foot and a hand in pieces beside a shank and a forearm in pieces too
    pytest.param(18, marks=SLOW),   # a hand marker seen only in the T-pose, while the rest of the hand is hidden
    47,                             # a two-marker pelvis whose markers swap across a gap: the hip they misplace
                                    # must not judge them
    pytest.param(45, marks=SLOW),   # a hip placed right only once doubtful joints are placed again
    pytest.param(46, marks=SLOW),   # three pelvis markers in five tracks, one linked on to another marker
])
def test_a_subject_with_occlusions_ghosts_and_brief_tracks_is_calibrated_right(seed):
    # At the benchmark's artefacts: every marker must end up on its own body part, every joint in place.
    trial = simulate_trial(seed=seed, seconds=20.0)
    result = calibrate(PointData(Path(f"subject{seed}"), trial.rate_hz, [], trial.points_mm))
    assert result.ok, result.problems
    assert result.skeleton.template == "full_body"
    names = trial.body.names
    present = np.isfinite(result.fragments.positions_mm[:, :, 0])
    for m, marker in enumerate(result.marker_names):
        for f in np.flatnonzero(result.fragment_marker == m):
            frames = np.flatnonzero(result.fragments.source_channel[:, f] >= 0)
            identity = Counter(trial.identity[frames, result.fragments.source_channel[frames, f]]).most_common(1)[0][0]
            segment = next(s.name for s in result.skeleton.segments if marker in [k.name for k in s.markers])
            assert names[trial.layout.segment_index[identity]] == segment, (marker, present[:, f].sum())
    for name, centres in result.joint_centres_mm.items():
        truth = trial.joint_centres_mm[:, trial.body.index(name if name != "lower_torso" else "upper_torso")]
        assert np.nanmedian(np.linalg.norm(centres - truth, axis=1)) < 10.0, name


def test_one_segment_fitting_worse_than_its_limit_refuses_the_skeleton(clean_trial, clean_result):
    # The whole skeleton's error passes; its worst segment does not: the refusal names that segment.
    errors = clean_result.skeleton.calibration["segment_errors_mm2"]
    worst = max(errors, key=lambda name: errors[name] or 0.0)
    limit = 0.5 * (errors[worst] + sorted(v or 0.0 for v in errors.values())[-2])   # between the worst two
    strict = calibrate(PointData(Path("clean.c3d"), clean_trial.rate_hz, [], clean_trial.points_mm),
                       CalibrationOptions(max_segment_error_mm2=limit))
    assert not strict.ok
    assert any(f"1 segment(s) fit their markers worse than the {limit:g} mm²" in p and worst in p
               for p in strict.problems), strict.problems
    # Its lead, the line the calibration table shows, names the segment in words and fits that line.
    lead = next(p for p in strict.problems if worst in p).split(";")[0]
    assert lead == f"the {spoken(worst)} fits its markers poorly" and len(lead) <= 80, lead


def test_a_joint_never_estimable_refuses_the_skeleton_with_what_to_do(clean_trial, monkeypatch):
    # A joint placed in no frame at all refuses the trial rather than crash it; no cheap trial has one: blank one.
    from mocap.calibrate import joint_placement
    estimate_all = joint_placement.estimate_all_joints

    def one_joint_unplaced(frag, segments, edges):
        estimates = estimate_all(frag, segments, edges)
        first = next(iter(estimates))
        estimates[first].centres_mm[:] = np.nan
        return estimates
    monkeypatch.setattr(joint_placement, "estimate_all_joints", one_joint_unplaced)
    result = calibrate(PointData(Path("clean.c3d"), clean_trial.rate_hz, [], clean_trial.points_mm))
    assert not result.ok and result.skeleton is None
    assert "1 joint(s) could not be placed" in result.problems[0] and "keep every marker in view" in result.problems[0]


def test_a_real_trial_that_never_stood_in_a_tpose_is_refused_not_named_by_chance(shared_data):
    # pyCGM's movement trial (2.7 s, a descent, arms hanging still) gives a tree shaped like an upper body with a
    # pelvis, and its cheapest reading named the legs as arms: only the bones' directions say no T-pose was held.
    from bench.real_labels import is_model_output
    data = read_points(shared_data / "mocap" / "pycgm_Test_Movement_trial.c3d")
    cameras_saw = [k for k, label in enumerate(data.labels) if not is_model_output(label)]
    data = PointData(data.path, data.rate_hz, [data.labels[k] for k in cameras_saw], data.points_mm[:, cameras_saw],
                     data.units)
    result = calibrate(data, CalibrationOptions(up=(0.0, 0.0, 1.0), rigid_mm=8.0))
    assert not result.ok
    assert any(problem.startswith("did not start in a T-pose") for problem in result.problems)
