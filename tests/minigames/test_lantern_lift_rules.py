"""Lantern Lift's rules with scripted hand heights."""
from minigames.lantern_lift.rules import RELEASE_BELOW_M, LiftCounter


def feed(counter, heights, dt=0.1, side="left"):
    other = "right" if side == "left" else "left"
    return [counter.update(dt, {side: h, other: 0.8}) for h in heights]


def test_a_lift_counts_after_the_hold_time():
    counter = LiftCounter(1.8, hold_s=0.3)
    events = feed(counter, [1.9, 1.9, 1.9])
    assert events == [None, None, ("left", 1.9)]


def test_a_brief_touch_of_the_line_does_not_count():
    counter = LiftCounter(1.8, hold_s=0.3)
    assert feed(counter, [1.9, 1.7, 1.9, 1.7, 1.9]) == [None] * 5


def test_the_hand_must_come_down_before_the_next_lift():
    counter = LiftCounter(1.8, hold_s=0.0)
    assert feed(counter, [1.9])[0] == ("left", 1.9)
    assert feed(counter, [1.9, 1.7, 1.9]) == [None, None, None]        # 1.7 is not low enough
    assert feed(counter, [1.8 - RELEASE_BELOW_M - 0.01, 2.0])[1] == ("left", 2.0)


def test_both_hands_count_separately_and_peak_is_reported():
    counter = LiftCounter(1.8, hold_s=0.0)
    assert counter.update(0.1, {"left": 1.85, "right": 0.8}) == ("left", 1.85)
    assert counter.update(0.1, {"left": 2.1, "right": 1.95}) == ("right", 1.95)


def test_missing_height_is_ignored():
    counter = LiftCounter(1.8, hold_s=0.0)
    assert counter.update(0.1, {"left": None, "right": None}) is None
