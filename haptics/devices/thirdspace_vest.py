"""The TN Games 3RD Space vest (eight pneumatic cells, four on the chest and four on the back) over USB HID.

Facts (DEVICES.md 5, from libthirdspacevest, BSD): VID 0x1BD7, PID 0x5000; 10-byte reports; byte 0 = 0x02, byte 1 =
a key index, bytes 2-9 a TEA-encrypted block (32 rounds, delta 0x9E3779B9) under a 16-byte key taken from a
364-byte table at that index; a checksum from a 16-entry table; cells 0-7, speeds 1-10; the vest answers every
command with a 10-byte status; there is no counter, so a fixed packet can be replayed.

What is not confirmed lives in ONE function, `thirdspace_protocol.unconfirmed_vest_report` (marked): the plaintext
order (the library's ``00 00 00 00 00 chk cell speed`` or the SDK notes' ``… speed cell chk 00``), the checksum
formula, how the key is read from the table and the report-id byte hidapi needs. The two tables are not ours to
ship: give the path of libthirdspacevest's ``thirdspacevest.h`` as ``key_tables``; without it the driver says so
(``probe``, ``open``) instead of sending guesses. The twin (``twin: true``) uses tables of its own, made up and
marked as such, so the encryption round trip is tested, never the vendor's secret.

A cell is puffed when its intensity rises from 0 (speed = intensity x 10, at least 1) and, with ``refire_ms``, again
while it stays on.

>>> from haptics.devices.thirdspace_twin import VestTwinBus, twin_tables
>>> bus = VestTwinBus(twin_tables())
>>> vest = ThirdSpaceVest("vest", 8, config={}, twin=True, hid=bus)
>>> vest.open(); vest.send({c: (0.35 if c == 2 else 0.0) for c in range(8)})
>>> bus.vest.commands
[(2, 4)]
>>> vest.close()
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

from haptics.devices.base import DeviceError, HapticDevice, Param
from haptics.devices.thirdspace_protocol import (
    CELLS,
    KEY_TABLE_BYTES,
    PLAINTEXT_LAYOUTS,
    PRODUCT_ID,
    REPORT_BYTES,
    SPEEDS,
    TABLES_ENV,
    VENDOR_ID,
    VestTables,
    find_tables,
    load_tables,
    unconfirmed_vest_report,
)
from haptics.safety import SafetyLimits
from input_plugins.devices import hid as hid_access


class ThirdSpaceVest(HapticDevice):
    type_name = "thirdspace_vest"
    description = "TN Games 3RD Space pneumatic vest (USB HID; needs libthirdspacevest's key tables)"
    default_tactors = CELLS
    max_tactors = CELLS
    params = {
        "key_tables": Param(str, "", "path of libthirdspacevest's thirdspacevest.h (its two tables)"),
        "plaintext": Param(str, "libthirdspacevest", "libthirdspacevest | sdk_notes (unconfirmed order)"),
        "key_index": Param(int, 0x1D, "the key table index sent in byte 1"),
        "refire_ms": Param(float, 0.0, "puff a cell again this often while it stays on (0: once per pulse)"),
    }

    def __init__(self, name: str = "", tactor_count: int = 0, limits: SafetyLimits | None = None,
                 config: Mapping[str, Any] | None = None, twin: bool = False, hid: Any = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name, tactor_count, limits, config, twin)
        if self.config["plaintext"] not in PLAINTEXT_LAYOUTS:
            raise ValueError(f"plaintext {self.config['plaintext']!r} must be one of {', '.join(PLAINTEXT_LAYOUTS)}")
        if not 0 <= int(self.config["key_index"]) <= KEY_TABLE_BYTES - 16:
            raise ValueError(f"key_index {self.config['key_index']!r} must be within 0..{KEY_TABLE_BYTES - 16} "
                             f"(an index into the {KEY_TABLE_BYTES}-byte key table; 29 = 0x1D by default)")
        if not 0 <= float(self.config["refire_ms"]) <= 60_000:
            raise ValueError(f"refire_ms {self.config['refire_ms']!r} must be within 0..60000 (0: once per pulse)")
        self.hid, self.clock = hid, clock
        self.handle: Any = None
        self.tables: VestTables | None = None
        self._on = [False] * self.tactor_count
        self._fired_s = [0.0] * self.tactor_count
        self._levels: dict[int, float] = {}
        self.puffs = 0

    def _tables(self) -> VestTables:
        if self.config["key_tables"]:
            return load_tables(self.config["key_tables"])
        if self.twin:
            from haptics.devices.thirdspace_twin import twin_tables
            return twin_tables()
        found = find_tables()
        if found:
            return load_tables(found)
        raise DeviceError(f"{self.name}: key tables absent: set key_tables (or ${TABLES_ENV}) to libthirdspacevest's "
                          f"include/thirdspacevest/thirdspacevest.h (BSD; not shipped here)")

    def open(self) -> None:
        try:
            self.tables = self._tables()
        except ValueError as exc:
            raise DeviceError(f"{self.name}: {exc}") from exc
        if self.twin and self.hid is None:
            from haptics.devices.thirdspace_twin import VestTwinBus
            self.hid = VestTwinBus(self.tables)
        try:
            found = hid_access.find_devices([VENDOR_ID], [PRODUCT_ID], hid=self.hid)
        except ImportError as exc:
            raise DeviceError(f"{self.name}: {exc}") from exc
        if not found:
            raise DeviceError(f"{self.name}: no 3RD Space vest (USB {VENDOR_ID:04x}:{PRODUCT_ID:04x}) found")
        try:
            self.handle = hid_access.open_path(found[0]["path"], hid=self.hid)
        except OSError as exc:
            raise DeviceError(f"{self.name}: cannot open the vest ({exc}); on Linux a udev rule for "
                              f"{VENDOR_ID:04x}:{PRODUCT_ID:04x} gives access") from exc
        self._on = [False] * self.tactor_count
        self.is_open = True

    def close(self) -> None:
        if self.handle is not None:
            try:
                self.handle.close()
            except Exception:
                pass
            self.handle = None
        self.is_open = False

    def _puff(self, cell: int, level: float, now: float) -> None:
        assert self.tables is not None
        speed = max(SPEEDS[0], min(SPEEDS[1], round(level * SPEEDS[1])))
        report = unconfirmed_vest_report(cell, speed, self.tables, int(self.config["key_index"]),
                                         str(self.config["plaintext"]))
        if self.handle is None:
            raise DeviceError(f"{self.name}: not open")
        try:
            self.handle.write(report)
            self.handle.read(REPORT_BYTES)        # the status answer; not interpreted
        except OSError as exc:
            raise DeviceError(f"{self.name}: write failed ({exc})") from exc
        self._fired_s[cell] = now
        self.puffs += 1

    def send(self, intensities: dict[int, float]) -> None:
        now = self.clock()
        for cell in range(self.tactor_count):
            level = float(intensities.get(cell, 0.0))
            if level > 0 and not self._on[cell]:
                self._puff(cell, level, now)
            self._on[cell] = level > 0
        self._levels = intensities
        self.frames += 1

    def all_off(self) -> None:
        """A puff ends by itself; nothing more is sent."""
        self._on = [False] * self.tactor_count

    def tick(self, now_s: float) -> None:
        refire = float(self.config["refire_ms"]) / 1000.0
        if refire <= 0:
            return
        now = self.clock()
        levels = self._levels
        for cell in range(self.tactor_count):
            if self._on[cell] and now - self._fired_s[cell] >= refire:
                self._puff(cell, float(levels.get(cell, 0.0)), now)

    @classmethod
    def probe(cls) -> str:
        found = hid_access.probe([VENDOR_ID], [PRODUCT_ID])
        tables = find_tables()
        if tables:
            return f"{found}; key tables from {tables} (the plaintext layout is unconfirmed)"
        return (f"{found}; key tables absent: set key_tables (or ${TABLES_ENV}) to libthirdspacevest's "
                f"thirdspacevest.h, which is not shipped")

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out.update({"puffs": self.puffs, "tables": self.tables.source if self.tables else None})
        return out
