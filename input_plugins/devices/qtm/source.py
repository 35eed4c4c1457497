"""``marker_source`` with ``source: qualisys``: unlabelled 3D points from Qualisys QTM's real-time server (TCP).

The session: wait for the greeting, set the protocol version, ask for every frame's 3DNoLabels, read data
packets; ``StreamFrames Stop`` on close. QTM's error packets are logged, not fatal.

::

    - type: marker_source
      source: qualisys
      host: 192.168.1.30          # the QTM machine; port 22223
"""
from __future__ import annotations

import logging
import socket
import time

from input_plugins.devices.markers.points import BadFrame
from input_plugins.devices.markers.source import NetworkMarkers
from input_plugins.devices.qtm.codec import (
    QTM_COMMAND,
    QTM_DATA,
    QTM_ERROR,
    QtmPackets,
    parse_qtm_data,
    qtm_command,
    qtm_text,
)
from input_plugins.devices.qtm.twin import QtmTwin
from input_plugins.node import NodeError

log = logging.getLogger(__name__)

GREETING_TIMEOUT_S = 2.0
VERSION = "Version 1.25"
STREAM = "StreamFrames AllFrames 3DNoLabels"
STOP = "StreamFrames Stop"


class QtmMarkers(NetworkMarkers):
    transport = "qualisys"

    def start_twin(self) -> QtmTwin:
        return QtmTwin()

    def open(self) -> None:
        address = self._network_open()
        self._packets = QtmPackets()
        sock = self._sock = socket.create_connection(address, timeout=GREETING_TIMEOUT_S)
        self._start(sock)
        sock.setblocking(False)

    def _start(self, sock: socket.socket) -> None:
        """Greeting, protocol version, then ask for every frame's unlabelled 3D points."""
        deadline = time.monotonic() + GREETING_TIMEOUT_S
        sock.settimeout(GREETING_TIMEOUT_S)
        try:
            while time.monotonic() < deadline:
                self._packets.feed(sock.recv(4096))
                if any(kind == QTM_COMMAND and b"connected" in body for kind, body in self._packets.packets()):
                    break
            else:
                raise NodeError("marker_source: QTM did not greet (is this a QTM RT server?)")
            sock.sendall(qtm_command(VERSION))
            sock.sendall(qtm_command(STREAM))
        except TimeoutError as exc:
            raise NodeError(f"marker_source: QTM did not answer within {GREETING_TIMEOUT_S:g} s") from exc

    def poll(self, now_s: float) -> None:
        data = self._received()
        if data:
            self._packets.feed(data)
            corrupt = self._packets.corrupt
            for kind, body in self._packets.packets():
                self._packet(now_s, kind, body)
            self.dropped += self._packets.corrupt - corrupt
        self._check_stall(now_s)

    def _packet(self, now_s: float, kind: int, body: bytes) -> None:
        if kind == QTM_DATA:
            try:
                self._emit_points(now_s, parse_qtm_data(body).points_mm)
            except BadFrame:
                self.dropped += 1
        elif kind == QTM_ERROR:
            log.warning("marker_source: QTM says %s", qtm_text(body))

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._sock.sendall(qtm_command(STOP))
            except OSError:          # the server is gone already: there is nothing left to stop
                pass
        super().close()
