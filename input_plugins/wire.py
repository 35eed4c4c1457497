"""The wire format of the TCP bridge and of recordings: length-prefixed msgpack frames, versioned.

Each frame is a 4-byte big-endian payload length, then a msgpack map. The first frame of a stream or a
file is a hello, ``{"magupta": "signals" | "recording", "version": 1, ...}``; every later frame is one
sample, ``{"t": time_s, "s": stream, "v": value, "u": unit}`` (plus ``"c": [[label, unit, type], ...]``
when the stream has channel metadata).

A frame that does not decode, or decodes into something that is not a sample, is dropped and counted;
a length beyond :data:`MAX_FRAME_BYTES` means the stream lost its framing, which the reader reports
so the connection can be reset.

>>> decoder = FrameDecoder()
>>> data = encode(hello("signals")) + encode(sample_message(Sample(1.0, "gait.speed_kmh", 3.5, "km/h")))
>>> [m.get("s") for m in decoder.feed(data[:7]) + decoder.feed(data[7:])]
[None, 'gait.speed_kmh']
"""
from __future__ import annotations

import struct
from typing import Any

import msgpack
import numpy as np

from input_plugins.sample import ChannelInfo, Sample

VERSION = 1
MAX_FRAME_BYTES = 1 << 20
_LENGTH = struct.Struct(">I")


class WireError(ValueError):
    """A frame is not a valid sample."""


class Desynchronised(WireError):
    """The length prefix is impossible: the byte stream has lost its framing."""


def _numpy(value: Any) -> Any:
    """msgpack's hook for what it cannot pack itself (numpy arrays and scalars); called only for those."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot send a {type(value).__name__} over the wire")


_PACKER = msgpack.Packer(use_bin_type=True, default=_numpy)


def encode(message: dict[str, Any]) -> bytes:
    # One packer reused: no per-message set-up, and no Python walk over the value (the hook handles numpy).
    payload = _PACKER.pack(message)
    return _LENGTH.pack(len(payload)) + payload


def hello(kind: str, **extra: Any) -> dict[str, Any]:
    return {"magupta": kind, "version": VERSION, **extra}


def check_hello(message: dict[str, Any], kind: str) -> None:
    if not isinstance(message, dict) or message.get("magupta") != kind:
        raise WireError(f"not a Magupta {kind} stream (first frame was {str(message)[:80]!r})")
    if message.get("version") != VERSION:
        raise WireError(f"{kind} stream version {message.get('version')!r}; this program reads version {VERSION}")


def sample_message(sample: Sample) -> dict[str, Any]:
    message = {"t": sample.time_s, "s": sample.stream, "v": sample.value, "u": sample.unit}
    if sample.channels:
        message["c"] = [[c.label, c.unit, c.type] for c in sample.channels]
    return message


def message_sample(message: Any) -> Sample:
    """The sample in a decoded frame; WireError if it is not one."""
    if not isinstance(message, dict):
        raise WireError("frame is not a map")
    try:
        time_s, stream, value = message["t"], message["s"], message["v"]
    except KeyError as exc:
        raise WireError(f"frame lacks field {exc}") from exc
    if not isinstance(time_s, (int, float)) or isinstance(time_s, bool) or not np.isfinite(time_s):
        raise WireError(f"field t must be a finite number, not {time_s!r}")
    if not isinstance(stream, str) or not stream:
        raise WireError("field s must be a non-empty stream name")
    unit = message.get("u", "")
    if not isinstance(unit, str):
        raise WireError("field u must be a string")
    channels: tuple[ChannelInfo, ...] = ()
    if "c" in message:
        try:
            channels = tuple(ChannelInfo(str(a), str(b), str(c)) for a, b, c in message["c"])
        except (TypeError, ValueError) as exc:
            raise WireError("field c must be a list of [label, unit, type]") from exc
    if isinstance(value, list):
        value = tuple(value)
    return Sample(float(time_s), stream, value, unit, channels)


class FrameDecoder:
    """Splits a byte stream into decoded frames; keeps a partial frame for the next ``feed``."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.dropped = 0

    def feed(self, data: bytes) -> list[Any]:
        self._buffer += data
        messages = []
        while len(self._buffer) >= 4:
            (length,) = _LENGTH.unpack_from(self._buffer)
            if length > MAX_FRAME_BYTES:
                self._buffer.clear()
                self.dropped += 1
                raise Desynchronised(f"frame length {length} exceeds {MAX_FRAME_BYTES}")
            if len(self._buffer) < 4 + length:
                break
            payload = bytes(self._buffer[4:4 + length])
            del self._buffer[:4 + length]
            try:
                messages.append(msgpack.unpackb(payload, raw=False, strict_map_key=False))
            except Exception:   # msgpack raises several types for garbage; all mean "drop this frame"
                self.dropped += 1
        return messages

    @property
    def pending_bytes(self) -> int:
        return len(self._buffer)
