"""The session log: events as they happen, a torn line skipped, a cut-off session told from a live one and
completed when the patient's next session opens."""
import doctest
import importlib
import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from profiles.c3d_export import POIS
from profiles.session_log import SessionLog, is_live, read_events, recover_session
from profiles.tables import SeriesWriter
from tests.conftest import ROOT
from tests.durable.test_appender import wait_until


def test_a_closed_session_has_events_and_a_summary(tmp_path):
    log = SessionLog.open(tmp_path, "demo")
    log.event("scene", scene="Ship")
    log.event("artifact", type="shell", count=1)
    log.close({"points": 1})
    events = read_events(log.folder)
    assert [e["kind"] for e in events] == ["session_start", "scene", "artifact", "session_end"]
    assert all(e["patient"] == "demo" for e in events)
    assert json.loads((log.folder / "summary.json").read_text())["points"] == 1
    assert json.loads((log.folder / "session.json").read_text())["state"] == "closed"


def test_a_torn_last_line_is_skipped(tmp_path):
    log = SessionLog.open(tmp_path, "demo")
    log.event("scene", scene="Ship")
    with open(log.folder / "events.jsonl", "a") as handle:
        handle.write('{"kind": "half')
    assert [e["kind"] for e in read_events(log.folder)] == ["session_start", "scene"]


def test_a_killed_writer_loses_at_most_the_last_second(tmp_path):
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from profiles.session_log import SessionLog
        log = SessionLog.open(__import__("pathlib").Path({str(tmp_path)!r}), "demo")
        print(log.folder, flush=True)
        i = 0
        while True:
            log.event("tick", i=i, wall_s=time.monotonic())
            i += 1
            time.sleep(0.01)
    """)
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        folder = writer.stdout.readline().strip()
        wait_until(lambda: sum(e["kind"] == "tick" for e in read_events(folder)) > 50, "fifty events")
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        writer.wait()
    events = read_events(folder)
    ticks = [e for e in events if e["kind"] == "tick"]
    assert len(ticks) > 50
    assert [e["i"] for e in ticks] == list(range(len(ticks)))       # nothing corrupt, nothing out of order
    assert ticks[-1]["wall_s"] > killed_at - 1.0                     # each event reaches the OS at once
    meta = json.loads(open(os.path.join(folder, "session.json")).read())
    assert meta["state"] == "open" and not os.path.exists(os.path.join(folder, "summary.json"))
    assert not is_live(folder)


def test_a_field_named_like_the_logs_own_keys_does_not_replace_them(tmp_path):
    now_s = [0.0]
    log = SessionLog.open(tmp_path, "demo", clock=lambda: now_s[0])
    now_s[0] = 42.0
    log.event("movement", t_s=1.03, patient="x", speed_kmh=4.1)      # the Temple's game time is called t_s
    log.close()
    movement = next(e for e in read_events(log.folder) if e["kind"] == "movement")
    assert movement == {"t_s": 42.0, "kind": "movement", "patient": "demo", "game_t_s": 1.03, "game_patient": "x",
                        "speed_kmh": 4.1}


def write_signals(folder, seconds, rate_hz=60):
    series = SeriesWriter(folder / "signals.csv", [(signal, "m") for _, signal in POIS],
                          widths={signal: 3 for _, signal in POIS})
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        series.write(t, {"hand.left.pos_m": (0.2, 0.3, 1.0 + 0.1 * t), "hand.right.pos_m": (-0.2, 0.3, 1.2)})
    series.close()


def cut_off_session(data_dir, seconds=2.0):
    """A session as a killed game leaves it: open, no summary, no pois.c3d, its lock gone with its process."""
    log = SessionLog.open(data_dir, "demo")
    log.event("scene", scene="Island")
    write_signals(log.folder, seconds)
    log._events.close()          # the file closes as a killed process's does, without the session's close()
    return log.folder


def test_a_cut_off_session_gets_its_c3d_once_and_a_live_or_closed_one_is_left_alone(tmp_path):
    folder = cut_off_session(tmp_path)
    leftover = folder / ".pois.c3d.abc123.tmp.c3d"          # a rebuild that was itself interrupted
    leftover.write_bytes(b"half")
    assert recover_session(folder)
    points = ezc3d.c3d(str(folder / "pois.c3d"))["data"]["points"]
    assert points.shape[2] == 120 and np.allclose(points[2, 0, [0, -1]], [1000.0, 1000.0 + 100 * 119 / 60], atol=0.1)
    assert not leftover.exists()
    assert not recover_session(folder)                      # current: not rebuilt again
    assert json.loads((folder / "session.json").read_text())["state"] == "open"

    live = SessionLog.open(tmp_path, "demo")                # running in this process: its lock is held
    write_signals(live.folder, 1.0)
    assert is_live(live.folder) and not recover_session(live.folder)
    assert not (live.folder / "pois.c3d").exists()
    live.close()
    assert not is_live(live.folder)


def test_a_session_too_short_or_damaged_is_logged_and_left_as_it_is(tmp_path, caplog):
    short = cut_off_session(tmp_path / "a", seconds=1 / 60)
    damaged = cut_off_session(tmp_path / "b")
    (damaged / "signals.csv").write_text("garbage\n")
    with caplog.at_level(logging.INFO, logger="profiles.session_log"):
        assert not recover_session(short) and not recover_session(damaged)
    assert not (short / "pois.c3d").exists() and not (damaged / "pois.c3d").exists()
    assert "two frames" in caplog.text and "not a signals table" in caplog.text


def test_the_patients_next_session_recovers_the_one_a_kill_cut_off(tmp_path):
    """A real kill: a process writes a session's tables and is SIGKILLed; opening the patient's next session
    builds the cut-off session's pois.c3d from the rows it left."""
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from profiles.c3d_export import POIS
        from profiles.session_log import SessionLog
        from profiles.tables import SeriesWriter
        log = SessionLog.open(__import__("pathlib").Path({str(tmp_path)!r}), "demo")
        series = SeriesWriter(log.folder / "signals.csv", [(s, "m") for _, s in POIS], widths={{s: 3 for _, s in POIS}})
        print(log.folder, flush=True)
        k = 0
        while True:
            series.write(k / 60, {{"hand.left.pos_m": (0.1, 0.2, 1.0), "hand.right.pos_m": (0.3, 0.2, 1.5)}})
            k += 1
            time.sleep(0.002)
    """)
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        folder = Path(writer.stdout.readline().strip())
        wait_until(lambda: (folder / "signals.csv").exists() and (folder / "signals.csv").read_text().count("\n") > 120,
                   "two seconds of rows")
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        writer.wait()
    assert not (folder / "pois.c3d").exists()
    rows = (folder / "signals.csv").read_text().count("\n") - 1
    following = SessionLog.open(tmp_path, "demo")
    points = ezc3d.c3d(str(folder / "pois.c3d"))["data"]["points"]
    assert abs(points.shape[2] - rows) <= 2 and np.allclose(points[2, 1, 1:], 1500.0)
    assert json.loads((folder / "session.json").read_text())["state"] == "open"
    following.close()


@pytest.mark.parametrize("name", ["profiles.session_log", "profiles.tables", "profiles.c3d_export"])
def test_docstring_examples_run(name):
    failures, tried = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0
