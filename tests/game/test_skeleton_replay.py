"""The calibrated skeleton played back over its trial: bones from joint to joint, hidden where not placed."""
import doctest
from types import SimpleNamespace

import numpy as np
from panda3d.core import NodePath

import game.skeleton_replay as replay_module
from game.skeleton_replay import SkeletonReplay, bone_tracks, to_scene
from mocap.skeleton import Marker, Segment


def test_usage_example_runs():
    failures, _ = doctest.testmod(replay_module)
    assert failures == 0


def _arm(frames: int = 4):
    """A trunk carrying one arm: shoulder at y = 200 mm, elbow at 500, the forearm's markers out to 800."""
    segments = [Segment("upper_torso", None, None, [Marker("t1", None), Marker("t2", None)]),
                Segment("head", "upper_torso", None, [Marker("h1", None)]),
                Segment("upper_arm_l", "upper_torso", None, [Marker("u1", None)]),
                Segment("forearm_l", "upper_arm_l", None, [Marker("f1", None), Marker("f2", None)])]
    names = ["t1", "t2", "h1", "u1", "f1", "f2"]
    markers = np.tile(np.array([[0, 0, 1400], [0, 0, 1300], [0, 0, 1700], [0, 350, 1450],
                                [0, 650, 1450], [0, 850, 1450.0]]), (frames, 1, 1))
    joints = {"head": np.tile([0, 0, 1550.0], (frames, 1)), "upper_arm_l": np.tile([0, 200, 1450.0], (frames, 1)),
              "forearm_l": np.tile([0, 500, 1450.0], (frames, 1))}
    joints["forearm_l"][2] = np.nan            # the elbow could not be placed in frame 2
    return SimpleNamespace(skeleton=SimpleNamespace(segments=segments), marker_names=names, joint_centres_mm=joints,
                           rate_hz=60.0, labelled_points=lambda: (names, markers))


def test_bones_run_from_the_root_through_every_joint_to_the_end_markers():
    tracks = {(name, tuple(start[0]), tuple(end[0])) for name, start, end in bone_tracks(_arm())}
    middle = (0.0, 100.0, 1500.0)           # the root's bones start between the neck and the shoulder
    assert tracks == {("upper_torso", middle, (0.0, 0.0, 1550.0)), ("upper_torso", middle, (0.0, 200.0, 1450.0)),
                      ("head", (0.0, 0.0, 1550.0), (0.0, 0.0, 1700.0)),
                      ("upper_arm_l", (0.0, 200.0, 1450.0), (0.0, 500.0, 1450.0)),
                      ("forearm_l", (0.0, 500.0, 1450.0), (0.0, 750.0, 1450.0))}


def test_each_bone_is_placed_and_scaled_to_its_length_and_hidden_where_an_end_is_missing():
    replay = SkeletonReplay(NodePath("pane"), _arm(), (0, 1, 0, 1))
    assert replay.show_frame(0) == 5
    forearm = next(h for (name, _, _), h in zip(replay.tracks, replay.bones) if name == "forearm_l")
    assert np.allclose(forearm.getPos(), to_scene(np.array([0, 500, 1450.0])))
    assert np.isclose(forearm.getScale()[1], 0.25)           # 250 mm, in metres along the bone
    end = replay.root.getRelativePoint(forearm, (0, 1, 0))
    assert np.allclose(end, to_scene(np.array([0, 750, 1450.0])), atol=1e-4)
    # Frame 2 has no elbow: the upper arm and forearm bones are not drawn, the rest are.
    assert replay.show_frame(2) == 3 and forearm.isHidden()
    assert replay.show_frame(6) == 3                        # frames wrap around the trial
    assert replay.play(1 / 60.0) == 5
