"""The soak's verdicts on made-up samples and sessions: growth is found where it is and only there, and a file
that does not read back is named with what is wrong."""
import doctest
import json
import random

import numpy as np
import pytest

import bench.soak
from bench.soak import CURVE_POINTS, check_session, container_summary, memory_summary
from input_plugins.recording import Recorder
from input_plugins.sample import Sample
from profiles.c3d_export import write_points_c3d


def test_the_docstring_examples_run():
    failures, tried = doctest.testmod(bench.soak)
    assert tried > 0 and failures == 0


def samples(game_s: float, rss_mb, queues) -> list[dict]:
    return [{"game_s": t, "rss_mb": rss_mb(t), "python_objects": 1000, "queues": queues(t)}
            for t in np.arange(0.0, game_s + 1e-9, 10.0)]


def test_memory_that_levels_off_after_warm_up_has_no_growth_and_its_curve_is_thinned():
    run = samples(3600, lambda t: 200.0 + min(t, 300.0) / 10, lambda t: {})     # start-up: +30 MB, then flat
    summary = memory_summary(run, warm_up_s=300)
    assert summary["growth_pct"] == 0.0 and summary["first_median_mb"] == 230.0
    assert summary["samples_taken"] == 361
    curve = summary["samples"]
    assert len(curve) <= CURVE_POINTS + 1 and curve[0] == [0.0, 200.0] and curve[-1][0] == 3600.0


def test_memory_that_keeps_climbing_is_growth():
    run = samples(3600, lambda t: 200.0 + t / 100, lambda t: {})     # 36 MB an hour
    summary = memory_summary(run, warm_up_s=300)
    assert 14 < summary["growth_pct"] < 16


def test_a_bounded_queue_is_not_growth_and_a_list_appended_every_frame_is():
    rng = random.Random(1)
    run = samples(3600, lambda t: 200.0, lambda t: {"graph.nodes.1:speech._queue": rng.randint(0, 20),
                                                    "graph.nodes.2:tracker.session.milliseconds": int(t * 60)})
    summary = container_summary(run, "queues", warm_up_s=300)
    assert set(summary["growing"]) == {"graph.nodes.2:tracker.session.milliseconds"}
    assert summary["growing"]["graph.nodes.2:tracker.session.milliseconds"] == pytest.approx(60 * 3600, rel=0.01)
    first, last = summary["maxima_first_last"]["graph.nodes.1:speech._queue"]
    assert 0 <= first <= 20 and 0 <= last <= 20


def test_a_container_that_appears_late_counts_as_empty_before():
    run = samples(1000, lambda t: 200.0, lambda t: {"late": 5} if t > 800 else {})
    assert container_summary(run, "queues", warm_up_s=0)["maxima_first_last"]["late"] == [0, 5]


@pytest.fixture
def session(tmp_path):
    """A session folder written by the game's own writers, every file good."""
    (tmp_path / "events.jsonl").write_text("".join(json.dumps({"t_s": i, "kind": k}) + "\n" for i, k in
                                                   enumerate(["session_start", "autoplay_round", "stopped"])))
    (tmp_path / "signals.csv").write_text("time_s,gait.speed_kmh [km/h],gait.heel_strike\n0.0,3.1,\n0.1,,left\n")
    (tmp_path / "movements_reach.csv").write_text('game,arm,extra\nlantern_lift,left,"{""x"": 1}"\n')
    recorder = Recorder(tmp_path / "input.mgrec", rig="test")
    for i in range(5):
        recorder.write(Sample(i / 60, "gait.speed_kmh", 3.0))
    recorder.close()
    write_points_c3d(tmp_path / "pois.c3d", ["LWRI"], np.linspace(0, 1, 31), np.zeros((31, 1, 3)))
    (tmp_path / "summary.json").write_text('{"points": 3}')
    (tmp_path / "notes.bin").write_bytes(b"\x00\x01")
    return tmp_path


def test_a_good_session_reads_back_file_by_file(session):
    files = check_session(session)
    assert not [name for name, figures in files.items() if "error" in figures], files
    assert files["events.jsonl"] == {"events": 3, "rounds": 2, "stopped": 1, "stalled": 0}
    assert files["signals.csv"] == {"rows": 2, "columns": 3}
    assert files["input.mgrec"]["samples"] == 5
    assert files["pois.c3d"]["labels"] == ["LWRI"] and files["pois.c3d"]["frames"] == 61
    assert files["notes.bin"] == {"bytes": 2, "read_as": "bytes only"}


@pytest.mark.parametrize("name,damage,problem", [
    ("events.jsonl", lambda p: p.write_text(p.read_text() + '{"kind": "torn'), "line 4"),
    ("signals.csv", lambda p: p.write_text(p.read_text() + "0.2,3.0\n"), "line 4 has 2 cells"),
    ("signals.csv", lambda p: p.write_text(p.read_text() + "0.2,fast,\n"), "line 4"),
    ("signals.csv", lambda p: p.write_text(p.read_text() + "0.05,3.0,\n"), "before"),
    ("movements_reach.csv", lambda p: p.write_text(p.read_text() + 'x,left,"{broken"\n'), "Expecting"),
    ("input.mgrec", lambda p: p.write_bytes(b"not a recording"), "replay failed"),
    ("pois.c3d", lambda p: p.write_bytes(b"\x00" * 100), "OSError"),
    ("summary.json", lambda p: p.write_text("{"), "JSONDecodeError"),
])
def test_a_damaged_file_is_named_with_its_problem(session, name, damage, problem):
    damage(session / name)
    files = check_session(session)
    assert problem in files[name].get("error", ""), files[name]
    assert [n for n, figures in files.items() if "error" in figures] == [name]
