"""Left and right from the knees over the whole trial: in any posture, in any lab frame, mirrored when the body is."""
from collections import Counter

import numpy as np
import pytest

from mocap.calibrate.body_sides import sides_from_knees
from mocap.calibrate.bone_naming import NamingInfo, sided_by_knees
from mocap.calibrate.joints import JointEstimate
from mocap.calibrate.naming import Naming

NAMES = ["upper_torso", "head", "lower_torso", "upper_arm_l", "forearm_l", "hand_l", "upper_arm_r", "forearm_r",
         "hand_r", "thigh_l", "shank_l", "foot_l", "thigh_r", "shank_r", "foot_r"]
EDGES = [(0, 1), (0, 2), (0, 3), (3, 4), (4, 5), (0, 6), (6, 7), (7, 8), (2, 9), (9, 10), (10, 11), (2, 12), (12, 13),
         (13, 14)]
RATE_HZ = 100.0


def _down(forward_deg: np.ndarray) -> np.ndarray:
    """Per frame, the unit vector pointing down turned forward by ``forward_deg`` (body frame: x forward, z up)."""
    a = np.radians(forward_deg)
    return np.stack([np.sin(a), np.zeros_like(a), -np.cos(a)], axis=1)


def _joints(knee_deg, hip_deg, axes: np.ndarray, origin_mm=(0.0, 0.0, 0.0)) -> dict:
    """A full body's joints per frame, the knees bent ``knee_deg`` (the shank turned back from the thigh) and the
    hips ``hip_deg`` (the thigh turned forward from hanging), built in the body frame (x forward, y left, z up) and
    set into the lab by ``axes`` (rows: where the body's forward, left and up point in the lab, per frame or once)."""
    knee_deg, hip_deg = np.broadcast_arrays(np.asarray(knee_deg, float), np.asarray(hip_deg, float))
    frames = len(knee_deg)
    axes = np.broadcast_to(axes, (frames, 3, 3))

    def lab(body_mm):
        body_mm = np.broadcast_to(np.asarray(body_mm, float), (frames, 3))
        return np.asarray(origin_mm) + np.einsum("fi,fij->fj", body_mm, axes)

    joints = {"neck": lab([0, 0, 600]), "waist": lab([0, 0, 100])}
    for side, y in (("l", 1.0), ("r", -1.0)):
        shoulder = np.array([0, 200 * y, 500.0])
        joints[f"shoulder_{side}"] = lab(shoulder)
        joints[f"elbow_{side}"] = lab(shoulder + [0, 0, -300])
        joints[f"wrist_{side}"] = lab(shoulder + [0, 0, -550])
        hip = np.array([0, 100 * y, 0.0])
        knee = hip + 450 * _down(hip_deg)
        ankle = knee + 450 * _down(hip_deg - knee_deg)
        joints[f"hip_{side}"], joints[f"knee_{side}"], joints[f"ankle_{side}"] = lab(hip), lab(knee), lab(ankle)
    return joints


JOINT_OF_EDGE = {(0, 1): "neck", (0, 2): "waist", (0, 3): "shoulder_l", (3, 4): "elbow_l", (4, 5): "wrist_l",
                 (0, 6): "shoulder_r", (6, 7): "elbow_r", (7, 8): "wrist_r", (2, 9): "hip_l", (9, 10): "knee_l",
                 (10, 11): "ankle_l", (2, 12): "hip_r", (12, 13): "knee_r", (13, 14): "ankle_r"}


def _estimates(joints: dict) -> dict:
    return {edge: JointEstimate(joints[joint], 0.0, "", 0.0, 0.0, "", np.zeros(0))
            for edge, joint in JOINT_OF_EDGE.items()}


def _sides(joints: dict, names=NAMES):
    return sides_from_knees(names, EDGES, _estimates(joints), len(joints["neck"]), RATE_HZ)


UPRIGHT = np.eye(3)                                     # forward x, left y, up z
PRONE = np.array([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])  # face down, head towards +x: forward is the floor
MIRROR = np.diag([1.0, -1.0, 1.0])


def _swapped(names: list[str]) -> list[str]:
    return [n[:-2] + {"_l": "_r", "_r": "_l"}[n[-2:]] if n[-2:] in ("_l", "_r") else n for n in names]


SWAPPED = _swapped(NAMES)


