"""The benchmark's reading of how the real recordings' labelled parts moved."""
from __future__ import annotations

import numpy as np

from bench.real_labels import is_model_output, motion_of_parts
from mocap.io import read_points


def _markers(path):
    data = read_points(path)
    keep = [k for k, label in enumerate(data.labels) if not is_model_output(label)]
    return data.points_mm[:, keep], [data.labels[k] for k in keep]


def test_the_freeform_trial_moved_neither_its_left_knee_nor_its_right_wrist(shared_data):
    # Measured by hand from the labelled markers: the left knee's and right wrist's markers barely move relative
    # to the bone beyond (SD 5.8 and 2.4 mm), while the right knee bends through 56-169 degrees.
    points, labels = _markers(shared_data / "mocap" / "nimble_nick_freeform_001.c3d")
    motion = motion_of_parts(points, labels, rigid_mm=8.0)
    as_one = {(a, b) for a, b, _ in motion["parts_moved_as_one"]}
    assert as_one == {("shank_l", "thigh_l"), ("forearm_r", "hand_r")}
    # A spine that bends and shoulder markers that ride the shoulder blades: the thorax is not one rigid body.
    assert "upper_torso" in motion["parts_not_rigid"]
    assert motion["as_moved"]["LANK"] == motion["as_moved"]["LKNE"] == "shank_l+thigh_l"
    assert motion["as_moved"]["RANK"] == "shank_r"
    # The heel marker sits on the calcaneus but moved with the shank in this trial: an ankle held stiff.
    assert motion["markers_with_another_part"]["RHEL"]["moved_with"] == "shank_r"


def test_the_static_trial_moved_every_part_as_one(shared_data):
    points, labels = _markers(shared_data / "mocap" / "pycgm_Test_Static_trial.c3d")
    motion = motion_of_parts(points, labels, rigid_mm=8.0)
    parts = {part for pair in motion["parts_moved_as_one"] for part in pair[:2]}
    assert len(parts) == 15
    assert len(set(motion["as_moved"].values())) == 1


def test_a_part_whose_markers_slide_is_not_rigid():
    frames = 300
    rng = np.random.default_rng(1)
    head = np.array([[0, 0, 1700.0], [100, 0, 1700.0], [50, 80, 1720.0]])
    # Three thorax markers, one of which slides 4 cm back and forth over the others.
    slide = 20 * np.sin(np.linspace(0, 12, frames))[:, None] * np.array([1.0, 0, 0])
    trunk = np.array([[0, 0, 1400.0], [0, 150, 1350.0], [80, 60, 1300.0]])
    points = np.concatenate([np.repeat(head[None], frames, 0),
                             np.repeat(trunk[None], frames, 0) + np.stack([slide, 0 * slide, -slide], 1)], 1)
    points += rng.normal(scale=0.5, size=points.shape)
    motion = motion_of_parts(points, ["LFHD", "RFHD", "ARIEL", "C7", "T10", "STRN"], rigid_mm=8.0)
    assert list(motion["parts_not_rigid"]) == ["upper_torso"]
    assert motion["parts_not_rigid"]["upper_torso"] > 8.0
