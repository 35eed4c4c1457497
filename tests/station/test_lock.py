"""station.lock: one holder at a time, released on close or silence, refusals as sentences."""
from __future__ import annotations

import doctest

import station.lock
from station.lock import ControlLock


def test_doctests() -> None:
    assert doctest.testmod(station.lock).failed == 0


def test_one_holder_others_refused_with_a_sentence() -> None:
    now = [0.0]
    lock = ControlLock(heartbeat_timeout_s=10, clock=lambda: now[0])
    assert lock.refusal("a") == "Nobody has control: take control first."
    assert lock.take("a", "Dr Lee")[0] and lock.take("a", "Dr Lee")[0]       # taking again is fine
    ok, sentence = lock.take("b", "Sam")
    assert not ok and sentence.startswith("Dr Lee has control")
    assert lock.refusal("a") is None and lock.refusal("b") is not None
    assert not lock.release("b") and lock.holds("a")


def test_heartbeats_keep_it_and_silence_or_a_closed_socket_frees_it() -> None:
    now = [0.0]
    lock = ControlLock(heartbeat_timeout_s=10, clock=lambda: now[0])
    lock.take("a", "Dr Lee")
    for t in range(5, 60, 5):
        now[0] = float(t)
        lock.heartbeat("a")
        assert lock.holds("a")
    now[0] += 10.5
    assert not lock.holds("a") and lock.holder is None
    lock.take("b", "Sam")
    changes = lock.changes
    assert lock.disconnected("b") and lock.holder is None and lock.changes == changes + 1
    assert not lock.disconnected("b")
