"""3Dconnexion SpaceNavigator: through spacenavd's socket, or raw HID. Drives ``pointer.*``.

The wire formats are in `input_plugins.devices.spacenav.codec`. The v1 spacenavd handshake (device queries, raw
axes) is not used: v0 motion and buttons are all the game needs, and every daemon version speaks it.

Rig snippets::

    - type: spacenav              # via spacenavd
    - type: spacenav_hid          # straight from the USB device

With ``twin: true`` the driver starts the device's twin (a spacenavd on a private socket, or a SpaceNavigator on
a twin HID bus) playing a scripted hand, and reads it exactly as the device (rigs/spacenav_twin.yaml).
"""
from __future__ import annotations

import os
import socket
from typing import Any

from input_plugins.devices import hid as hidio
from input_plugins.devices.spacenav.codec import (
    HID_PRODUCTS_046D,
    HID_VENDORS,
    SpaceNavState,
    parse_spacenav_hid,
    parse_spnav,
)
from input_plugins.devices.spacenav.twin import SpacenavdTwin, hid_bus
from input_plugins.node import NodeError, Param, Source
from input_plugins.plugins.pointer import PoseIntegrator, pointer_samples

DEFAULT_SOCKET = "/var/run/spnav.sock"


class _PointerSource(Source):
    params = {"speed_m_s": Param(float, 0.5, "pointer.pose speed at a full push"),
              "turn_dps": Param(float, 90.0, "pointer.pose turn rate at a full twist"),
              "twin": Param(bool, False, "read the device's twin (a scripted hand) instead of the device")}

    def _start(self) -> None:
        self.state = SpaceNavState()
        self.integrator = PoseIntegrator(self.config["speed_m_s"], self.config["turn_dps"])
        self._last_s: float | None = None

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
    sock: socket.socket | None = None
    twin: SpacenavdTwin | None = None

    @classmethod
    def socket_path(cls, configured: str = "") -> str:
        return configured or os.environ.get("SPNAV_SOCKET") or DEFAULT_SOCKET

    @classmethod
    def probe(cls) -> str:
        path = cls.socket_path()
        return f"usable (spacenavd at {path})" if os.path.exists(path) else f"device not found (no spacenavd at {path})"

    def open(self) -> None:
        self._start()
        if self.config["twin"]:
            self.twin = SpacenavdTwin(scripted=True)
        path = self.twin.path if self.twin is not None else self.socket_path(self.config["socket"])
        sock = self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(path)
        except OSError as exc:
            sock.close()
            self.sock = None
            raise NodeError(f"spacenav: cannot reach spacenavd at {path} ({exc.strerror or exc})") from exc
        sock.setblocking(False)
        self._buffer = b""

    def poll(self, now_s: float) -> None:
        if self.sock is None:
            raise ConnectionError("spacenav: the socket is closed")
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
                if event[0] == "motion" and isinstance(event[1], tuple):
                    self.state.axes = list(event[1])
                elif event[0] == "press" and isinstance(event[1], int):
                    self.state.buttons |= 1 << event[1]
                elif isinstance(event[1], int):
                    self.state.buttons &= ~(1 << event[1])
                changed = True
        if changed or self._last_s is not None:
            self._publish(now_s)

    def close(self) -> None:
        sock, self.sock = self.sock, None
        twin, self.twin = self.twin, None
        if sock is not None:
            sock.close()
        if twin is not None:
            twin.close()


class SpaceNavHidSource(_PointerSource):
    type_name = "spacenav_hid"
    description = "3Dconnexion SpaceNavigator as raw HID through hidapi (pointer.*)"
    device: Any = None

    @classmethod
    def probe(cls) -> str:
        return hidio.probe(HID_VENDORS)

    def open(self) -> None:
        self._start()
        bus = hid_bus() if self.config["twin"] else None
        try:
            devices = hidio.find_devices(HID_VENDORS, hid=bus)
        except ImportError as exc:
            raise NodeError(f"spacenav_hid: {exc}") from exc
        devices = [d for d in devices if d["vendor_id"] != 0x046D or d["product_id"] in HID_PRODUCTS_046D]
        if not devices:
            raise NodeError("spacenav_hid: no SpaceNavigator on USB (046D:C626 or a 256F device)")
        self.device = hidio.open_path(devices[0]["path"], hid=bus)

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
        device, self.device = self.device, None
        if device is not None:
            device.close()
