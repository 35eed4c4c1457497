"""The calibrated skeleton tracking its trial: bones from joint to joint, where the tracker put them."""
import doctest

import numpy as np
from panda3d.core import NodePath

import game.skeleton_replay as replay_module
from game.skeleton_replay import Replay, SkeletonReplay, to_scene, track_replay
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton


def test_usage_example_runs():
    failures, _ = doctest.testmod(replay_module)
    assert failures == 0


def test_bones_follow_the_true_joints_and_vanish_while_the_body_is_out_of_view():
    trial = simulate_trial(seed=5, motion="free", seconds=2.0)
    points = trial.points_mm.copy()
    points[60:75] = np.nan                   # a quarter of a second with the body out of view
    replay = track_replay(truth_skeleton(trial.body, trial.layout), points, trial.rate_hz)
    by_name = {}
    for name, start, _ in replay.bones:
        by_name.setdefault(name, start)
    # A bone starts at its segment's proximal joint: the tracked elbow against the simulator's.
    elbow = by_name["forearm_l"]
    truth = trial.joint_centres_mm[:, trial.body.index("forearm_l")]
    seen = np.isfinite(elbow[:, 0])
    assert np.median(np.linalg.norm(elbow[seen] - truth[seen], axis=1)) < 10.0
    assert not seen[62:75].any() and seen[:60].all()
    assert np.isnan(replay.markers_mm[65]).all()
    # Each end segment ends beyond its proximal joint, by about its length.
    hand = next(end - start for name, start, end in replay.bones if name == "hand_l")
    length = np.linalg.norm(hand[seen], axis=1)
    assert 50 < np.median(length) < 300


def _one_bone(frames: int = 4) -> Replay:
    start = np.tile([0, 500, 1450.0], (frames, 1))
    end = np.tile([0, 750, 1450.0], (frames, 1))
    end[2] = np.nan
    return Replay(60.0, [("forearm_l", start, end)], np.zeros((frames, 2, 3)), 1.0)


def test_each_bone_is_placed_and_scaled_to_its_length_and_hidden_where_an_end_is_missing():
    shown = SkeletonReplay(NodePath("pane"), _one_bone(), (0, 1, 0, 1))
    assert shown.show_frame(0) == 1
    bone = shown.bones[0]
    assert np.allclose(bone.getPos(), to_scene(np.array([0, 500, 1450.0])))
    assert np.isclose(bone.getScale()[1], 0.25)             # 250 mm, in metres along the bone
    end = shown.root.getRelativePoint(bone, (0, 1, 0))
    assert np.allclose(end, to_scene(np.array([0, 750, 1450.0])), atol=1e-4)
    assert shown.show_frame(2) == 0 and bone.isHidden()
    assert shown.show_frame(5) == 1 and not bone.isHidden()     # frames wrap around the trial