def test_a_prone_subject_bending_the_knees_names_its_sides():
    # Lying face down, heels raised towards the ceiling and lowered again, the head pointing along the lab's x.
    joints = _joints(knee_deg=45 + 45 * np.sin(np.linspace(0, 6, 200)), hip_deg=0.0, axes=PRONE)
    found = _sides(joints)
    assert (found.legs_swapped, found.arms_swapped, found.missing) == (False, False, "")
    assert found.share_left == {"knee_l": 1.0, "knee_r": 1.0, "shoulders": 1.0}
    wrong = _sides(joints, SWAPPED)         # the names the other way round: both sides reported swapped
    assert (wrong.legs_swapped, wrong.arms_swapped) == (True, True)
    assert wrong.swap(SWAPPED) == NAMES


def test_a_kneeling_subject_turning_on_the_spot_names_its_sides_in_any_lab_frame():
    # Kneeling (thighs upright, shanks on the floor behind) while turning a full circle about the lab's up.
    turn = np.radians(np.linspace(0, 360, 300))
    c, s = np.cos(turn), np.sin(turn)
    heading = np.stack([np.stack([c, s, 0 * c], 1), np.stack([-s, c, 0 * c], 1), np.tile([0, 0, 1.0], (300, 1))], 1)
    joints = _joints(knee_deg=np.full(300, 90.0), hip_deg=0.0, axes=heading, origin_mm=(2000.0, -500.0, 450.0))
    assert _sides(joints).missing == "" and not _sides(joints).legs_swapped
    y_up = np.array([[1, 0, 0], [0, 0, -1.0], [0, 1, 0]])      # the same trial recorded in a Y-up lab
    turned = {k: v @ y_up.T for k, v in joints.items()}
    found = _sides(turned)
    assert (found.legs_swapped, found.arms_swapped) == (False, False)


def test_a_mirrored_body_gets_mirrored_names():
    joints = _joints(knee_deg=np.linspace(0, 100, 150), hip_deg=np.linspace(0, 80, 150), axes=UPRIGHT)
    assert not _sides(joints).legs_swapped
    # The mirror image of the body: what was its left is now on its right, so the same names are all wrong.
    mirrored = {k: v @ MIRROR for k, v in joints.items()}
    found = _sides(mirrored)
    assert (found.legs_swapped, found.arms_swapped) == (True, True)
    assert found.swap(NAMES) == SWAPPED


def test_knees_that_never_bent_tell_no_side_and_a_trial_without_a_tpose_is_refused_with_the_reason():
    joints = _joints(knee_deg=np.full(200, 5.0), hip_deg=np.linspace(0, 60, 200), axes=PRONE)
    found = _sides(joints)
    assert not found.told and found.unbent == ["knee_l", "knee_r"]
    assert "the left knee and the right knee never bent past 20°" in found.missing
    assert "bend both knees once in the trial" in found.missing
    lying = Naming("full_body", list(NAMES), 0, 0.0, "feet", tpose_angles_deg={n: 90.0 for n in NAMES[1:]})
    info = NamingInfo("full_body")
    sided_by_knees(lying, EDGES, _estimates(joints), 200, RATE_HZ, info)
    assert len(info.problems) == 1
    assert info.problems[0].startswith("left could not be told from right (start in a T-pose, or bend both knees")
    assert "did not start in a T-pose" in info.problems[0]
    assert "nor could the knees tell the sides: the left knee and the right knee never bent" in info.problems[0]
    assert info.lacked_motion == ["knee_l", "knee_r"]


def test_one_knee_bent_is_not_enough():
    joints = _joints(knee_deg=np.linspace(0, 90, 200), hip_deg=0.0, axes=UPRIGHT)
    still = _joints(knee_deg=np.zeros(200), hip_deg=0.0, axes=UPRIGHT)
    for part in ("hip_r", "knee_r", "ankle_r"):
        joints[part] = still[part]
    found = _sides(joints)
    assert not found.told and found.unbent == ["knee_r"] and "the right knee never bent" in found.missing


