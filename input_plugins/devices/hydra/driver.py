"""Razer Hydra (Sixense): both controllers' position, orientation, buttons, trigger and stick over HID.

The reports are in `input_plugins.devices.hydra.codec`. Interface 0 is data and 1 control, swapped on some
systems: if reports arrive on "control", the handles are swapped. Motion mode is asked for with the feature
report when no report arrives within 1 s, again every 5 s; gamepad mode is restored at exit. The magnetic
"hemisphere flip" correction that VRPN and Monado apply is not done here yet: keep the controllers in front of
the base.

Rig snippet::

    - type: hydra        # pointer.pose follows the right controller; its stick drives pointer.velocity

``twin: true`` reads the Hydra's twin on a twin HID bus instead (rigs/hydra_twin.yaml).
"""
from __future__ import annotations

from typing import Any

from input_plugins.devices import hid as hidio
from input_plugins.devices.hydra.codec import (
    FEATURE_BYTES,
    PRODUCT_ID,
    REPORT_BYTES,
    VENDOR_ID,
    Controller,
    feature_report,
    parse_hydra_report,
)
from input_plugins.devices.hydra.twin import HydraTwin
from input_plugins.node import NodeError, Param, Source
from input_plugins.sample import Sample

WAIT_FOR_REPORTS_S = 1.0
RETRY_MOTION_MODE_S = 5.0


class HydraSource(Source):
    type_name = "hydra"
    description = "Razer Hydra: both controllers (hydra.*, pointer.* from the right one)"
    params = {"twin": Param(bool, False, "read the Hydra's twin (scripted controllers) instead of the device")}
    data: Any = None
    control: Any = None

    @classmethod
    def probe(cls) -> str:
        return hidio.probe((VENDOR_ID,), (PRODUCT_ID,))

    def open(self) -> None:
        bus = HydraTwin(scripted=True).bus() if self.config["twin"] else None
        try:
            devices = hidio.find_devices((VENDOR_ID,), (PRODUCT_ID,), hid=bus)
        except ImportError as exc:
            raise NodeError(f"hydra: {exc}") from exc
        by_interface = {d.get("interface_number", i): d for i, d in enumerate(devices)}
        if 0 not in by_interface or 1 not in by_interface:
            raise NodeError("hydra: no Razer Hydra on USB (1532:0300 with interfaces 0 and 1)")
        self.data = hidio.open_path(by_interface[0]["path"], hid=bus)
        self.control = hidio.open_path(by_interface[1]["path"], hid=bus)
        self._opened_s: float | None = None
        self._mode_sent_s: float | None = None
        self._last_report_s: float | None = None
        self.sequence: int | None = None

    def _read(self, device: Any) -> list[bytes]:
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
            self.control.get_feature_report(0, FEATURE_BYTES)      # the device wants the read-back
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
        control = self.control
        if control is not None:
            try:
                control.send_feature_report(feature_report(motion=False))
            except Exception:       # unplugged already: there is no mode left to restore
                pass
        for name in ("data", "control"):
            device = getattr(self, name)
            if device is not None:
                try:
                    device.close()
                finally:
                    setattr(self, name, None)
