"""Qualisys QTM's real-time protocol (RT 1.25, TCP port 22223), the part that carries unlabelled 3D points.

Every packet is a u32 size (this 8-byte header included) and a u32 type (0 error, 1 command, 2 XML, 3 data,
4 no more data), little-endian. Commands are NUL-terminated ASCII. The server greets with
``QTM RT Interface connected``; the client sets ``Version 1.25`` and asks ``StreamFrames AllFrames 3DNoLabels``,
and stops with ``StreamFrames Stop``. A data packet's body is an i64 timestamp (µs), a u32 frame number and a u32
component count; each component is a u32 size, a u32 type, and for 3DNoLabels (2) a u32 marker count, 4 bytes
of drop/sync counts, then per marker f32 x y z (mm) and a u32 id (the residual variant, 10, adds an f32).

>>> frame = parse_qtm_data(qtm_data_packet(7, 1_500_000, np.array([[1.0, 2.0, 3.0]]))[QTM_HEADER.size:])
>>> frame.number, frame.time_s, frame.points_mm.tolist()
(7, 1.5, [[1.0, 2.0, 3.0]])
"""
from __future__ import annotations

import struct
from collections.abc import Iterator

import numpy as np

from input_plugins.devices.markers.points import BadFrame, PointFrame

QTM_PORT = 22223
MAX_PACKET_BYTES = 1 << 24                 # more is a corrupt size, not a packet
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
    """A QTM Data packet with one 3DNoLabels component (what the twin streams)."""
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    rows = []
    for k, p in enumerate(points):
        rows.append(struct.pack("<fffI", *p, k) + (struct.pack("<f", 0.5) if residual else b""))
    marker_bytes = b"".join(rows)
    component = struct.pack("<IIIHH", 16 + len(marker_bytes), QTM_3D_NO_LABELS_RESIDUAL if residual
                            else QTM_3D_NO_LABELS, len(points), 0, 0) + marker_bytes
    return qtm_packet(QTM_DATA, struct.pack("<qII", timestamp_us, number, 1) + component)


def qtm_text(body: bytes) -> str:
    """A command or error packet's text."""
    return body.rstrip(b"\0").decode("ascii", "replace")


class QtmPackets:
    """Reassembles packets from TCP chunks. A size that cannot be right leaves nothing after it to trust: the
    buffer is dropped and counted (``corrupt``)."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.corrupt = 0

    def feed(self, chunk: bytes) -> None:
        self._buffer += chunk

    def packets(self) -> Iterator[tuple[int, bytes]]:
        while len(self._buffer) >= QTM_HEADER.size:
            size, kind = QTM_HEADER.unpack_from(self._buffer)
            if size < QTM_HEADER.size or size > MAX_PACKET_BYTES:
                self.corrupt += 1
                self._buffer.clear()
                return
            if len(self._buffer) < size:
                return
            body = bytes(self._buffer[QTM_HEADER.size:size])
            del self._buffer[:size]
            yield kind, body
