"""The output in a process of its own: the same `HapticOutput`, with its thread and devices in a child process, so
that the game's frame loop holding the GIL cannot delay a pulse, the thread can have real-time priority where the
OS grants it (nothing else runs in there), and a game process that dies (even by SIGKILL) turns every motor off at
once: the child sees its pipe close.

``haptics.rig_output.output_from_config(outputs, source, process=True)`` returns a `ProcessOutput`, with the same calls.
``submit``, ``heartbeat`` and ``all_off`` write one message each straight into a non-blocking pipe from the
caller's thread (a write of less than PIPE_BUF bytes is atomic: whole, or refused and counted as dropped), so no
thread of ours waits for the game's GIL on the way; ``state`` and ``stats`` are the child's, at most `REPORT_S`
old; ``on_command`` is called from a receiver thread with the child's times (this machine's monotonic clock).
Devices with ``twin: true`` run their twins in the child. An output process that ends without being closed
(a bug, an OOM kill) has its devices reported lost and another started with the input layer's backoff.
``step`` is not offered: tests that step a clock use the in-process output.

>>> from haptics.commands import TactorCommand
>>> out = ProcessOutput([{"type": "simulated_haptics", "name": "sleeve", "tactors": 4}], "rig.yaml")
>>> out.start()
>>> out.submit([TactorCommand("sleeve", 2, 0.5, 60_000.0, "test")])
>>> import time; deadline = time.monotonic() + 30
>>> while out.state().get("sleeve", [0] * 4)[2] != 0.5 and time.monotonic() < deadline:
...     time.sleep(0.005)
>>> out.state()
{'sleeve': [0.0, 0.0, 0.5, 0.0]}
>>> out.close(); out.state()
{'sleeve': [0.0, 0.0, 0.0, 0.0]}
"""
from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
import select
import signal
import struct
import threading
import time
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

from haptics.commands import TactorCommand
from haptics.output import HapticOutput, build_devices, register_live
from input_plugins.node import BACKOFF_MAX_S, BACKOFF_START_S

log = logging.getLogger(__name__)

REPORT_S = 0.01            # the child reports sent commands and state this often
STATS_S = 0.1
START_TIMEOUT_S = 60.0
ATOMIC_BYTES = 4000        # below PIPE_BUF (4096 on Linux, 512 by POSIX's minimum... Linux and macOS give more)
CHUNK = 32                 # commands per message
MAX_ROWS = 100_000         # sent-command records the child keeps while the parent does not read


