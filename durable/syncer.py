"""The background syncer: every open `durable.Appender` is flushed and synced on time even when nothing new is
written, so the last rows of a table reach the OS within ``flush_every_s`` and the disk within ``sync_every_s``
while the frame loop is busy, stalled or stuck in Python code.

One daemon thread (``durable-sync``) wakes every :data:`TICK_S` and asks each registered appender to
`maintain` itself: a flush (a ``write(2)`` into the page cache, done under the appender's own lock, which a
writer holds only for the length of a buffered write) and, when due, an ``fsync`` (done outside that lock, so
the frame loop never waits for the disk). The thread starts with the first appender; a process that
forks gets a new one in the child on the child's first appender. If the thread is not running, each appender
syncs inside its own ``write()`` as before, so nothing depends on the thread for correctness, only for
timeliness. What the thread cannot do: run while another thread holds the GIL in C code that never releases it.

A test drives a syncer of its own by hand:

>>> import tempfile, pathlib
>>> from durable.appender import Appender
>>> syncer, now_s = Syncer(auto_start=False), [0.0]
>>> path = pathlib.Path(tempfile.mkdtemp()) / "rows.csv"
>>> rows = Appender(path, flush_every_s=0.2, syncer=syncer, clock=lambda: now_s[0])
>>> rows.write("a\\n"); path.read_text()        # in Python's buffer, and no later write comes to flush it
''
>>> now_s[0] = 0.15; syncer.tick(); path.read_text()
'a\\n'
>>> rows.close()
"""
from __future__ import annotations

import atexit
import logging
import os
import threading
import weakref
from pathlib import Path
from typing import Protocol

log = logging.getLogger(__name__)

TICK_S = 0.1        # how often the thread looks: an appender's deadlines are met to within this


class Maintained(Protocol):
    """What the syncer needs of a file it keeps (`durable.Appender` is one); named here so that the syncer does
    not import the appender that imports it."""

    path: Path

    @property
    def closed(self) -> bool: ...

    def maintain(self, lead_s: float = 0.0) -> None: ...

    def sync(self) -> None: ...


class Syncer:
    """Keeps a weak set of open appenders and maintains them from a daemon thread (or by `tick` in tests)."""

    def __init__(self, tick_s: float = TICK_S, auto_start: bool = True) -> None:
        self.tick_s = tick_s
        self.auto_start = auto_start
        self._appenders: weakref.WeakSet[Maintained] = weakref.WeakSet()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.ticks = 0
        self._failures: dict[str, str] = {}     # path -> the last error logged for it, so a full disk logs once

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def add(self, appender: Maintained) -> None:
        with self._lock:
            self._appenders.add(appender)
        if self.auto_start and not self.running:
            self.start()

    def discard(self, appender: Maintained) -> None:
        with self._lock:
            self._appenders.discard(appender)

    def appenders(self) -> list[Maintained]:
        with self._lock:
            return list(self._appenders)

    def tick(self) -> None:
        """Flush and sync every appender that is due; an appender's I/O error is logged, never raised here
        (its next ``write()`` raises it to the code that owns the file)."""
        for appender in self.appenders():
            try:
                appender.maintain(self.tick_s)
            except (OSError, ValueError) as exc:     # ValueError: closed between the listing and the call
                key, text = str(appender.path), str(exc)
                if not appender.closed and self._failures.get(key) != text:
                    self._failures[key] = text
                    log.warning("could not flush %s: %s", key, text)
        self.ticks += 1

    def sync_all(self) -> None:
        """Flush and fsync every open appender now (at exit, and for callers that want a checkpoint)."""
        for appender in self.appenders():
            try:
                appender.sync()
            except (OSError, ValueError):
                continue

    def start(self) -> None:
        with self._lock:
            if self.running:
                return
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="durable-sync", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        self._thread = None

    def _run(self) -> None:
        while not self._stop.wait(self.tick_s):
            self.tick()

    def _after_fork_in_child(self) -> None:
        # The parent's thread does not exist here, and a lock it held at the fork would never be released.
        self._lock = threading.Lock()
        self._thread = None
        self._stop = threading.Event()


#: the process's syncer, used by every Appender not handed another one
SYNCER = Syncer()
atexit.register(SYNCER.sync_all)
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=SYNCER._after_fork_in_child)