def test_a_tpose_reading_the_knees_contradict_is_refused_and_one_they_confirm_is_kept():
    joints = _joints(knee_deg=np.linspace(0, 90, 200), hip_deg=0.0, axes=UPRIGHT)
    in_tpose = {n: 10.0 for n in NAMES[1:]}
    info = NamingInfo("full_body")
    kept = sided_by_knees(Naming("full_body", list(NAMES), 0, 0.0, "feet", tpose_angles_deg=in_tpose), EDGES,
                          _estimates(joints), 200, RATE_HZ, info)
    assert kept.names == NAMES and kept.sides_from == "knees" and not info.problems
    info = NamingInfo("full_body")
    sided_by_knees(Naming("full_body", list(SWAPPED), 0, 0.0, "feet", tpose_angles_deg=in_tpose), EDGES,
                   _estimates(joints), 200, RATE_HZ, info)
    assert len(info.problems) == 1 and info.problems[0].startswith("the T-pose and the knees disagree")
    # Off the T-pose the knees alone name the sides.
    info = NamingInfo("full_body")
    lying = {n: 90.0 for n in NAMES[1:]}
    named = sided_by_knees(Naming("full_body", list(SWAPPED), 0, 0.0, "feet", tpose_angles_deg=lying), EDGES,
                           _estimates(joints), 200, RATE_HZ, info)
    assert named.names == NAMES and not info.problems


def test_limbs_read_as_legs_that_are_shorter_than_the_arms_tell_no_side():
    # A tree hung together wrongly, arms read as legs: the "knees" bend consistently, but the limbs are too short.
    joints = _joints(knee_deg=np.linspace(0, 90, 200), hip_deg=0.0, axes=UPRIGHT)
    for side in "lr":
        joints[f"wrist_{side}"] = joints[f"shoulder_{side}"] + [0, 0, -1200.0]
    found = _sides(joints)
    assert not found.told and "no longer than those read as arms" in found.missing


@pytest.mark.slow
def test_the_real_kneel_to_prone_trial_is_named_right_by_its_knees(shared_data, monkeypatch):
    # auto-marker-label's KneeltoProne01: kneeling down to lying prone, never in a T-pose. Its 15 labelled parts
    # are found; the names, told from the knees, must be the labels' wherever the naming accepts them.
    import dataclasses

    from bench.real_labels import is_model_output, part_of
    from mocap.calibrate import pipeline
    from mocap.calibrate.bone_naming import name_bones
    from mocap.calibrate.pipeline import CalibrationOptions, calibrate
    from mocap.io import PointData, read_points

    data = read_points(shared_data / "mocap" / "automarkerlabel_KneeltoProne01.c3d")
    keep = [k for k, label in enumerate(data.labels) if not is_model_output(label)]
    labels = [data.labels[k] for k in keep]
    data = PointData(data.path, data.rate_hz, labels, data.points_mm[:, keep], data.units)
    given = []          # what the naming stage was handed, to read it again mirrored and in another lab frame
    monkeypatch.setattr(pipeline, "name_bones", lambda *args: given.append(args) or name_bones(*args))
    result = calibrate(data, CalibrationOptions(up=(0.0, 0.0, 1.0), rigid_mm=8.0))
    naming = result.stages["naming"]
    assert naming.template == "full_body"
    assert not naming.problems, naming.problems
    assert result.skeleton is not None and result.fragment_marker is not None
    segment_of_marker = [u for u, segment in enumerate(result.skeleton.segments) for _ in segment.markers]
    parts: dict[int, Counter] = {}
    for f, m in enumerate(result.fragment_marker):
        channel = result.fragments.source_channel[:, f]
        for c, n in Counter(channel[channel >= 0]).items():
            if m >= 0 and (part := part_of(labels[c])) is not None:
                parts.setdefault(segment_of_marker[m], Counter())[part] += n
    named = {result.skeleton.segments[u].name: c.most_common(1)[0][0] for u, c in parts.items()}
    assert len(named) == 15
    assert all(name == part for name, part in named.items()), named

    # The same stage inputs mirrored (x -> -x) get the mirrored names; turned into a Y-up lab, with the options
    # still saying Z-up, the same names.
    trial, mended, edges, options = given[0]
    names = name_bones(*given[0])[0].names
    for transform, expected in ((np.diag([-1.0, 1.0, 1.0]), _swapped(names)),
                                (np.array([[1, 0, 0], [0, 0, -1.0], [0, 1, 0]]), names)):
        moved = dataclasses.replace(trial, frag_mm=trial.frag_mm @ transform.T)
        estimates = {e: dataclasses.replace(j, centres_mm=j.centres_mm @ transform.T)
                     for e, j in mended.estimates.items()}
        read, info = name_bones(moved, dataclasses.replace(mended, estimates=estimates), edges, options)
        assert read.names == expected and not info.problems
