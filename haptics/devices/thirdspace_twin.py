"""The 3RD Space vest's twin: a HID bus of its own whose vest decrypts what it is sent (with the same tables as the
driver) and records the (cell, speed) puffs; it answers each command with a 10-byte status.

`twin_tables` are made up from a fixed seed: NOT the vest's tables (those are libthirdspacevest's and are not
shipped), only a stand-in so the round trip runs.

>>> tables = twin_tables()
>>> len(tables.key_table), len(tables.nibble_table), tables.source
(364, 16, "twin: made up, not the vest's")
"""
from __future__ import annotations

import random
from typing import Any

from haptics.devices.thirdspace_protocol import (
    KEY_TABLE_BYTES,
    PRODUCT_ID,
    REPORT_BYTES,
    VENDOR_ID,
    VestTables,
    tea_decrypt,
)


def twin_tables(seed: int = 22) -> VestTables:
    rng = random.Random(seed)
    return VestTables(bytes(rng.randrange(256) for _ in range(KEY_TABLE_BYTES)),
                      bytes(rng.sample(range(256), 16)), "twin: made up, not the vest's")


class VestTwin:
    """The vest: decodes reports written in the libthirdspacevest layout (what the twin checks)."""

    def __init__(self, tables: VestTables) -> None:
        self.tables = tables
        self.commands: list[tuple[int, int]] = []        # (cell, speed)
        self.reports: list[bytes] = []
        self.rejected = 0
        self.path = b""
        self.closed = False
        self._answers = 0

    def open_path(self, path: bytes) -> None:
        self.path, self.closed = path, False

    def set_nonblocking(self, flag: int) -> None:
        """Twin reads never block."""

    def write(self, data: bytes | list[int]) -> int:
        data = bytes(data)
        self.reports.append(data)
        if len(data) != REPORT_BYTES + 1 or data[1] != 0x02:
            self.rejected += 1
            return len(data)
        index = data[2]
        t = self.tables.key_table
        key = tuple(int.from_bytes(t[index + 4 * i:index + 4 * i + 4], "little") for i in range(4))
        plain = tea_decrypt(data[3:], (key[0], key[1], key[2], key[3]))
        self.commands.append((plain[6], plain[7]))
        self._answers += 1
        return len(data)

    def read(self, size: int) -> list[int]:
        if self._answers:
            self._answers -= 1
            return [0x02] + [0] * (min(size, REPORT_BYTES) - 1)
        return []

    def close(self) -> None:
        self.closed = True


class _Handle:
    def __init__(self, bus: VestTwinBus) -> None:
        self._bus = bus
        self._device: VestTwin | None = None

    def open_path(self, path: bytes) -> None:
        if path != self._bus.info["path"]:
            raise OSError(f"open failed: no twin device at {path!r}")
        self._device = self._bus.vest
        self._device.open_path(path)

    def _twin(self) -> VestTwin:
        if self._device is None:
            raise OSError("not open")
        return self._device

    def set_nonblocking(self, flag: int) -> None:
        self._twin().set_nonblocking(flag)

    def write(self, data: bytes | list[int]) -> int:
        return self._twin().write(data)

    def read(self, size: int) -> list[int]:
        return self._twin().read(size)

    def close(self) -> None:
        self._twin().close()


class VestTwinBus:
    """Stands in for hidapi's ``hid`` module: ``enumerate()`` lists the twin vest, ``device()`` gives a handle."""

    def __init__(self, tables: VestTables | None = None, present: bool = True) -> None:
        self.vest = VestTwin(tables or twin_tables())
        self.present = present
        self.info: dict[str, Any] = {"vendor_id": VENDOR_ID, "product_id": PRODUCT_ID, "path": b"twin-vest",
                                     "product_string": "3RD Space vest (twin)"}

    def enumerate(self) -> list[dict[str, Any]]:
        return [self.info] if self.present else []

    def device(self) -> _Handle:   # hidapi's spelling: hid.device()
        return _Handle(self)
