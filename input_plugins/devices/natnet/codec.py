"""OptiTrack NatNet 3.x / 4.x, unicast: the messages a client needs to receive Motive's unlabelled markers.

Every message is a u16 message ID and a u16 payload byte count, little-endian. The client sends Connect (0: 270
bytes starting "Ping", the wanted NatNet version at bytes 265-268) to the server's command port (1510) and
receives ServerInfo (1) and the frames (7, FrameOfData) on that same socket, sending a KeepAlive (10) now and
then. Multicast (239.255.42.99) is never joined. A frame lists marker sets, legacy markers, rigid bodies,
skeletons, (from 4.1) assets, then the labelled markers; from 4.1 every section carries its byte size.

>>> parse_natnet_server_info(natnet_server_info((4, 1))[NATNET_HEADER.size:])
(4, 1)
"""
from __future__ import annotations

import struct

import numpy as np

from input_plugins.devices.markers.points import BadFrame, PointFrame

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
        """(count, byte size); the size is 0 before 4.1, which does not send it."""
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
    labelled markers, plus ``occluded`` extra markers flagged occluded (what the twin streams)."""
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
