"""What a session writes while it runs: signals.csv, movement tables, input.mgrec, pois.c3d."""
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

from game.session_data import LOGGED, SessionData
from host.build import recording_into
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.simulated import SimulatedPatientNode
from input_plugins.recording import read_recording
from tests.conftest import ROOT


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
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from profiles.tables import SeriesWriter
        writer = SeriesWriter(__import__("pathlib").Path({str(tmp_path / "signals.csv")!r}),
                              [("gait.speed_kmh", "km/h")])
        print("ready", flush=True)
        i = 0
        while True:
            writer.write(time.monotonic(), {{"gait.speed_kmh": float(i)}})
            i += 1
            time.sleep(0.005)
    """)
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    writer.stdout.readline()
    time.sleep(1.5)
    os.kill(writer.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    writer.wait()
    lines = (tmp_path / "signals.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:] if line.count(",") == 1 and line.split(",")[1]]
    values = [float(r[1]) for r in rows]
    assert values == [float(i) for i in range(len(values))] and len(values) > 50
    assert float(rows[-1][0]) > killed_at - 1.0
