"""Multi-view triangulation of 2D keypoints: accuracy with noise, distortion, occlusion and wrong keypoints."""
from __future__ import annotations

import numpy as np
import pytest

from mocap.markerless.fusion.triangulation import keypoints_to_canonical, triangulate
from mocap.markerless.joints import COCO_17, INDEX, JOINTS, to_coco17
from mocap.optical.cameras import Camera, look_at

from .synthetic import Walker

K = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])


def cameras(distortion=(-0.12, 0.03, 0.0, 0.0, 0.0)):
    out = []
    for k, eye_m in enumerate(([3.5, -2.5, 1.8], [3.5, 2.5, 1.8], [-2.5, 3.0, 2.2], [-2.5, -3.0, 1.2])):
        R, t = look_at(np.array(eye_m) * 1000, np.array([0.0, 0.0, 1000.0]))
        out.append(Camera(f"cam{k}", 1280, 720, K, np.array(distortion), R, t))
    return out


def test_noisy_keypoints_of_a_walker_within_a_centimetre_and_outliers_dropped():
    rng = np.random.default_rng(3)
    cams = cameras()
    walker = Walker((-1.0, 0.0), 0.0, 0.8)
    errors = []
    for k in range(30):
        truth = walker.joints(k / 30)
        px = np.stack([c.project(truth * 1000) for c in cams]) + rng.normal(0, 1.5, size=(4, len(JOINTS), 2))
        conf = rng.uniform(0.6, 1.0, size=(4, len(JOINTS)))
        conf[0, INDEX["wrist_r"]] = 0.0                              # hidden in one camera
        px[1, INDEX["knee_l"]] += (60.0, -25.0)                        # the other knee's keypoint, confidently
        px[2, INDEX["hand_l"]] = np.nan
        result = triangulate(cams, px, conf)
        assert result.views[INDEX["knee_l"]] == 3 and result.views[INDEX["wrist_r"]] == 3
        errors.append(np.linalg.norm(result.positions_m - truth, axis=1))
    errors = np.array(errors)
    assert np.median(errors) < 0.01 and errors.max() < 0.04


def test_a_joint_seen_once_is_not_placed_and_bad_shapes_are_refused():
    cams = cameras(distortion=(0, 0, 0, 0, 0))[:2]
    truth = np.array([[0.0, 0.0, 1.0], [0.1, 0.2, 1.2]])
    px = np.stack([c.project(truth * 1000) for c in cams])
    conf = np.array([[1.0, 1.0], [1.0, 0.1]])                        # joint 1 too unsure in the second camera
    result = triangulate(cams, px, conf)
    assert result.positions_m[0] == pytest.approx(truth[0], abs=1e-6)
    assert np.isnan(result.positions_m[1]).all() and result.confidence[1] == 0 and result.views[1] == 0
    with pytest.raises(ValueError, match="cameras"):
        triangulate(cams, px[:, :1], conf)


def test_keypoints_by_coco_name_map_to_canonical_joints():
    named = {name: [10.0 * k, 5.0 * k, 0.9] for k, name in enumerate(COCO_17)}
    px, conf = keypoints_to_canonical(named)
    assert px[INDEX["wrist_l"]].tolist() == named["left_wrist"][:2]
    assert conf[INDEX["pelvis"]] == pytest.approx(0.9)                 # the middle of the hips
    assert conf[INDEX["heel_l"]] == 0 and np.isnan(px[INDEX["heel_l"]]).all()
    assert set(to_coco17(np.c_[px, np.zeros(len(JOINTS))], conf)) == set(COCO_17)
