"""A HID bus of the twins' own, standing in for hidapi's ``hid`` module: ``enumerate()`` lists the twin devices,
``device()`` gives a handle that ``open_path`` binds to one of them.

A `TwinHidDevice` hands out its queued input reports (``reports``) and records the feature reports it is sent;
subclasses make reports of their own (`pending`). ``fail_after`` reads, it raises OSError as an unplugged device.

>>> device = TwinHidDevice([b"\\x01\\x02"])
>>> bus = TwinHidBus([({"vendor_id": 1, "product_id": 2, "path": b"p"}, device)])
>>> handle = bus.device(); handle.open_path(b"p"); handle.set_nonblocking(1)
>>> handle.read(64), handle.read(64)
([1, 2], [])
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any


class TwinHidDevice:
    def __init__(self, reports: list[bytes] | None = None, fail_after: int | None = None) -> None:
        self.reports = [bytes(r) for r in reports or []]
        self.fail_after = fail_after
        self.reads = 0
        self.features: list[bytes] = []
        self.path = b""
        self.closed = False

    # --- what hidapi's device offers ---------------------------------------------------------------
    def open_path(self, path: bytes) -> None:
        self.path, self.closed = path, False

    def set_nonblocking(self, flag: int) -> None:
        """Twin reads never block."""

    def read(self, size: int) -> list[int]:
        self.reads += 1
        if self.fail_after is not None and self.reads > self.fail_after:
            raise OSError("read error (device unplugged)")
        if not self.reports:
            self.reports.extend(self.pending())
        return list(self.reports.pop(0)[:size]) if self.reports else []

    def send_feature_report(self, data: bytes | list[int]) -> int:
        self.features.append(bytes(data))
        self.feature(bytes(data))
        return len(data)

    def get_feature_report(self, report_id: int, size: int) -> list[int]:
        return [0] * size

    def close(self) -> None:
        self.closed = True

    # --- the device -------------------------------------------------------------------------------
    def pending(self) -> list[bytes]:
        """Reports the device makes by itself when the queue is empty (none here)."""
        return []

    def feature(self, data: bytes) -> None:
        """A feature report arrived (nothing happens here)."""


class _Handle:
    """What ``hid.device()`` returns: bound to a twin by ``open_path``."""

    def __init__(self, bus: TwinHidBus) -> None:
        self._bus = bus
        self._device: TwinHidDevice | None = None

    def open_path(self, path: bytes) -> None:
        for k, (info, device) in enumerate(self._bus.entries):
            if info["path"] == path:
                if self._bus.factory is not None:
                    device = self._bus.factory(len(self._bus.opened))
                    self._bus.entries[k] = (info, device)
                device.open_path(path)
                self._device = device
                self._bus.opened.append(device)
                return
        raise OSError(f"open failed: no twin device at {path!r}")

    def _twin(self) -> TwinHidDevice:
        if self._device is None:
            raise OSError("not open")
        return self._device

    def set_nonblocking(self, flag: int) -> None:
        self._twin().set_nonblocking(flag)

    def read(self, size: int) -> list[int]:
        return self._twin().read(size)

    def send_feature_report(self, data: bytes | list[int]) -> int:
        return self._twin().send_feature_report(data)

    def get_feature_report(self, report_id: int, size: int) -> list[int]:
        return self._twin().get_feature_report(report_id, size)

    def close(self) -> None:
        self._twin().close()


class TwinHidBus:
    """``entries``: (the hidapi enumerate record, the twin device) pairs. ``factory``, if given, makes a fresh
    twin device at each open instead (a device unplugged and plugged in again); it is told how many opens came
before."""

    def __init__(self, entries: list[tuple[dict[str, Any], TwinHidDevice]],
                 factory: Callable[[int], TwinHidDevice] | None = None) -> None:
        self.entries = entries
        self.factory = factory
        self.opened: list[TwinHidDevice] = []

    def enumerate(self) -> list[dict[str, Any]]:
        return [dict(info) for info, _ in self.entries]

    def device(self) -> _Handle:
        return _Handle(self)
