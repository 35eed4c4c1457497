"""bench/markerless.py at a tiny size: every part runs, reports ours beside its baseline, and the figures make sense."""
import json

import numpy as np
import pytest

from bench import markerless, markerless_measures


@pytest.fixture(scope="module")
def quick():
    return markerless.run(quick=True, parts=("walk", "merge"))


def test_the_walk_through_scores_both_fusers_against_the_best_sensor_on_the_same_frames(quick):
    json.dumps(quick)
    accuracy = quick["walk_through"]["accuracy_same_frames"]
    errors = accuracy["error_m"]
    assert errors["best_sensor"]["n"] == errors["filtered"]["n"] == errors["thesis"]["n"] > 500
    assert 0.005 < errors["filtered"]["mean"] < errors["best_sensor"]["mean"] < 0.2
    assert set(accuracy["per_joint_mean_m"]) == set(markerless.JOINTS)
    assert set(accuracy["by_best_sensor_confidence"]) == {"tracked", "inferred"}
    for fuser in markerless.FUSERS:
        handover = quick["walk_through"]["handover"][fuser]
        assert handover["handovers"] >= 2 and handover["jump_beyond_true_motion_m"]["at_handover"]["n"] > 0
        crossing = quick["walk_through"]["with_therapist_crossing"]["avatar"][fuser]
        assert crossing["frames"] > 100 and crossing["avatar_not_patient_frames"] <= crossing["frames"]
    assert set(quick["goals_met"]) >= {"fused_30_percent_below_best_sensor", "handover_jump_at_most_10_cm",
                                       "merge_at_most_1_ms"}


def test_merge_time_is_timed_beside_the_numpy_floor(quick):
    timing = quick["merge_time"]
    assert timing["cells"] == 3 and timing["joints"] == 27
    for name in ("filtered", "thesis", "numpy_weighted_mean"):
        assert timing[name]["ms_median"] > 0
    assert timing["filtered"]["over_numpy_mean"] > 1


def test_matching_a_fused_person_to_the_truth_is_one_to_one():
    from mocap.markerless.joints import INDEX
    from mocap.markerless.pose import PersonPose
    truth = {1: np.zeros((27, 3)), 2: np.zeros((27, 3))}
    truth[2][:, 1] = 2.0
    near, far, nobody = PersonPose.empty(7), PersonPose.empty(8), PersonPose.empty(9)
    near.positions_m[INDEX["pelvis"]], near.confidence[INDEX["pelvis"]] = (0.1, 0.0, 1.0), 1.0
    far.positions_m[INDEX["pelvis"]], far.confidence[INDEX["pelvis"]] = (0.2, 0.1, 1.0), 1.0
    assert markerless.match_people([near, far, nobody], truth) == {7: 1}


def test_extrinsics_from_a_calibration_walk_within_the_goal():
    result = markerless.extrinsics_from_walks((100,), seconds=12.0)
    walk = result["calibration_walk_over_the_overlap"]
    assert walk["failed"] == []
    assert walk["translation_error_cm"]["max"] < 3.0 and walk["rotation_error_deg"]["max"] < 2.0
    assert result["straight_walk_through_5442"]["runs"] == 1


def test_the_tree_over_loopback_loses_nothing():
    result = markerless.loopback(cells=2, seconds=2.0)
    if "skipped" in result:
        pytest.skip(result["skipped"])
    assert result["frames_merged"] > 20 and result["messages_lost"] == 0
    assert result["latency_ms"]["median"] > 0 and result["latency_ms"]["p99"] >= result["latency_ms"]["median"]


def test_the_game_measures_compare_both_rigs_against_the_truth():
    result = markerless_measures.game_measures((100,), quick=True, motions=("reach",))
    json.dumps(result)
    marker, wide = result["reach"]["marker_rig"], result["reach"]["wide_area_filtered"]
    assert marker["reaches"] >= 1 and marker["height_abs_error_m_mean"] < 0.01
    assert wide["reaches_made"] == marker["reaches_made"] and wide["reaches"] >= 1


def test_mediapipe_and_keraal_run_or_say_why_not(monkeypatch, tmp_path):
    figures = markerless.mediapipe_images()
    if "skipped" in figures:
        assert "absent" in figures["skipped"] or "mediapipe" in figures["skipped"]
    else:
        assert figures["median_normalised_error"] <= markerless.GOALS["mediapipe_median_normalised"]
    monkeypatch.setattr(markerless, "KINECT", tmp_path / "no_such_folder")
    assert "absent" in markerless.keraal()["skipped"]


def test_the_command_line_fuse_is_timed_as_a_user_runs_it():
    result = markerless.cli_fuse((100,))
    for method in ("best", "thesis"):
        assert result[method]["failed"] == [] and result[method]["frames_per_run"] > 100
        assert result[method]["wall_s_mean"] > 0 and 0.005 < result[method]["fused_error_m_mean"] < 0.2


def test_triangulation_is_scored_on_the_same_joint_frames_as_the_depth_fusion():
    result = markerless.triangulation_in_overlap((100,))
    assert result["joint_frames"] > 100 and result["cameras_per_joint_mean"] >= 2
    tri, fused = result["triangulated_colour_cameras_error_m"], result["filtered_depth_fusion_error_m"]
    assert tri["n"] == fused["n"] and 0.005 < tri["mean"] < 0.2


def test_the_command_line_align_and_detect_are_timed_as_a_user_runs_them():
    align = markerless.cli_align((100,), seconds=12.0)
    assert align["failed"] == [] and align["wall_s_mean"] > 0
    assert align["translation_error_cm"]["max"] < 3.0 and align["rotation_error_deg"]["max"] < 2.0
    detect = markerless.cli_detect()
    assert "skipped" in detect or (detect["people"] == 1 and detect["coco_keypoints"] == 17)
