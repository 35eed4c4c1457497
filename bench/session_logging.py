"""Session logging overhead per frame: every logged signal to signals.csv (flushed per row, synced every
second) plus the raw input recording of the simulated patient's samples, against the same frame
without logging, measured in the same run. Goal: <= 0.2 ms per frame at 60 Hz.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from game.session_data import SessionData
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.simulated import SimulatedPatientNode

FRAMES = 3000


def _rig():
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock), autopilot=True)
    graph = bus_graph([SimulatedPatientNode({}, context)], context)
    graph.open()
    return clock, context, graph


def run() -> dict:
    clock, context, graph = _rig()            # the baseline: the same rig, nothing recorded
    bare = []
    for _ in range(FRAMES):
        clock.advance(1 / 60)
        started = time.perf_counter()
        graph.poll()
        bare.append(time.perf_counter() - started)
    clock, context, graph = _rig()
    with tempfile.TemporaryDirectory() as tmp:
        data = SessionData(Path(tmp), context.bus, graph, clock())
        plain, logged = [], []
        for _ in range(FRAMES):
            clock.advance(1 / 60)
            started = time.perf_counter()
            graph.poll()
            middle = time.perf_counter()
            data.frame(clock())
            done = time.perf_counter()
            plain.append(middle - started)
            logged.append(done - middle)
        data.close()
        sizes = {p.name: p.stat().st_size for p in Path(tmp).iterdir()}
    recording = np.asarray(plain) - np.median(bare)       # what the raw input recording adds to the input
    ms = (np.asarray(logged) + np.clip(recording, 0, None)) * 1000
    return {"frames": FRAMES, "logging_ms_median": round(float(np.median(ms)), 4),
            "logging_ms_p95": round(float(np.percentile(ms, 95)), 4),
            "input_frame_ms_median_without_logging": round(float(np.median(bare) * 1000), 4),
            "input_frame_ms_median_with_recording": round(float(np.median(plain) * 1000), 4),
            "signals_csv_bytes_per_minute": int(sizes.get("signals.csv", 0) / (FRAMES / 60 / 60)),
            "meets_goal": float(np.percentile(ms, 95)) <= 0.2}


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
