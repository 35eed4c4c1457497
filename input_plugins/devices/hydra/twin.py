"""A Razer Hydra's twin on a twin HID bus: the data interface (0) and the control interface (1).

Like the device, it stays silent until the motion-mode feature report arrives on the control interface, then
(when ``scripted``) reports at 60 Hz: the left controller still at (-0.2, 0.3, 0.0) m, the right one circling
0.1 m around (0.2, 0.3, 0.0) m once every 4 s with its stick pushed half forward. The gamepad-mode report stops it.
Unscripted, a test queues reports itself: ``twin.data.reports.append(hydra_report(...))``.

>>> twin = HydraTwin(scripted=True)
>>> twin.data.read(64), twin.control.send_feature_report(feature_report(True)), len(twin.data.read(64))
([], 91, 52)
"""
from __future__ import annotations

import math
import time

from input_plugins.devices.hid_twin import TwinHidBus, TwinHidDevice
from input_plugins.devices.hydra.codec import PRODUCT_ID, VENDOR_ID, feature_report, hydra_block, hydra_report

REPORT_HZ = 60.0
CIRCLE_S = 4.0


class _Control(TwinHidDevice):
    def __init__(self, owner: HydraTwin) -> None:
        super().__init__()
        self.owner = owner

    def feature(self, data: bytes) -> None:
        if data == feature_report(True):
            self.owner.motion_mode = True
        elif data == feature_report(False):
            self.owner.motion_mode = False


class _Data(TwinHidDevice):
    def __init__(self, owner: HydraTwin) -> None:
        super().__init__()
        self.owner = owner
        self._next_s = 0.0

    def pending(self) -> list[bytes]:
        owner, now_s = self.owner, time.monotonic()
        if not (owner.scripted and owner.motion_mode) or now_s < self._next_s:
            return []
        self._next_s = max(self._next_s + 1.0 / REPORT_HZ, now_s - 1.0)
        return [owner.scripted_report(now_s - owner.started_s)]


class HydraTwin:
    """Both interfaces of one Hydra; ``bus()`` puts them on a twin HID bus as hidapi lists them."""

    def __init__(self, scripted: bool = False) -> None:
        self.scripted, self.motion_mode = scripted, False
        self.started_s = time.monotonic()
        self.sequence = 0
        self.data: TwinHidDevice = _Data(self)
        self.control: TwinHidDevice = _Control(self)

    def scripted_report(self, t_s: float) -> bytes:
        angle = 2 * math.pi * t_s / CIRCLE_S
        right = (200 + int(100 * math.cos(angle)), 300 + int(100 * math.sin(angle)), 0)
        self.sequence = (self.sequence + 1) & 0xFF
        return hydra_report(left=hydra_block((-200, 300, 0)), right=hydra_block(right, stick=(0, 16384)),
                            sequence=self.sequence)

    def bus(self) -> TwinHidBus:
        record = {"vendor_id": VENDOR_ID, "product_id": PRODUCT_ID}
        return TwinHidBus([({**record, "path": b"twin:hydra:0", "interface_number": 0}, self.data),
                           ({**record, "path": b"twin:hydra:1", "interface_number": 1}, self.control)])
