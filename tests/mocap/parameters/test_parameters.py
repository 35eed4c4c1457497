"""Movement parameters from tracked postures: walking speed, reaches, head angles, smoothness."""
import numpy as np
import pytest

from mocap.parameters.gait import WalkingSpeed
from mocap.parameters.head import HeadMovements, head_angles_deg
from mocap.parameters.reach import ReachDetector
from mocap.parameters.smoothness import log_dimensionless_jerk, sparc
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_posture, truth_skeleton
from mocap.track.session import TrackingSession

LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.0)


def _session(trial):
    session = TrackingSession(truth_skeleton(trial.body, trial.layout))
    values = [session.feed(k / trial.rate_hz, p)[1] for k, p in enumerate(trial.points_mm)]
    return session, values


@pytest.mark.parametrize("speed_kmh", [1.5, 4.5])
def test_walking_speed_from_tracked_heels_matches_the_belt(speed_kmh):
    trial = simulate_trial(seed=31, motion="walk", seconds=15.0, speed_kmh=speed_kmh, artefacts=LAB)
    session, values = _session(trial)
    assert values[-1]["gait.speed_kmh"] == pytest.approx(speed_kmh, abs=0.05)
    steps = [s.speed_kmh for s in session.parameters.gait.steps if s.accepted]
    assert len(steps) >= 12 and np.std(steps) < 0.1
    assert any(v.get("gait.heel_strike") == "left" for v in values)


def test_a_step_with_an_occlusion_gap_is_not_used():
    speed = WalkingSpeed()
    t = np.arange(0, 10, 1 / 60)
    u = np.mod(t, 1.0)
    heel = np.where(u < 0.6, 300 - 1000 * u, -300 + 600 * (0.5 - 0.5 * np.cos(np.pi * (u - 0.6) / 0.4)))
    for time_s, x in zip(t, heel, strict=True):
        gap = 4.2 < time_s < 4.4                          # the heel hidden in the middle of a stance
        speed.update(time_s, {"left": None if gap else np.array([x, 0, 0])})
    assert speed.rejected.get("gap in the stance (occlusion)") == 1
    assert speed.speed_kmh == pytest.approx(3.6, abs=0.01)


def test_a_change_of_pace_is_followed():
    speed = WalkingSpeed()
    t, x, phase = 0.0, 0.0, 0.0
    for k in range(60 * 30):
        t = k / 60
        belt = 1.0 if t < 15 else 1.4                     # m/s
        phase += 1 / 60
        u = phase % 1.0
        x = 300 - 1000 * belt * u if u < 0.6 else -300 + 600 * belt * (0.5 - 0.5 * np.cos(np.pi * (u - 0.6) / 0.4))
        speed.update(t, {"left": np.array([x, 0, 0])})
    assert speed.speed_kmh == pytest.approx(1.4 * 3.6, abs=0.05)


def test_reach_heights_match_the_true_wrist_top():
    trial = simulate_trial(seed=32, motion="reach", seconds=16.0, artefacts=LAB)
    skeleton = truth_skeleton(trial.body, trial.layout)
    session, values = _session(trial)
    _, origin = truth_posture(trial, skeleton)
    reaches = session.parameters.reach_log
    assert [r.side for r in reaches] == ["left", "right", "left", "right"]
    for r in reaches:
        wrist = origin[:, session.model.index("hand_l" if r.side == "left" else "hand_r"), 2]
        window = slice(int(r.start_s * 60), int(r.peak_s * 60) + 30)
        assert r.height_mm == pytest.approx(wrist[window].max(), abs=5.0)
        assert r.above_shoulder_mm > 300 and r.sparc < 0 and np.isfinite(r.log_dimensionless_jerk)
    assert sum("reach.left.peak_m" in v for v in values) == 2


def test_reaches_below_the_minimum_rise_are_not_reaches():
    detector = ReachDetector("left")
    t = np.arange(0, 4, 1 / 60)
    z = 800 + 100 * np.sin(np.pi * t) ** 2                 # lifting 100 mm only
    assert not [r for ti, h in zip(t, z, strict=True) if (r := detector.update(ti, np.array([0, 0, h]), None))]


def test_head_angles_follow_the_simulated_head_in_each_axis():
    trial = simulate_trial(seed=33, motion="head", seconds=12.0, fixed_markers={"head": 4, "upper_torso": 4},
                           artefacts=Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0, ghosts_per_s=0.0))
    skeleton = truth_skeleton(trial.body, trial.layout)
    session, values = _session(trial)
    world, _ = truth_posture(trial, skeleton)
    model = session.model
    truth = np.array([head_angles_deg(w[model.index("upper_torso")], w[model.index("head")], session.parameters.axes)
                      for w in world])
    seen = np.array([[v["head.flexion_deg"], v["head.lateral_deg"], v["head.rotation_deg"]] for v in values])
    assert np.sqrt(np.mean((seen - truth) ** 2, axis=0)).max() < 1.0
    axes = [m.axis for m in session.parameters.head_log]
    assert axes.count("lateral") == axes.count("flexion") == axes.count("rotation") == 4   # twice to each side
    assert max(abs(v["head.lateral_dps"]) for v in values) > 30


def test_head_angle_signs_match_the_game():
    from scipy.spatial.transform import Rotation
    axes = np.eye(3)
    chin_down = Rotation.from_euler("y", 20, degrees=True).as_matrix()     # top of the head forwards
    towards_left_shoulder = Rotation.from_euler("x", -15, degrees=True).as_matrix()
    look_left = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    assert head_angles_deg(np.eye(3), chin_down, axes)[0] == pytest.approx(20)
    assert head_angles_deg(np.eye(3), towards_left_shoulder, axes)[1] == pytest.approx(15)
    assert head_angles_deg(np.eye(3), look_left, axes)[2] == pytest.approx(30)


def test_a_head_movement_is_counted_once_it_returns_to_neutral():
    movements = HeadMovements()
    done = []
    for k in range(240):
        angle = 40 * np.sin(np.pi * k / 120) if k < 120 else 0.0
        done += movements.update(k / 60, np.array([0.0, 0.0, angle]))[1]
    assert len(done) == 1 and done[0].axis == "rotation" and done[0].peak_deg == pytest.approx(40, abs=0.1)


def test_smoother_movements_score_higher():
    t = np.linspace(0, 1, 61)
    smooth = 30 * t ** 2 * (1 - t) ** 2
    jerky = smooth + 0.2 * np.abs(np.sin(2 * np.pi * 6 * t))
    assert sparc(smooth, 60) > sparc(jerky, 60)
    assert log_dimensionless_jerk(smooth, 60) > log_dimensionless_jerk(jerky, 60)
    assert np.isnan(sparc(np.zeros(10), 60)) and np.isnan(log_dimensionless_jerk([1.0, np.nan, 2, 3, 4], 60))
