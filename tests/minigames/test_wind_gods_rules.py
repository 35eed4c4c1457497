"""Three Wind Gods: movements carried through neutral, melodies, mistakes, smoothness, with scripted head angles."""
import numpy as np
import pytest

from minigames.three_wind_gods.rules import (
    AXES,
    MISTAKES_PER_LEVEL,
    SETTLE_S,
    Level,
    MovementDetector,
    melody,
)

ARCS = {"flexion": 95.0, "rotation": 130.0, "lateral": 60.0}
DT = 1 / 60


def min_jerk(a, b, seconds):
    tau = np.linspace(0, 1, int(seconds / DT))
    return a + (b - a) * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)


def legs(*points, seconds=1.0, rest_s=0.6):
    """Minimum-jerk legs through ``points`` (degrees), with rest at neutral before and after."""
    rest = np.zeros(int(rest_s / DT))
    moves = [min_jerk(a, b, seconds) for a, b in zip(points, points[1:], strict=False)]
    return np.concatenate([rest, *moves, rest])


def run(detector, axis, angles, start=0.0, others=None):
    reached, ended = [], []
    for i, angle in enumerate(angles):
        frame = {a: 0.0 for a in AXES} | (others(i) if others else {}) | {axis: float(angle)}
        r, e = detector.update(start + i * DT, frame)
        reached += [r] if r else []
        ended += [e] if e else []
    return reached, ended


def test_melodies_grow_by_one_note_per_level_and_repeat():
    assert [len(melody(level, 2, seed=4)) for level in (1, 2, 3, 4)] == [2, 3, 4, 5]
    assert melody(3, 2, seed=4) == melody(3, 2, seed=4)
    assert set(n for lvl in range(1, 8) for n in melody(lvl, 3, seed=1)) == set(AXES)


def test_a_one_sided_turn_does_not_pass_a_95_deg_pipe():
    detector = MovementDetector({**ARCS, "rotation": 95.0})
    reached, ended = run(detector, "rotation", legs(0, 50, 0))         # the 50 deg to one side
    assert reached == [] and len(ended) == 1
    movement = ended[0]
    assert not movement.sounded and movement.crossings == []
    assert movement.high_deg == pytest.approx(50, abs=0.1)
    [record] = movement.records()                                       # still logged: the attempt and its size
    assert record.arc_deg == pytest.approx(50, abs=0.5) and not movement.reached(record)


def test_even_a_large_turn_to_one_side_is_no_arc():
    detector = MovementDetector({**ARCS, "rotation": 95.0})
    reached, ended = run(detector, "rotation", legs(0, 100, 0, seconds=1.5))
    assert reached == [] and len(ended) == 1 and ended[0].crossings == []


def test_a_full_left_to_right_turn_sounds_once_with_its_arc_and_extremes():
    detector = MovementDetector(ARCS)
    reached, ended = run(detector, "rotation", legs(0, 70, -70, 0, seconds=1.2))
    assert [m.axis for m in reached] == ["rotation"] and len(ended) == 1
    movement = ended[0]
    [arc] = movement.crossings
    assert (arc.from_deg, arc.to_deg, arc.arc_deg) == pytest.approx((70, -70, 140), abs=0.2)
    assert movement.reached(arc) and movement.sounded_count == 1
    assert arc.peak_dps == pytest.approx(1.875 * 140 / 1.2, rel=0.03)
    assert np.isfinite(arc.smoothness)
    assert (movement.low_deg, movement.high_deg) == pytest.approx((-70, 70), abs=0.1)


def test_the_pipe_sounds_on_the_frame_the_arc_is_reached_not_at_the_end():
    detector = MovementDetector(ARCS)
    angles = legs(0, 70, -70, 0, seconds=1.2)
    sounded_at = None
    for i, angle in enumerate(angles):
        r, _ = detector.update(i * DT, {"flexion": 0.0, "rotation": float(angle), "lateral": 0.0})
        if r is not None:
            sounded_at = angle
    assert sounded_at is not None and -70 < sounded_at <= 70 - 130 + 1.5


def test_asymmetric_movements_sound_when_each_side_is_a_quarter_of_the_arc():
    detector = MovementDetector(ARCS)
    reached, ended = run(detector, "rotation", legs(0, 45, -90, 0, seconds=1.2))     # 45 left, 90 right: 135
    assert len(reached) == 1 and ended[0].crossings[0].arc_deg == pytest.approx(135, abs=0.3)
    detector = MovementDetector(ARCS)
    reached, ended = run(detector, "rotation", legs(0, 20, -120, 0, seconds=1.2))    # 20 deg is not a side
    assert reached == [] and ended[0].crossings == []


