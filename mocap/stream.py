"""Wire formats for unlabelled 3D points arriving live: our own small framed format, and Qualisys QTM's real-time
protocol (3DNoLabels), parsed without a vendor SDK.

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

    def frames(self):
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


# --- Qualisys QTM real-time protocol (reference DEVICES.md section 6) ---------------------------------------------
QTM_HEADER = struct.Struct("<II")          # size including this header, packet type
QTM_ERROR, QTM_COMMAND, QTM_XML, QTM_DATA, QTM_NO_MORE_DATA = 0, 1, 2, 3, 4
QTM_3D_NO_LABELS, QTM_3D_NO_LABELS_RESIDUAL = 2, 10


def qtm_packet(kind: int, body: bytes) -> bytes:
    return QTM_HEADER.pack(QTM_HEADER.size + len(body), kind) + body


def qtm_command(text: str) -> bytes:
    return qtm_packet(QTM_COMMAND, text.encode("ascii") + b"\0")


def parse_qtm_data(body: bytes) -> PointFrame:
    """A QTM Data packet's body: i64 timestamp (us), u32 frame, u32 components; the first 3DNoLabels component's
    markers (f32 x y z, u32 id; the Res variant adds an f32 residual) become the frame's points (mm)."""
    if len(body) < 16:
        raise BadFrame(f"QTM data body of {len(body)} bytes is shorter than its 16-byte header")
    timestamp_us, number, components = struct.unpack_from("<qII", body)
    offset = 16
    for _ in range(components):
        if offset + 8 > len(body):
            raise BadFrame("QTM component header runs past the packet")
        size, kind = struct.unpack_from("<II", body, offset)
        if size < 8 or offset + size > len(body):
            raise BadFrame(f"QTM component size {size} does not fit the packet")
        if kind in (QTM_3D_NO_LABELS, QTM_3D_NO_LABELS_RESIDUAL):
            stride = 16 if kind == QTM_3D_NO_LABELS else 20
            if size < 16:
                raise BadFrame("QTM 3DNoLabels component is shorter than its header")
            (count,) = struct.unpack_from("<I", body, offset + 8)
            if 16 + count * stride > size:
                raise BadFrame(f"QTM 3DNoLabels says {count} markers but has room for {(size - 16) // stride}")
            raw = np.frombuffer(body, dtype="<f4", count=count * stride // 4, offset=offset + 16)
            points = raw.reshape(count, stride // 4)[:, :3].astype(float)
            return PointFrame(number, timestamp_us / 1e6, points)
        offset += size
    raise BadFrame("QTM data packet has no 3DNoLabels component; ask for `StreamFrames AllFrames 3DNoLabels`")


def qtm_data_packet(number: int, timestamp_us: int, points_mm: np.ndarray, residual: bool = False) -> bytes:
    """A QTM Data packet with one 3DNoLabels component (for tests and the simulator's QTM stand-in)."""
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    rows = []
    for k, p in enumerate(points):
        rows.append(struct.pack("<fffI", *p, k) + (struct.pack("<f", 0.5) if residual else b""))
    marker_bytes = b"".join(rows)
    component = struct.pack("<IIIHH", 16 + len(marker_bytes), QTM_3D_NO_LABELS_RESIDUAL if residual
                            else QTM_3D_NO_LABELS, len(points), 0, 0) + marker_bytes
    return qtm_packet(QTM_DATA, struct.pack("<qII", timestamp_us, number, 1) + component)
