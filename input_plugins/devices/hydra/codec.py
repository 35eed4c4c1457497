"""Razer Hydra's HID reports, both ways: the 52-byte input report and the 91-byte mode feature report.

VID 1532 PID 0300, interface 0 data and 1 control (swapped on some systems). The device streams only in motion
mode, set by a 91-byte feature report on the control interface. A 52-byte input report holds a sequence counter
at byte 7 and one 22-byte block per controller at offsets 8 (left) and 30 (right):

====  ===========  =================================================
 rel  type         field
====  ===========  =================================================
 0    3 x int16    position x y z, mm
 6    4 x int16    quaternion w x y z, /32768
 14   u8           buttons: 1 bumper, 2 "3", 4 "1", 8 "2", 16 "4", 32 start, 64 stick
 15   2 x int16    joystick x y, /32768
 19   u8           trigger, /255
====  ===========  =================================================

The Hydra's own axes (x right, y forward, z up, as Monado's mapping implies) are ours. Its report rate is not
documented.

>>> parse_hydra_report(hydra_report(right=hydra_block((100, 200, 300)), sequence=9))[1]["right"].position_m
(0.1, 0.2, 0.3)
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

VENDOR_ID, PRODUCT_ID = 0x1532, 0x0300
REPORT_BYTES = 52
FEATURE_BYTES = 91
BLOCK_OFFSETS = {"left": 8, "right": 30}
_BLOCK = struct.Struct("<3h x 4h B 2h x B")      # pos, (pad), quat, buttons, stick, (pad), trigger
BUTTONS = {"bumper": 0x01, "3": 0x02, "1": 0x04, "2": 0x08, "4": 0x10, "start": 0x20, "stick": 0x40}


def feature_report(motion: bool) -> bytes:
    """The 91-byte mode report (report ID 0 first): motion mode, or back to gamepad mode."""
    report = bytearray(FEATURE_BYTES)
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
        w, x, y, z = (float(q) for q in quaternion / norm)
        controllers[side] = Controller((px / 1000.0, py / 1000.0, pz / 1000.0), (w, x, y, z), buttons & 0x7F,
                                       (sx / 32768.0, sy / 32768.0), trigger / 255.0)
    return data[7], controllers


def hydra_block(pos_mm: tuple[int, int, int] = (0, 0, 0), quat: tuple[int, int, int, int] = (32767, 0, 0, 0),
                buttons: int = 0, stick: tuple[int, int] = (0, 0), trigger: int = 0) -> bytes:
    """One controller's 22 bytes (position in mm, the quaternion w x y z and the stick in 1/32768)."""
    return _BLOCK.pack(*pos_mm, *quat, buttons, *stick, trigger)


def hydra_report(left: bytes | None = None, right: bytes | None = None, sequence: int = 5) -> bytes:
    """A 52-byte input report of two controller blocks (still controllers at the origin by default)."""
    data = bytearray(REPORT_BYTES)
    data[7] = sequence & 0xFF
    data[8:8 + _BLOCK.size] = left or hydra_block()
    data[30:30 + _BLOCK.size] = right or hydra_block()
    return bytes(data)
