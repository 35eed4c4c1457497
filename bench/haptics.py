"""Haptics benchmark: pulse-train timing while a game-like frame loop loads the CPU, and request-to-wire latency.

- ``onset_jitter``: twelve tactors pulsed in staggered trains (20 ms pulses, every 48 ms, tactor k 4 ms after
  tactor k-1: an onset every 4 ms, the board's 250 Hz carrier underneath) while the main thread runs a frame loop
  at 60 Hz holding the GIL for 10 ms a frame (Python game logic and rendering). The board is our vibrotactor
  twin in a separate process behind a pty; every onset is timed *there*, when the SET frame arrives, against the
  time it was scheduled. Ours: `HapticOutput`'s output thread. Baseline, same run, same board: a naive scheduler
  that looks at the pulses once a frame, in the frame loop. Jitter = spread of the onset error about its median
  (p99 of |error - median|); lateness and missed pulses are reported too.
- ``request_to_wire``: `submit` of one command until its bytes arrive at the twin, in another process: the board
  over a pty and the bHaptics Player over a loopback websocket (one request every 25 ms; every 150 ms for the
  Player, whose clients keep 100 ms per position). Idle, and under the frame loop's load.

Timestamps are time.monotonic(), shared by every process on the machine. Goals: jitter p99 <= 2 ms, request to
wire <= 5 ms median. ``python -m bench haptics``; ``python -m bench.haptics twin board|player PORT_FILE OUT_FILE``
serves a twin for the runs.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from haptics import TactorCommand
from haptics.devices.board_protocol import SET
from haptics.devices.vibrotactor_board import VibrotactorBoard
from haptics.rig_output import output_from_config

ROOT = Path(__file__).resolve().parent.parent
FRAME_S = 1 / 60
WORK_S = 0.010            # GIL held per frame by the load
TACTORS = 12
PULSE_MS, PERIOD_MS, STAGGER_MS = 20.0, 48.0, 4.0
TRAIN_S = 5.0


# --- the twins, in their own process -----------------------------------------------------------------------------
def serve_twin(kind: str, port_file: str, out_file: str) -> None:
    """Serve a twin until stdin closes, then write what it received (monotonic times) to ``out_file``."""
    try:    # the twin stands for a microcontroller, which no other program preempts
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
    except (AttributeError, OSError):
        pass
    if kind == "board":
        from haptics.devices.board_twin import BoardPty, BoardTwin
        board = BoardTwin(TACTORS)
        pty = BoardPty(board, realtime=True)
        Path(port_file).write_text(pty.port)
        sys.stdin.read()
        pty.stop()
        rows: list[Any] = [[t, cmd, payload.hex()] for t, cmd, payload in board.received]
    else:
        from haptics.devices.bhaptics_twin import PlayerTwin
        player = PlayerTwin()
        Path(port_file).write_text(player.url)
        sys.stdin.read()
        player.close()
        rows = [[t, doc] for t, doc in player.received]
    Path(out_file).write_text(json.dumps(rows))


class _Twin:
    def __init__(self, kind: str) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="bench-haptics-"))
        self.port_file, self.out_file = self.folder / "port", self.folder / "out.json"
        self.proc = subprocess.Popen([sys.executable, "-m", "bench.haptics", "twin", kind, str(self.port_file),
                                      str(self.out_file)], cwd=ROOT, stdin=subprocess.PIPE)
        deadline = time.monotonic() + 30
        while not self.port_file.exists() or not self.port_file.read_text():
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError(f"the {kind} twin did not start")
            time.sleep(0.01)
        time.sleep(0.05)
        self.address = self.port_file.read_text()

    def finish(self) -> list[Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
        rows: list[Any] = json.loads(self.out_file.read_text())
        return rows


def _board_onsets(rows: list[Any]) -> list[list[float]]:
    """Per tactor, the twin's times at which it went from off to on."""
    onsets: list[list[float]] = [[] for _ in range(TACTORS)]
    state = [0] * TACTORS
    for t, cmd, payload_hex in rows:
        if cmd != SET:
            continue
        payload = bytes.fromhex(payload_hex)
        for k in range(min(TACTORS, len(payload))):
            if payload[k] and not state[k]:
                onsets[k].append(t)
            state[k] = payload[k]
    return onsets


# --- the load -----------------------------------------------------------------------------------------------
def _busy(seconds: float) -> None:
    """Pure Python for ``seconds``, holding the GIL as game logic does."""
    end = time.perf_counter() + seconds
    x = 0
    while time.perf_counter() < end:
        for i in range(200):
            x = (x * 31 + i) % 1000003


def _frame_loop(until_s: float, each_frame: Any = None) -> int:
    frames = 0
    next_frame = time.monotonic()
    while time.monotonic() < until_s:
        _busy(WORK_S)
        if each_frame is not None:
            each_frame(time.monotonic())
        frames += 1
        next_frame += FRAME_S
        pause = next_frame - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        else:
            next_frame = time.monotonic()
    return frames


