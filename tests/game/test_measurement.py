"""Baselines measured on the ship are the study's measures, as the mini-games compute them."""
import numpy as np
import pytest

from game.measurement import HOW, MEASURE_S, Measurement, demo_pose

FRAME_S = 1 / 60


def measure(parameter, signal, frames=int(MEASURE_S * 60)):
    m = Measurement(parameter)
    for k in range(frames):
        m.add(signal(k * FRAME_S), time_s=k * FRAME_S)
    return m.result()


def test_the_neck_baseline_is_the_mean_arc_from_side_to_side():
    # Left 60, right 65, left 55 ... as a patient imitates the avatar: arcs of 125 and 120.
    points_s, angles = [0, 1, 2.5, 4, 5.2], [0, 60, -65, 55, 0]
    arc = measure("cervical_rotation_deg", lambda t: float(np.interp(t, points_s, angles)))
    assert arc == pytest.approx((125 + 120) / 2, abs=0.5)


def test_a_one_sided_turn_gives_no_neck_baseline():
    assert measure("cervical_rotation_deg", lambda t: 60 * np.sin(np.pi * t / 3) ** 2) is None


def test_a_turn_held_at_the_other_side_when_time_is_up_counts():
    arc = measure("cervical_lateral_deg", lambda t: float(np.interp(t, [0, 1, 3], [0, 30, -35])))
    assert arc == pytest.approx(65, abs=0.5)


def test_a_swing_cut_off_by_the_end_is_left_out():
    # 60 -> -60 -> 60 -> (time is up on the way back at -10): only the two whole arcs count.
    arc = measure("cervical_flexion_deg", lambda t: float(np.interp(t, [0, 1, 2.5, 4, 6], [0, 60, -60, 60, -10])))
    assert arc == pytest.approx(120, abs=0.5)


def test_the_reach_baseline_is_the_mean_of_each_reach_top():
    def wrist(t):   # two reaches, to 1.95 and 1.85 m, from 0.8 m
        return 0.8 + max(0.0, np.sin(np.pi * t / 1.5)) * (1.15 if t < 1.5 else 0.0) \
            + max(0.0, np.sin(np.pi * (t - 3) / 1.5)) * (1.05 if 3 < t < 4.5 else 0.0)
    assert measure("reach_height_left_m", wrist) == pytest.approx(1.90, abs=0.005)
    assert measure("reach_height_right_m", lambda t: 0.8 + 0.4 * min(t, 1.0)) is None   # still up: no top yet


def test_walking_speed_is_weighted_by_time():
    m = Measurement("walking_speed_kmh")
    for t in np.arange(0, 3, 0.5):            # slow frames at 3 km/h ...
        m.add(3.0, time_s=t)
    for t in np.arange(3, 6, 1 / 60):         # ... fast ones at 4 km/h
        m.add(4.0, time_s=t)
    assert m.result() == pytest.approx(3.5, abs=0.1)
    m.add(9.0, time_s=1.0)                    # a repeated (older) frame is not counted
    assert m.result() == pytest.approx(3.5, abs=0.1)


def test_rest_levels_and_unknown_parameters():
    assert measure("emg_rest_uv", lambda t: 6.0 + 0.1 * np.sin(t)) == pytest.approx(6.0, abs=0.1)
    assert Measurement("cervical_rotation_deg").result() is None
    with pytest.raises(KeyError, match="no measurement"):
        Measurement("grip_n")
    assert all(demo_pose(HOW[p][2], 1.0) is not None for p in HOW)
