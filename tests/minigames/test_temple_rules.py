"""Temple of Magupta's rules with scripted walking speeds and commands."""
import numpy as np
import pytest

from minigames.temple_of_magupta.rules import (
    COLLISION_PENALTY_S,
    LANES,
    START_SPEED_M_S,
    Item,
    Lanes,
    TempleRun,
    make_course,
    speed_zone,
)

TYPES = ["shell", "coin", "jade"]


@pytest.mark.parametrize("kmh,zone", [(3.14, "red"), (3.15, "yellow"), (3.5, "yellow"), (3.85, "yellow"),
                                      (3.86, "green"), (0.0, "red"), (9.0, "green")])
def test_speed_zones_are_ten_percent_around_the_baseline(kmh, zone):
    assert speed_zone(kmh, baseline_kmh=3.5) == zone


def test_a_zero_baseline_is_refused():
    with pytest.raises(ValueError):
        speed_zone(3.0, 0.0)


def test_lanes_stop_at_the_outer_walls():
    lanes = Lanes()
    assert lanes.index == LANES // 2
    assert [lanes.move("right") for _ in range(4)] == [True, True, False, False]
    assert lanes.index == LANES - 1
    assert [lanes.move("left") for _ in range(5)] == [True, True, True, True, False]
    assert lanes.index == 0
    assert not lanes.move("stop") and lanes.index == 0


def run_with(course, kmh, seconds, dt=0.1, **kwargs):
    run = TempleRun(course, kwargs.pop("length_m", 100.0), kwargs.pop("time_limit_s", 60.0), 3.5, **kwargs)
    events = []
    for _ in range(int(seconds / dt)):
        events += run.step(dt, kmh)
    return run, events


def test_green_accelerates_to_the_maximum_yellow_holds_red_slows():
    green, _ = run_with([], 4.5, 20, length_m=10_000, time_limit_s=1000, max_speed_m_s=5.0)
    assert green.speed_m_s == 5.0
    yellow, _ = run_with([], 3.5, 5, length_m=10_000)
    assert yellow.speed_m_s == START_SPEED_M_S
    red, _ = run_with([], 2.0, 10, length_m=10_000)
    assert red.speed_m_s == 0.0 and red.distance_m < 10


def test_an_obstacle_in_the_lane_costs_time_not_the_game():
    course = [Item(10.0, LANES // 2, "hole"), Item(20.0, LANES // 2, "debris"), Item(30.0, 0, "hole")]
    run, events = run_with(course, 3.5, 20, length_m=100, time_limit_s=60)
    assert run.collisions == 2 and [e.kind for e in events].count("collision") == 2
    assert run.time_left_s == pytest.approx(60 - 20 - 2 * COLLISION_PENALTY_S, abs=0.2)
    assert not run.done


def test_artifacts_are_collected_only_in_the_current_lane():
    course = [Item(5.0, LANES // 2, "coin"), Item(6.0, 0, "shell")]
    run, events = run_with(course, 3.5, 5)
    assert [e.item.kind for e in events if e.kind == "artifact"] == ["coin"]


def test_a_lane_change_dodges_the_hole():
    course = [Item(9.0, LANES // 2, "hole")]
    run = TempleRun(course, 100.0, 60.0, 3.5)
    run.step(1.0, 3.5)
    run.lanes.move("left")
    events = [e for _ in range(10) for e in run.step(0.5, 3.5)]
    assert run.collisions == 0 and not [e for e in events if e.kind == "collision"]


def test_a_successful_run():
    course = make_course(120, TYPES, 10, 5, seed=3)
    run, events = run_with(course, 4.5, 60, length_m=120, time_limit_s=60)
    assert run.done and run.success and events[-1].kind == "finished"
    assert run.mean_speed_kmh() == pytest.approx(4.5)
    assert run.zone_time_s["green"] > 0


def test_an_unsuccessful_run_keeps_what_was_found():
    course = [Item(3.0, LANES // 2, "jade")] + make_course(200, TYPES, 10, 5, seed=4)
    run, events = run_with(course, 2.5, 70, length_m=200, time_limit_s=60)
    assert run.done and not run.success and events[-1].kind == "timeout"
    assert any(e.kind == "artifact" and e.item.kind == "jade" for e in events)
    assert run.time_left_s == 0.0


def test_courses_are_fair_and_reproducible():
    course = make_course(500, TYPES, 30, 25, seed=9)
    assert course == make_course(500, TYPES, 30, 25, seed=9)
    rows = {}
    for item in course:
        rows.setdefault(item.distance_m, []).append(item)
    for row in rows.values():
        lanes = [i.lane for i in row]
        assert len(lanes) == len(set(lanes))                                   # one item per lane
        assert sum(i.kind in ("hole", "debris") for i in row) < LANES           # a way through
    assert min(i.distance_m for i in course) >= 20                             # a calm start
    kinds = [i.kind for i in course]
    assert kinds.count("shell") > kinds.count("jade")                          # valuable ones are rarer


def test_the_mean_walking_speed_is_weighted_by_time_not_by_frame():
    run = TempleRun([], 10_000.0, 600.0, 3.5)
    for _ in range(120):               # a minute at 3 km/h in slow frames (2 per second) ...
        run.step(0.5, 3.0)
    for _ in range(60 * 60):           # ... then a minute at 5 km/h in fast ones (60 per second)
        run.step(1 / 60, 5.0)
    assert run.mean_speed_kmh() == pytest.approx(4.0, abs=0.02)     # the study's mean over the whole game
    assert np.mean(run.speeds_kmh) > 4.9                            # not the mean per frame
    assert TempleRun([], 100.0, 60.0, 3.5).mean_speed_kmh() == 0.0