def test_a_short_crossing_is_measured_but_does_not_sound():
    detector = MovementDetector(ARCS)
    reached, ended = run(detector, "rotation", legs(0, 55, -55, 0, seconds=1.2))     # 110 under a 130 pipe
    assert reached == []
    [arc] = ended[0].crossings                       # the study's CROM counts it: 110 deg, honestly
    assert arc.arc_deg == pytest.approx(110, abs=0.3) and not ended[0].reached(arc)


def test_passing_neutral_does_not_end_a_movement_but_resting_there_does():
    detector = MovementDetector(ARCS)
    _, ended = run(detector, "flexion", legs(0, 50, -50, 50, -50, 0, seconds=1.0))
    assert len(ended) == 1
    movement = ended[0]
    assert movement.sounded_count == 3 and len(movement.crossings) == 3
    assert movement.end_s - movement.start_s > 4.0
    rest_start = (0.6 + 5 * 1.0)
    assert movement.end_s == pytest.approx(rest_start + SETTLE_S, abs=0.2)


def test_a_slow_crossing_is_one_movement_and_tracker_noise_at_rest_still_ends_it():
    detector = MovementDetector(ARCS)
    angles = legs(0, 70, -70, 0, seconds=6.0)            # 140 deg in 6 s: about 40 deg/s through neutral
    noisy = angles + np.random.default_rng(5).normal(0, 1.0, len(angles))   # frame to frame, 60 deg/s of noise
    noisy = np.concatenate([noisy, np.random.default_rng(6).normal(0, 1.0, 120)])
    reached, ended = run(detector, "rotation", noisy)
    assert len(reached) == 1 and len(ended) == 1
    assert ended[0].crossings[0].arc_deg == pytest.approx(140, abs=5)


def test_a_movement_already_under_way_is_not_measured_but_the_next_one_is():
    detector = MovementDetector(ARCS)
    late = min_jerk(70, -70, 1.0)[10:]                    # the turn began before the player's turn was seen
    reached, ended = run(detector, "rotation", np.concatenate([late, min_jerk(-70, 0, 1.0), np.zeros(40),
                                                               legs(0, 70, -70, 0, seconds=1.2)]))
    assert len(reached) == 1 and len(ended) == 2
    assert ended[0].crossings == [] and ended[0].start_s > 0.1      # seen only from neutral on: one-sided
    assert [round(s.arc_deg) for s in ended[1].crossings] == [140]
    detector.disarm()                                     # the gods play: look again from neutral
    reached, _ = run(detector, "rotation", np.full(30, 60.0), start=20.0)
    assert reached == [] and detector.current is None     # held far to one side: nothing starts


def test_noise_at_neutral_makes_no_movement():
    detector = MovementDetector(ARCS)
    noise = np.random.default_rng(4).normal(0, 1.0, 1200)
    reached, ended = run(detector, "lateral", noise)
    assert reached == [] and ended == []


def test_the_axis_is_the_one_that_moved_most_for_its_arc():
    detector = MovementDetector(ARCS)
    angles = legs(0, 50, -50, 0)
    reached, _ = run(detector, "flexion", angles, others=lambda i: {"rotation": float(angles[i]) * 0.3})
    assert [m.axis for m in reached] == ["flexion"]


def test_arcs_must_be_given_for_every_axis():
    with pytest.raises(ValueError, match="lateral"):
        MovementDetector({"flexion": 95.0, "rotation": 130.0, "lateral": 0.0})


def test_smooth_movements_score_better_than_jerky_ones():
    smooth_angles = legs(0, 50, -50, 0, seconds=1.5)
    moving = np.abs(smooth_angles) > 0                       # shaky while moving, still at rest
    shaky_angles = smooth_angles + moving * 1.5 * np.sin(2 * np.pi * 5 * np.arange(len(smooth_angles)) * DT)
    [smooth] = run(MovementDetector(ARCS), "flexion", smooth_angles)[1][0].crossings
    [shaky] = run(MovementDetector(ARCS), "flexion", shaky_angles)[1][0].crossings
    assert smooth.smoothness > -9.0 > shaky.smoothness       # -9: the game's default bonus threshold


def test_levels_count_correct_notes_mistakes_replays_and_pass_over():
    level = Level(1, ["flexion", "rotation"])
    assert level.play("flexion") == "correct" and level.expected == "rotation"
    assert level.play("lateral") == "mistake"
    assert level.play("rotation") == "correct" and level.complete
    stuck = Level(2, ["lateral"])
    outcomes = [stuck.play("flexion") for _ in range(MISTAKES_PER_LEVEL * MISTAKES_PER_LEVEL)]
    assert outcomes.count("replay") == MISTAKES_PER_LEVEL - 1 and outcomes[-1] == "passed over"
    assert stuck.complete                                # nobody is stuck for ever
