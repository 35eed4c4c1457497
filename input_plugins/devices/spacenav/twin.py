"""A SpaceNavigator's twins: a spacenavd on a private unix socket, and the device itself on a twin HID bus.

Both play the same 8-second hand on the cap when ``scripted`` (a push forward, a rest, a twist to the left, a
rest, button 0 tapped), as a spacenavd sends it (motion events at 60 Hz) or as the USB device reports it (reports
1, 2 and 3). Unscripted, a test sends what it wants: ``twin.send(spnav_motion(...))``.

>>> script(1.0), script(4.0), script(6.2)
(((0, 200, 0, 0, 0, 0), 0), ((0, 0, 0, 150, 0, 0), 0), ((0, 0, 0, 0, 0, 0), 1))
"""
from __future__ import annotations

import socket
import tempfile
import threading
import time
from pathlib import Path

from input_plugins.devices.hid_twin import TwinHidBus, TwinHidDevice
from input_plugins.devices.spacenav.codec import hid_reports, spnav_button, spnav_motion

SCRIPT_S = 8.0
EVENT_HZ = 60.0
ACCEPT_WAIT_S = 3.0
Axes = tuple[int, int, int, int, int, int]


def script(t_s: float) -> tuple[Axes, int]:
    """The scripted hand at ``t_s``: (axes in our axes and device units, buttons)."""
    t = t_s % SCRIPT_S
    axes: Axes = (0, 0, 0, 0, 0, 0)
    if t < 2.0:
        axes = (0, 200, 0, 0, 0, 0)            # a push away from the user: forward
    elif 3.0 <= t < 5.0:
        axes = (0, 0, 0, 150, 0, 0)            # a twist: heading to the left
    return axes, (1 if 6.0 <= t < 6.5 else 0)


class SpacenavdTwin:
    """A unix socket server speaking spacenavd's v0 events, in a directory of its own (``path``)."""

    def __init__(self, path: str | Path | None = None, scripted: bool = False) -> None:
        self._own_dir = None if path is not None else tempfile.mkdtemp(prefix="spnav-twin-")
        self.path = str(path) if path is not None else str(Path(self._own_dir or ".") / "spnav.sock")
        self.scripted = scripted
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.server.bind(self.path)
        self.server.listen(1)
        self.server.settimeout(0.1)
        self.conn: socket.socket | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="twin-spacenavd", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while self.conn is None and not self._stop.is_set():
            try:
                self.conn, _ = self.server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
        started_s, buttons = time.monotonic(), 0
        while self.scripted and not self._stop.wait(1.0 / EVENT_HZ):
            axes, pressed = script(time.monotonic() - started_s)
            data = spnav_motion(axes, int(1000 / EVENT_HZ))
            if pressed != buttons:
                data += spnav_button(0, bool(pressed))
                buttons = pressed
            try:
                self._sendall(data)
            except OSError:
                return

    def _sendall(self, data: bytes) -> None:
        if self.conn is None:
            raise OSError("no client")
        self.conn.sendall(data)

    def send(self, data: bytes) -> None:
        """Send ``data`` to the client, waiting for it to connect (a stall guard of 3 s)."""
        deadline = time.monotonic() + ACCEPT_WAIT_S
        while self.conn is None and time.monotonic() < deadline:
            time.sleep(0.01)
        self._sendall(data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self.conn is not None:
            self.conn.close()
        self.server.close()
        if self._own_dir is not None:
            Path(self.path).unlink(missing_ok=True)
            Path(self._own_dir).rmdir()


class SpaceNavHidTwin(TwinHidDevice):
    """A SpaceNavigator (046D:C626) on USB: queued reports, then, if ``scripted``, the script at 60 Hz."""

    def __init__(self, reports: list[bytes] | None = None, fail_after: int | None = None,
                 scripted: bool = False) -> None:
        super().__init__(reports, fail_after)
        self.scripted = scripted
        self._started_s = time.monotonic()
        self._next_s = self._started_s

    def pending(self) -> list[bytes]:
        now_s = time.monotonic()
        if not self.scripted or now_s < self._next_s:
            return []
        self._next_s = max(self._next_s + 1.0 / EVENT_HZ, now_s - 1.0)
        axes, buttons = script(now_s - self._started_s)
        return hid_reports(axes, buttons)


HID_RECORD = {"vendor_id": 0x046D, "product_id": 0xC626, "path": b"twin:spacenav", "interface_number": 0}


def hid_bus(device: TwinHidDevice | None = None) -> TwinHidBus:
    """A HID bus holding one SpaceNavigator (scripted unless ``device`` is given)."""
    return TwinHidBus([(dict(HID_RECORD), device or SpaceNavHidTwin(scripted=True))])
