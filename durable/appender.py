"""One append-writer for every file that grows while a session runs (recordings, session tables, the event log).

Writes reach the OS at most every ``flush_every_s`` (0.2 s by default) and the disk at least every
``sync_every_s`` (1 s), so a killed process loses at most the last flush interval and a power cut at most
the last second; ``close()`` flushes and syncs whatever is left. The file is opened for appending with
owner-only permissions, so a session reopened after a crash keeps what it had.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "events.jsonl"
>>> log = Appender(path, flush_every_s=0.0)
>>> log.write('{"kind": "scene"}\\n')
>>> path.read_text()
'{"kind": "scene"}\\n'
>>> log.close(); log.closed
True
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

from durable.atomic import FILE_MODE

FLUSH_EVERY_S = 0.2     # writes are handed to the OS this often: a killed process loses at most this much
SYNC_EVERY_S = 1.0      # and synced to disk this often: a power cut loses at most this much


class Appender:
    """Append text (``binary=False``, UTF-8) or bytes to ``path``, flushed and synced on a schedule."""

    def __init__(self, path: Path | str, *, binary: bool = False, flush_every_s: float = FLUSH_EVERY_S,
                 sync_every_s: float = SYNC_EVERY_S, clock: Callable[[], float] = time.monotonic) -> None:
        self.path = Path(path)
        self.flush_every_s = flush_every_s
        self.sync_every_s = sync_every_s
        self._clock = clock
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, FILE_MODE)
        self.handle: IO = os.fdopen(fd, "ab") if binary else os.fdopen(fd, "a", encoding="utf-8", newline="")
        self._last_flush_s = self._last_sync_s = clock()

    @property
    def closed(self) -> bool:
        return self.handle.closed

    def write(self, data: str | bytes) -> None:
        """Append ``data``; flush and sync if their intervals have passed."""
        self.handle.write(data)
        self.written()

    def written(self) -> None:
        """Call after writing to ``handle`` directly (e.g. through ``csv.writer``): flush and sync when due."""
        now = self._clock()
        if now - self._last_flush_s < self.flush_every_s:
            return
        self.handle.flush()
        self._last_flush_s = now
        if now - self._last_sync_s >= self.sync_every_s:
            os.fsync(self.handle.fileno())
            self._last_sync_s = now

    def close(self) -> None:
        """Flush, sync and close; calling it again does nothing."""
        if not self.handle.closed:
            self.handle.flush()
            os.fsync(self.handle.fileno())
            self.handle.close()
