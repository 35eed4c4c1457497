"""Dwell selection on a stepped clock: passing over never selects, a steady hover selects once after dwell_s, short
gaps are forgiven, a selection needs the key left and re-entered."""
import math

import pytest

from game.interaction import DwellSelector

FRAME_S = 1 / 60


def run(selector, keys, dt=FRAME_S):
    return [selector.update(key, dt) for key in keys]


def test_a_hand_passing_over_never_selects():
    dwell = DwellSelector(dwell_s=1.0, grace_s=0.2)
    sweep = [None] * 10 + ["a"] * 50 + [None] * 5 + ["b"] * 59 + [None] * 30 + ["a"] * 59 + ["c"] * 59
    assert all(selected is None for selected in run(dwell, sweep))


def test_a_steady_hover_selects_once_exactly_after_dwell_s():
    dwell = DwellSelector(dwell_s=1.0, grace_s=0.2)
    selected = run(dwell, ["a"] * 300)
    assert selected.count("a") == 1
    assert selected.index("a") == 60          # frame 0 starts the clock; 60 frames of 1/60 s later: 1.0 s
    assert dwell.progress == 0.0 and dwell.hovering == "a"


def test_progress_climbs_from_zero_to_one():
    dwell = DwellSelector(dwell_s=0.5, grace_s=0.1)
    seen = []
    for _ in range(30):
        dwell.update("a", 0.02)
        seen.append(dwell.progress)
    assert seen[0] == 0.0 and all(b >= a for a, b in zip(seen[:24], seen[1:25], strict=True))
    assert seen[24] == pytest.approx(0.96) and seen[25] == 0.0       # selected on frame 25, then the ring empties


def test_a_gap_shorter_than_grace_is_forgiven_a_longer_one_starts_again():
    forgiven = DwellSelector(dwell_s=1.0, grace_s=0.2)
    selected = run(forgiven, ["a"] * 30 + [None] * 11 + ["a"] * 40)
    assert "a" in selected and selected.index("a") == 30 + 11 + 30     # the 11 missing frames are not counted
    restarted = DwellSelector(dwell_s=1.0, grace_s=0.2)
    selected = run(restarted, ["a"] * 30 + [None] * 12 + ["a"] * 59)
    assert "a" not in selected


def test_another_key_restarts_the_clock_at_once():
    dwell = DwellSelector(dwell_s=1.0, grace_s=0.2)
    assert "a" not in run(dwell, ["a"] * 50 + ["b"] + ["a"] * 59)


def test_after_a_selection_the_key_must_be_left_and_reentered():
    dwell = DwellSelector(dwell_s=0.5, grace_s=0.1)
    first = run(dwell, ["a"] * 100)
    assert first.count("a") == 1
    assert run(dwell, [None] * 3 + ["a"] * 100).count("a") == 0     # a gap within grace is not leaving
    assert run(dwell, [None] * 10 + ["a"] * 40).count("a") == 1     # left, re-entered: selectable again
    assert run(dwell, ["b"] * 40 + ["a"] * 40) == [None] * 30 + ["b"] + [None] * 39 + ["a"] + [None] * 9


@pytest.mark.parametrize("dt", [math.nan, -1.0, math.inf, None])
def test_a_bad_frame_time_counts_as_no_time(dt):
    dwell = DwellSelector(dwell_s=0.5, grace_s=0.1)
    assert run(dwell, ["a"] * 100, dt=dt) == [None] * 100
    assert dwell.progress == 0.0


@pytest.mark.parametrize("dwell_s, grace_s", [(0, 0.1), (-1, 0), (math.nan, 0.1), (1.0, 1.0), (1.0, -0.1)])
def test_bad_settings_are_refused(dwell_s, grace_s):
    with pytest.raises(ValueError, match="dwell_s|grace_s"):
        DwellSelector(dwell_s=dwell_s, grace_s=grace_s)


def test_reset_forgets_the_hover():
    dwell = DwellSelector(dwell_s=1.0)
    run(dwell, ["a"] * 50)
    dwell.reset()
    assert dwell.hovering is None and dwell.progress == 0.0
    assert "a" not in run(dwell, ["a"] * 50)
