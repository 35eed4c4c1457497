"""Razer Hydra (Sixense): both controllers' position, orientation, buttons, trigger and stick over HID.

Facts from ``../shared/reference/DEVICES.md`` section 3: VID 1532 PID 0300, interface 0 data and 1
control (swapped on some systems: if reports arrive on "control", the handles are swapped). The device
streams only in motion mode, set by a 91-byte feature report on the control interface when no report
arrives within 1 s, retried every 5 s; gamepad mode is restored at exit. A 52-byte input report holds
a sequence counter at byte 7 and one 22-byte block per controller at offsets 8 and 30:

====  ===========  =================================================
 rel  type         field
====  ===========  =================================================
 0    3 x int16    position x y z, mm
 6    4 x int16    quaternion w x y z, /32768
 14   u8           buttons: 1 bumper, 2 "3", 4 "1", 8 "2", 16 "4", 32 start, 64 stick
 15   2 x int16    joystick x y, /32768
 19   u8           trigger, /255
====  ===========  =================================================

The Hydra's own axes (x right, y forward, z up, as Monado's mapping implies) are ours. Its report rate
is not documented; the magnetic "hemisphere flip" correction that VRPN and Monado apply is not done
here yet: keep the controllers in front of the base.

Rig snippet::

    - type: hydra        # pointer.pose follows the right controller; its stick drives pointer.velocity
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from input_plugins.node import NodeError, Source
from input_plugins.plugins import hidio
from input_plugins.sample import Sample

VENDOR_ID, PRODUCT_ID = 0x1532, 0x0300
REPORT_BYTES = 52
BLOCK_OFFSETS = {"left": 8, "right": 30}
_BLOCK = struct.Struct("<3h x 4h B 2h x B")      # pos, (pad), quat, buttons, stick, (pad), trigger
WAIT_FOR_REPORTS_S = 1.0
RETRY_MOTION_MODE_S = 5.0
BUTTONS = {"bumper": 0x01, "3": 0x02, "1": 0x04, "2": 0x08, "4": 0x10, "start": 0x20, "stick": 0x40}


def feature_report(motion: bool) -> bytes:
    """The 91-byte mode report (report ID 0 first): motion mode, or back to gamepad mode."""
    report = bytearray(91)
    report[6], report[8] = 0x01, 0x04
    report[9], report[89] = (0x03, 0x06) if motion else (0x00, 0x05)
    return bytes(report)


@dataclass(frozen=True)
class Controller:
    position_m: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float]
    buttons: int
    stick: tuple[float, float]
    trigger: float

    def hpr_deg(self) -> tuple[float, float, float]:
        w, x, y, z = self.quaternion_wxyz
        heading, pitch, roll = Rotation.from_quat([x, y, z, w]).as_euler("ZXY", degrees=True)
        return float(heading), float(pitch), float(roll)

    def pose(self) -> tuple[float, ...]:
        return tuple(round(v, 6) for v in (*self.position_m, *self.hpr_deg()))


def parse_hydra_report(report: bytes | list[int]) -> tuple[int, dict[str, Controller]] | None:
    """(sequence, {"left": ..., "right": ...}) from one input report, or None if it is not a valid one."""
    data = bytes(report)
    if len(data) == REPORT_BYTES + 1 and data[0] == 0:     # some stacks keep the report ID 0 in front
        data = data[1:]
    if len(data) != REPORT_BYTES:
        return None
    controllers = {}
    for side, offset in BLOCK_OFFSETS.items():
        px, py, pz, qw, qx, qy, qz, buttons, sx, sy, trigger = _BLOCK.unpack_from(data, offset)
        quaternion = np.array([qw, qx, qy, qz]) / 32768.0
        norm = float(np.linalg.norm(quaternion))
        if not 0.8 < norm < 1.2:        # not a rotation: garbage, or a controller not yet tracked
            return None
        controllers[side] = Controller((px / 1000.0, py / 1000.0, pz / 1000.0),
                                       tuple(float(q) for q in quaternion / norm), buttons & 0x7F,
                                       (sx / 32768.0, sy / 32768.0), trigger / 255.0)
    return data[7], controllers


class HydraSource(Source):
    type_name = "hydra"
    description = "Razer Hydra: both controllers (hydra.*, pointer.* from the right one)"

    @classmethod
    def probe(cls) -> str:
        return hidio.probe((VENDOR_ID,), (PRODUCT_ID,))

    def open(self) -> None:
        try:
            devices = hidio.find_devices((VENDOR_ID,), (PRODUCT_ID,))
        except ImportError as exc:
            raise NodeError(f"hydra: {exc}") from exc
        by_interface = {d.get("interface_number", i): d for i, d in enumerate(devices)}
        if 0 not in by_interface or 1 not in by_interface:
            raise NodeError("hydra: no Razer Hydra on USB (1532:0300 with interfaces 0 and 1)")
        self.data = hidio.open_path(by_interface[0]["path"])
        self.control = hidio.open_path(by_interface[1]["path"])
        self._opened_s = self._mode_sent_s = None
        self._last_report_s = None
        self.sequence = None

    def _read(self, device) -> list[bytes]:
        reports = []
        for _ in range(32):
            report = device.read(64)
            if not report:
                break
            reports.append(bytes(report))
        return reports

    def poll(self, now_s: float) -> None:
        if self._opened_s is None:
            self._opened_s = now_s
        reports = self._read(self.data)
        if not reports:
            swapped = self._read(self.control)
            if swapped and any(len(r) >= REPORT_BYTES for r in swapped):
                self.data, self.control = self.control, self.data   # the interface numbers lied
                reports = swapped
        for report in reports:
            parsed = parse_hydra_report(report)
            if parsed is None:
                self.dropped += 1
                continue
            self._last_report_s = now_s
            self.sequence, controllers = parsed
            self._emit(now_s, controllers)
        quiet_since = self._last_report_s if self._last_report_s is not None else self._opened_s
        if now_s - quiet_since >= WAIT_FOR_REPORTS_S and (
                self._mode_sent_s is None or now_s - self._mode_sent_s >= RETRY_MOTION_MODE_S):
            self.control.send_feature_report(feature_report(motion=True))
            self.control.get_feature_report(0, 91)      # the device wants the read-back
            self._mode_sent_s = now_s

    def _emit(self, now_s: float, controllers: dict[str, Controller]) -> None:
        for side, controller in controllers.items():
            self.emit(Sample(now_s, f"hydra.{side}.pose", controller.pose(), "m, deg"))
            self.emit(Sample(now_s, f"hydra.{side}.buttons", controller.buttons))
            self.emit(Sample(now_s, f"hydra.{side}.trigger", controller.trigger))
            self.emit(Sample(now_s, f"hydra.{side}.stick", controller.stick))
        right = controllers["right"]
        self.emit(Sample(now_s, "pointer.pose", right.pose(), "m, deg"))
        self.emit(Sample(now_s, "pointer.buttons", right.buttons))
        # The right stick steers like a desktop 6-DOF device: push forward to go, sideways to turn.
        self.emit(Sample(now_s, "pointer.velocity", (0.0, right.stick[1], 0.0, -right.stick[0], 0.0, 0.0)))

    def close(self) -> None:
        control = getattr(self, "control", None)
        if control is not None:
            try:
                control.send_feature_report(feature_report(motion=False))
            except Exception:
                pass
        for name in ("data", "control"):
            device = getattr(self, name, None)
            if device is not None:
                try:
                    device.close()
                finally:
                    setattr(self, name, None)
