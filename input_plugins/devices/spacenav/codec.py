"""3Dconnexion SpaceNavigator's two wire formats, both ways: spacenavd's socket events and the raw HID reports.

- spacenavd (protocol v0): an AF_UNIX stream socket (``$SPNAV_SOCKET`` or ``/var/run/spnav.sock``) delivering
  events of 8 native-order int32: type 0 motion (x y z rx ry rz, then ms since the last motion), 1 button press,
  2 release (button number). Axes: x right, y up, z towards the user.
- Raw HID (046D:C626, newer devices VID 256F): report 1 = int16 LE x y z at bytes 1-6 (newer devices: all six
  axes at bytes 1-12), report 2 = rx ry rz, report 3 = buttons at byte 1. Range about +-350; y and z (and pitch,
  roll) point the other way from ours.

Ours: (x right, y forward, z up, heading about up, pitch about right, roll about forward), in device units.

>>> parse_spnav(spnav_motion((10, 20, 30, 1, 2, 3), 16))[0]
[('motion', (10, 20, 30, 1, 2, 3), 16)]
>>> state = SpaceNavState()
>>> all(parse_spacenav_hid(r, state) for r in hid_reports((10, 20, 30, 1, 2, 3), 1)), state.axes, state.buttons
(True, [10, 20, 30, 1, 2, 3], 1)
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

SPNAV_EVENT = struct.Struct("=8i")
SPNAV_MOTION, SPNAV_PRESS, SPNAV_RELEASE = 0, 1, 2
FULL_SCALE = 350.0          # device units for a full push or twist
MAX_PLAUSIBLE = 100_000     # beyond this an int32 is garbage, not a motion
HID_VENDORS = (0x046D, 0x256F)
HID_PRODUCTS_046D = (0xC626, 0xC627, 0xC628, 0xC62B)

Motion = tuple[str, tuple[int, int, int, int, int, int], int]
Button = tuple[str, int]
Event = Motion | Button


def parse_spnav(buffer: bytes) -> tuple[list[Event], bytes, int]:
    """Split spacenavd bytes into events; return (events, leftover bytes, dropped count).

    Events: ("motion", (x, y, z, rx, ry, rz) in our axes and device units, period_ms),
    ("press", button) and ("release", button).
    """
    events: list[Event] = []
    dropped = 0
    whole = len(buffer) - len(buffer) % SPNAV_EVENT.size
    for offset in range(0, whole, SPNAV_EVENT.size):
        kind, a, b, c, d, e, f, g = SPNAV_EVENT.unpack_from(buffer, offset)
        if kind == SPNAV_MOTION and all(abs(v) <= MAX_PLAUSIBLE for v in (a, b, c, d, e, f)) and 0 <= g <= 60_000:
            # spacenavd: x right, y up, z towards the user; rx, ry, rz about those axes.
            events.append(("motion", (a, -c, b, e, d, -f), g))
        elif kind in (SPNAV_PRESS, SPNAV_RELEASE) and 0 <= a < 64:
            events.append(("press" if kind == SPNAV_PRESS else "release", a))
        else:
            dropped += 1
    return events, bytes(buffer[whole:]), dropped


def spnav_motion(axes: Sequence[int], period_ms: int = 16) -> bytes:
    """A motion event for ``axes`` in our axes (the inverse of `parse_spnav`)."""
    x, y, z, heading, pitch, roll = (int(v) for v in axes)
    return SPNAV_EVENT.pack(SPNAV_MOTION, x, z, -y, pitch, heading, -roll, period_ms)


def spnav_button(button: int, pressed: bool) -> bytes:
    return SPNAV_EVENT.pack(SPNAV_PRESS if pressed else SPNAV_RELEASE, button, 0, 0, 0, 0, 0, 0)


class SpaceNavState:
    """Latest axes and buttons, updated by either transport."""

    def __init__(self) -> None:
        self.axes: list[float] = [0.0] * 6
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


def hid_reports(axes: Sequence[int], buttons: int) -> list[bytes]:
    """The three reports of an older SpaceNavigator for ``axes`` in our axes (the inverse of the parser)."""
    x, y, z, heading, pitch, roll = (int(v) for v in axes)
    return [bytes([1]) + struct.pack("<3h", x, -y, -z), bytes([2]) + struct.pack("<3h", -pitch, -roll, heading),
            bytes([3, buttons & 0xFF])]
