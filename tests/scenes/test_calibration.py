"""The calibration assistant's table: one readable line per refused trial."""
from types import SimpleNamespace

import numpy as np

from mocap.calibrate.bone_naming import no_body_problem
from mocap.poi import JOINT_POIS
from scenes.calibration import short_reason


def _refused(problem: str, lacked: list[str], skeleton=None, error_mm2=np.inf):
    return SimpleNamespace(skeleton=skeleton, error_mm2=error_mm2, problems=[problem], lacked_motion=lacked)


def test_a_refusal_for_joints_kept_still_names_them():
    # The bones numbered fit their markers well: the fit is not the reason.
    result = _refused("the 13 segments found do not form a body the game knows (...)", ["knee_l", "elbow_r"],
                      skeleton=object(), error_mm2=1.2)
    assert short_reason(result) == "did not move: left knee, right elbow"


def test_a_poor_fit_names_the_worst_segments():
    result = _refused("the skeleton fits the markers with an error of 305 mm² (formula 4.2), above the 250 mm² a "
                      "usable skeleton needs; worst: thigh_l (1488 mm²), shank_l (848 mm²); repeat", [],
                      skeleton=object(), error_mm2=305.0)
    assert short_reason(result) == "markers fit within 17 mm only (worst: thigh_l, shank_l)"


def test_a_trial_where_nothing_moved_says_so_in_its_own_words():
    result = _refused("all markers moved as one rigid body: no joint moved in this trial; record a gym motion",
                      list(JOINT_POIS))
    assert short_reason(result) == "all markers moved as one rigid body: no joint moved in this trial"


def test_a_joint_no_motion_supports_reads_as_did_not_move() -> None:
    result = _refused("the right wrist barely moved: the right hand could not be told from the right forearm (the "
                      "distances ... varied by 3.1 mm at most ...); move the right wrist through its range in the gym "
                      "motion and calibrate again", ["wrist_r"], skeleton=object(), error_mm2=3.0)
    assert short_reason(result) == "did not move: right wrist"


def test_a_trial_not_started_in_a_t_pose_says_so_not_that_the_markers_fit_poorly() -> None:
    # An exact reading refused for its posture still has a skeleton fitting its markers well.
    result = _refused("did not start in a T-pose (arms out to the sides); the bones were read as full body, but only "
                      "1 of 8 point within 45° of their T-pose direction in the frame read as the T-pose (the fullest "
                      "of the first second; farthest off: head 141°); start the trial in a T-pose", [],
                      skeleton=object(), error_mm2=28.0)
    assert short_reason(result) == "did not start in a T-pose (arms out to the sides)"


def test_a_long_reason_is_cut_at_a_word_and_the_ways_out_of_the_side_refusals_are_kept_whole() -> None:
    long = _refused("the 16 segments found do not form a body the game knows (full body 15, upper body 8, one arm 4); "
                    "segment_6 beside the right upper arm holds no bone", [])
    cut = short_reason(long)
    assert cut.endswith("...") and len(cut) <= 80
    assert long.problems[0].startswith(cut[:-3]) and long.problems[0][len(cut) - 3] == " "   # a whole word
    for problem in ("left could not be told from right (start in a T-pose, or bend both knees once); did not start",
                    "the T-pose and the knees disagree on left and right (bend both knees once); read in the T-pose"):
        assert short_reason(_refused(problem, [])) == problem.split(";")[0]


def test_segments_that_form_no_body_are_refused_in_a_line_the_table_shows_whole() -> None:
    problem = no_body_problem(16, "the 16 segments found do not form a body the game knows (full body 15, ...)")
    shown = short_reason(_refused(problem, []))
    assert not shown.endswith("...") and "16 segments" in shown and "split" in shown
