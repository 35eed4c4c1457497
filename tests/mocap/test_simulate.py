"""The simulator: shuffled anonymous channels that still add up to the truth, and the artefacts it promises."""
import json

import numpy as np
import pytest

from mocap.__main__ import main
from mocap.io import read_points
from mocap.simulate.markers import Artefacts
from mocap.simulate.motion import T_POSE_S, stance_travel_m
from mocap.simulate.trial import EMPTY, GHOST, simulate_trial


@pytest.fixture(scope="module")
def trial():
    return simulate_trial(seed=11, seconds=6.0)


def test_channels_hold_exactly_the_captured_markers_and_ghosts(trial):
    for f in range(0, trial.points_mm.shape[0], 37):
        for c, code in enumerate(trial.identity[f]):
            if code >= 0:
                assert np.allclose(trial.points_mm[f, c], trial.markers_mm[f, code])
            elif code == EMPTY:
                assert np.isnan(trial.points_mm[f, c]).all()
    assert (trial.identity == GHOST).any()


def test_channel_order_is_shuffled_from_frame_to_frame(trial):
    same = np.mean([np.array_equal(trial.identity[f], trial.identity[f + 1]) for f in range(100)])
    assert same < 0.1


def test_occlusion_hides_about_the_asked_fraction(trial):
    hidden = np.isnan(trial.markers_mm[:, :, 0]).mean()
    assert 0.07 <= hidden <= 0.11


def test_every_segment_carries_two_to_four_markers(trial):
    counts = np.bincount(trial.layout.segment_index, minlength=15)
    assert counts.sum() == 36 and counts.min() >= 2 and counts.max() <= 4


def test_the_trial_starts_in_the_t_pose(trial):
    first = int(T_POSE_S * trial.rate_hz)
    for name, rotvec in trial.motion.joint_rotvec.items():
        assert np.allclose(rotvec[:first], 0), name
    later = np.mean([np.abs(r[first * 3:]).max() for r in trial.motion.joint_rotvec.values()])
    assert later > np.radians(20)       # and then the joints really move


def test_noise_level_matches_the_setting():
    clean = simulate_trial(seed=2, seconds=3.0, artefacts=Artefacts(noise_sd_mm=0.0, occlusion_fraction=0.0,
                                                                     ghosts_per_s=0.0))
    noisy = simulate_trial(seed=2, seconds=3.0, artefacts=Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0,
                                                                     ghosts_per_s=0.0))
    assert np.std(noisy.markers_mm - clean.markers_mm) == pytest.approx(1.0, abs=0.05)


def test_treadmill_walking_moves_a_standing_foot_back_at_the_belt_speed():
    walk = simulate_trial(seed=3, motion="walk", seconds=10.0, speed_kmh=4.0,
                          artefacts=Artefacts(noise_sd_mm=0, occlusion_fraction=0, ghosts_per_s=0))
    ankle = walk.joint_centres_mm[:, walk.body.index("foot_l")]
    excursion_m = (ankle[:, 0].max() - ankle[:, 0].min()) / 1000
    assert excursion_m == pytest.approx(stance_travel_m(4.0), rel=0.02)
    # On the belt (the ankle at its lowest) the foot moves backwards at the belt speed.
    on_belt = ankle[:, 2] < ankle[:, 2].min() + 0.5
    velocity_m_s = np.gradient(ankle[:, 0], 1 / 60.0) / 1000
    assert np.median(velocity_m_s[on_belt][5:-5]) == pytest.approx(-4.0 / 3.6, rel=0.02)
    assert walk.motion.belt_speed_kmh == 4.0


def test_upper_body_marker_set_only_instruments_the_upper_body():
    upper = simulate_trial(seed=4, seconds=2.0, marker_set="upper")
    names = {upper.body.names[k] for k in upper.layout.segment_index}
    assert not names & {"thigh_l", "shank_l", "foot_l", "thigh_r", "shank_r", "foot_r"}


def test_cli_writes_c3d_and_truth(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "s"), "--seconds", "2", "--seed", "5"]) == 0
    report = json.loads(capsys.readouterr().out)
    data = read_points(tmp_path / "s.c3d")
    assert data.points_mm.shape == (120, report["channels"], 3)
    truth = np.load(tmp_path / "s.truth.npz")
    assert truth["identity"].shape == (120, report["channels"])
    assert (tmp_path / "s.truth.yaml").read_text().startswith("format: magupta-simulated-truth")


def test_cli_holds_the_joints_asked_still_and_refuses_unknown_ones(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "s"), "--seconds", "2", "--still-joints", "knee_l,wrist_r"]) == 0
    assert json.loads(capsys.readouterr().out)["motion"] == "gym, still: knee_l, wrist_r"
    truth = np.load(tmp_path / "s.truth.npz")
    assert not truth["angle_shank_l"].any() and not truth["angle_hand_r"].any() and truth["angle_shank_r"].any()
    assert main(["simulate", "--out", str(tmp_path / "t"), "--still-joints", "knee"]) == 2
    assert "unknown joint 'knee'" in capsys.readouterr().err and not (tmp_path / "t.c3d").exists()
