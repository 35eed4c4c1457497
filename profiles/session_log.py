"""The session log: events written as they happen, so a crash loses at most the last second.

A session is a folder ``sessions/<start time>/`` under the patient's folder holding:

- ``session.json``: who, when, and ``"state": "open"`` until the session closes normally;
- ``events.jsonl``: one JSON object per line (scene changes, rewards, configuration changes, results);
- ``summary.json``: written atomically when the session closes normally.

A session whose ``session.json`` still says ``open`` and that has no summary was cut off; its events are
still readable line by line (a torn last line is skipped by :func:`read_events`), and its tables up to its last
second (`game.session_data`). While a session runs, its process holds a lock on ``events.jsonl``
(`durable.lock`), which the kernel drops however the process ends: that is how a cut-off session is told from
one that is still running. :func:`recover_session` completes what a cut-off session could not: it builds
``pois.c3d`` from ``signals.csv``. `SessionLog.open` recovers the patient's earlier sessions before it starts a
new one, so the game's next session for a patient repairs the last; readers of the sessions call
:func:`recover_sessions` first. A recovered session still says ``open``: it was cut off, and stays marked so.

>>> import tempfile, pathlib
>>> log = SessionLog.open(pathlib.Path(tempfile.mkdtemp()), "demo", clock=lambda: 0.0)
>>> log.event("scene", scene="ship")
>>> log.close({"scenes": 1})
>>> [e["kind"] for e in read_events(log.folder)]
['session_start', 'scene', 'session_end']
"""
from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from durable import Appender, atomic_write_text, ensure_private_dir, in_use, temp_files_of
from profiles.c3d_export import write_pois_c3d
from profiles.datadir import patient_dir

log = logging.getLogger(__name__)

RESERVED = ("t_s", "kind", "patient")     # an event's own keys


class SessionLog:
    def __init__(self, folder: Path, patient_id: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.folder = ensure_private_dir(folder)
        self.patient_id = patient_id
        self.clock = clock
        self._start_s = clock()
        # Each event reaches the OS at once (a killed game loses none) and the disk within a second; the lock says
        # "this session is live" to any other process for as long as this one runs.
        self._events = Appender(self.folder / "events.jsonl", flush_every_s=0.0, exclusive=True)
        self.closed = False
        self._meta = {"schema": 1, "patient": patient_id, "state": "open",
                      "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        atomic_write_text(self.folder / "session.json", json.dumps(self._meta, indent=2) + "\n", keep_previous=False)
        self.event("session_start")

    @classmethod
    def open(cls, data_dir: Path, patient_id: str, clock: Callable[[], float] = time.monotonic) -> SessionLog:
        sessions = patient_dir(data_dir, patient_id) / "sessions"
        recover_sessions(sessions)
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
        return cls(sessions / stamp, patient_id, clock)

    def event(self, kind: str, **fields: Any) -> None:
        """Append one event; flushed to the OS at once, synced to disk within a second. A field named like one
        of the event's own keys (:data:`RESERVED`) is stored as ``game_<name>``."""
        if self.closed:
            return
        # The log's own keys win: a mini-game's field of the same name (the Temple's game time ``t_s``) is kept
        # as ``game_<name>``, so every event's ``t_s`` is the session's clock and the log stays in time order.
        record: dict[str, Any] = {"t_s": round(self.clock() - self._start_s, 4), "kind": kind,
                                  "patient": self.patient_id}
        for name, value in fields.items():
            record[f"game_{name}" if name in RESERVED else name] = value
        self._events.write(json.dumps(record, default=str) + "\n")

    def close(self, summary: dict[str, Any] | None = None) -> None:
        if self.closed:
            return
        self.event("session_end")
        self._events.close()
        self.closed = True
        duration_s = self.clock() - self._start_s
        body = {"patient": self.patient_id, "duration_s": round(duration_s, 3), **(summary or {})}
        atomic_write_text(self.folder / "summary.json", json.dumps(body, indent=2, default=str) + "\n",
                          keep_previous=False)
        self._meta["state"] = "closed"
        atomic_write_text(self.folder / "session.json", json.dumps(self._meta, indent=2) + "\n", keep_previous=False)


def read_events(folder: Path) -> list[dict[str, Any]]:
    """Every complete event of a session; a line torn by a crash is skipped, not fatal."""
    events = []
    with open(Path(folder) / "events.jsonl", encoding="utf-8") as handle:
        for line in handle:
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return events


def is_live(folder: Path) -> bool:
    """Whether a running process (this one included) is still writing the session in ``folder``."""
    return in_use(Path(folder) / "events.jsonl")


def recover_session(folder: Path) -> bool:
    """Complete a session a crash cut off, as far as its files allow; True if something was rebuilt.

    Builds ``pois.c3d`` from ``signals.csv`` when it is missing or older than the table, and removes what an
    interrupted atomic write left. Does nothing to a live session, nor to a closed one whose C3D is current. A
    session too short for a C3D (under two frames) or with a damaged table is logged and left as it is; nothing
    here raises for a patient's files."""
    folder = Path(folder)
    signals, pois = folder / "signals.csv", folder / "pois.c3d"
    if not signals.is_file() or is_live(folder):
        return False
    for leftover in temp_files_of(pois):
        leftover.unlink(missing_ok=True)
    try:
        if pois.exists() and pois.stat().st_mtime_ns >= signals.stat().st_mtime_ns:
            return False
        frames = write_pois_c3d(folder)
    except (ValueError, RuntimeError, OSError) as exc:
        log.info("session %s: pois.c3d not rebuilt: %s", folder, exc)
        return False
    log.warning("session %s was cut off: rebuilt pois.c3d (%d frames) from signals.csv", folder, frames)
    return True


def recover_sessions(sessions_dir: Path) -> list[Path]:
    """`recover_session` for every session under ``sessions_dir``; returns the folders it rebuilt."""
    sessions_dir = Path(sessions_dir)
    if not sessions_dir.is_dir():
        return []
    return [folder for folder in sorted(p for p in sessions_dir.iterdir() if p.is_dir()) if recover_session(folder)]
