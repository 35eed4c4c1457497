"""3Dconnexion SpaceNavigator: through spacenavd's socket, or raw HID. Drives ``pointer.*``.

Facts from ``../shared/reference/DEVICES.md`` section 4:

- spacenavd (protocol v0): an AF_UNIX stream socket (``$SPNAV_SOCKET`` or ``/var/run/spnav.sock``)
  delivering events of 8 native-order int32: type 0 motion (x y z rx ry rz, then ms since the last
  motion), 1 button press, 2 release (button number). Axes: x right, y up, z towards the user.
- Raw HID (046D:C626, newer devices VID 256F): report 1 = int16 LE x y z at bytes 1-6 (newer devices:
  all six axes at bytes 1-12), report 2 = rx ry rz, report 3 = buttons at byte 1. Range about +-350;
  y and z (and pitch, roll) point the other way from ours.

The v1 spacenavd handshake (device queries, raw axes) is not used: v0 motion and buttons are all the
game needs, and every daemon version speaks it.

Rig snippets::

    - type: spacenav              # via spacenavd
    - type: spacenav_hid          # straight from the USB device
"""
from __future__ import annotations

import os
import socket
import struct

from input_plugins.node import NodeError, Param, Source
from input_plugins.plugins import hidio
from input_plugins.plugins.pointer import PoseIntegrator, pointer_samples

SPNAV_EVENT = struct.Struct("=8i")
DEFAULT_SOCKET = "/var/run/spnav.sock"
FULL_SCALE = 350.0          # device units for a full push or twist
MAX_PLAUSIBLE = 100_000     # beyond this an int32 is garbage, not a motion
HID_VENDORS = (0x046D, 0x256F)
HID_PRODUCTS_046D = (0xC626, 0xC627, 0xC628, 0xC62B)


def parse_spnav(buffer: bytes) -> tuple[list[tuple], bytes, int]:
    """Split spacenavd bytes into events; return (events, leftover bytes, dropped count).

    Events: ("motion", (x, y, z, rx, ry, rz) in our axes and device units, period_ms),
    ("press", button) and ("release", button).
    """
    events, dropped = [], 0
    whole = len(buffer) - len(buffer) % SPNAV_EVENT.size
    for offset in range(0, whole, SPNAV_EVENT.size):
        kind, a, b, c, d, e, f, g = SPNAV_EVENT.unpack_from(buffer, offset)
        if kind == 0 and all(abs(v) <= MAX_PLAUSIBLE for v in (a, b, c, d, e, f)) and 0 <= g <= 60_000:
            # spacenavd: x right, y up, z towards the user; rx, ry, rz about those axes.
            # Ours: (x, y forward, z up, heading about up, pitch about right, roll about forward).
            events.append(("motion", (a, -c, b, e, d, -f), g))
        elif kind in (1, 2) and 0 <= a < 64:
            events.append(("press" if kind == 1 else "release", a))
        else:
            dropped += 1
    return events, bytes(buffer[whole:]), dropped


class SpaceNavState:
    """Latest axes and buttons, updated by either transport."""

    def __init__(self) -> None:
        self.axes = [0.0] * 6
        self.buttons = 0

    def velocity(self) -> tuple[float, ...]:
        return tuple(max(-1.0, min(1.0, v / FULL_SCALE)) for v in self.axes)


def _hid_rotation(rx: int, ry: int, rz: int) -> list[float]:
    # HID rotations: pitch about x, roll about y (towards the user), yaw about z (down) -> (heading, pitch, roll).
    return [rz, -rx, -ry]


def parse_spacenav_hid(report: bytes | list[int], state: SpaceNavState) -> bool:
    """Apply one HID input report to ``state``; False (and nothing changed) if it is not a valid one."""
    data = bytes(report)
    if len(data) < 2:
        return False
    report_id = data[0]
    if report_id in (1, 2) and len(data) >= 7:
        a, b, c = struct.unpack_from("<3h", data, 1)
        if report_id == 2:
            state.axes[3:6] = _hid_rotation(a, b, c)
            return True
        state.axes[0:3] = [a, -b, -c]          # HID: y towards the user, z down
        if len(data) >= 13:                     # newer devices send all six axes in report 1
            state.axes[3:6] = _hid_rotation(*struct.unpack_from("<3h", data, 7))
        return True
    if report_id == 3:
        state.buttons = data[1]
        return True
    return False


