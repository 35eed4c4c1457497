"""The simulated subject: minimum-jerk reaches, an arm that never overstretches, tremor in its band and size, noise
that grows with the distance, reproducible with a seed, and a pass-over that sweeps through its via point."""
import numpy as np
import pytest

from game.interaction import DwellSelector, make_technique
from game.interaction.body import Target
from game.interaction.simulated_hand import PointingTrial, SimulatedArm, StandingSubject, minimum_jerk


def test_minimum_jerk_starts_and_ends_at_rest():
    s = minimum_jerk(np.array([0.0, 0.5, 1.0, 1.5]))
    assert s.tolist() == [0.0, 0.5, 1.0, 1.0]
    speed = np.gradient(minimum_jerk(np.linspace(0, 1, 101)))
    assert speed[0] < 1e-3 and speed[-1] < 1e-3 and np.argmax(speed) == 50


def test_a_standing_subject_has_plausible_proportions():
    subject = StandingSubject(height_m=1.75)
    assert 1.55 < subject.head_m[2] < 1.7 and 1.35 < subject.shoulder_m[2] < 1.5
    assert 0.5 < subject.arm_length_m < 0.65 and subject.shoulder_m[0] > 0
    assert np.linalg.norm(subject.rest_hand_m - subject.shoulder_m) < subject.arm_length_m
    assert StandingSubject(side="left").shoulder_m[0] < 0


def test_tremor_is_in_its_band_and_of_its_size():
    arm = SimulatedArm(np.random.default_rng(0), tremor_mm=1.5)
    t = np.arange(0, 20, 1 / 240)
    x = np.array([arm.tremor_m(ti)[0] for ti in t])
    assert np.sqrt(np.mean(x ** 2)) * 1000 == pytest.approx(1.5, rel=0.35)
    spectrum = np.abs(np.fft.rfft(x))
    freqs = np.fft.rfftfreq(len(x), 1 / 240)
    assert 8.0 <= freqs[np.argmax(spectrum)] <= 12.0


def test_endpoint_noise_grows_with_the_distance_and_the_arm_never_overstretches():
    arm = SimulatedArm(np.random.default_rng(1), overshoot_sd_fraction=0.0)
    start = arm.subject.rest_hand_m
    spread = {}
    for distance in (0.1, 0.3):
        aim = start + [0, distance, 0]
        spread[distance] = np.std([arm.noisy_end(start, aim) - aim for _ in range(300)], axis=0).mean()
    assert spread[0.3] > 2 * spread[0.1]
    far = arm.noisy_end(start, start + [0, 5.0, 0])
    assert np.linalg.norm(far - arm.subject.shoulder_m) <= arm.subject.arm_length_m + 1e-9


def test_a_seed_makes_the_same_trial():
    def trajectory(seed):
        technique = make_technique("gogo")
        target = Target("t", np.array([0.3, 1.5, 1.4]), 0.1)
        trial = PointingTrial(SimulatedArm(np.random.default_rng(seed)), technique, target, [target])
        hands = []
        for _ in range(120):
            frame = trial.frame()
            hands.append(frame.hand_m)
            trial.see(technique.hovered(frame, [target]))
        return np.array(hands)
    assert np.array_equal(trajectory(4), trajectory(4)) and not np.array_equal(trajectory(4), trajectory(5))


@pytest.mark.parametrize("name", ["gogo", "aperture", "homer"])
def test_the_subject_selects_a_far_target_with_a_far_reaching_technique(name):
    params = {"arm_length_m": StandingSubject().arm_length_m} if name == "gogo" else {}
    technique, dwell = make_technique(name, **params), DwellSelector()
    target = Target("far", np.array([0.4, 2.0, 1.5]), 0.1)
    trial = PointingTrial(SimulatedArm(np.random.default_rng(2)), technique, target, [target])
    selected = None
    while selected is None and trial.time_s < 8.0:
        frame = trial.frame()
        hovered = technique.hovered(frame, [target])
        selected = dwell.update(hovered, trial.dt_s)
        trial.see(hovered)
    assert selected == "far"


def test_a_pass_over_sweeps_through_its_via_point_and_holds_at_the_goal():
    arm = SimulatedArm(np.random.default_rng(3), tremor_mm=0.0, sway_mm=0.0)
    via, goal = arm.subject.rest_hand_m + [0.1, 0.2, 0.2], arm.subject.rest_hand_m + [0.25, 0.25, 0.3]
    frames = arm.pass_over(via, goal)
    hands = np.array([f.hand_m for f in frames])
    assert np.linalg.norm(hands - via, axis=1).min() < 0.01
    np.testing.assert_allclose(hands[-1], goal, atol=1e-9)
    speeds = np.linalg.norm(np.diff(hands, axis=0), axis=1) * arm.rate_hz
    nearest_via = int(np.argmin(np.linalg.norm(hands - via, axis=1)))
    assert speeds[nearest_via] > 0.5 * speeds.max()                            # it does not stop there
