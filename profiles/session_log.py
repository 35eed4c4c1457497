"""The session log: events written as they happen, so a crash loses at most the last second.

A session is a folder ``sessions/<start time>/`` under the patient's folder holding:

- ``session.json``: who, when, and ``"state": "open"`` until the session closes normally;
- ``events.jsonl``: one JSON object per line (scene changes, rewards, configuration changes, results);
- ``summary.json``: written atomically when the session closes normally.

A session whose ``session.json`` still says ``open`` and that has no summary was cut off; its events are
still readable line by line (a torn last line is skipped by :func:`read_events`).

>>> import tempfile, pathlib
>>> log = SessionLog.open(pathlib.Path(tempfile.mkdtemp()), "demo", clock=lambda: 0.0)
>>> log.event("scene", scene="ship")
>>> log.close({"scenes": 1})
>>> [e["kind"] for e in read_events(log.folder)]
['session_start', 'scene', 'session_end']
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from durable import Appender, atomic_write_text, ensure_private_dir
from profiles.datadir import patient_dir


class SessionLog:
    def __init__(self, folder: Path, patient_id: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.folder = ensure_private_dir(folder)
        self.patient_id = patient_id
        self.clock = clock
        self._start_s = clock()
        # Each event reaches the OS at once (a killed game loses none) and the disk at least every second.
        self._events = Appender(self.folder / "events.jsonl", flush_every_s=0.0)
        self.closed = False
        self._meta = {"schema": 1, "patient": patient_id, "state": "open",
                      "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        atomic_write_text(self.folder / "session.json", json.dumps(self._meta, indent=2) + "\n", keep_previous=False)
        self.event("session_start")

    @classmethod
    def open(cls, data_dir: Path, patient_id: str, clock: Callable[[], float] = time.monotonic) -> SessionLog:
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
        return cls(patient_dir(data_dir, patient_id) / "sessions" / stamp, patient_id, clock)

    def event(self, kind: str, **fields: Any) -> None:
        """Append one event; flushed to the OS at once, synced to disk at least every second."""
        if self.closed:
            return
        record = {"t_s": round(self.clock() - self._start_s, 4), "kind": kind, "patient": self.patient_id, **fields}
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
