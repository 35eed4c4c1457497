"""A unicast Motive's twin on 127.0.0.1: answers Connect with ServerInfo, then streams FrameOfData packets of a
simulated walk (points in metres) at 60 Hz to the client that connected, as long as it keeps sending.

Every message ID it heard is kept in ``heard``. A test gives a ``script`` (the datagrams to send after Connect,
ServerInfo included or not, damaged ones too) instead::

    twin = NatNetTwin(script=[natnet_frame(0, points_m, (3, 1)), natnet_server_info((3, 1)), ...])
    source = MarkerSource({"source": "natnet", "port": twin.port})

It answers only the address that sent Connect: nothing is broadcast, no multicast group is used.
"""
from __future__ import annotations

import select
import socket
from collections.abc import Iterator

import numpy as np

from input_plugins.devices.markers.twin import PacedTwin
from input_plugins.devices.natnet.codec import NATNET_CONNECT, NATNET_HEADER, natnet_frame, natnet_server_info

STREAMED_VERSION = (4, 1)
LISTEN_WAIT_S = 0.05


class NatNetTwin(PacedTwin):
    def __init__(self, script: list[bytes] | None = None, rate_hz: float = 60.0,
                 version: tuple[int, int] = STREAMED_VERSION) -> None:
        self.version = version
        self.heard: list[int] = []
        self.bad_datagrams = 0          # shorter than a message header: dropped and counted
        super().__init__(script, rate_hz, socket.SOCK_DGRAM)

    def encode(self, number: int, time_s: float, points_mm: np.ndarray) -> bytes:
        return natnet_frame(number, points_mm / 1000.0, self.version)

    def packets(self) -> Iterator[bytes]:
        if self.script is None:
            yield natnet_server_info(self.version)
        yield from super().packets()

    def serve(self) -> None:
        client: tuple[str, int] | None = None
        packets = self.packets()
        while not self.stopped():
            ready, _, _ = select.select([self.sock], [], [], 0.0 if client else LISTEN_WAIT_S)
            if ready:
                datagram, sender = self.sock.recvfrom(1 << 16)
                if len(datagram) < NATNET_HEADER.size:
                    self.bad_datagrams += 1
                else:
                    message, _ = NATNET_HEADER.unpack_from(datagram)
                    self.heard.append(message)
                    if message == NATNET_CONNECT and sender != client:
                        client, packets = sender, self.packets()      # a new client starts from ServerInfo
            if client is not None and self.pace():
                packet = next(packets, None)
                if packet is not None:
                    self.sock.sendto(packet, client)
                    self.sent += 1