def _train(base_s: float) -> list[TactorCommand]:
    out = []
    for k in range(TACTORS):
        t = base_s + k * STAGGER_MS / 1000
        while t < base_s + TRAIN_S:
            out.append(TactorCommand("sleeve", k, 0.8, PULSE_MS, "test", start_s=t))
            t += PERIOD_MS / 1000
    return out


def _errors(commands: list[TactorCommand], onsets: list[list[float]]) -> dict[str, Any]:
    errors, missed = [], 0
    for k in range(TACTORS):
        scheduled = sorted(c.start_s for c in commands if c.tactor == k)
        seen = sorted(onsets[k])
        j = 0
        for s in scheduled:
            while j < len(seen) and seen[j] < s - 0.002:
                j += 1
            if j < len(seen) and seen[j] < s + PULSE_MS / 1000:
                errors.append(seen[j] - s)
                j += 1
            else:
                missed += 1
    e = np.asarray(errors) * 1000
    if not len(e):
        return {"onsets": 0, "missed": missed}
    spread = np.abs(e - np.median(e))
    return {"onsets": int(len(e)), "missed": missed, "jitter_p99_ms": round(float(np.percentile(spread, 99)), 3),
            "lateness_median_ms": round(float(np.median(e)), 3), "lateness_p99_ms": round(float(np.percentile(e, 99)),
                                                                                          3),
            "lateness_max_ms": round(float(e.max()), 3)}


def onset_jitter_ours(process: bool = False) -> dict[str, Any]:
    twin = _Twin("board")
    out = output_from_config([{"type": "vibrotactor_board", "name": "sleeve", "port": twin.address}],
                                   "bench", process=process, run_folder=tempfile.mkdtemp())
    out.start()
    time.sleep(0.2)
    commands = _train(time.monotonic() + 0.3)
    out.submit(commands)
    frames = _frame_loop(time.monotonic() + 0.3 + TRAIN_S + 0.1, lambda now: out.heartbeat(now))
    host = out.stats()
    out.close()
    result = _errors(commands, _board_onsets(twin.finish()))
    result.update({"frames": frames, "host_side_onset_delay_p99_ms": host.get("onset_delay_p99_ms"),
                   "realtime": host.get("realtime")})
    return result


def wakeup_floor() -> dict[str, Any]:
    """What any thread of the game process gets under the same load: a bare thread sleeping to deadlines 4 ms
    apart (no I/O, no scheduling work). The in-process output cannot beat it; the machine's load shows here."""
    late: list[float] = []

    def sleeper() -> None:
        t = time.monotonic() + 0.3
        end = t + TRAIN_S
        while t < end:
            pause = t - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            late.append(time.monotonic() - t)
            t += STAGGER_MS / 1000

    thread = threading.Thread(target=sleeper)
    thread.start()
    _frame_loop(time.monotonic() + 0.3 + TRAIN_S + 0.05)
    thread.join()
    e = np.asarray(late) * 1000
    spread = np.abs(e - np.median(e))
    return {"wakeups": int(len(e)), "jitter_p99_ms": round(float(np.percentile(spread, 99)), 3),
            "lateness_median_ms": round(float(np.median(e)), 3)}


def machine_load() -> dict[str, Any]:
    try:
        one, five, _ = os.getloadavg()
    except OSError:
        return {}
    return {"loadavg_1min": round(one, 2), "loadavg_5min": round(five, 2), "cpus": os.cpu_count()}


def onset_jitter_naive() -> dict[str, Any]:
    twin = _Twin("board")
    board = VibrotactorBoard("sleeve", TACTORS, config={"port": twin.address})
    board.open()
    commands = _train(time.monotonic() + 0.3)
    sent = [0.0] * TACTORS

    def each_frame(now: float) -> None:
        nonlocal sent
        levels = [0.0] * TACTORS
        for c in commands:
            if c.start_s <= now < c.start_s + c.duration_ms / 1000:
                levels[c.tactor] = c.intensity
        if levels != sent:
            board.send(dict(enumerate(levels)))
            sent = levels
        board.tick(now)

    frames = _frame_loop(time.monotonic() + 0.3 + TRAIN_S + 0.1, each_frame)
    board.close()
    result = _errors(commands, _board_onsets(twin.finish()))
    result["frames"] = frames
    return result


