"""Magupta points: our own small framed format for unlabelled 3D points arriving live, and the frame every marker
codec decodes to (`PointFrame`; QTM's and NatNet's codecs sit in their device folders).

**Magupta points, version 1** (little-endian; one UDP datagram per frame, or over TCP each frame preceded by its
u32 byte length)::

    offset  size  field
    0       4     magic b"MPT1"
    4       4     u32 frame number (wraps)
    8       8     f64 capture time in seconds (the sender's clock)
    16      2     u16 point count n
    18      2     u16 flags: bit 0 set = the points are in metres (else millimetres)
    20      12n   n x (f32 x, f32 y, f32 z)
    20+12n  4     u32 CRC-32 (zlib) of everything before it

A NaN coordinate is allowed (a point the sender lost). Anything else that does not parse is dropped and counted
by the receiver (`decode_frame` raises `BadFrame`); a TCP stream that loses its framing is resynchronised on the
next magic.

>>> import numpy as np
>>> payload = encode_frame(7, 1.25, np.array([[1.0, 2, 3], [4, 5, 6]]))
>>> frame = decode_frame(payload)
>>> frame.number, frame.time_s, frame.points_mm.tolist()
(7, 1.25, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
>>> stream = TcpFrames(); stream.feed(b"junk" + frame_for_tcp(payload) + frame_for_tcp(payload)[:9])
>>> [f.number for f in stream.frames()], stream.dropped_bytes
([7], 4)
"""
from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

MAGIC = b"MPT1"
HEADER = struct.Struct("<4sIdHH")
MAX_POINTS = 4096                      # a capture volume's worth; more is a corrupt count
METRES = 0x0001


class BadFrame(ValueError):
    """A frame that does not parse; the message says which field."""


@dataclass
class PointFrame:
    number: int
    time_s: float
    points_mm: np.ndarray       # (n, 3)


def encode_frame(number: int, time_s: float, points_mm: np.ndarray) -> bytes:
    points = np.asarray(points_mm, dtype="<f4").reshape(-1, 3)
    body = HEADER.pack(MAGIC, number & 0xFFFFFFFF, float(time_s), len(points), 0) + points.tobytes()
    return body + struct.pack("<I", zlib.crc32(body))


def decode_frame(data: bytes) -> PointFrame:
    if len(data) < HEADER.size + 4:
        raise BadFrame(f"{len(data)} bytes is shorter than a header ({HEADER.size + 4})")
    magic, number, time_s, count, flags = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise BadFrame(f"magic {magic!r} is not {MAGIC!r}")
    if count > MAX_POINTS:
        raise BadFrame(f"point count {count} is more than {MAX_POINTS}")
    size = HEADER.size + 12 * count + 4
    if len(data) != size:
        raise BadFrame(f"{len(data)} bytes, but {count} points need {size}")
    (crc,) = struct.unpack_from("<I", data, size - 4)
    if crc != zlib.crc32(data[:size - 4]):
        raise BadFrame("CRC-32 does not match: the frame was damaged")
    if not np.isfinite(time_s):
        raise BadFrame("the capture time is not a number")
    points = np.frombuffer(data, dtype="<f4", count=3 * count, offset=HEADER.size).reshape(-1, 3).astype(float)
    if flags & METRES:
        points = points * 1000.0
    return PointFrame(number, time_s, points)


def frame_for_tcp(payload: bytes) -> bytes:
    return struct.pack("<I", len(payload)) + payload


class TcpFrames:
    """Reassembles length-prefixed frames from TCP chunks; junk before a frame is skipped up to the next magic."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.dropped_bytes = 0
        self.bad_frames = 0

    def feed(self, chunk: bytes) -> None:
        self._buffer += chunk

    def frames(self) -> Iterator[PointFrame]:
        while True:
            if len(self._buffer) < 8:
                return
            if bytes(self._buffer[4:8]) != MAGIC:
                at = self._buffer.find(MAGIC, 5)
                skip = at - 4 if at >= 4 else max(0, len(self._buffer) - 7)
                if skip <= 0:
                    skip = 1
                self.dropped_bytes += skip
                del self._buffer[:skip]
                continue
            (length,) = struct.unpack_from("<I", self._buffer)
            if length > HEADER.size + 12 * MAX_POINTS + 4:
                self.dropped_bytes += 1
                del self._buffer[:1]
                continue
            if len(self._buffer) < 4 + length:
                return
            payload = bytes(self._buffer[4:4 + length])
            del self._buffer[:4 + length]
            try:
                yield decode_frame(payload)
            except BadFrame:
                self.bad_frames += 1
