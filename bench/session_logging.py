"""Session logging overhead per frame: every logged signal to signals.csv plus the raw input recording of the
simulated patient's samples, against the same frame without logging, measured in the same run. Goal: <= 0.2 ms
per frame at 60 Hz.

Two parts:

- flat out (``FRAMES`` frames as fast as they go): the CPU cost of a frame's logging (the top-level keys);
- paced at 60 Hz for ``PACED_S`` seconds each, where the once-a-second syncs come due as in a real session:
  the appenders' background syncer thread (`durable.syncer`, how the game runs) against the writers syncing inside
  ``write()`` (the syncer stopped: how every appender worked before it). An ``fsync`` takes milliseconds on a
  real disk, so the frames that paid for one show in ``p99``/``max`` and ``frames_over_1ms_pct``.

``python -m bench.session_logging``: one JSON object on stdout, a progress bar of the paced part on stderr.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from durable import SYNCER
from game.session_data import SessionData
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.simulated import SimulatedPatientNode
from input_plugins.recording import Recorder

FRAMES = 3000
PACED_S = 10.0
RATE_HZ = 60


def _rig():
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock), autopilot=True)
    graph = bus_graph([SimulatedPatientNode({}, context)], context)
    graph.open()
    return clock, context, graph


def _recording_into(graph):
    """What the host hands the game (``host.build.recording_into``): a recording tapped into the graph."""
    def record_input(path: Path) -> Recorder:
        recorder = Recorder(path, rig=graph.name)
        graph.tap(recorder.write)
        return recorder
    return record_input


def _bare(frames: int) -> np.ndarray:
    clock, _, graph = _rig()
    times = []
    for _ in range(frames):
        clock.advance(1 / RATE_HZ)
        started = time.perf_counter()
        graph.poll()
        times.append(time.perf_counter() - started)
    return np.asarray(times)


def _logged(frames: int, folder: Path, paced: bool = False, bar=None) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: the input poll (with the recording tap) and SessionData.frame, in seconds."""
    clock, context, graph = _rig()
    data = SessionData(folder, context.bus, clock(), _recording_into(graph))
    plain, logged = [], []
    start = time.perf_counter()
    for k in range(frames):
        if paced:
            wait_s = start + k / RATE_HZ - time.perf_counter()
            if wait_s > 0:
                time.sleep(wait_s)
            if bar is not None:
                bar.update(1)
        clock.advance(1 / RATE_HZ)
        started = time.perf_counter()
        graph.poll()
        middle = time.perf_counter()
        data.frame(clock())
        done = time.perf_counter()
        plain.append(middle - started)
        logged.append(done - middle)
    data.close()
    return np.asarray(plain), np.asarray(logged)


def _cost_ms(plain: np.ndarray, logged: np.ndarray, bare_median_s: float) -> np.ndarray:
    recording = plain - bare_median_s         # what the raw input recording adds to the input
    return (logged + np.clip(recording, 0, None)) * 1000


def _paced(bare_median_s: float, syncer_thread: bool, bar) -> dict:
    SYNCER.stop()
    SYNCER.auto_start = syncer_thread
    try:
        with tempfile.TemporaryDirectory() as tmp:
            ms = _cost_ms(*_logged(int(PACED_S * RATE_HZ), Path(tmp), paced=True, bar=bar), bare_median_s)
    finally:
        SYNCER.auto_start = True
    return {"logging_ms_median": round(float(np.median(ms)), 4),
            "logging_ms_p99": round(float(np.percentile(ms, 99)), 4), "logging_ms_max": round(float(ms.max()), 4),
            "frames_over_1ms_pct": round(float(np.mean(ms > 1.0) * 100), 2)}


def run() -> dict:
    bare = _bare(FRAMES)                      # the baseline: the same rig, nothing recorded
    bare_median_s = float(np.median(bare))
    with tempfile.TemporaryDirectory() as tmp:
        plain, logged = _logged(FRAMES, Path(tmp))
        sizes = {p.name: p.stat().st_size for p in Path(tmp).iterdir()}
    ms = _cost_ms(plain, logged, bare_median_s)
    paced_frames = 2 * int(PACED_S * RATE_HZ)
    with tqdm(total=paced_frames, unit="frame", desc="session logging at 60 Hz", file=sys.stderr) as bar:
        with_thread = _paced(bare_median_s, True, bar)
        inline = _paced(bare_median_s, False, bar)
    return {"frames": FRAMES, "logging_ms_median": round(float(np.median(ms)), 4),
            "logging_ms_p95": round(float(np.percentile(ms, 95)), 4),
            "logging_ms_p99": round(float(np.percentile(ms, 99)), 4),
            "logging_ms_max": round(float(np.max(ms)), 4),
            "input_frame_ms_median_without_logging": round(bare_median_s * 1000, 4),
            "input_frame_ms_median_with_recording": round(float(np.median(plain) * 1000), 4),
            "signals_csv_bytes_per_minute": int(sizes.get("signals.csv", 0) / (FRAMES / RATE_HZ / 60)),
            "meets_goal": float(np.percentile(ms, 95)) <= 0.2,
            "paced_60hz": {"seconds": PACED_S, "syncer_thread": with_thread, "writer_syncs_inline": inline}}


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
