"""A g.MOBIlab's twin: answers channel selection with 0x63 and streams int16 frames after ``a``, until ``b``.

Each selected channel carries a 40 Hz sine of 1000 counts times its position (the second selected channel twice
the first). Faults: ``answer`` (the byte the selection is answered with; b"" for none), ``rail_after`` (the
n-th streaming read is a block on the rail, as when the framing slips) and ``split_read`` (the n-th read ends
inside a frame; the rest comes with the next).

>>> twin = GMobilabTwin(frames_per_read=4)
>>> _ = twin.write(bytes([0x63, 0x0C, 0x20])); twin.read(1)
b'c'
>>> _ = twin.write(b"a"); len(twin.read(4096))      # 4 frames of 2 channels
16
"""
from __future__ import annotations

import numpy as np

from input_plugins.devices.gmobilab.codec import RAIL, RATE_HZ, SELECT_ACK, START, STOP
from input_plugins.devices.twin import SerialTwin

SIGNAL_HZ = 40.0
SIGNAL_COUNTS = 1000
RAIL_FRAMES = 16


class GMobilabTwin(SerialTwin):
    rate_hz = RATE_HZ

    def __init__(self, answer: bytes = bytes([SELECT_ACK]), frames_per_read: int = 32, rail_after: int | None = None,
                 split_read: int | None = None) -> None:
        super().__init__()
        self.answer, self.units_per_read = answer, frames_per_read
        self.rail_after, self.split_read = rail_after, split_read
        self.is_streaming, self.reads, self.frames_sent, self.channels = False, 0, 0, 0
        self.bad_bytes = 0            # host bytes that were no command (dropped, as the device does)
        self._held = b""
        self._commands = b""          # the host's bytes not yet understood (a selection split across reads)

    @property
    def streaming(self) -> bool:
        return self.is_streaming

    def receive(self, data: bytes) -> None:
        """Commands in the byte stream, however the tty cut it: ``c`` mask space, ``a``, ``b``."""
        self._commands += data
        while self._commands:
            head = self._commands[:1]
            if head == b"c":
                if len(self._commands) < 3:
                    return
                self.channels = bin(self._commands[1]).count("1")
                self.queue += self.answer
                self._commands = self._commands[3:]
                continue
            if head == START:
                self.is_streaming = True
            elif head == STOP:
                self.is_streaming = False
            else:
                self.bad_bytes += 1
            self._commands = self._commands[1:]

    def frames(self, count: int) -> np.ndarray:
        """The next ``count`` frames of the known signal, (count, channels) int16."""
        t = (self.frames_sent + np.arange(count)) / RATE_HZ
        self.frames_sent += count
        columns = [SIGNAL_COUNTS * np.sin(2 * np.pi * SIGNAL_HZ * t) * (c + 1) for c in range(self.channels)]
        return np.stack(columns, axis=1).astype("<i2") if columns else np.zeros((count, 0), "<i2")

    def stream(self, units: int) -> bytes:
        self.reads += 1
        if self.reads == self.rail_after and not self._held:
            return np.full((RAIL_FRAMES, self.channels), RAIL[1], dtype="<i2").tobytes()
        data = self.frames(units).tobytes()
        if self.reads == self.split_read:
            data, self._held = data[:-3], data[-3:]
        elif self._held:
            data, self._held = self._held + data, b""
        return data
