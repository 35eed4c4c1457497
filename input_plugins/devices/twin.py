"""What the twins share: a serial device's side of the bytes, served behind a pseudo-terminal.

A serial twin (`SerialTwin`) answers what the host writes and, while the device streams, makes ``rate_hz`` units
(blocks, frames) a second. In a test it is the driver's port itself: ``read`` hands out the answers, then
``units_per_read`` units per call, on whatever clock the test steps. In a rig, `PtyTwin` serves it behind a
pseudo-terminal paced by the wall clock, so the driver opens a real serial port (pyserial) and cannot tell:

>>> class Echo(SerialTwin):
...     def receive(self, data: bytes) -> None:
...         self.queue += data.upper()
>>> twin = Echo()
>>> twin.write(b"hello"), twin.read(3), twin.read(10)
(5, b'HEL', b'LO')
"""
from __future__ import annotations

import os
import select
import socket
import threading
import time
import tty

PTY_POLL_S = 0.002            # how often the twin looks for the host's bytes and for units due
MAX_BURST_S = 2.0             # a twin starved for longer skips the rest (as a device whose radio dropped out)
MAX_BACKLOG_BYTES = 1 << 18   # bytes the host has not read yet; beyond this they are lost (and counted)


class SerialTwin:
    """The device end of a serial line. Subclasses override `receive` (the host's bytes) and `stream`."""

    rate_hz: float = 0.0          # streaming units per second (0: the device only answers)
    units_per_read: int = 1       # in memory: units made by one ``read`` while streaming

    def __init__(self) -> None:
        self.queue = b""                  # answers not yet read by the host
        self.written: list[bytes] = []    # every write of the host, as it came

    # --- the host's view: a serial port ------------------------------------------------------------
    def write(self, data: bytes | bytearray) -> int:
        data = bytes(data)
        self.written.append(data)
        self.receive(data)
        return len(data)

    def read(self, size: int) -> bytes:
        if self.queue:
            out, self.queue = self.queue[:size], self.queue[size:]
            return out
        return self.stream(self.units_per_read) if self.streaming else b""

    def reset_input_buffer(self) -> None:
        self.queue = b""

    def send_break(self, duration: float = 0.25) -> None:
        """A break on the line; the twins need none to wake up."""

    def close(self) -> None:
        """The host closed the port; the device stays as it was."""

    # --- the device -----------------------------------------------------------------------------
    @property
    def streaming(self) -> bool:
        return False

    def receive(self, data: bytes) -> None:
        """The host wrote ``data``; queue the answers on ``self.queue``."""

    def stream(self, units: int) -> bytes:
        """The next ``units`` of the device's stream."""
        return b""

    def answers(self) -> bytes:
        out, self.queue = self.queue, b""
        return out


class PtyTwin:
    """Serves a `SerialTwin` behind a pseudo-terminal in a daemon thread; ``port`` is the path to open.

    ``with PtyTwin(TmsiTwin()) as twin: serial.serial_for_url(twin.port)`` — the bytes go through the kernel's
    tty layer (raw mode) exactly as from a USB-serial adapter or a Bluetooth rfcomm port."""

    def __init__(self, twin: SerialTwin) -> None:
        self.twin = twin
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self.lost_bytes = 0               # what the host did not read in time (a full tty buffer)
        self._backlog = b""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"twin-{type(twin).__name__}", daemon=True)
        self._thread.start()

    def __enter__(self) -> PtyTwin:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _serve(self) -> None:
        last_s = time.monotonic()
        while not self._stop.is_set():
            self._receive(PTY_POLL_S)
            now_s = time.monotonic()
            out = self.twin.answers()
            if self.twin.streaming and self.twin.rate_hz > 0:
                last_s = max(last_s, now_s - MAX_BURST_S)
                units = int((now_s - last_s) * self.twin.rate_hz)
                last_s += units / self.twin.rate_hz
                out += self.twin.stream(units) if units else b""
            else:
                last_s = now_s
            self._send(out)

    def _receive(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the host's bytes and hand what came to the twin; whether any was ready."""
        ready, _, _ = select.select([self._master], [], [], timeout_s)
        if ready:
            try:
                data = os.read(self._master, 4096)
            except (BlockingIOError, OSError):
                data = b""
            if data:
                self.twin.write(data)
        return bool(ready)

    def _send(self, data: bytes) -> None:
        """Write what the tty takes; keep the rest for the next turn, as the device's send buffer does."""
        self._backlog += data
        while self._backlog:
            try:
                sent = os.write(self._master, self._backlog)
            except (BlockingIOError, OSError):
                break
            self._backlog = self._backlog[sent:]
        if len(self._backlog) > MAX_BACKLOG_BYTES:
            self.lost_bytes += len(self._backlog)
            self._backlog = b""

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class LoopbackTwin:
    """A network twin on 127.0.0.1 (never another interface, never broadcast or multicast), served by ``serve``
    in a daemon thread until `close`. ``address`` is where the driver connects or sends."""

    def __init__(self, kind: socket.SocketKind = socket.SOCK_STREAM) -> None:
        self.sock = socket.socket(socket.AF_INET, kind)
        self.sock.bind(("127.0.0.1", 0))
        if kind == socket.SOCK_STREAM:
            self.sock.listen(1)
        self.sock.settimeout(0.1)
        self.address: tuple[str, int] = self.sock.getsockname()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"twin-{type(self).__name__}", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.address[1]

    def _run(self) -> None:
        try:
            self.serve()
        except OSError:           # the socket was closed under the twin: it is over
            pass

    def serve(self) -> None:
        """The device's side of the conversation; return when ``self.stopped()``."""

    def stopped(self, wait_s: float = 0.0) -> bool:
        return self._stop.wait(wait_s) if wait_s > 0 else self._stop.is_set()

    def accept(self) -> socket.socket | None:
        """The next client of a stream twin, or None once stopped."""
        while not self.stopped():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            conn.settimeout(0.1)
            return conn
        return None

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()
