"""Twins of the live marker senders: the frames of a simulated walk, paced as a tracker sends them, on 127.0.0.1.

`simulated_walk` is what every marker twin (ours, QTM's, NatNet's) streams by default: the simulated subject 41
walking at 3 km/h, seen by a simulated passive tracker (noise, occlusions, ghosts), only the seen points of each
frame, looped. A test gives a ``script`` instead: the exact packets to send, damaged ones included.

``PointsUdpTwin(target)`` sends Magupta points datagrams to ``target``; ``PointsTcpTwin()`` serves them, each
frame length-prefixed, to the client that connects to its ``address``::

    twin = PointsTcpTwin()
    source = MarkerSource({"source": "tcp", "port": twin.port})
"""
from __future__ import annotations

import functools
import itertools
import socket
from collections.abc import Iterable, Iterator

import numpy as np

from input_plugins.devices.markers.points import encode_frame, frame_for_tcp
from input_plugins.devices.twin import LoopbackTwin

WALK_SEED = 41
WALK_SECONDS = 10.0
WALK_SPEED_KMH = 3.0


@functools.lru_cache(maxsize=4)
def simulated_walk(seed: int = WALK_SEED, seconds: float = WALK_SECONDS) -> tuple[tuple[np.ndarray, ...], float]:
    """(every frame's seen points in mm, the frame rate in Hz) of a simulated walk; made once per process."""
    from mocap.simulate.live import LAB
    from mocap.simulate.trial import simulate_trial
    trial = simulate_trial(seed=seed, motion="walk", seconds=seconds, speed_kmh=WALK_SPEED_KMH, artefacts=LAB)
    frames = tuple(points[np.isfinite(points[:, 0])] for points in trial.points_mm)
    return frames, float(trial.rate_hz)


def walk_frames(seed: int = WALK_SEED) -> Iterator[tuple[int, float, np.ndarray]]:
    """(frame number, capture time in s, points in mm), looping the walk for ever."""
    frames, rate_hz = simulated_walk(seed)
    for number in itertools.count():
        yield number, number / rate_hz, frames[number % len(frames)]


class PacedTwin(LoopbackTwin):
    """A sender of ``rate_hz`` packets a second: the ``script`` once, or the encoded walk for ever."""

    def __init__(self, script: Iterable[bytes] | None = None, rate_hz: float = 60.0,
                 kind: socket.SocketKind = socket.SOCK_STREAM) -> None:
        self.script = None if script is None else list(script)
        self.rate_hz = rate_hz
        self.sent = 0                       # packets sent
        super().__init__(kind)

    def encode(self, number: int, time_s: float, points_mm: np.ndarray) -> bytes:
        """One frame as this transport carries it."""
        return encode_frame(number, time_s, points_mm)

    def packets(self) -> Iterator[bytes]:
        if self.script is not None:
            yield from self.script
            return
        for number, time_s, points in walk_frames():
            yield self.encode(number, time_s, points)

    def pace(self) -> bool:
        """Wait for the next packet's turn; False once the twin is stopped."""
        return not self.stopped(1.0 / self.rate_hz)


class PointsUdpTwin(PacedTwin):
    """Sends Magupta points datagrams to ``target`` (the marker source's bound address)."""

    def __init__(self, target: tuple[str, int], script: Iterable[bytes] | None = None,
                 rate_hz: float = 60.0) -> None:
        self.target = target
        super().__init__(script, rate_hz, socket.SOCK_DGRAM)

    def serve(self) -> None:
        for packet in self.packets():
            if not self.pace():
                return
            self.sock.sendto(packet, self.target)
            self.sent += 1


class PointsTcpTwin(PacedTwin):
    """Serves Magupta points over TCP, each frame preceded by its u32 length, to one client at a time."""

    def encode(self, number: int, time_s: float, points_mm: np.ndarray) -> bytes:
        return frame_for_tcp(encode_frame(number, time_s, points_mm))

    def serve(self) -> None:
        while (conn := self.accept()) is not None:
            with conn:
                try:
                    for packet in self.packets():
                        if not self.pace():
                            return
                        conn.sendall(packet)
                        self.sent += 1
                    while not self.stopped(0.05):      # the script is over: keep the line open
                        pass
                except OSError:                        # the client went away: wait for the next one
                    continue
