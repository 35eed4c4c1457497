"""The soak benchmark, a minute of game time instead of an hour: its JSON has every figure and every file of the
session reads back. Memory growth is not judged here: over a minute it is start-up, not a leak."""
import json

import pytest

from bench.soak import CURVE_POINTS, SAMPLE_EVERY_S, run

pytestmark = [pytest.mark.slow, pytest.mark.autoplay]

GAME_S = 60.0


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    folder = tmp_path_factory.mktemp("soak")
    return run(GAME_S, keep=folder), folder


def test_the_result_is_one_json_object_with_every_figure(soak):
    result, _ = soak
    json.dumps(result)
    assert result["game_seconds"] == GAME_S and result["rounds"] == 1
    assert result["wall_seconds"] > 0 and result["game_s_per_wall_s"] > 0 and result["game_cpu_seconds"] > 0
    memory = result["memory"]
    for key in ("samples", "growth_pct", "first_median_mb", "last_median_mb", "peak_mb_outside", "at_exit_mb"):
        assert key in memory, key
    times = [t for t, _ in memory["samples"]]
    assert times == sorted(times) and len(times) <= CURVE_POINTS + 1
    assert times[-1] >= GAME_S - SAMPLE_EVERY_S and len(times) >= GAME_S / SAMPLE_EVERY_S
    assert memory["at_exit_mb"] is not None      # the look after the session closed, kept out of the curve
    assert all(50 < mb < 20_000 for _, mb in memory["samples"])
    assert set(result["meets_goal"]) == {"memory", "queues", "files"}


def test_the_queues_of_the_default_rig_are_measured(soak):
    result, _ = soak
    queues = result["queues"]["maxima_first_last"]
    assert any(name.startswith("graph.nodes.") and "mocap_tracker" in name for name in queues), sorted(queues)
    assert "bus._signals" in queues and all(len(pair) == 2 for pair in queues.values())
    assert "session_data.series.signals" in result["buffers"]["maxima_first_last"]
    assert {"gui_widgets", "render_nodes", "vertex_data_kb", "textures"} <= set(result["panda"]["maxima_first_last"])
    assert isinstance(result["live_instances_growing"], dict)


def test_every_file_of_the_session_reads_back(soak):
    result, folder = soak
    assert result["files_unreadable"] == [] and result["files_missing"] == [], result["files"]
    assert result["meets_goal"]["files"]
    files = result["files"]
    assert files["events.jsonl"]["stopped"] == 1 and files["events.jsonl"]["stalled"] == 0
    assert files["signals.csv"]["rows"] >= GAME_S * 30 - 1           # a row per stepped frame
    assert files["input.mgrec"]["samples"] > 0 and files["input.mgrec"]["duration_s"] > GAME_S - 5
    assert files["pois.c3d"]["labels"] == ["LWRI", "RWRI"] and files["pois.c3d"]["frames"] > 0
    assert "error" not in files["profile.yaml"]
    assert (folder / "stats.jsonl").stat().st_size > 0
