"""Wire formats for unlabelled 3D points arriving live: our own small framed format, Qualisys QTM's real-time
protocol (3DNoLabels) and OptiTrack NatNet's frames (3.x, 4.x), parsed without a vendor SDK.

**Superseded.** The live codecs are in the input layer's device folders: `input_plugins.devices.markers.points`
(this format), `input_plugins.devices.qtm.codec` and `input_plugins.devices.natnet.codec`, tested in
tests/input_plugins/test_marker_codecs.py. Nothing in the game or the input layer reads this module any more; it
stays only while tests/mocap/test_stream.py imports it (mocap may not import the input layer, so it cannot
re-export them). Delete both together.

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


# --- OptiTrack NatNet 3.x / 4.x (reference DEVICES.md section 6) -------------------------------------------------
# Unicast only: the client sends Connect to the server's command port (1510) and receives ServerInfo and the
# frames on that same socket, sending a keep-alive now and then. Multicast (239.255.42.99) is not joined.
NATNET_HEADER = struct.Struct("<HH")        # message ID, byte count of the payload
NATNET_CONNECT, NATNET_SERVER_INFO, NATNET_FRAME, NATNET_KEEP_ALIVE = 0, 1, 7, 10
NATNET_COMMAND_PORT = 1510
NATNET_OCCLUDED = 0x01                      # a labelled marker's position is the model's guess, not a seen point
NATNET_RIGID_BODY_V3 = 38                   # i32 id, 3 f32 position, 4 f32 quaternion, f32 error, i16 params
NATNET_MARKER_V3 = 26                       # i32 id, 3 f32 position, f32 size, i16 params, f32 residual
MAX_NATNET_COUNT = 100_000


def natnet_packet(message_id: int, payload: bytes) -> bytes:
    return NATNET_HEADER.pack(message_id, len(payload) & 0xFFFF) + payload


def natnet_connect(version: tuple[int, int] = (4, 1)) -> bytes:
    """The Connect request: 270 bytes starting "Ping", the wanted NatNet version at bytes 265-268."""
    body = bytearray(270)
    body[:4] = b"Ping"
    body[265:267] = bytes(version)
    return natnet_packet(NATNET_CONNECT, bytes(body))


def natnet_keep_alive() -> bytes:
    return natnet_packet(NATNET_KEEP_ALIVE, b"")


def natnet_server_info(version: tuple[int, int], name: str = "Motive") -> bytes:
    """ServerInfo: the 256-byte application name, its version, then the NatNet version (4 bytes each)."""
    return natnet_packet(NATNET_SERVER_INFO, name.encode()[:255].ljust(256, b"\0") + bytes([3, 0, 0, 0])
                         + bytes([version[0], version[1], 0, 0]))


def parse_natnet_server_info(payload: bytes) -> tuple[int, int]:
    if len(payload) < 264:
        raise BadFrame(f"NatNet ServerInfo of {len(payload)} bytes is shorter than its 264")
    return payload[260], payload[261]


class _Reader:
    """Bounds-checked little-endian reads through a NatNet payload; a short field names itself."""

    def __init__(self, data: bytes) -> None:
        self.data, self.at = data, 0

    def take(self, size: int, field: str) -> int:
        if size < 0 or self.at + size > len(self.data):
            raise BadFrame(f"NatNet frame ends inside {field} (byte {self.at} of {len(self.data)})")
        start, self.at = self.at, self.at + size
        return start

    def i32(self, field: str) -> int:
        return struct.unpack_from("<i", self.data, self.take(4, field))[0]

    def count(self, field: str) -> int:
        n = self.i32(field)
        if not 0 <= n <= MAX_NATNET_COUNT:
            raise BadFrame(f"NatNet {field} {n} is not a count")
        return n

    def name(self, field: str) -> None:
        end = self.data.find(b"\0", self.at)
        if end < 0:
            raise BadFrame(f"NatNet {field} has no terminating NUL")
        self.at = end + 1


def parse_natnet_frame(payload: bytes, version: tuple[int, int], scale_mm: float = 1000.0) -> PointFrame:
    """A FrameOfData payload (after the 4-byte header) -> every seen marker as a point (mm).

    The points are the labelled-marker list (which carries the unlabelled ones, flag 0x10, when Motive streams
    them), less markers flagged occluded; an empty list falls back to the legacy "other markers". Rigid bodies,
    skeletons and assets are skipped: by their byte sizes from 4.1 on, by their 3.x layouts before. NatNet
    before 3.0 is refused (its rigid bodies carry marker lists of their own)."""
    major, minor = version
    if major < 3:
        raise BadFrame(f"NatNet {major}.{minor} is not supported; set Motive's bitstream to 3.1 or 4.1")
    sized = (major, minor) >= (4, 1)
    r = _Reader(payload)
    number = r.i32("the frame number")

    def section(field: str) -> tuple[int, int]:
        n = r.count(f"{field} count")
        return n, (r.i32(f"{field} byte size") if sized else 0)

    n, _ = section("marker set")                        # named sets: their points are repeated below
    for _ in range(n):
        r.name("marker set name")
        r.take(12 * r.count("marker set's marker count"), "a marker set's points")
    n, _ = section("legacy marker")
    legacy = np.frombuffer(payload, "<f4", 3 * n, r.take(12 * n, "the legacy markers")).reshape(n, 3)
    n, size = section("rigid body")
    r.take(size if sized else n * NATNET_RIGID_BODY_V3, "the rigid bodies")
    n, size = section("skeleton")
    if sized:
        r.take(size, "the skeletons")
    else:
        for _ in range(n):
            r.i32("a skeleton id")
            r.take(r.count("a skeleton's rigid body count") * NATNET_RIGID_BODY_V3, "a skeleton's rigid bodies")
    if sized:
        n, size = section("asset")
        r.take(size, "the assets")
    n, size = section("labelled marker")
    stride = NATNET_MARKER_V3
    if sized and n and size != n * stride:
        raise BadFrame(f"NatNet labelled markers: {n} of {stride} bytes do not fill the stated {size}")
    start = r.take(n * stride, "the labelled markers")
    rows = np.frombuffer(payload, np.dtype([("id", "<i4"), ("xyz", "<f4", 3), ("size", "<f4"), ("params", "<i2"),
                                            ("residual", "<f4")]), n, start)
    seen = rows["xyz"][(rows["params"] & NATNET_OCCLUDED) == 0]
    points = seen if n else legacy
    return PointFrame(number, 0.0, points.astype(float) * scale_mm)


def natnet_frame(number: int, points_m: np.ndarray, version: tuple[int, int] = (4, 1), rigid_bodies: int = 1,
                 skeletons: int = 1, occluded: int = 0) -> bytes:
    """A FrameOfData packet with one marker set, rigid bodies, skeletons (and an asset list from 4.1) before the
    labelled markers, plus ``occluded`` extra markers flagged occluded (for tests and a stand-in server)."""
    sized = tuple(version) >= (4, 1)
    points = np.asarray(points_m, dtype="<f4").reshape(-1, 3)

    def section(count: int, body: bytes) -> bytes:
        return struct.pack("<i", count) + (struct.pack("<i", len(body)) if sized else b"") + body

    rigid = struct.pack("<i3f4ffh", 1, 0.1, 0.2, 0.3, 0, 0, 0, 1, 0.001, 1)
    marker_set = b"body\0" + struct.pack("<i", len(points)) + points.tobytes()
    skeleton = struct.pack("<ii", 7, 2) + rigid * 2
    rows = b"".join(struct.pack("<i3ffhf", k, *p, 0.014, 0x10, 0.0002) for k, p in enumerate(points))
    rows += b"".join(struct.pack("<i3ffhf", 900 + k, 9, 9, 9, 0.014, NATNET_OCCLUDED, 0) for k in range(occluded))
    body = struct.pack("<i", number) + section(1, marker_set) + section(0, b"") \
        + section(rigid_bodies, rigid * rigid_bodies) + section(skeletons, skeleton * skeletons)
    if sized:
        body += section(0, b"")
    body += section(len(points) + occluded, rows)
    body += section(0, b"") + section(0, b"")            # force plates, devices
    body += struct.pack("<IIdQQhh", 0, 0, 1.5, 0, 0, 0, 0)   # suffix: timecode, timestamp, stamps, params
    return natnet_packet(NATNET_FRAME, body)
