"""The game killed mid-session (SIGKILL, a real ``main.py --autoplay`` process): every file of the session is
readable and reaches to the last second, and the patient's next session rebuilds the cut-off session's pois.c3d.

The rig is the default one with the simulated ECG added, so the session logs a heart rate next to the heel strikes
of the Temple's treadmill walk. The test watches the session's files while the game plays and kills it right after
an event lands in ``events.jsonl`` (each event reaches the OS at once), so that event's ``t_s`` is the game's clock
at the kill to within a frame or two: the tables must reach to within a second of it. "A second" is wall time (a
kill loses what had not reached the OS), so it is turned into game seconds with the rate the game was seen to run
at. Nothing here waits a fixed time: progress is read from the files, and the only clock is a stall guard.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.node import Context
from input_plugins.recording import ReplaySource, read_recording
from tests.conftest import AUTOPLAY_BUDGET_GAME_S, ROOT, run_game

pytestmark = pytest.mark.autoplay

STALL_S = 300.0            # wall seconds without any new byte in the session: the game hung (a safety net only)
WALKS_BEFORE_KILL = 6      # walking records of the Temple seen before the kill is sent
RIG = """\
schema: 1
description: the default rig (simulated patient, simulated tracker) with the simulated ECG and its R-peak detector
graph:
  type: bus
  inputs:
    - type: mocap_tracker
      inputs:
        - type: simulated_markers
          inputs:
            - type: simulated_patient
              id: body
              rate_hz: 60
              publish_body: false
              inputs:
                - type: keyboard
    - type: heart_rate
      rate_hz: 512
      inputs:
        - type: ecg_simulator
          inputs:
            - ref: body
