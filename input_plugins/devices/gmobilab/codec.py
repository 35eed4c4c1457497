"""g.tec g.MOBIlab's serial protocol: channel selection, the headerless int16 frames, and their scaling.

57600 baud 8N1 without flow control; the port is flushed and sent a break before the device answers. Channels are
selected with ``c``, a mask (ch1 = 0x80 ... ch8 = 0x01) and a space, answered by the byte 0x63; ``a`` starts and
``b`` stops streaming (neither is answered). A frame is one int16 per selected channel, with no header, sync word
or checksum, at a fixed 256 Hz. Two independent drivers agree on all of this.

**Not confirmed** (so kept in one small function each): the byte order (little-endian is implied by both drivers
copying into native shorts on x86) and the scaling. `counts_to_uv` uses TOBI's sensitivity / 2^17 microvolts
per count with the EMG sensitivity of 5000 µV; calibrate against a known signal before trusting absolute
microvolts.

>>> select_command([5, 6]).hex(" ")
'63 0c 20'
>>> FrameParser(2).feed(bytes([1, 0, 2, 0, 3])).tolist()
[[1, 2]]
"""
from __future__ import annotations

import numpy as np

BAUD = 57600
RATE_HZ = 256.0
SELECT_ACK = 0x63
START, STOP = b"a", b"b"
EMG_SENSITIVITY_UV = 5000.0
RAIL = (-32768, 32767)


def channel_mask(channels: list[int]) -> int:
    """ch1 = 0x80 ... ch8 = 0x01."""
    if not channels or any(not 1 <= c <= 8 for c in channels) or len(set(channels)) != len(channels):
        raise ValueError(f"channels must be distinct numbers 1..8, not {channels}")
    mask = 0
    for c in channels:
        mask |= 0x80 >> (c - 1)
    return mask


def select_command(channels: list[int]) -> bytes:
    return bytes([ord("c"), channel_mask(channels), ord(" ")])


def counts_to_uv(counts: np.ndarray, sensitivity_uv: float = EMG_SENSITIVITY_UV) -> np.ndarray:
    """Raw counts to microvolts. UNCONFIRMED scaling (TOBI's formula); see the module docstring."""
    return np.asarray(counts, dtype=float) * sensitivity_uv / (2 * 2 ** 16)


def on_the_rail(frames: np.ndarray) -> bool:
    """Every value of a block of at least 8 frames at full scale: the framing slipped (a real signal never
    sits on the rail on every channel at once)."""
    return len(frames) >= 8 and bool(np.all((frames == RAIL[1]) | (frames == RAIL[0])))


class FrameParser:
    """Bytes -> (frames, channels) int16; keeps a partial frame for the next call."""

    def __init__(self, channels: int) -> None:
        self.channels = channels
        self._buffer = b""

    def feed(self, data: bytes) -> np.ndarray:
        self._buffer += data
        frame_bytes = 2 * self.channels
        whole = len(self._buffer) - len(self._buffer) % frame_bytes
        frames = np.frombuffer(self._buffer[:whole], dtype="<i2").reshape(-1, self.channels)
        self._buffer = self._buffer[whole:]
        return frames

    def reset(self) -> None:
        self._buffer = b""