def _child(outputs: list[dict[str, Any]], source: str, options: dict[str, Any], inbox: Connection,
           outbox: Connection) -> None:
    """The child: a threaded HapticOutput driven by the parent's messages until they stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)          # Ctrl-C is the parent's; we stop when it closes us
    options = {"realtime": True, **options}
    options.pop("process", None)
    out = HapticOutput.from_config(outputs, source, **options)
    rows: list[tuple[float, str, int, float, float, str]] = []
    lock = threading.Lock()
    stop = threading.Event()
    lost_rows = [0]

    def on_command(t: float, device: str, tactor: int, level: float, ms: float, mode: str) -> None:
        with lock:
            if len(rows) < MAX_ROWS:
                rows.append((t, device, tactor, level, ms, mode))
            else:
                lost_rows[0] += 1

    out.on_command = on_command
    out.start()
    send_lock = threading.Lock()

    def report() -> None:
        last_state: dict[str, list[float]] = {}
        next_stats = 0.0
        while not stop.wait(REPORT_S):
            with lock:
                batch = rows[:]
                rows.clear()
            state = out.state()
            now = time.monotonic()
            message: dict[str, Any] = {}
            if batch:
                message["sent"] = batch
            if state != last_state:
                message["state"] = last_state = state
            if now >= next_stats:
                stats = out.stats()
                stats["records_lost"] = lost_rows[0]
                message["stats"], next_stats = stats, now + STATS_S
            if message:
                try:
                    with send_lock:
                        outbox.send(message)
                except (OSError, EOFError):
                    return

    reporter = threading.Thread(target=report, name="haptics-report", daemon=True)
    reporter.start()
    with send_lock:
        outbox.send({"ready": [d.describe() for d in out.devices], "state": out.state(), "stats": out.stats()})
    reason = "the game process ended"
    try:
        while True:
            kind, payload = inbox.recv()
            if kind == "submit":
                out.submit([TactorCommand(*c) for c in payload])
            elif kind == "heartbeat":
                out.heartbeat(payload)
            elif kind == "all_off":
                out.all_off(payload)
            elif kind == "close":
                reason = "close"
                break
    except (EOFError, OSError):
        pass                                   # the parent is gone: everything off, now
    finally:
        out.all_off(reason)
        stop.set()
        reporter.join(timeout=1.0)
        out.close()
        try:
            with send_lock:
                outbox.send({"state": out.state(), "stats": out.stats(), "closed": True})
        except (OSError, EOFError):
            pass


class ProcessOutput(HapticOutput):
    """`HapticOutput`'s calls, its thread and devices in a child process (see the module's docstring). None of the
    in-process machinery is built here (HapticOutput.__init__ is not called)."""

    def __init__(self, outputs: Sequence[Any], source: str, **options: Any) -> None:
        # the devices as configured (validated here, so a bad rig fails in the game, not in the child)
        self.devices = build_devices(outputs, source)
        self.outputs = [dict(o) for o in outputs]
        self.source, self.options = source, options
        self.on_command: Callable[[float, str, int, float, float, str], None] | None = None
        self.clock: Callable[[], float] = time.monotonic
        self._state: dict[str, list[float]] = {d.name: [0.0] * d.tactor_count for d in self.devices}
        self._stats: dict[str, Any] = {}
        self._lock = threading.RLock()
        self._ready = threading.Event()
        self._finished = threading.Event()
        self._dropped = 0
        self._write_fd: int | None = None
        self._writer: Connection | None = None
        self._reader: Connection | None = None
        self._process: Any = None
        self._receiver: threading.Thread | None = None
        self._shutting = False
        self._backoff_s = BACKOFF_START_S
        self.restarts = 0                      # output processes started again after one ended

    def start(self, thread: bool = True) -> None:
        if self._process is not None:
            return
        self._spawn()
        register_live(self)
        if not self._ready.wait(START_TIMEOUT_S):
            log.warning("haptics: the output process did not start within %.0f s", START_TIMEOUT_S)

    def _spawn(self) -> None:
        context = multiprocessing.get_context("spawn")      # the child holds no copy of our ends of the pipes
        child_in, writer = context.Pipe(duplex=False)
        reader, child_out = context.Pipe(duplex=False)
        process = context.Process(target=_child, args=(self.outputs, self.source, self.options, child_in,
                                                       child_out), name="haptics-output", daemon=True)
        process.start()
        child_in.close()
        child_out.close()
        with self._lock:
            self._process, self._writer, self._reader = process, writer, reader
            self._write_fd = writer.fileno()
            os.set_blocking(self._write_fd, False)
        self._receiver = threading.Thread(target=self._receive_loop, args=(reader,), name="haptics-receive",
                                          daemon=True)
        self._receiver.start()

    def _child_died(self) -> None:
        """The output process ended without being closed: report its devices lost, start another with backoff."""
        if self._shutting:
            return
        code = self._process.exitcode if self._process is not None else None
        with self._lock:
            self._state = {name: [0.0] * len(levels) for name, levels in self._state.items()}
            self._stats = {**self._stats, "lost": [d.name for d in self.devices]}
            if self._writer is not None:
                self._writer.close()
            self._write_fd = None
        self.restarts += 1
        log.warning("haptics: the output process ended (exit code %s); starting another in %.1f s", code,
                    self._backoff_s)
        timer = threading.Timer(self._backoff_s, self._restart)
        timer.daemon = True
        timer.start()
        self._backoff_s = min(BACKOFF_MAX_S, self._backoff_s * 2)

    def _restart(self) -> None:
        if not self._shutting:
            self._spawn()

    def _post(self, kind: str, payload: Any, must: bool = False) -> bool:
        """One message into the pipe, whole or not at all (never blocks unless ``must``)."""
        data = pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)
        frame = struct.pack("!i", len(data)) + data
        with self._lock:
            fd = self._write_fd
            if fd is None:
                return False
            deadline = time.monotonic() + (2.0 if must else 0.0)
            while True:
                try:
                    written = os.write(fd, frame)
                except BlockingIOError:
                    written = 0
                except OSError:
                    return False
                if written == len(frame):
                    return True
                if written:                              # only when the frame is above PIPE_BUF: finish it
                    frame = frame[written:]
                    select.select([], [fd], [], 0.1)
                    continue
                if time.monotonic() >= deadline:
                    self._dropped += 1
                    return False
                select.select([], [fd], [], 0.01)

    def _receive_loop(self, reader: Connection) -> None:
        while True:
            try:
                message = reader.recv()
            except (EOFError, OSError):
                self._ready.set()
                self._child_died()
                return
            with self._lock:
                if "state" in message:
                    self._state = message["state"]
                if "stats" in message:
                    self._stats = message["stats"]
            if "ready" in message:
                self._ready.set()
                self._backoff_s = BACKOFF_START_S
            listener = self.on_command
            if listener is not None:
                for row in message.get("sent", []):
                    try:
                        listener(*row)
                    except Exception as exc:
                        log.warning("haptics: on_command failed (%s)", exc)
            if message.get("closed"):
                self._finished.set()
                return

    def submit(self, commands: Sequence[TactorCommand]) -> None:
        rows = [(c.device, c.tactor, c.intensity, c.duration_ms, c.mode, c.start_s) for c in commands]
        for k in range(0, len(rows), CHUNK):
            if not self._post("submit", rows[k:k + CHUNK]):
                self._dropped += len(rows[k + CHUNK:])
                return

    def all_off(self, reason: str) -> None:
        self._post("all_off", reason, must=True)

    def heartbeat(self, now_s: float | None = None) -> None:
        self._post("heartbeat", now_s)

    def state(self) -> dict[str, list[float]]:
        with self._lock:
            return {k: list(v) for k, v in self._state.items()}

    def step(self, now_s: float | None = None) -> float:
        raise NotImplementedError("a ProcessOutput runs its own thread in the child; step the in-process output")

    def stats(self) -> dict[str, Any]:
        with self._lock:
            out = dict(self._stats)
        out["dropped"] = out.get("dropped", 0) + self._dropped
        out["process"] = {"pid": self._process.pid if self._process else None,
                          "alive": bool(self._process and self._process.is_alive()), "restarts": self.restarts}
        return out

    def close(self) -> None:
        if self._process is None or self._shutting:
            return
        self._shutting = True
        self._post("close", None, must=True)
        self._finished.wait(10.0)
        self._process.join(timeout=10.0)
        if self._process.is_alive():
            self._process.kill()
        with self._lock:
            if self._writer is not None:
                self._writer.close()
            self._write_fd = None
            self._state = {name: [0.0] * len(levels) for name, levels in self._state.items()}
        if self._reader is not None:
            self._reader.close()
