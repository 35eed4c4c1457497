"""One append-writer for every file that grows while a session runs (recordings, session tables, the event log).

Whatever is written reaches the OS within ``flush_every_s`` (0.2 s by default) and the disk within
``sync_every_s`` (1 s), also when nothing more is written after it: the writer flushes when it writes after the
interval, and the background `durable.syncer.Syncer` flushes and syncs whatever is still waiting. So a killed
process loses at most the last ``flush_every_s``, a power cut at most the last second, whether the frame loop
goes on, stalls or is stuck. ``write()`` never waits for the disk: the ``fsync`` runs in the syncer's thread,
outside the lock that writers take. ``close()`` flushes and syncs whatever is left. The file is opened for
appending with owner-only permissions, so a session reopened after a crash keeps what it had; ``exclusive=True``
also holds `durable.lock` on it while it is open, so another process can tell a live file from a cut-off one.

A ``csv.writer`` writes straight into an Appender (it only needs ``write``).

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
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from durable.atomic import FILE_MODE
from durable.lock import lock_exclusive
from durable.syncer import SYNCER, Syncer

FLUSH_EVERY_S = 0.2     # writes are handed to the OS this often: a killed process loses at most this much
SYNC_EVERY_S = 1.0      # and synced to disk this often: a power cut loses at most this much


class Appender:
    """Append text (``binary=False``, UTF-8) or bytes to ``path``, flushed and synced on a schedule.

    ``clock`` times the schedule (a test hands a fake one); ``syncer`` is the process's `durable.syncer.SYNCER`
    unless a test hands its own. Safe to write from several threads (the input thread and the frame loop)."""

    def __init__(self, path: Path | str, *, binary: bool = False, flush_every_s: float = FLUSH_EVERY_S,
                 sync_every_s: float = SYNC_EVERY_S, clock: Callable[[], float] = time.monotonic,
                 syncer: Syncer | None = None, exclusive: bool = False) -> None:
        self.path = Path(path)
        self.flush_every_s = flush_every_s
        self.sync_every_s = sync_every_s
        self._clock = clock
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, FILE_MODE)
        if exclusive:
            try:
                lock_exclusive(fd, self.path)
            except OSError:
                os.close(fd)
                raise
        self.handle: IO[Any] = os.fdopen(fd, "ab") if binary else os.fdopen(fd, "a", encoding="utf-8", newline="")
        # The writer's lock covers the buffer (writes and flushes); the sync lock covers the fsync, so write()
        # never waits for the disk, and close() (which takes both) never closes the file under a running fsync.
        self._lock = threading.Lock()
        self._sync_lock = threading.Lock()
        self._last_flush_s = self._last_sync_s = clock()
        self._unflushed_since: float | None = None     # when the oldest byte still in Python's buffer was written
        self._unsynced_since: float | None = None      # when the oldest byte not yet on disk was written
        self._syncer = SYNCER if syncer is None else syncer
        self._syncer.add(self)

    @property
    def closed(self) -> bool:
        return self.handle.closed

    def write(self, data: str | bytes) -> None:
        """Append ``data``; hand it to the OS if ``flush_every_s`` has passed since the last flush."""
        with self._lock:
            self.handle.write(data)
            now = self._clock()
            if self._unsynced_since is None:
                self._unsynced_since = now
            if now - self._last_flush_s >= self.flush_every_s:
                self.handle.flush()
                self._last_flush_s, self._unflushed_since = now, None
            elif self._unflushed_since is None:
                self._unflushed_since = now
        if now - self._last_sync_s >= self.sync_every_s and not self._syncer.running:
            self.sync()          # no syncer thread in this process (a test's own syncer): sync here, as is due

    def maintain(self, lead_s: float = 0.0) -> None:
        """The syncer's call: flush what waits in the buffer and fsync what waits for the disk, each when it
        would otherwise miss its deadline within the next ``lead_s`` (the syncer's tick)."""
        now = self._clock()
        with self._lock:
            if self.handle.closed:
                return
            if self._unflushed_since is not None and now - self._unflushed_since >= self.flush_every_s - lead_s:
                self.handle.flush()
                self._last_flush_s, self._unflushed_since = now, None
            sync_due = (self._unsynced_since is not None
                        and now - self._unsynced_since >= self.sync_every_s - lead_s)
        if sync_due:
            self.sync()

    def sync(self) -> None:
        """Flush and fsync now (the fsync outside the writer's lock)."""
        with self._sync_lock:
            with self._lock:
                if self.handle.closed:
                    return
                now = self._clock()
                self.handle.flush()
                self._last_flush_s, self._unflushed_since = now, None
                pending, self._unsynced_since = self._unsynced_since is not None, None
                fd = self.handle.fileno()
            if pending:
                os.fsync(fd)
            self._last_sync_s = now

    def close(self) -> None:
        """Flush, sync and close; calling it again does nothing."""
        self._syncer.discard(self)
        with self._sync_lock, self._lock:
            if not self.handle.closed:
                self.handle.flush()
                os.fsync(self.handle.fileno())
                self.handle.close()
