"""The simulated people: a real gait over the floor, a skeleton that holds together, the patient following the game."""
import numpy as np
import pytest

from mocap.markerless.joints import INDEX
from mocap.markerless.simulate.world import SAMPLE_HZ, LabPatient, Walker, World, random_body
from mocap.simulate.live import BodyState


@pytest.fixture(scope="module")
def walker():
    return Walker(1, random_body(np.random.default_rng(5)), [(2.0, -3.0), (2.0, 3.0), (3.0, 3.0)], speed_kmh=4.0,
                  start_s=0.5)


def test_the_walker_moves_at_the_walking_speed_and_a_standing_foot_stays_put(walker):
    joints = walker.joints_m
    pelvis_speed = np.linalg.norm(np.diff(joints[:, INDEX["pelvis"], :2], axis=0), axis=1) * SAMPLE_HZ
    assert np.median(pelvis_speed[walker.pace[1:] == 1.0]) == pytest.approx(4.0 / 3.6, rel=0.02)
    for side in ("l", "r"):
        heel = joints[:, INDEX[f"heel_{side}"]]
        on_floor = (heel[:-1, 2] < 0.003) & (walker.pace[1:] == 1.0)
        heel_speed = np.linalg.norm(np.diff(heel[:, :2], axis=0), axis=1) * SAMPLE_HZ
        assert on_floor.sum() > 100
        assert np.median(heel_speed[on_floor]) < 0.05        # not a sliding statue
        assert heel[:, 2].max() > 0.03                       # the foot lifts in swing
    assert joints[..., 2].min() >= -1e-9                     # nobody below the floor


def test_the_walker_turns_at_a_sharp_corner_and_ends_at_the_last_waypoint(walker):
    end = walker.truth_joints(walker.end_s + 5.0)
    assert end[INDEX["pelvis"], :2] == pytest.approx([3.0, 3.0], abs=1e-6)
    nose = end[INDEX["nose"]] - end[INDEX["head"]]
    assert nose[0] > 0.8 * np.linalg.norm(nose[:2])          # facing +x, the last leg's direction
    assert walker.truth_joints(0.0)[INDEX["pelvis"], :2] == pytest.approx([2.0, -3.0], abs=1e-6)


def test_bones_keep_their_length_through_the_walk(walker):
    joints = walker.joints_m
    for a, b in (("hip_l", "knee_l"), ("knee_r", "ankle_r"), ("shoulder_l", "elbow_l"), ("elbow_r", "wrist_r")):
        length = np.linalg.norm(joints[:, INDEX[a]] - joints[:, INDEX[b]], axis=1)
        assert np.ptp(length) < 1e-9


def test_joint_definitions_match_the_mappings():
    patient = LabPatient(0, seed=23)
    joints = patient.truth_joints(0.0)
    ears = (joints[INDEX["ear_l"]] + joints[INDEX["ear_r"]]) / 2
    assert joints[INDEX["head"]] == pytest.approx(ears)     # the head is the middle of the ears (MediaPipe's)
    assert joints[INDEX["heel_l"], 2] == pytest.approx(0.0, abs=1e-9)
    assert joints[INDEX["ear_l"], 1] > joints[INDEX["ear_r"], 1]           # facing +x: the left is +y
    wrist, hand = joints[INDEX["wrist_l"]], joints[INDEX["hand_l"]]
    assert 0.03 < np.linalg.norm(hand - wrist) < 0.15


def test_the_patient_follows_the_body_state_at_its_place_and_heading():
    patient = LabPatient(0, seed=23, position_m=(2.0, 1.0), heading_deg=90.0)   # facing +y
    patient.set_state(BodyState(), 0.0)
    rest = patient.truth_joints(0.0)
    assert rest[INDEX["pelvis"], :2] == pytest.approx([2.0, 1.0], abs=1e-6)
    assert rest[INDEX["nose"], 1] > rest[INDEX["head"], 1]
    patient.set_state({"speed_kmh": 0.0, "elevation_deg": {"left": 170.0, "right": 0.0}}, 1.0)
    raised = patient.truth_joints(1.0)
    assert raised[INDEX["wrist_l"], 2] > raised[INDEX["head"], 2] > raised[INDEX["wrist_r"], 2]
    patient.set_state(BodyState(speed_kmh=3.0), 2.0)
    ankles = [patient.truth_joints(2.0 + k / 30)[INDEX["ankle_l"]] for k in range(10)]
    assert np.linalg.norm(ankles[-1] - ankles[0]) > 0.05     # the walking phase advances with time


def test_the_world_gives_everyone_and_refuses_twins():
    a = LabPatient(0, seed=23)
    b = Walker(1, random_body(np.random.default_rng(1)), [(1.0, 0.0)])
    world = World([a, b])
    assert sorted(world.truth(0.0)) == [0, 1] and world.roles == {0: "patient", 1: "subject"}
    assert world.person(1) is b
    with pytest.raises(KeyError, match="no person 7"):
        world.person(7)
    with pytest.raises(ValueError, match="ids must differ"):
        World([a, LabPatient(0, subject=a.subject)])
    with pytest.raises(ValueError, match="speed_kmh must be above 0"):
        Walker(2, b.body, [(0.0, 0.0), (1.0, 0.0)], speed_kmh=0.0)


def test_side_stepping_faces_one_way_with_planted_feet_that_never_cross():
    walker = Walker(2, random_body(np.random.default_rng(6)), [(2.4, -2.0), (2.4, 2.0)], speed_kmh=2.5,
                    facing_deg=180.0)
    joints = walker.joints_m
    face = joints[:, INDEX["nose"]] - joints[:, INDEX["head"]]
    assert (face[:, 0] < 0).all() and np.abs(face[:, 1]).max() < 1e-9        # facing -x throughout
    # Facing -x the person's left is -y: the left foot stays on the -y side of the right one.
    assert (joints[:, INDEX["ankle_l"], 1] < joints[:, INDEX["ankle_r"], 1] - 0.02).all()
    heel = joints[:, INDEX["heel_r"]]
    on_floor = (heel[:-1, 2] < 0.003) & (walker.pace[1:] == 1.0)
    assert on_floor.sum() > 100
    assert np.median(np.linalg.norm(np.diff(heel[:, :2], axis=0), axis=1)[on_floor]) * SAMPLE_HZ < 0.05
    assert walker.truth_joints(walker.end_s + 1)[INDEX["pelvis"], 1] == pytest.approx(2.0, abs=1e-6)
    with pytest.raises(ValueError, match="must run sideways"):
        Walker(3, walker.body, [(0.0, 0.0), (3.0, 0.0)], facing_deg=180.0)
