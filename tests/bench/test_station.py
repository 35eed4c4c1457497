"""The station benchmark, briefly: one round of each kind, a few seconds each. No timing is judged here (the figures
depend on the machine); what is checked is the JSON's shape, that every reading client got updates, and that the
server's queues for its clients, the one that stopped reading included, stayed bounded, and that one was dropped."""
import json

import pytest

from bench.station import KINDS, READERS, run

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def result():
    # 8 s, not less: the stalled client must be dropped within the round (its buffers fill, then the 2 s send
    # timeout), and a busy machine's slow game fills them more slowly.
    return run(measure_s=8.0, rounds=1)


def test_the_result_is_one_json_object_with_every_figure(result):
    json.dumps(result, allow_nan=False)
    for kind in ("baseline", "station", "station_no_clients"):
        figures = result[kind]
        assert figures["frames"] > 0 and 0 < figures["median_ms"] <= figures["p99_ms"], (kind, figures)
    assert set(result["per_round_median_ms"]) == set(KINDS) == set(result["frames_per_s"])
    assert isinstance(result["median_difference_ms"], float) and isinstance(result["meets_goal"], bool)
    assert result["goal_median_difference_ms"] == 0.2


def test_every_reader_got_updates_and_the_queues_stayed_bounded(result):
    updates = result["updates_per_s_per_reader"]
    assert len(updates["all"]) == READERS and updates["min"] > 0
    queues = result["server_queues"]
    assert queues["bounded"] and queues["max_snapshots_waiting_per_client"] <= 1
    assert queues["max_queued_control_messages"] <= queues["control_queue_bound"]
    # Never more than the readers and the stalled one. The stalled one is usually still there at the first sample;
    # on a busy machine whose readers connect slowly it may already be gone (dropped after the send timeout), so
    # its presence is checked by its login below and its drop in the next test.
    assert READERS <= queues["max_clients_connected"] <= READERS + 1
    assert result["server"][0]["logins"] == READERS + 1


def test_the_client_that_stops_reading_is_held_to_one_snapshot_skipped_and_dropped(result):
    # Its tiny receive buffer and the server's bounded send buffer make the stall reach the server within the round.
    stalled = result["stalled_client"]
    assert len(stalled) == 1 and result["stalled_client_dropped_every_round"]
    seen = stalled[0]
    assert seen["dropped_as_stalled"] and seen["max_snapshots_waiting"] <= 1 and seen["skipped"] > 0, seen
    assert seen["connected_s_before_drop"] >= seen["send_timeout_s"]         # dropped only after the send timeout
    assert result["server"][0]["stalled"] == 1
