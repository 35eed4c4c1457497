"""Face of Cronos: reach detection, climb compensation, relaxation timing, with scripted signals."""
import numpy as np
import pytest

from minigames.face_of_cronos.rules import MAX_STEP_FACTOR, Climb, ReachTracker, climb_for_reach

REST = 0.8


def test_a_reach_at_the_goal_climbs_one_step_lower_less_higher_more_capped():
    assert climb_for_reach(1.9, REST, 1.9, 0.6) == pytest.approx(0.6)
    assert climb_for_reach(1.35, REST, 1.9, 0.6) == pytest.approx(0.3)
    assert climb_for_reach(3.0, REST, 1.9, 0.6) == pytest.approx(0.6 * MAX_STEP_FACTOR)
    assert climb_for_reach(0.5, REST, 1.9, 0.6) == 0.0
    with pytest.raises(ValueError):
        climb_for_reach(1.0, REST, 0.7, 0.6)


def test_low_reaches_must_be_made_up_by_later_ones():
    climb = Climb(face_height_m=6.0, reaches_allowed=10, goal_m=1.9, rest_m=REST)
    for _ in range(4):
        climb.add(1.6, target_m=1.85)                 # below the goal: behind schedule
    assert climb.remaining_m > 6.0 - 4 * climb.step_m
    assert climb.needed_per_reach_m() > 1.9           # so the rest must go higher than the goal
    for _ in range(6):
        climb.add(climb.needed_per_reach_m() + 0.01, target_m=1.85)
    assert climb.at_top and climb.over


def test_not_reaching_the_top_ends_after_the_allowed_reaches():
    climb = Climb(6.0, 5, 1.9, REST)
    holds = [climb.add(1.7, target_m=1.85)[1] for _ in range(5)]
    assert climb.over and not climb.at_top and holds == [False] * 5 and climb.holds == 0


def feed(tracker, heights, emg, dt=0.05, threshold=15.0):
    ended, relaxed = [], []
    for i, (h, e) in enumerate(zip(heights, emg, strict=True)):
        a, b = tracker.update(i * dt, h, (0.2, 0.3, h), e, threshold)
        ended += [a] if a else []
        relaxed += [b] if b else []
    return ended, relaxed


def reach_profile(peak=2.05, n_up=30, n_hold=5, n_down=30):
    up = REST + (peak - REST) * (1 - np.cos(np.linspace(0, np.pi, n_up))) / 2
    return list(up) + [peak] * n_hold + list(up[::-1])


def test_a_reach_is_found_with_height_time_velocity_and_path():
    tracker = ReachTracker("left", REST)
    heights = [REST] * 10 + reach_profile() + [REST] * 40
    emg = [6.0] * 10 + [80.0] * 65 + list(np.linspace(80, 5, 40))
    ended, relaxed = feed(tracker, heights, emg)
    assert len(ended) == 1
    reach = ended[0]
    assert reach.arm == "left" and reach.peak_m == pytest.approx(2.05)
    assert 0.5 < reach.movement_time_s < 2.0
    assert reach.peak_speed_m_s > 1.0
    assert len(reach.path) > 20 and len(reach.path[0]) == 4
    assert relaxed == [reach] and 0.5 < reach.relax_s < 2.5


def test_no_relaxation_before_the_next_reach_is_recorded_as_none():
    tracker = ReachTracker("right", REST)
    heights = [REST] * 5 + reach_profile() + [REST] * 3 + reach_profile() + [REST] * 5
    ended, relaxed = feed(tracker, heights, [60.0] * len(heights))
    assert len(ended) == 2 and relaxed == []
    assert ended[0].relax_s is None


def test_small_movements_are_not_reaches():
    tracker = ReachTracker("left", REST)
    ended, _ = feed(tracker, [REST + 0.2 * np.sin(i / 5) for i in range(200)], [6.0] * 200)
    assert ended == []