class _PointerSource(Source):
    params = {"speed_m_s": Param(float, 0.5, "pointer.pose speed at a full push"),
              "turn_dps": Param(float, 90.0, "pointer.pose turn rate at a full twist")}

    def _start(self) -> None:
        self.state = SpaceNavState()
        self.integrator = PoseIntegrator(self.config["speed_m_s"], self.config["turn_dps"])
        self._last_s = None

    def _publish(self, now_s: float) -> None:
        dt_s = 0.0 if self._last_s is None else min(0.1, now_s - self._last_s)
        self._last_s = now_s
        velocity = self.state.velocity()
        for sample in pointer_samples(now_s, velocity, self.integrator.step(velocity, dt_s), self.state.buttons):
            self.emit(sample)


class SpaceNavSocketSource(_PointerSource):
    type_name = "spacenav"
    description = "3Dconnexion SpaceNavigator through spacenavd's socket (pointer.*)"
    params = {**_PointerSource.params,
              "socket": Param(str, "", "the spacenavd socket (default $SPNAV_SOCKET or /var/run/spnav.sock)")}

    @classmethod
    def socket_path(cls, configured: str = "") -> str:
        return configured or os.environ.get("SPNAV_SOCKET") or DEFAULT_SOCKET

    @classmethod
    def probe(cls) -> str:
        path = cls.socket_path()
        return f"usable (spacenavd at {path})" if os.path.exists(path) else f"device not found (no spacenavd at {path})"

    def open(self) -> None:
        self._start()
        path = self.socket_path(self.config["socket"])
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.sock.connect(path)
        except OSError as exc:
            self.sock.close()
            raise NodeError(f"spacenav: cannot reach spacenavd at {path} ({exc.strerror or exc})") from exc
        self.sock.setblocking(False)
        self._buffer = b""

    def poll(self, now_s: float) -> None:
        changed = False
        while True:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                break
            if not data:
                raise ConnectionResetError("spacenavd closed the connection")
            events, self._buffer, dropped = parse_spnav(self._buffer + data)
            self.dropped += dropped
            for event in events:
                if event[0] == "motion":
                    self.state.axes = list(event[1])
                elif event[0] == "press":
                    self.state.buttons |= 1 << event[1]
                else:
                    self.state.buttons &= ~(1 << event[1])
                changed = True
        if changed or self._last_s is not None:
            self._publish(now_s)

    def close(self) -> None:
        if getattr(self, "sock", None) is not None:
            self.sock.close()
            self.sock = None


class SpaceNavHidSource(_PointerSource):
    type_name = "spacenav_hid"
    description = "3Dconnexion SpaceNavigator as raw HID through hidapi (pointer.*)"

    @classmethod
    def probe(cls) -> str:
        return hidio.probe(HID_VENDORS)

    def open(self) -> None:
        self._start()
        try:
            devices = hidio.find_devices(HID_VENDORS)
        except ImportError as exc:
            raise NodeError(f"spacenav_hid: {exc}") from exc
        devices = [d for d in devices if d["vendor_id"] != 0x046D or d["product_id"] in HID_PRODUCTS_046D]
        if not devices:
            raise NodeError("spacenav_hid: no SpaceNavigator on USB (046D:C626 or a 256F device)")
        self.device = hidio.open_path(devices[0]["path"])

    def poll(self, now_s: float) -> None:
        changed, failure = False, None
        try:
            for _ in range(64):      # drain what is queued, but never spin forever on a chatty device
                report = self.device.read(64)
                if not report:
                    break
                if parse_spacenav_hid(report, self.state):
                    changed = True
                else:
                    self.dropped += 1
        except OSError as exc:       # unplugged: still hand on what arrived before, then report it
            failure = exc
        if changed or self._last_s is not None:
            self._publish(now_s)
        if failure is not None:
            raise failure

    def close(self) -> None:
        if getattr(self, "device", None) is not None:
            try:
                self.device.close()
            finally:
                self.device = None
