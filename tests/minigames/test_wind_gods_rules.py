"""Three Wind Gods: movements, melodies, mistakes, smoothness, with scripted head angles."""
import numpy as np
import pytest

from minigames.three_wind_gods.rules import (
    AXES,
    MISTAKES_PER_LEVEL,
    Level,
    MovementDetector,
    log_dimensionless_jerk,
    melody,
)

RANGES = {"flexion": 35.0, "rotation": 50.0, "lateral": 25.0}


def min_jerk(amplitude, n=60):
    tau = np.linspace(0, 1, n)
    there = amplitude * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)
    return np.concatenate([there, there[::-1]])


def run(detector, axis, angles, dt=1 / 60, start=0.0):
    reached, ended = [], []
    for i, angle in enumerate(angles):
        r, e = detector.update(start + i * dt, {**{a: 0.0 for a in AXES}, axis: float(angle)})
        reached += [r] if r else []
        ended += [e] if e else []
    return reached, ended


def test_melodies_grow_by_one_note_per_level_and_repeat():
    assert [len(melody(level, 2, seed=4)) for level in (1, 2, 3, 4)] == [2, 3, 4, 5]
    assert melody(3, 2, seed=4) == melody(3, 2, seed=4)
    assert set(n for lvl in range(1, 8) for n in melody(lvl, 3, seed=1)) == set(AXES)


def test_a_movement_through_the_range_sounds_once_and_is_measured():
    detector = MovementDetector(RANGES)
    reached, ended = run(detector, "rotation", min_jerk(-55))          # turning right counts too
    assert [m.axis for m in reached] == ["rotation"] and len(ended) == 1
    movement = ended[0]
    assert movement.peak_deg == pytest.approx(55, abs=0.5) and movement.sounded
    assert movement.peak_dps > 50


def test_a_movement_short_of_the_range_does_not_sound():
    detector = MovementDetector(RANGES)
    reached, ended = run(detector, "lateral", min_jerk(20))
    assert reached == [] and len(ended) == 1 and not ended[0].sounded


def test_the_axis_is_the_one_that_moved_most_for_its_range():
    detector = MovementDetector(RANGES)
    angles = min_jerk(40)
    reached = []
    for i, a in enumerate(angles):   # flexion 40 of 35 wins over a little rotation on the side
        r, _ = detector.update(i / 60, {"flexion": float(a), "rotation": float(a) * 0.3, "lateral": 0.0})
        reached += [r] if r else []
    assert [m.axis for m in reached] == ["flexion"]


def test_smooth_movements_score_better_than_jerky_ones():
    t = np.linspace(0, 2, 120)
    smooth = log_dimensionless_jerk(t, min_jerk(40))
    jerky = log_dimensionless_jerk(t, min_jerk(40) + np.random.default_rng(2).normal(0, 0.8, 120))
    steps = log_dimensionless_jerk(t, np.clip(np.minimum(t * 60, (2 - t) * 60), 0, 40))
    assert smooth > -9.0 > jerky and smooth > steps
    assert log_dimensionless_jerk(t[:3], min_jerk(40)[:3]) == float("-inf")


def test_levels_count_correct_notes_mistakes_replays_and_pass_over():
    level = Level(1, ["flexion", "rotation"])
    assert level.play("flexion") == "correct" and level.expected == "rotation"
    assert level.play("lateral") == "mistake"
    assert level.play("rotation") == "correct" and level.complete
    stuck = Level(2, ["lateral"])
    outcomes = [stuck.play("flexion") for _ in range(MISTAKES_PER_LEVEL * MISTAKES_PER_LEVEL)]
    assert outcomes.count("replay") == MISTAKES_PER_LEVEL - 1 and outcomes[-1] == "passed over"
    assert stuck.complete                                # nobody is stuck for ever