"""


def complete_lines(path: Path) -> tuple[list[str], str]:
    """The newline-terminated lines of ``path`` and what follows the last newline (a line a kill tore)."""
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    *lines, rest = text.split("\n")
    return lines, rest


def read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    lines, _ = complete_lines(path)
    rows = list(csv.reader(lines))
    return rows[0], rows[1:]


@dataclass
class Watch:
    """What the test saw of the running session: (wall s, last table time s) pairs and the events."""
    folder: Path | None = None
    seen: list[tuple[float, float]] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    size: int = 0

    def look(self, sessions: Path) -> None:
        if self.folder is None:
            folders = sorted(sessions.iterdir()) if sessions.is_dir() else []
            if not folders:
                return
            self.folder = folders[0]
        lines, _ = complete_lines(self.folder / "events.jsonl")
        self.events = [json.loads(line) for line in lines]
        signals, _ = complete_lines(self.folder / "signals.csv")
        if len(signals) > 1:
            self.seen.append((time.monotonic(), float(signals[-1].split(",", 1)[0])))

    def bytes_written(self) -> int:
        if self.folder is None:
            return 0
        return sum(p.stat().st_size for p in self.folder.iterdir() if p.is_file())

    def walks(self) -> int:
        return sum(e["kind"] == "movement" and e.get("movement") == "walking" for e in self.events)

    def game_s_per_wall_s(self) -> float:
        """How fast the stepped clock ran, from the table's growth over the watch (a constant lag cancels)."""
        (w0, t0), (w1, t1) = self.seen[len(self.seen) // 4], self.seen[-1]
        return (t1 - t0) / (w1 - w0)


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """Play the Temple on the ECG rig; SIGKILL the game just after an event lands, once it has walked a while."""
    root = tmp_path_factory.mktemp("crash")
    rig, data = root / "rig.yaml", root / "data"
    rig.write_text(RIG)
    out, err = open(root / "stdout.txt", "w"), open(root / "stderr.txt", "w")
    game = subprocess.Popen([sys.executable, str(ROOT / "main.py"), "--headless", "--autoplay", "--data-dir",
                             str(data), "--rig", str(rig), "--play", "temple_of_magupta",
                             "--seconds", AUTOPLAY_BUDGET_GAME_S], cwd=ROOT, stdout=out, stderr=err,
                            env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    watch, sessions = Watch(), data / "patients" / "demo" / "sessions"
    last_progress, last_size = time.monotonic(), -1
    try:
        while True:
            if game.poll() is not None:
                pytest.fail(f"the game ended before the kill (exit {game.returncode}): "
                            f"{(root / 'stderr.txt').read_text()[-2000:]}")
            before = len(watch.events)
            watch.look(sessions)
            if watch.walks() >= WALKS_BEFORE_KILL and len(watch.events) > before and len(watch.seen) > 20:
                break      # a fresh event: the game's clock is at its t_s now
            size = watch.bytes_written()
            if size != last_size:
                last_progress, last_size = time.monotonic(), size
            elif time.monotonic() - last_progress > STALL_S:
                pytest.fail(f"stalled: the session wrote nothing for {STALL_S} s")
            time.sleep(0.02)
    finally:
        game.send_signal(signal.SIGKILL)
        game.wait()
        out.close()
        err.close()
    assert game.returncode == -signal.SIGKILL
    return watch, data


def test_session_json_still_says_open_and_there_is_no_summary(killed):
    watch, _ = killed
    meta = json.loads((watch.folder / "session.json").read_text())
    assert meta["state"] == "open" and meta["patient"] == "demo"
    assert not (watch.folder / "summary.json").exists()


def test_every_complete_event_parses_and_the_last_one_before_the_kill_is_there(killed):
    watch, _ = killed
    lines, torn = complete_lines(watch.folder / "events.jsonl")
    events = [json.loads(line) for line in lines]            # every complete line parses
    assert torn == ""                                        # each event is written whole
    assert watch.events[-1] in events and events[:len(watch.events)] == watch.events
    times = [e["t_s"] for e in events]
    assert times == sorted(times)                            # the session's own clock throughout


def test_signals_reach_to_within_a_second_of_the_kill_with_heart_rate_and_heel_strikes(killed):
    watch, _ = killed
    header, rows = read_table(watch.folder / "signals.csv")
    assert "heart.rate_bpm [bpm]" in header and "gait.heel_strike" in header
    assert all(len(row) == len(header) for row in rows)
    heel, heart = header.index("gait.heel_strike"), header.index("heart.rate_bpm [bpm]")
    numbers = [i for i in range(len(header)) if i != heel]
    table = np.array([[float(row[i]) if row[i] else np.nan for i in numbers] for row in rows])
    times = table[:, 0]
    assert (np.diff(times) > 0).all()
    killed_at_game_s = watch.events[-1]["t_s"]
    lag_wall_s = (killed_at_game_s - times[-1]) / watch.game_s_per_wall_s()
    assert lag_wall_s <= 1.0, f"the table ends {lag_wall_s:.2f} s (wall) before the kill"
    bpm = np.array([float(row[heart]) for row in rows if row[heart]])
    assert len(bpm) > 0 and ((40 < bpm) & (bpm < 200)).all()
    strikes = [row[heel] for row in rows if row[heel]]
    assert set(strikes) == {"left", "right"}
    walking_s = times[-1] - next(e["t_s"] for e in watch.events if e["kind"] == "minigame_start")
    assert 0.8 < len(strikes) / walking_s < 4.0              # steps per second of a walk, each strike once


def test_the_movement_tables_hold_every_movement_but_the_last_seconds(killed):
    watch, _ = killed
    lines, _ = complete_lines(watch.folder / "events.jsonl")
    events = [json.loads(line) for line in lines]
    header, rows = read_table(watch.folder / "signals.csv")
    table_end_s = float(rows[-1][0])
    walks = [e for e in events if e["kind"] == "movement" and e.get("movement") == "walking"]
    walk_header, walk_rows = read_table(watch.folder / "movements_walking.csv")
    assert {"game", "t_s", "speed_kmh"} <= set(walk_header) and all(len(r) == len(walk_header) for r in walk_rows)
    recorded = [float(r[walk_header.index("t_s")]) for r in walk_rows]
    expected = [e["game_t_s"] for e in walks]
    assert recorded == expected[:len(recorded)]
    missing = walks[len(recorded):]
    assert all(e["t_s"] > table_end_s - 1.0 for e in missing)   # only a row the kill caught in mid-write


def test_the_input_recording_replays(killed):
    watch, _ = killed
    samples, dropped = read_recording(watch.folder / "input.mgrec")
    assert dropped <= 1                                      # at most the frame the kill tore
    streams = {s.stream for s in samples}
    assert {"heart.rate_bpm", "gait.heel_strike", "gait.speed_kmh", "hand.left.pos_m"} <= streams
    _, rows = read_table(watch.folder / "signals.csv")
    span_s = samples[-1].time_s - samples[0].time_s
    assert span_s > float(rows[-1][0]) - 1.0 * watch.game_s_per_wall_s() - 0.1
    clock = SteppedClock()
    replay = ReplaySource({"path": str(watch.folder / "input.mgrec"), "speed": 0.0},
                          Context(clock=clock, bus=SignalBus(clock)))
    replay.open()
    assert len(replay.samples) == len(samples)


def test_the_next_session_rebuilds_the_c3d_and_closes_normally(killed):
    watch, data = killed
    assert not (watch.folder / "pois.c3d").exists()          # the kill came before the session could close
    result = run_game("--headless", "--autoplay", "--data-dir", str(data), "--seconds", "3",
                      env_extra={"OPENBLAS_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr[-2000:]
    assert "was cut off: rebuilt pois.c3d" in result.stderr
    c3d = ezc3d.c3d(str(watch.folder / "pois.c3d"))
    assert c3d["parameters"]["POINT"]["LABELS"]["value"] == ["LWRI", "RWRI"]
    _, rows = read_table(watch.folder / "signals.csv")
    points = c3d["data"]["points"]
    assert abs(points.shape[2] - (float(rows[-1][0]) - float(rows[0][0])) * 60) <= 2
    heights_mm = points[2][np.isfinite(points[2])]
    assert len(heights_mm) > 0.9 * points[2].size and ((300 < heights_mm) & (heights_mm < 2200)).all()
    assert json.loads((watch.folder / "session.json").read_text())["state"] == "open"   # still marked cut off

    following = next(p for p in sorted((data / "patients" / "demo" / "sessions").iterdir()) if p != watch.folder)
    assert json.loads((following / "session.json").read_text())["state"] == "closed"
    assert json.loads((following / "summary.json").read_text())["patient"] == "demo"
    assert ezc3d.c3d(str(following / "pois.c3d"))["data"]["points"].shape[2] > 60
