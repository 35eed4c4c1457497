"""What a session writes while it runs: signals.csv (with heart rate and heel strikes), movement tables, input.mgrec,
pois.c3d."""
import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import ezc3d
import numpy as np

from game.session_data import HELD_S, LOGGED, SessionData
from host.build import recording_into
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.simulated import SimulatedPatientNode
from input_plugins.recording import Recorder, read_recording
from profiles.c3d_export import read_pois
from tests.conftest import ROOT
from tests.durable.test_appender import wait_until


def run_session(folder, seconds=3.0):
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock), autopilot=True)
    graph = bus_graph([SimulatedPatientNode({}, context)], context)
    graph.open()
    data = SessionData(folder, context.bus, clock(), recording_into(graph))
    for _ in range(int(seconds * 60)):
        clock.advance(1 / 60)
        graph.poll()
        data.frame(clock())
    data.movement("reach", {"game": "g", "arm": "left", "max_height_m": 2.0, "wrist_path_m": [[0, 1, 2, 3]]})
    data.movement("reach", {"game": "g", "arm": "right", "max_height_m": 1.9, "wrist_path_m": [], "note": "x"})
    data.close()


def test_signals_csv_has_units_and_a_row_per_frame(tmp_path):
    run_session(tmp_path)
    rows = list(csv.reader(open(tmp_path / "signals.csv")))
    header = rows[0]
    assert header[0] == "time_s" and "gait.speed_kmh [km/h]" in header and "hand.left.pos_m.z [m]" in header
    assert "emg.trapezius_right.rms_uv [uV]" in header
    assert len(header) == 1 + sum(width for _, width in LOGGED)
    assert len(rows) == 1 + 180
    speeds = [float(r[1]) for r in rows[1:] if r[1]]
    assert len(speeds) > 170
    assert 3.0 <= np.mean(speeds) <= 4.5


def test_movement_tables_keep_lists_as_json_and_late_fields_in_extra(tmp_path):
    run_session(tmp_path, seconds=0.2)
    rows = list(csv.DictReader(open(tmp_path / "movements_reach.csv")))
    assert [r["arm"] for r in rows] == ["left", "right"]
    assert json.loads(rows[0]["wrist_path_m"]) == [[0, 1, 2, 3]]
    assert json.loads(rows[1]["extra"]) == {"note": "x"}


def test_the_wrists_as_c3d_and_the_input_recording(tmp_path):
    run_session(tmp_path)
    c3d = ezc3d.c3d(str(tmp_path / "pois.c3d"))
    assert c3d["parameters"]["POINT"]["LABELS"]["value"] == ["LWRI", "RWRI"]
    points = c3d["data"]["points"]
    assert points.shape[:2] == (4, 2) and points.shape[2] >= 170
    assert 500 < np.nanmax(points[2, 0]) < 2200                     # millimetres, wrist height
    samples, dropped = read_recording(tmp_path / "input.mgrec")
    assert dropped == 0 and {"gait.speed_kmh", "pose"} <= {s.stream for s in samples}
    assert oct(os.stat(tmp_path / "pois.c3d").st_mode & 0o777) == "0o600"


def test_a_killed_session_keeps_its_signals_up_to_the_last_second(tmp_path):
    """Rows stamped with the wall clock, the writer killed once it has written a hundred: what is on disk reaches
    to within a second of the kill (the appender hands rows to the OS within 0.2 s)."""
    path = tmp_path / "signals.csv"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from profiles.tables import SeriesWriter
        writer = SeriesWriter(__import__("pathlib").Path({str(path)!r}), [("gait.speed_kmh", "km/h")])
        i = 0
        while True:
            writer.write(time.monotonic(), {{"gait.speed_kmh": float(i)}})
            i += 1
            time.sleep(0.005)
    """)
    writer = subprocess.Popen([sys.executable, "-c", script])
    try:
        wait_until(lambda: path.exists() and path.read_text().count("\n") > 100, "a hundred rows")
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        writer.wait()
    lines = path.read_text().splitlines()
    rows = [line.split(",") for line in lines[1:] if line.count(",") == 1 and line.split(",")[1]]
    values = [float(r[1]) for r in rows]
    assert values == [float(i) for i in range(len(values))] and len(values) > 100
    assert float(rows[-1][0]) > killed_at - 1.0


def fake_bus():
    clock = SteppedClock()
    return clock, SignalBus(clock)


def no_recording(tmp_path):
    return lambda path: Recorder(path, rig="test")


def column(rows, name):
    index = rows[0].index(name)
    return [row[index] for row in rows[1:]]


def test_heart_rate_is_held_between_beats_and_heel_strikes_are_logged_once(tmp_path):
    clock, bus = fake_bus()
    bus.publish("gait.heel_strike", "right")                # before the session: not one of its strikes
    data = SessionData(tmp_path, bus, clock(), no_recording(tmp_path))
    strikes = {30: "left", 60: "right", 61: "left", 200: "right"}
    for frame in range(1, 421):                             # 7 s at 60 Hz
        clock.advance(1 / 60)
        if frame % 60 == 0 and frame <= 180:                # the ECG chain publishes a rate once a second, to 3 s
            bus.publish("heart.rate_bpm", 70.0 + frame / 60)
        if frame in strikes:
            bus.publish("gait.heel_strike", strikes[frame])
        data.frame(clock())
    data.close()
    rows = list(csv.reader(open(tmp_path / "signals.csv")))
    assert rows[0][-2:] == ["heart.rate_bpm [bpm]", "gait.heel_strike"]
    heel = column(rows, "gait.heel_strike")
    assert {frame + 1: side for frame, side in enumerate(heel) if side} == strikes
    heart = column(rows, "heart.rate_bpm [bpm]")
    filled = [frame + 1 for frame, bpm in enumerate(heart) if bpm]
    assert filled == list(range(60, 180 + int(HELD_S["heart.rate_bpm"] * 60) + 1))   # held 2.5 s past the last
    assert heart[59] == "71.0" and heart[119] == "72.0" and heart[179] == "73.0" and heart[200] == "73.0"


def test_pois_c3d_is_built_from_signals_csv(tmp_path):
    run_session(tmp_path, seconds=2.0)
    times, positions = read_pois(tmp_path / "signals.csv")
    c3d = ezc3d.c3d(str(tmp_path / "pois.c3d"))
    points = c3d["data"]["points"]
    grid_s = np.arange(times[0], times[-1] + 1e-3, 1 / 60)
    assert points.shape[2] == len(grid_s) >= 118
    for frame in (0, 60, len(grid_s) - 1):   # the first frame (before the wrists were seen: missing in both) ...
        row = int(np.argmin(np.abs(times - grid_s[frame])))     # the table's row at that time (stamps to 0.1 ms)
        assert np.allclose(points[:3, :, frame].T, positions[row] * 1000, atol=0.5, equal_nan=True)
    assert np.isfinite(points[:3, :, 1:]).all()
