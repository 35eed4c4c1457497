"""The avatar becomes the patient's calibrated skeleton and follows the tracked posture."""
import numpy as np
from panda3d.core import NodePath

from game.avatar import Avatar, load_skeleton, mocap_segments
from input_plugins.plugins.tracking import pose_message
from mocap.simulate.live import BodyState, LiveSubject
from mocap.simulate.truth import truth_skeleton
from mocap.track.session import TrackingSession


class _Bus:
    def __init__(self, values):
        self.values = values

    def value(self, name, default=None):
        return self.values.get(name, default)


def test_the_avatar_rebuilds_from_the_skeleton_and_raises_the_tracked_arm():
    subject = LiveSubject.from_seed(23)
    skeleton = truth_skeleton(subject.body, subject.layout)
    session = TrackingSession(skeleton)
    state = BodyState(elevation_deg={"left": 170.0, "right": 0.0})
    for k in range(30):
        frame, _ = session.feed(k / 60, subject.capture(state, 1 / 60))
    world = NodePath("world")
    avatar = Avatar(world, load_skeleton())
    assert "shin_l" in avatar.names()
    avatar.follow(_Bus({"mocap.skeleton": skeleton.to_dict(), "mocap.pose": pose_message(session, frame)}))
    assert "shank_l" in avatar.names() and "shin_l" not in avatar.names()
    left = avatar.joint("hand_l").getPos(world)
    right = avatar.joint("hand_r").getPos(world)
    assert left.z > avatar.joint("head").getPos(world).z > right.z      # the left arm overhead
    assert left.x < 0 < right.x                                          # the game's x is the patient's right
    assert abs(left.z - 2.0) < 0.2
    assert avatar.tracked          # a game animating the avatar itself leaves it alone


def test_without_a_tracker_the_avatar_follows_the_pose_signal():
    avatar = Avatar(NodePath("world"), load_skeleton())
    assert not avatar.tracked
    avatar.follow(_Bus({"pose": {"upper_arm_l": (0, 170, 0)}}))
    assert avatar.joint("hand_l").getZ(avatar.root) > 2.0
    assert avatar.tracked
    avatar.follow(_Bus({}))        # no body on this rig (the keyboard alone): the game may animate a figure
    assert not avatar.tracked


def test_segments_from_a_skeleton_point_their_bones_at_the_next_joint():
    subject = LiveSubject.from_seed(23)
    segments = {s.name: s for s in mocap_segments(truth_skeleton(subject.body, subject.layout).to_dict())}
    assert segments["thigh_l"].direction[2] < -0.9 and segments["upper_arm_l"].direction[0] < -0.9
    assert segments["head"].shape == "sphere" and segments["upper_torso"].parent is None
    assert 0.3 < segments["thigh_l"].length_m < 0.6
    assert np.isclose(segments["upper_torso"].offset_m[0], 0) and segments["upper_torso"].offset_m[2] > 1.0
