"""A QTM RT server's twin on 127.0.0.1: greets, answers the version, streams 3DNoLabels data packets of a
simulated walk at 60 Hz once asked (``StreamFrames AllFrames 3DNoLabels``), stops at ``StreamFrames Stop``.

Every command it was sent is kept in ``commands``. A test gives a ``script`` (the data packets to stream,
damaged ones included) instead of the walk::

    twin = QtmTwin(script=[qtm_data_packet(0, 0, points), QTM_HEADER.pack(3, 99)])
    source = MarkerSource({"source": "qualisys", "port": twin.port})
"""
from __future__ import annotations

import select
import socket

import numpy as np

from input_plugins.devices.markers.twin import PacedTwin
from input_plugins.devices.qtm.codec import QTM_COMMAND, QTM_ERROR, QtmPackets, qtm_data_packet, qtm_packet, qtm_text

GREETING = b"QTM RT Interface connected\0"
COMMAND_WAIT_S = 0.05


def qtm_answer(text: str) -> bytes:
    return qtm_packet(QTM_COMMAND, text.encode("ascii") + b"\0")


class QtmTwin(PacedTwin):
    def __init__(self, script: list[bytes] | None = None, rate_hz: float = 60.0) -> None:
        self.commands: list[str] = []
        super().__init__(script, rate_hz)

    def encode(self, number: int, time_s: float, points_mm: np.ndarray) -> bytes:
        return qtm_data_packet(number, int(round(time_s * 1e6)), points_mm)

    def serve(self) -> None:
        while (conn := self.accept()) is not None:
            with conn:
                try:
                    conn.sendall(qtm_packet(QTM_COMMAND, GREETING))
                    self._session(conn)
                except OSError:              # the client went away: wait for the next one
                    continue

    def _session(self, conn: socket.socket) -> None:
        incoming, streaming = QtmPackets(), False
        packets = self.packets()
        while not self.stopped():
            ready, _, _ = select.select([conn], [], [], 0.0 if streaming else COMMAND_WAIT_S)
            data = conn.recv(4096) if ready else None
            if data == b"":
                return
            if data:
                incoming.feed(data)
                for kind, body in incoming.packets():
                    streaming = self._command(conn, kind, body, streaming)
            if streaming and self.pace():
                packet = next(packets, None)
                if packet is not None:
                    conn.sendall(packet)
                    self.sent += 1

    def _command(self, conn: socket.socket, kind: int, body: bytes, streaming: bool) -> bool:
        """Answer one command; whether frames are streaming after it."""
        text = qtm_text(body)
        self.commands.append(text)
        if kind != QTM_COMMAND:
            conn.sendall(qtm_packet(QTM_ERROR, b"Command expected\0"))
        elif text.startswith("Version"):
            conn.sendall(qtm_answer(f"Version set to {text.split()[-1]}"))
        elif text == "StreamFrames AllFrames 3DNoLabels":
            return True
        elif text == "StreamFrames Stop":
            return False
        else:
            conn.sendall(qtm_packet(QTM_ERROR, f"Parse error: {text}\0".encode("ascii", "replace")))
        return streaming
