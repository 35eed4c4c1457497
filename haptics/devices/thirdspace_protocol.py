"""The 3RD Space vest's wire protocol: its USB ids, report size, the key tables (read from libthirdspacevest's
header), TEA and the one unconfirmed function that builds a report. Shared by the driver
(`haptics.devices.thirdspace_vest`) and its twin (`haptics.devices.thirdspace_twin`), so neither imports the other
for them. What the sources do not settle is kept in one function, `unconfirmed_vest_report`.
"""
from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

VENDOR_ID, PRODUCT_ID = 0x1BD7, 0x5000
REPORT_BYTES = 10
KEY_TABLE_BYTES = 364
CELLS = 8
SPEEDS = (1, 10)
TEA_DELTA = 0x9E3779B9
PLAINTEXT_LAYOUTS = ("libthirdspacevest", "sdk_notes")
TABLES_ENV = "MAGUPTA_THIRDSPACEVEST_H"
# where an installed libthirdspacevest puts its header; the first that exists serves when key_tables is not set
TABLE_PATHS = ("/usr/local/include/thirdspacevest/thirdspacevest.h", "/usr/include/thirdspacevest/thirdspacevest.h")


def find_tables() -> str | None:
    """The thirdspacevest.h to read the tables from: $MAGUPTA_THIRDSPACEVEST_H, else an installed library's."""
    candidates = [os.environ.get(TABLES_ENV, ""), *TABLE_PATHS]
    return next((p for p in candidates if p and Path(p).is_file()), None)


@dataclass(frozen=True)
class VestTables:
    key_table: bytes           # 364 bytes
    nibble_table: bytes        # 16 entries
    source: str                # where they came from ("twin: made up, not the vest's" for the twin)


def load_tables(path: str | Path) -> VestTables:
    """The two tables from libthirdspacevest's ``thirdspacevest.h`` (C arrays named *CACHE_KEY_TABLE and
    *CRC8_TABLE); ValueError naming the file and what is missing."""
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as exc:
        raise ValueError(f"key_tables {path}: cannot read it ({exc}); give the path of libthirdspacevest's "
                         f"include/thirdspacevest/thirdspacevest.h") from exc

    def array(name: str, size: int) -> bytes:
        match = re.search(name + r"\s*\[[^\]]*\]\s*=\s*\{([^}]*)\}", text)
        if not match:
            raise ValueError(f"key_tables {path}: no array {name} in it; is it libthirdspacevest's "
                             f"thirdspacevest.h?")
        values = [int(v, 0) for v in re.findall(r"0[xX][0-9a-fA-F]+|\d+", match.group(1))]
        if len(values) < size or any(not 0 <= v <= 255 for v in values):
            raise ValueError(f"key_tables {path}: {name} has {len(values)} byte values, {size} expected")
        return bytes(values[:size])

    return VestTables(array("CACHE_KEY_TABLE", KEY_TABLE_BYTES), array("CRC8_TABLE", 16), str(path))


def tea_encrypt(block: bytes, key: tuple[int, int, int, int]) -> bytes:
    """TEA (Wheeler & Needham), 32 rounds, on 8 bytes as two little-endian words."""
    v0, v1 = struct.unpack("<II", block)
    k0, k1, k2, k3 = key
    total = 0
    for _ in range(32):
        total = (total + TEA_DELTA) & 0xFFFFFFFF
        v0 = (v0 + ((((v1 << 4) + k0) & 0xFFFFFFFF) ^ ((v1 + total) & 0xFFFFFFFF) ^ (((v1 >> 5) + k1) & 0xFFFFFFFF))) \
            & 0xFFFFFFFF
        v1 = (v1 + ((((v0 << 4) + k2) & 0xFFFFFFFF) ^ ((v0 + total) & 0xFFFFFFFF) ^ (((v0 >> 5) + k3) & 0xFFFFFFFF))) \
            & 0xFFFFFFFF
    return struct.pack("<II", v0, v1)


def tea_decrypt(block: bytes, key: tuple[int, int, int, int]) -> bytes:
    """The inverse of `tea_encrypt`.

    >>> key = (1, 2, 3, 4)
    >>> tea_decrypt(tea_encrypt(b"12345678", key), key)
    b'12345678'
    """
    v0, v1 = struct.unpack("<II", block)
    k0, k1, k2, k3 = key
    total = (TEA_DELTA * 32) & 0xFFFFFFFF
    for _ in range(32):
        v1 = (v1 - ((((v0 << 4) + k2) & 0xFFFFFFFF) ^ ((v0 + total) & 0xFFFFFFFF) ^ (((v0 >> 5) + k3) & 0xFFFFFFFF))) \
            & 0xFFFFFFFF
        v0 = (v0 - ((((v1 << 4) + k0) & 0xFFFFFFFF) ^ ((v1 + total) & 0xFFFFFFFF) ^ (((v1 >> 5) + k1) & 0xFFFFFFFF))) \
            & 0xFFFFFFFF
        total = (total - TEA_DELTA) & 0xFFFFFFFF
    return struct.pack("<II", v0, v1)


# ======================================= UNCONFIRMED ============================================================
# Everything about the vest that the sources do not settle is in this one function. Change it here, nowhere else,
# once a capture with known tables decides (the published capture 02 1D 52 29 1E 9E DC 05 D5 E4 fires cell 1 at
# speed 10: with the real tables, `unconfirmed_vest_report(1, 10, tables)[1:]` must equal it).
def unconfirmed_vest_report(cell: int, speed: int, tables: VestTables, key_index: int = 0x1D,
                            layout: str = "libthirdspacevest") -> bytes:
    """UNCONFIRMED: the bytes handed to hidapi's ``write`` to puff ``cell`` at ``speed``.

    - key: four little-endian words from ``key_table[key_index + 4i .. +3]`` (libthirdspacevest's reading);
    - checksum: libthirdspacevest's nibble-table formula over (cell, speed);
    - plaintext: ``00 00 00 00 00 chk cell speed`` (``libthirdspacevest``) or ``00 00 00 00 speed cell chk 00``
      (``sdk_notes``, the reverse-engineering notes' order);
    - framing: a leading 0x00 report id for hidapi (the vest's reports are unnumbered), then 0x02, the key index,
      the encrypted block.
    """
    if layout not in PLAINTEXT_LAYOUTS:
        raise ValueError(f"plaintext {layout!r} must be one of {', '.join(PLAINTEXT_LAYOUTS)}")
    if not 0 <= key_index <= KEY_TABLE_BYTES - 16:
        raise ValueError(f"key_index {key_index} must be within 0..{KEY_TABLE_BYTES - 16}")
    t = tables.key_table
    key = tuple(int.from_bytes(t[key_index + 4 * i:key_index + 4 * i + 4], "little") for i in range(4))
    n = tables.nibble_table
    a = (n[cell & 0x0F] << 4) & 0xFF
    b = ((n[cell & 0x0F] >> 4) ^ (speed >> 4)) & 0x0F
    c = (a ^ n[b]) & 0xFF
    chk = (n[((c >> 4) ^ speed) & 0x0F] ^ ((c << 4) & 0xFF)) & 0xFF
    plain = (bytes([0, 0, 0, 0, 0, chk, cell, speed]) if layout == "libthirdspacevest"
             else bytes([0, 0, 0, 0, speed, cell, chk, 0]))
    block = tea_encrypt(plain, (key[0], key[1], key[2], key[3]))
    return bytes([0x00, 0x02, key_index]) + block
# ===================================== END UNCONFIRMED ==========================================================
