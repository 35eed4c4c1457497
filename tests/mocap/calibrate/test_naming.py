"""Bone names from the tree's shape, and the nearest reading of a tree that is no template's: which joints lacked
motion, which segments hold no bone, which bones were not found."""
import numpy as np
import pytest

from mocap.calibrate.naming import name_segments
from mocap.simulate.trial import simulate_trial


@pytest.fixture(scope="module")
def trial():
    return simulate_trial(seed=3, seconds=2.0)


def _name(trial, still: tuple[str, ...] = (), blade_on: str | None = None, reach: bool = False,
          unmarked: tuple[str, ...] = (), turn: np.ndarray | None = None):
    """Name the true T-pose tree of ``trial`` as calibration would see it when the proximal joints of the bones
    in ``still`` (simulator names: ``shank_l`` for the left knee) never moved, so each bone is one segment with
    its parent; ``blade_on`` puts a segment holding no bone (a shoulder blade) above that bone; ``reach`` hands the
    naming each end segment's markers; the bones in ``unmarked`` carried no markers, so no segment holds them;
    ``turn`` (a rotation) turns the whole body before it is read: a subject not upright in the frame read as the
    T-pose."""
    body = trial.body
    parent = body.parent_index()
    centres, markers = trial.joint_centres_mm[0], trial.markers_mm[0]
    if turn is not None:
        centres, markers = centres @ turn.T, markers @ turn.T
    top = list(range(len(parent)))
    gone = {body.index(b) for b in unmarked}

    def find(k: int) -> int:
        while top[k] != k:
            k = top[k]
        return k
    for bone in still:
        top[body.index(bone)] = find(parent[body.index(bone)])
    groups = sorted({find(k) for k in range(len(parent)) if k not in gone})
    node = {g: n for n, g in enumerate(groups)}
    joints = {}
    for child, p in enumerate(parent):
        if p >= 0 and child not in gone and find(child) != find(p):
            joints[(node[find(p)], node[find(child)])] = centres[child]
    count = len(groups)
    on = {node[g]: markers[np.isin(trial.layout.segment_index,
                                   [k for k in range(len(parent)) if find(k) == g and k not in gone])] for g in groups}
    distal = {u: np.nanmean(points, axis=0) for u, points in on.items()}
    if blade_on:
        arm = node[find(body.index(blade_on))]
        (torso, _), shoulder = next(((e, c) for e, c in joints.items() if e[1] == arm))
        del joints[(torso, arm)]
        joints[(torso, count)] = shoulder + np.array([0.0, 0.0, -60.0])
        joints[(count, arm)] = shoulder
        distal[count] = shoulder
        on[count] = shoulder[None]
        count += 1
    joints.update({(b, a): c for (a, b), c in list(joints.items())})
    edges = [e for e in joints if e[0] < e[1]]
    return name_segments(edges, count, lambda a, b: joints[(a, b)], lambda u: distal[u], np.array([0, 0, 1.0]),
                         np.array([1.0, 0, 0]), (lambda u: on[u]) if reach else None)


def test_a_tree_shaped_like_the_body_is_named_exactly_and_has_nothing_to_tell(trial):
    naming = _name(trial)
    assert naming.template == "full_body"
    assert sorted(naming.names) == sorted(trial.body.names)
    assert naming.lacking() == [] and naming.describe() == ""


def test_the_bones_of_an_exact_reading_point_as_in_the_tpose(trial):
    naming = _name(trial)
    assert naming.stands_in_tpose()
    assert max(naming.tpose_angles_deg.values()) < 45.0 and len(naming.tpose_angles_deg) == 14


def test_a_body_lying_down_in_the_frame_read_as_the_tpose_is_not_taken_for_a_tpose(trial):
    # Lying on the back, head forward: the tree keeps the body's shape and some exact reading is always cheapest,
    # but its bones point a quarter turn from where a T-pose puts them (a trial that began kneeling or lying).
    supine = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    naming = _name(trial, turn=supine)
    assert naming.template is not None and not naming.stands_in_tpose()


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
    assert "the left forearm could not be told from the upper arm: the left elbow barely moved" in elbow.describe()


@pytest.mark.parametrize("side", ["l", "r"])
def test_how_far_an_end_segment_reaches_tells_a_hand_joined_to_its_forearm_from_a_hand_not_found(trial, side):
    # Both leave the arm ending in one segment pointing the same way: only the markers past the wrist differ.
    joined = _name(trial, (f"hand_{side}",), reach=True)
    assert (f"forearm_{side}", f"hand_{side}") in joined.held.values() and joined.missing == []
    assert f"the {'left' if side == 'l' else 'right'} hand could not be told from the forearm" in joined.describe()
    unmarked = _name(trial, unmarked=(f"hand_{side}",), reach=True)
    assert unmarked.missing == [f"hand_{side}"] and (f"forearm_{side}",) in unmarked.held.values()
    assert unmarked.lacking() == [f"wrist_{side}"]          # it may have lacked motion, or carried no markers


@pytest.mark.parametrize("still", [("hand_l", "upper_torso"), ("foot_r",), ("hand_l", "hand_r")])
def test_the_reach_of_end_segments_leaves_every_joined_reading_right(trial, still):
    naming = _name(trial, still, reach=True)
    assert naming.missing == [] and naming.extra == []
    joined = {bones for bones in naming.held.values() if len(bones) > 1}
    simulator_to_template = {"upper_torso": ("upper_torso", "lower_torso")}
    expected = {simulator_to_template.get(b, (trial.body.segments[trial.body.parent_index()[trial.body.index(b)]].name,
                                              b)) for b in still}
    assert {tuple(sorted(b)) for b in joined} == {tuple(sorted(b)) for b in expected}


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


def test_a_shoulder_girdle_beside_each_upper_arm_is_the_bodys_own_not_a_departure():
    from mocap.calibrate.naming import Naming
    # The nimblephysics freeform trial's reading: acromion markers on a segment of their own beside each upper arm,
    # three joints joined, a forearm in two pieces.
    held = {0: ("upper_torso",), 1: ("head",), 2: ("upper_arm_l",), 3: ("forearm_l", "hand_l"), 4: ("upper_arm_r",),
            5: ("forearm_r", "hand_r"), 6: ("lower_torso",), 7: ("thigh_l", "shank_l"), 8: ("foot_l",),
            9: ("thigh_r",), 10: ("shank_r",), 11: ("foot_r",)}
    parents = [-1, 0, 0, 14, 0, 4, 0, 6, 7, 6, 9, 10, 4, 2, 2]
    naming = Naming(None, [f"segment_{u + 1}" for u in range(15)], 0, 1.0, "none", "full_body", held, [12, 13, 14],
                    [], parents, at_shoulder=[12, 13])
    assert naming.girdles == [12, 13] and naming.departures == 4 and naming.credible
    assert naming.lacking() == ["wrist_l", "wrist_r", "knee_l"]
    # The same segments joined to the arms nearer the elbow than the shoulder are pieces, not girdles.
    at_elbows = Naming(None, naming.names, 0, 1.0, "none", "full_body", held, [12, 13, 14], [], parents)
    assert at_elbows.girdles == [] and at_elbows.departures == 6 and not at_elbows.credible
