"""The naming's T-pose: joints placed only after it are carried back to it, down the tree if need be."""
import numpy as np

from mocap.calibrate.bone_naming import joints_in_tpose, legs_cross_arms
from mocap.calibrate.joints import JointEstimate

QUARTER_TURN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
STEP_MM = np.array([1000.0, 0.0, 0.0])


def _placed_after_the_tpose(point_mm):
    """A joint estimate placed only in frame 1, after the subject turned a quarter and stepped a metre."""
    centres = np.array([[np.nan] * 3, QUARTER_TURN @ point_mm + STEP_MM])
    return JointEstimate(centres, 0.0, "sphere fit", 0.0, 0.0, "", np.zeros(0))


def test_a_joint_of_two_marker_segments_is_carried_on_the_joint_carried_before_it():
    # A chain: a chest of three markers, a pelvis of two, a thigh of two, in the T-pose (frame 0) and after a
    # turn and a step (frame 1). Waist and hip were placed only in frame 1; in the T-pose the pelvis and thigh
    # show two points each, too few to carry the hip back on, until the waist is carried back on the chest.
    tpose = np.array([[0, 0, 1000], [100, 0, 1000], [0, 100, 1000], [50, 0, 800], [0, 50, 700], [30, 0, 400],
                      [0, 30, 300]], float)
    frag = np.stack([tpose, tpose @ QUARTER_TURN.T + STEP_MM])
    segments = [[[0], [1], [2]], [[3], [4]], [[5], [6]]]
    waist, hip = np.array([0.0, 0.0, 900.0]), np.array([0.0, 0.0, 500.0])
    estimates = {(0, 1): _placed_after_the_tpose(waist), (1, 2): _placed_after_the_tpose(hip)}
    placed = joints_in_tpose(frag, segments, [(0, 1), (1, 2)], estimates, reference=0)
    assert np.allclose(placed[(0, 1)], waist, atol=1e-6)
    assert np.allclose(placed[(1, 2)], hip, atol=1e-6)


def test_a_joint_with_nothing_to_carry_it_stays_where_it_was_placed_nearest_the_tpose():
    tpose = np.array([[50, 0, 800], [0, 50, 700], [30, 0, 400], [0, 30, 300]], float)
    frag = np.stack([tpose, tpose @ QUARTER_TURN.T + STEP_MM])
    hip = np.array([0.0, 0.0, 500.0])
    placed = joints_in_tpose(frag, [[[0], [1]], [[2], [3]]], [(0, 1)], {(0, 1): _placed_after_the_tpose(hip)}, 0)
    assert np.allclose(placed[(0, 1)], QUARTER_TURN @ hip + STEP_MM)


def _turning(point_mm, frames=8):
    """A joint of a subject turning on the spot through a full circle, one estimate per frame."""
    angles = np.linspace(0, 2 * np.pi, frames, endpoint=False)
    turns = np.stack([[[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]] for a in angles])
    return JointEstimate(turns @ np.asarray(point_mm, float), 0.0, "sphere fit", 0.0, 0.0, "", np.zeros(0))


BODY = ["upper_torso", "upper_arm_l", "upper_arm_r", "lower_torso", "thigh_l", "thigh_r"]
EDGES = [(0, 1), (0, 2), (0, 3), (3, 4), (3, 5)]


def test_legs_named_against_the_arms_are_caught_whichever_way_the_subject_faces():
    shoulders = {(0, 1): _turning([0, 180, 1400]), (0, 2): _turning([0, -180, 1400]), (0, 3): _turning([0, 0, 1000])}
    right = shoulders | {(3, 4): _turning([0, 100, 900]), (3, 5): _turning([0, -100, 900])}
    crossed = shoulders | {(3, 4): _turning([0, -100, 900]), (3, 5): _turning([0, 100, 900])}
    assert legs_cross_arms(BODY, EDGES, right, 8) is None
    assert legs_cross_arms(BODY, EDGES, crossed, 8) == 1.0
    # Without legs (an upper body) there is nothing to check.
    assert legs_cross_arms(BODY[:3], EDGES[:2], shoulders, 8) is None


def test_the_spread_of_a_segment_holding_two_bones_is_what_its_markers_measured():
    # Three markers, the third turning slightly about a joint between it and the other two: the spread reported
    # for the joined segment is that pair's, and a segment holding one bone gets none.
    from mocap.calibrate.bone_naming import joined_spread_mm
    from mocap.calibrate.naming import Naming
    from mocap.calibrate.noise import Trial
    frames = 240
    angle = np.deg2rad(3.0) * np.sin(np.linspace(0, 4 * np.pi, frames))
    frag = np.zeros((frames, 4, 3))
    frag[:, 1] = [100.0, 0.0, 0.0]
    frag[:, 2] = np.stack([100 + 80 * np.cos(angle), 80 * np.sin(angle), np.zeros(frames)], axis=1)
    frag[:, 3] = [0.0, 300.0, 0.0]
    trial = Trial(frag, 60.0, [0, 1, 2, 3], {}, 0.2, 1.0, 300, 0, False)
    naming = Naming(None, ["segment_1", "segment_2"], 1, 1.0, "none", "one_arm",
                    {0: ("forearm_l", "hand_l"), 1: ("upper_arm_l",)}, [], [], [1, -1])
    spread = joined_spread_mm(trial, [[[0], [1], [2]], [[3]]], naming)
    assert list(spread) == [0]
    swing_mm = np.ptp(np.linalg.norm(frag[:, 2] - frag[:, 0], axis=1))
    assert 0.1 * swing_mm < spread[0] < swing_mm
