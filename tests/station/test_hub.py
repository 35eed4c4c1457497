"""StationHub: the latest snapshot, a bounded command queue with counted drops, replies, across threads."""
from __future__ import annotations

import doctest
import threading

import station.hub
from station.hub import StationHub


def test_doctests() -> None:
    assert doctest.testmod(station.hub).failed == 0


def test_latest_is_the_newest_reference_with_its_sequence() -> None:
    hub = StationHub()
    first, second = {"time_s": 1.0}, {"time_s": 2.0}
    hub.publish(first)
    hub.publish(second)
    sequence, snapshot = hub.latest()
    assert sequence == 2 and snapshot is second     # a reference, not a copy


def test_full_queue_refuses_and_counts_and_never_grows() -> None:
    hub = StationHub(max_commands=3)
    results = [hub.submit({"type": "pause", "id": str(i)}) for i in range(10)]
    assert results == [True] * 3 + [False] * 7
    assert hub.stats["dropped_commands"] == 7 and hub.stats["pending_commands"] == 3
    assert [c["id"] for c in hub.drain()] == ["0", "1", "2"]
    assert hub.submit({"type": "pause", "id": "again"})


def test_replies_are_bounded_when_nobody_collects_them() -> None:
    hub = StationHub(max_replies=4)
    for i in range(10):
        hub.reply(str(i), True, "ok")
    taken = hub.replies()
    assert [r["id"] for r in taken] == ["6", "7", "8", "9"]
    assert hub.stats["dropped_replies"] == 6 and hub.replies() == []


def test_publishing_and_submitting_from_two_threads_loses_nothing() -> None:
    hub = StationHub(max_commands=100_000)
    done = threading.Event()
    drained: list[dict] = []

    def game() -> None:
        for i in range(5000):
            hub.publish({"i": i})
            drained.extend(hub.drain())
        done.set()

    thread = threading.Thread(target=game)
    thread.start()
    for i in range(2000):
        assert hub.submit({"type": "pause", "id": str(i)})
        sequence, snapshot = hub.latest()
        assert snapshot is None or snapshot["i"] == sequence - 1
    thread.join()
    drained.extend(hub.drain())
    assert [c["id"] for c in drained] == [str(i) for i in range(2000)]
    assert hub.stats["published"] == 5000 and done.is_set()
