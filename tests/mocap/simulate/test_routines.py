"""Routines as patients do them: one part at a time in any order, partly, and stepping to another spot."""
import numpy as np

from mocap.simulate.body import random_body
from mocap.simulate.motion import T_POSE_S
from mocap.simulate.routines import BACKGROUND, BLOCKS, add_stepping, exercise_blocks


def _activity(motion, names):
    """Per frame, the largest joint angle (rad) of the named segments."""
    return np.max([np.linalg.norm(motion.joint_rotvec[n], axis=1) for n in names], axis=0)


def test_blocks_exercise_one_part_at_a_time_after_the_t_pose():
    rng = np.random.default_rng(1)
    body = random_body(rng)
    motion = exercise_blocks(body, rng, seconds=20.0, rate_hz=60.0)
    first = int(T_POSE_S * 60)
    assert all(np.allclose(r[:first], 0) for r in motion.joint_rotvec.values())
    busiest = np.argmax([_activity(motion, block) for block in BLOCKS], axis=0)[first + 60:]
    # Every part gets its turn, and a turn lasts seconds, not frames.
    assert set(busiest) == set(range(len(BLOCKS)))
    assert np.mean(busiest[1:] != busiest[:-1]) < 0.02


def test_parts_out_of_their_turn_only_sway():
    rng = np.random.default_rng(2)
    body = random_body(rng)
    motion = exercise_blocks(body, rng, seconds=20.0, rate_hz=60.0, shuffle=False)
    legs = _activity(motion, BLOCKS[3] + BLOCKS[4])
    arms_turn = slice(int(5.0 * 60), int(8.0 * 60))      # blocks 1-2 (the arms) run about 4.9-11 s
    assert legs[arms_turn].max() < 3 * BACKGROUND * np.radians(100)
    assert legs.max() > np.radians(60)


def test_partial_routines_use_less_of_the_range():
    body = random_body(np.random.default_rng(3))
    full = exercise_blocks(body, np.random.default_rng(4), seconds=20.0, amplitude=(1.0, 1.0))
    partial = exercise_blocks(body, np.random.default_rng(4), seconds=20.0, amplitude=(0.45, 0.5))
    for name in ("shank_l", "forearm_r", "head"):
        assert np.abs(partial.joint_rotvec[name]).max() < 0.6 * np.abs(full.joint_rotvec[name]).max()


def test_stepping_takes_the_subject_elsewhere_and_walks_the_legs_there():
    rng = np.random.default_rng(5)
    body = random_body(rng)
    motion = exercise_blocks(body, rng, seconds=20.0, rate_hz=60.0)
    before = motion.root_position_m.copy()
    knee_before = motion.joint_rotvec["shank_l"][:, 1].copy()
    add_stepping(body, motion, rng, bouts=2)
    moved = np.linalg.norm((motion.root_position_m - before)[-1, :2])
    assert moved > 0.1 and "2 stepping bouts" in motion.label
    assert not np.allclose(motion.joint_rotvec["shank_l"][:, 1], knee_before)
    assert np.allclose(motion.root_position_m[:int(T_POSE_S * 60)], before[:int(T_POSE_S * 60)])
