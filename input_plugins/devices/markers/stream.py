"""``marker_source`` with ``source: udp`` or ``source: tcp``: our own Magupta points format
(`input_plugins.devices.markers.points`), one frame per datagram, or length-prefixed over a TCP connection.

::

    - type: marker_source
      source: udp                 # binds 127.0.0.1:5760 and reads every datagram sent there
    - type: marker_source
      source: tcp                 # connects to 127.0.0.1:5761 and reads the stream
      twin: true                  # ... or to the twin, serving a simulated walk
"""
from __future__ import annotations

import socket

from input_plugins.devices.markers.points import BadFrame, TcpFrames, decode_frame
from input_plugins.devices.markers.source import NetworkMarkers
from input_plugins.devices.markers.twin import PointsTcpTwin, PointsUdpTwin

DATAGRAMS_PER_POLL = 64
CONNECT_TIMEOUT_S = 2.0


class UdpMarkers(NetworkMarkers):
    """Binds ``host:port`` (5760) and decodes every datagram; with ``twin: true`` it binds a free loopback port
    and the twin sends there."""

    transport = "udp"

    def open(self) -> None:
        self.frames_in = 0
        self._last_frame_s: float | None = None
        self._twin = None
        address = ("127.0.0.1", 0) if self.config["twin"] else (self.config["host"],
                                                                self.config["port"] or 5760)
        sock = self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(address)
        sock.setblocking(False)
        if self.config["twin"]:
            self._twin = PointsUdpTwin(sock.getsockname())

    def poll(self, now_s: float) -> None:
        sock = self._socket()
        for _ in range(DATAGRAMS_PER_POLL):
            try:
                datagram = sock.recv(65535)
            except BlockingIOError:
                break
            try:
                self._emit_points(now_s, decode_frame(datagram).points_mm)
            except BadFrame:
                self.dropped += 1
        self._check_stall(now_s)


class TcpMarkers(NetworkMarkers):
    """Connects to ``host:port`` (5761) and reassembles the length-prefixed frames; junk is skipped to the next
    magic and counted."""

    transport = "tcp"

    def start_twin(self) -> PointsTcpTwin:
        return PointsTcpTwin()

    def open(self) -> None:
        address = self._network_open()
        sock = self._sock = socket.create_connection(address, timeout=CONNECT_TIMEOUT_S)
        sock.setblocking(False)
        self._frames = TcpFrames()

    def poll(self, now_s: float) -> None:
        data = self._received()
        if data:
            self._frames.feed(data)
            before = self._frames.bad_frames
            for frame in self._frames.frames():
                self._emit_points(now_s, frame.points_mm)
            self.dropped += self._frames.bad_frames - before
        self._check_stall(now_s)
