"""Scoring refuses a joint no motion supports (two segments whose markers all kept their distances), and a joint
placed out of a bone's reach of its segment's markers."""
from pathlib import Path

import numpy as np

from mocap.calibrate import assembly, fit_error
from mocap.calibrate.pipeline import calibrate
from mocap.calibrate.scoring import unmoved_joints
from mocap.io import PointData
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.simulate.worlds import world_trial

FRAMES = 300
T = np.linspace(0, 6, FRAMES)
RNG = np.random.default_rng(5)
AT_ORIGIN = np.zeros((FRAMES, 3))     # the joint, about which the child turns


def about_z(radius_mm: float, swing_rad: float) -> np.ndarray:
    angle = swing_rad * np.sin(T)
    return (np.stack([radius_mm * np.cos(angle), radius_mm * np.sin(angle), np.zeros(FRAMES)], axis=1)
            + RNG.normal(0, 0.5, (FRAMES, 3)))


def fixed(x: float, y: float, z: float) -> np.ndarray:
    return np.repeat([[x, y, z]], FRAMES, axis=0) + RNG.normal(0, 0.5, (FRAMES, 3))


def test_a_joint_that_turned_is_supported() -> None:
    frag = np.stack([fixed(-50, 0, 0), fixed(0, -50, 0), about_z(100, 0.8), about_z(150, 0.8)], axis=1)
    assert unmoved_joints(frag, [[[0], [1]], [[2], [3]]], [-1, 0], [None, AT_ORIGIN], 2.5, 30) == []


def test_a_wrist_that_barely_moved_is_not() -> None:
    """A forearm of one marker, and a 'hand' of the wrist bar and the finger marker: the wrist turned 1°."""
    frag = np.stack([fixed(-250, 0, 0), about_z(30, 0.02), about_z(-30, 0.02), about_z(80, 0.02)], axis=1)
    found = unmoved_joints(frag, [[[0]], [[1], [2], [3]]], [-1, 0], [None, AT_ORIGIN], 2.5, 30)
    assert [(child, parent) for child, parent, _ in found] == [(1, 0)]
    assert found[0][2] < 5.0


def test_pairs_seen_together_too_briefly_prove_nothing() -> None:
    frag = np.stack([fixed(-250, 0, 0), about_z(30, 0.02)], axis=1)
    frag[20:, 0] = np.nan
    assert unmoved_joints(frag, [[[0]], [[1]]], [-1, 0], [None, AT_ORIGIN], 2.5, 30) == []


def test_a_marker_on_the_joints_axis_gives_no_verdict_on_a_joint_that_turned_far() -> None:
    """A parent of one marker 6 mm from the joint (an epicondyle) keeps its distances to a child turning ±60°."""
    frag = np.stack([fixed(6, 0, 0), about_z(100, 1.05), about_z(160, 1.05)], axis=1)
    assert unmoved_joints(frag, [[[0]], [[1], [2]]], [-1, 0], [None, AT_ORIGIN], 2.5, 30) == []
    # Without knowing where the joint is, the same pairs read as a joint that never moved.
    assert [(c, p) for c, p, _ in unmoved_joints(frag, [[[0]], [[1], [2]]], [-1, 0], [None, None], 2.5, 30)] == [(1, 0)]



def test_a_two_marker_skeleton_with_an_ankle_fitted_far_from_the_foot_is_refused_naming_it() -> None:
    # Tuning seed 3107 of two markers a segment: the whole-skeleton fit put the left ankle 0.7-0.8 m from the
    # foot's markers, and the skeleton was accepted with its names right.
    trial = world_trial("sparse_120hz", 3107)
    result = calibrate(PointData(Path("sparse.c3d"), trial.rate_hz, [], trial.points_mm))
    assert not result.ok
    assert any(p.startswith("the left ankle was not found: ") for p in result.problems), result.problems


def test_a_skeleton_no_frame_could_score_says_so_not_an_infinite_error(monkeypatch) -> None:
    # Formula 4.2 finds no frame to score (a joint the rigid model could not place, or no frame with three markers
    # of the root): the refusal says what, not "an error of inf mm²".
    monkeypatch.setattr(assembly, "fit_error", lambda *args, **kwargs: fit_error._failed(args[4]))
    trial = simulate_trial(seed=1, seconds=8.0, artefacts=Artefacts(occlusion_fraction=0.0, ghosts_per_s=0.0))
    result = calibrate(PointData(Path("clean.c3d"), trial.rate_hz, [], trial.points_mm))
    assert not result.ok
    assert result.problems[0].startswith("the skeleton could not be fitted to any frame; "), result.problems
    assert not any("inf mm²" in p for p in result.problems)
