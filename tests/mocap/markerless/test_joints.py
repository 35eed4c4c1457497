"""The canonical joint set and its mappings from MediaPipe, COCO and Kinect v2."""
import numpy as np
import pytest

from mocap.markerless.joints import (
    BONES,
    COCO_17,
    INDEX,
    JOINTS,
    KINECT_V2_25,
    LIMBS,
    MEDIAPIPE_33,
    from_coco17,
    from_kinect_v2,
    from_mediapipe,
    from_names,
    to_coco17,
    unknown_names,
)


def test_the_stick_figure_and_the_limbs_use_only_canonical_joints():
    assert len(set(JOINTS)) == len(JOINTS) == 27
    assert {j for bone in BONES for j in bone} <= set(JOINTS)
    assert {j for limb in LIMBS.values() for j in limb} <= set(JOINTS)
    assert len(MEDIAPIPE_33) == 33 and len(COCO_17) == 17 and len(KINECT_V2_25) == 25


def test_every_coco_name_is_a_mediapipe_name():
    assert set(COCO_17) <= set(MEDIAPIPE_33)


def test_mediapipe_maps_sides_and_derived_joints():
    xyz = np.random.default_rng(0).normal(size=(33, 3))
    positions, confidence = from_mediapipe(xyz, np.full(33, 0.8))
    mp = {n: k for k, n in enumerate(MEDIAPIPE_33)}
    assert np.allclose(positions[INDEX["wrist_l"]], xyz[mp["left_wrist"]])
    assert np.allclose(positions[INDEX["heel_r"]], xyz[mp["right_heel"]])
    assert np.allclose(positions[INDEX["hand_l"]], (xyz[mp["left_index"]] + xyz[mp["left_pinky"]]) / 2)
    assert np.allclose(positions[INDEX["neck"]], (xyz[mp["left_shoulder"]] + xyz[mp["right_shoulder"]]) / 2)
    assert confidence[INDEX["spine_mid"]] == 0 and np.isnan(positions[INDEX["spine_mid"]]).all()


def test_a_derived_joint_needs_all_its_parts():
    visibility = np.ones(33)
    visibility[MEDIAPIPE_33.index("left_hip")] = 0.0
    positions, confidence = from_mediapipe(np.zeros((33, 3)), visibility)
    assert confidence[INDEX["pelvis"]] == 0 and confidence[INDEX["hip_l"]] == 0
    assert confidence[INDEX["hip_r"]] == 1


def test_kinect_maps_its_names():
    xyz = np.arange(75, dtype=float).reshape(25, 3)
    positions, confidence = from_kinect_v2(xyz, np.ones(25))
    assert np.allclose(positions[INDEX["pelvis"]], xyz[0])
    assert np.allclose(positions[INDEX["foot_r"]], xyz[KINECT_V2_25.index("FootRight")])
    assert np.allclose(positions[INDEX["hand_l"]], xyz[KINECT_V2_25.index("HandLeft")])
    assert confidence[INDEX["nose"]] == 0 and confidence[INDEX["heel_l"]] == 0


def test_coco_round_trip():
    xyz = np.random.default_rng(1).normal(size=(17, 3))
    positions, confidence = from_coco17(xyz, np.full(17, 0.5))
    back = to_coco17(positions, confidence)
    assert set(back) == set(COCO_17)
    assert np.allclose([back[name][:3] for name in COCO_17], xyz)


def test_wrong_shapes_are_refused():
    with pytest.raises(ValueError, match="33"):
        from_mediapipe(np.zeros((17, 3)), np.ones(17))


def test_names_from_any_set_and_canonical_wins():
    named = {"left_hip": (0, 1, 1, 1.0), "right_hip": (0, -1, 1, 1.0), "pelvis": (5, 5, 5, 0.4),
             "WristRight": (1, 2, 3, 1.0), "mystery": (0, 0, 0, 1.0)}
    positions, confidence = from_names(named)
    assert positions[INDEX["pelvis"]].tolist() == [5, 5, 5] and confidence[INDEX["pelvis"]] == 0.4
    assert positions[INDEX["wrist_r"]].tolist() == [1, 2, 3]
    assert unknown_names(named) == ["mystery"]
    with pytest.raises(ValueError, match="confidence"):
        from_names({"head": (1, 2, 3)})
