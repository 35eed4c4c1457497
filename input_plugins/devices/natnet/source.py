"""``marker_source`` with ``source: natnet``: OptiTrack Motive's markers over NatNet 3.x / 4.x, unicast only.

A UDP socket on the interface that reaches the server sends Connect to its command port (1510); the ServerInfo and
the frames come back to this socket, and a KeepAlive goes out every second so Motive keeps sending. The version
comes from ServerInfo unless ``natnet_version`` says it; frames that arrive before it cannot be parsed and are
dropped (and counted in ``frames_before_server_info``). The multicast group is never joined.

::

    - type: marker_source
      source: natnet
      host: 192.168.1.40          # the Motive machine
"""
from __future__ import annotations

import logging
import socket

from input_plugins.devices.markers.points import BadFrame
from input_plugins.devices.markers.source import NetworkMarkers
from input_plugins.devices.natnet.codec import (
    NATNET_FRAME,
    NATNET_HEADER,
    NATNET_SERVER_INFO,
    natnet_connect,
    natnet_keep_alive,
    parse_natnet_frame,
    parse_natnet_server_info,
)
from input_plugins.devices.natnet.twin import NatNetTwin
from input_plugins.node import NodeError

log = logging.getLogger(__name__)

KEEP_ALIVE_S = 1.0          # unicast NatNet: Motive keeps sending while the client says it is there
DATAGRAMS_PER_POLL = 64
RECEIVE_BUFFER_BYTES = 1 << 20
ASKED_VERSION = (4, 1)      # what Connect asks for when the rig names none


def parse_version(text: str) -> tuple[int, int]:
    try:
        major, minor = (int(x) for x in text.split(".")[:2])
    except ValueError as error:
        raise NodeError(f"marker_source: natnet_version {text!r} is not like 4.1") from error
    return major, minor


class NatNetMarkers(NetworkMarkers):
    transport = "natnet"

    def start_twin(self) -> NatNetTwin:
        return NatNetTwin()

    def open(self) -> None:
        server = self._network_open()
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.connect(server)               # no packet is sent: this only picks the local interface
            local = probe.getsockname()[0]
        finally:
            probe.close()
        self._server = server
        sock = self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        sock.bind((local, 0))
        sock.setblocking(False)
        wanted = self.config["natnet_version"]
        self._version: tuple[int, int] | None = parse_version(wanted) if wanted else None
        sock.sendto(natnet_connect(self._version or ASKED_VERSION), server)
        self._keep_alive_s: float | None = None
        self.frames_before_server_info = 0

    def poll(self, now_s: float) -> None:
        sock = self._socket()
        for _ in range(DATAGRAMS_PER_POLL):
            try:
                datagram, sender = sock.recvfrom(1 << 16)
            except BlockingIOError:
                break
            self._datagram(now_s, datagram, sender[0])
        if self._keep_alive_s is None or now_s - self._keep_alive_s >= KEEP_ALIVE_S:
            self._keep_alive_s = now_s
            packet = natnet_keep_alive() if self._version else natnet_connect(ASKED_VERSION)
            try:
                sock.sendto(packet, self._server)
            except OSError as error:
                raise ConnectionError(f"marker_source: cannot reach NatNet server {self._server}: {error}") \
                    from error
        self._check_stall(now_s)

    def _datagram(self, now_s: float, datagram: bytes, sender: str) -> None:
        if len(datagram) < NATNET_HEADER.size:
            self.dropped += 1
            return
        message, _ = NATNET_HEADER.unpack_from(datagram)
        payload = datagram[NATNET_HEADER.size:]
        try:
            if message == NATNET_SERVER_INFO:
                if not self.config["natnet_version"]:
                    self._version = parse_natnet_server_info(payload)
                    log.info("marker_source: NatNet server %s speaks %d.%d", sender, *self._version)
            elif message == NATNET_FRAME:
                if self._version is None:
                    self.frames_before_server_info += 1   # cannot be parsed without the version
                    self.dropped += 1
                    return
                frame = parse_natnet_frame(payload, self._version, self.config["scale_mm"])
                self._emit_points(now_s, frame.points_mm)
        except BadFrame as error:
            self.dropped += 1
            log.debug("marker_source: dropped a NatNet packet: %s", error)
