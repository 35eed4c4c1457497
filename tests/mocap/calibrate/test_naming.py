"""Bone names from the tree's shape, and the nearest reading of a tree that is no template's: which joints lacked
motion, which segments hold no bone, which bones were not found."""
import numpy as np
import pytest

from mocap.calibrate.naming import name_segments
from mocap.simulate.trial import simulate_trial


@pytest.fixture(scope="module")
def trial():
    return simulate_trial(seed=3, seconds=2.0)


def _name(trial, still: tuple[str, ...] = (), blade_on: str | None = None):
    """Name the true T-pose tree of ``trial`` as calibration would see it when the proximal joints of the bones
    in ``still`` (simulator names: ``shank_l`` for the left knee) never moved, so each bone is one segment with
    its parent; ``blade_on`` puts a segment holding no bone (a shoulder blade) above that bone."""
    body = trial.body
    parent = body.parent_index()
    centres, markers = trial.joint_centres_mm[0], trial.markers_mm[0]
    top = list(range(len(parent)))

    def find(k: int) -> int:
        while top[k] != k:
            k = top[k]
        return k
    for bone in still:
        top[body.index(bone)] = find(parent[body.index(bone)])
    groups = sorted({find(k) for k in range(len(parent))})
    node = {g: n for n, g in enumerate(groups)}
    joints = {}
    for child, p in enumerate(parent):
        if p >= 0 and find(child) != find(p):
            joints[(node[find(p)], node[find(child)])] = centres[child]
    count = len(groups)
    distal = {node[g]: np.nanmean(markers[np.isin(trial.layout.segment_index,
                                                  [k for k in range(len(parent)) if find(k) == g])], axis=0)
              for g in groups}
    if blade_on:
        arm = node[find(body.index(blade_on))]
        (torso, _), shoulder = next(((e, c) for e, c in joints.items() if e[1] == arm))
        del joints[(torso, arm)]
        joints[(torso, count)] = shoulder + np.array([0.0, 0.0, -60.0])
        joints[(count, arm)] = shoulder
        distal[count] = shoulder
        count += 1
    joints.update({(b, a): c for (a, b), c in list(joints.items())})
    edges = [e for e in joints if e[0] < e[1]]
    return name_segments(edges, count, lambda a, b: joints[(a, b)], lambda u: distal[u], np.array([0, 0, 1.0]),
                         np.array([1.0, 0, 0]))


def test_a_tree_shaped_like_the_body_is_named_exactly_and_has_nothing_to_tell(trial):
    naming = _name(trial)
    assert naming.template == "full_body"
    assert sorted(naming.names) == sorted(trial.body.names)
    assert naming.lacking() == [] and naming.describe() == ""


@pytest.mark.parametrize("still, joints", [(("shank_l",), ["knee_l"]), (("forearm_r",), ["elbow_r"]),
                                           (("hand_r",), ["wrist_r"]), (("upper_torso",), ["waist"]),
                                           (("thigh_r",), ["hip_r"]), (("upper_arm_l",), ["shoulder_l"]),
                                           (("shank_l", "forearm_r"), ["elbow_r", "knee_l"])])
def test_segments_holding_two_bones_tell_which_joint_lacked_motion(trial, still, joints):
    naming = _name(trial, still)
    assert naming.template is None and naming.nearest == "full_body"
    assert sorted(naming.lacking()) == joints
    assert naming.names == [f"segment_{u + 1}" for u in range(len(naming.names))]    # nothing is named


def test_the_length_of_a_bone_tells_a_still_elbow_from_a_still_wrist(trial):
    # Both leave an arm of two segments, pointing the same way: only the upper one's length differs.
    elbow, wrist = _name(trial, ("forearm_l",)), _name(trial, ("hand_l",))
    assert elbow.lacking() == ["elbow_l"] and wrist.lacking() == ["wrist_l"]
    assert "the left elbow lacked motion (the left upper arm and forearm moved as one)" in elbow.describe()


def test_a_segment_holding_no_bone_is_told_apart_from_a_still_joint(trial):
    naming = _name(trial, blade_on="upper_arm_l")
    assert naming.template is None
    assert naming.extra == [15] and naming.lacking() == []
    assert "segment_16 beside the upper torso holds no bone of the body" in naming.describe()


def test_a_tree_far_from_every_template_is_not_read(trial):
    joints = {(0, k): np.array([0.0, 100.0 * k, 0.0]) for k in range(1, 7)}   # one segment with six leaves
    joints.update({(b, a): c for (a, b), c in list(joints.items())})
    naming = name_segments([(0, k) for k in range(1, 7)], 7, lambda a, b: joints[(a, b)],
                           lambda u: np.array([0.0, 100.0 * u, -50.0]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))
    assert naming.template is None
    assert not naming.credible and naming.lacking() == [] and naming.describe() == ""