def request_to_wire(kind: str, loaded: bool, n: int, process: bool = False) -> dict[str, Any]:
    twin = _Twin("board" if kind == "pty" else "player")
    entry = ({"type": "vibrotactor_board", "name": "sleeve", "port": twin.address} if kind == "pty" else
             {"type": "bhaptics", "name": "sleeve", "url": twin.address})
    out = output_from_config([entry], "bench", process=process, run_folder=tempfile.mkdtemp())
    out.start()
    time.sleep(0.3)
    spacing = 0.025 if kind == "pty" else 0.25     # bHaptics: the on and the off each keep 100 ms per position
    requests: list[tuple[float, int]] = []
    start = time.monotonic() + 0.1
    state = {"next": start, "i": 0}

    def each_frame(now: float) -> None:
        out.heartbeat(now)
        while now >= state["next"] and state["i"] < n:
            tactor = state["i"] % (TACTORS if kind == "pty" else 20)
            t0 = time.monotonic()
            out.submit([TactorCommand("sleeve", tactor, 1.0, 10.0 if kind == "pty" else 50.0, "test")])
            requests.append((t0, tactor))
            state["i"] += 1
            state["next"] += spacing

    if loaded:
        _frame_loop(start + n * spacing + 0.3, each_frame)
    else:
        while state["i"] < n:
            each_frame(time.monotonic())
            time.sleep(max(0.0, state["next"] - time.monotonic()))
        time.sleep(0.3)
    out.close()
    rows = twin.finish()
    arrivals: list[list[float]]
    if kind == "pty":
        arrivals = _board_onsets(rows)
    else:
        arrivals = [[] for _ in range(20)]
        for t, doc in rows:
            for item in doc.get("Submit", []):
                frame = item.get("Frame", {})
                if frame.get("position") == "VestFront":
                    for dot in frame.get("dotPoints", []):
                        if dot.get("intensity", 0) > 0:
                            arrivals[dot["index"]].append(t)
    latencies = []
    for t0, tactor in requests:            # its bytes, before the next request on the same tactor could come
        after = [t for t in arrivals[tactor] if t0 <= t < t0 + spacing]
        if after:
            latencies.append(min(after) - t0)
    ms = np.asarray(latencies) * 1000
    return {"requests": len(requests), "arrived": int(len(ms)),
            "median_ms": round(float(np.median(ms)), 3) if len(ms) else None,
            "p99_ms": round(float(np.percentile(ms, 99)), 3) if len(ms) else None}


def run() -> dict[str, Any]:
    steps = [("onset_jitter.ours_process", lambda: onset_jitter_ours(process=True)),
             ("onset_jitter.ours_thread", onset_jitter_ours),
             ("onset_jitter.naive_per_frame", onset_jitter_naive),
             ("onset_jitter.thread_wakeup_floor", wakeup_floor),
             ("request_to_wire.pty.idle", lambda: request_to_wire("pty", False, 200)),
             ("request_to_wire.pty.loaded", lambda: request_to_wire("pty", True, 200)),
             ("request_to_wire.pty.loaded_process", lambda: request_to_wire("pty", True, 200, process=True)),
             ("request_to_wire.websocket.idle", lambda: request_to_wire("websocket", False, 30)),
             ("request_to_wire.websocket.loaded", lambda: request_to_wire("websocket", True, 30)),
             ("request_to_wire.websocket.loaded_process",
              lambda: request_to_wire("websocket", True, 30, process=True))]
    results: dict[str, Any] = {"machine_before": machine_load(), "onset_jitter": {},
                               "request_to_wire": {"pty": {}, "websocket": {}},
                               "load": {"frame_hz": round(1 / FRAME_S), "gil_held_ms_per_frame": WORK_S * 1000},
                               "train": {"tactors": TACTORS, "pulse_ms": PULSE_MS, "period_ms": PERIOD_MS,
                                         "stagger_ms": STAGGER_MS, "seconds": TRAIN_S}}
    for name, step in tqdm(steps, desc="haptics", file=sys.stderr):
        parts = name.split(".")
        target = results
        for part in parts[:-1]:
            target = target[part]
        target[parts[-1]] = step()
    results["machine_after"] = machine_load()
    jitter = results["onset_jitter"]
    ours, naive = jitter["ours_process"], jitter["naive_per_frame"]
    pty, ws = results["request_to_wire"]["pty"], results["request_to_wire"]["websocket"]
    results["goals"] = {
        "onset_jitter_p99_ms<=2 (process)": ours.get("jitter_p99_ms", 1e9) <= 2.0 and ours.get("missed", 1) == 0,
        "onset_jitter_p99_ms<=2 (thread)": jitter["ours_thread"].get("jitter_p99_ms", 1e9) <= 2.0,
        "better_than_naive_per_frame": ours.get("jitter_p99_ms", 1e9) < naive.get("jitter_p99_ms", 0),
        "request_to_wire_pty_median_ms<=5": (pty["loaded"]["median_ms"] or 1e9) <= 5.0,
        "request_to_wire_websocket_median_ms<=5": (ws["loaded"]["median_ms"] or 1e9) <= 5.0,
    }
    return results


if __name__ == "__main__":
    if len(sys.argv) >= 5 and sys.argv[1] == "twin":
        serve_twin(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        print(json.dumps(run(), indent=2))
