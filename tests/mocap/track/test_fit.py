"""The small fits of tracking: inverse kinematics with joint priors, and the final fit's pull on joints."""
import numpy as np
from scipy.spatial.transform import Rotation

from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.track.fit import JointPrior, refine_posture, solve_two_segments
from mocap.track.joint_motion import JointMotion
from mocap.track.model import TrackingModel

AXIS = np.array([0.0, 1.0, 0.0])              # the forearm's long axis in the reference pose
ELBOW_MM = np.array([0.0, 300.0, 0.0])
OFFSET_MM = np.array([0.0, 250.0, 0.0])       # the wrist in the forearm's frame
HAND_MM = np.array([[20.0, 40.0, 0.0], [-15.0, 80.0, 10.0], [0.0, 60.0, -25.0]])


def _arm(twist_deg: float):
    """An upper arm held still, the forearm bent 40 degrees and twisted about its axis, the hand straight on."""
    upper = np.eye(3)
    forearm = Rotation.from_euler("ZY", [40, twist_deg], degrees=True).as_matrix()   # bent, then twisted
    hand = forearm.copy()
    wrist = ELBOW_MM + forearm @ OFFSET_MM
    return upper, forearm, hand, wrist + HAND_MM @ hand.T


def _twist_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(rotation).as_rotvec() @ AXIS))


def _solve(elbow: JointPrior, wrist: JointPrior, observed: np.ndarray):
    start = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    return solve_two_segments(ELBOW_MM, np.eye(3), start, OFFSET_MM, start, HAND_MM, observed, elbow, wrist)


def test_the_unseen_twist_goes_to_the_joint_that_usually_twists():
    upper, forearm, hand, observed = _arm(twist_deg=30.0)
    untwisted = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    # Last seen: elbow untwisted, wrist straight. The hand's markers show the whole turn of 30 degrees.
    elbow = JointPrior(upper.T @ untwisted, AXIS, twist_mm_per_rad=2.0, swing_mm_per_rad=5.0)
    wrist = JointPrior(np.eye(3), AXIS, twist_mm_per_rad=200.0, swing_mm_per_rad=5.0)
    inner, outer, rms = _solve(elbow, wrist, observed)
    assert rms < 0.5
    assert abs(_twist_deg(untwisted.T @ inner) - 30.0) < 1.0       # the forearm took the twist
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(outer.T @ hand).as_rotvec())) < 1.0


def test_a_joint_held_firmly_keeps_its_twist():
    _, _, _, observed = _arm(twist_deg=30.0)
    untwisted = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    elbow = JointPrior(untwisted, AXIS, twist_mm_per_rad=200.0, swing_mm_per_rad=5.0)
    wrist = JointPrior(np.eye(3), AXIS, twist_mm_per_rad=2.0, swing_mm_per_rad=5.0)
    inner, outer, rms = _solve(elbow, wrist, observed)
    assert rms < 0.5
    assert abs(_twist_deg(untwisted.T @ inner)) < 1.0              # the elbow kept its twist; the wrist turned
    assert abs(_twist_deg(inner.T @ outer) - 30.0) < 2.0


def test_learned_rates_tell_a_twisting_joint_from_a_still_one():
    motion = JointMotion(axes=np.array([[0.0, 1, 0], [0.0, 1, 0]]))
    for k in range(400):
        forearm = Rotation.from_euler("y", 40 * np.sin(k / 20), degrees=True).as_matrix()
        wrist = Rotation.from_euler("z", 30 * np.sin(k / 15), degrees=True).as_matrix()
        motion.update(np.stack([forearm, wrist]), np.array([True, True]))
    forearm_twist, _ = motion.weights_mm_per_rad(0, frames_unseen=10)
    wrist_twist, wrist_swing = motion.weights_mm_per_rad(1, frames_unseen=10)
    assert wrist_twist > 5 * forearm_twist
    assert wrist_twist > 5 * wrist_swing


def test_an_unseen_child_keeps_its_joint_angle_when_its_parent_turns():
    trial = simulate_trial(seed=3, motion="gym", seconds=1.0)
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    rest = np.tile(np.eye(3), (model.segments, 1, 1))
    world_rest, origin_rest = model.forward(rest, np.eye(3), model.root_origin_mm)
    # Everything still but the left upper arm, raised 30 degrees; the forearm's and hand's markers are hidden.
    relative = rest.copy()
    upper = model.index("upper_arm_l")
    relative[upper] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    world, origin = model.forward(relative, np.eye(3), model.root_origin_mm)
    seen_mm = model.marker_positions(world, origin)
    hidden = np.isin(model.marker_segment, [model.index("forearm_l"), model.index("hand_l")])
    fitted, _ = refine_posture(model, world_rest, origin_rest[model.root], seen_mm, ~hidden, iterations=6,
                               target=world_rest, target_mm_per_rad=25.0)
    joints = model.relative_from_world(fitted)
    for name in ("forearm_l", "hand_l"):
        k = model.index(name)
        assert np.degrees(np.linalg.norm(Rotation.from_matrix(joints[k]).as_rotvec())) < 0.5
    # damped a little
    assert abs(np.degrees(np.linalg.norm(Rotation.from_matrix(joints[upper]).as_rotvec())) - 30) < 3.0
