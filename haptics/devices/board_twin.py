"""The vibrotactor board's twin: the firmware's behaviour on the board's side of the bytes, including its watchdog,
on the twin's own clock.

In memory the twin is the driver's port (``write``/``read``); `BoardPty` serves it behind a pseudo-terminal, so the
host opens a real serial port, in this process or another: a test kills the host process and reads, from the
twin's own timestamps, how long after the last frame the motors went off. The pty server wakes at the watchdog's
deadline (not just every poll), as the firmware's loop checks it every millisecond.

>>> clock = [0.0]
>>> board = BoardTwin(tactors=3, clock=lambda: clock[0])
>>> _ = board.write(encode(SET, bytes([0, 200, 0])))
>>> board.levels, board.check()
([0.0, 0.784, 0.0], False)
>>> clock[0] = 0.1001
>>> board.check(), board.levels, board.trips[0].off_s - board.trips[0].last_rx_s <= 0.1 + 1e-3
(True, [0.0, 0.0, 0.0], True)
>>> FrameParser().feed(board.answers())
[(134, b'')]
"""
from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from haptics.devices.board_protocol import (
    CARRIER_HZ,
    ERR_COMMAND,
    ERR_CRC,
    ERR_LENGTH,
    ERROR,
    PING,
    PONG,
    PROTOCOL_VERSION,
    SET,
    STOP_ALL,
    VERSION,
    WATCHDOG,
    WATCHDOG_MS,
    FrameParser,
    VersionInfo,
    carrier_on_steps,
    encode,
    encode_version_reply,
)
from input_plugins.devices.twin import PTY_POLL_S, PtyTwin, SerialTwin

FIRMWARE_NAME = "magupta-vibrotactor-twin 1.0"


@dataclass(frozen=True)
class Trip:
    last_rx_s: float     # the twin's clock when the last valid frame arrived
    off_s: float         # the twin's clock when its watchdog turned the motors off
    late_s: float = 0.0  # how late the host OS woke the twin's loop for that check: the PC's delay, which the
    #                      board's own timer does not have, so a test can tell the firmware's logic from the load


class BoardTwin(SerialTwin):
    """What the firmware does with the host's bytes: SET, STOP_ALL, PING, VERSION, errors, the watchdog."""

    def __init__(self, tactors: int = 12, watchdog_ms: int = WATCHDOG_MS,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__()
        self.tactors, self.watchdog_s, self.clock = tactors, watchdog_ms / 1000.0, clock
        self.raw = [0] * tactors                      # the intensity bytes the motors run at
        self.parser = FrameParser(skip_bad_frames=True)      # as the firmware parses, byte by byte
        self.last_rx_s: float | None = None
        self.trips: list[Trip] = []
        self.wake_late_s = 0.0      # set by the pty server each time it wakes (0 in memory: the test is the clock)
        self.received: deque[tuple[float, int, bytes]] = deque(maxlen=200_000)   # (time, cmd, payload)
        self.changes: deque[tuple[float, tuple[int, ...]]] = deque(maxlen=200_000)  # motor states as they change
        self.errors = 0

    @property
    def levels(self) -> list[float]:
        return [round(b / 255.0, 3) for b in self.raw]

    def motors_on(self) -> bool:
        return any(self.raw)

    def _set(self, raw: list[int], now: float) -> None:
        if raw != self.raw:
            self.raw = raw
            self.changes.append((now, tuple(raw)))

    def receive(self, data: bytes) -> None:
        """The host's bytes, one at a time as the firmware's loop reads them (so answers and errors come in the
        firmware's order)."""
        now = self.clock()
        for byte in data:
            before = self.parser.bad_crc
            for cmd, payload in self.parser.feed(bytes([byte])):
                self._handle(cmd, payload, now)
            if self.parser.bad_crc != before:
                self.queue += encode(ERROR, bytes([ERR_CRC]))
                self.errors += 1

    def _handle(self, cmd: int, payload: bytes, now: float) -> None:
        self.last_rx_s = now
        self.received.append((now, cmd, payload))
        if cmd == SET:
            if not 1 <= len(payload) <= self.tactors:
                self.queue += encode(ERROR, bytes([ERR_LENGTH]))
                self.errors += 1
                return
            self._set(list(payload) + [0] * (self.tactors - len(payload)), now)
        elif cmd == STOP_ALL:
            self._set([0] * self.tactors, now)
        elif cmd == PING:
            self.queue += encode(PONG, payload[:1])
        elif cmd == VERSION:
            self.queue += encode_version_reply(VersionInfo(PROTOCOL_VERSION, self.tactors, CARRIER_HZ,
                                                           round(self.watchdog_s * 1000), FIRMWARE_NAME))
        else:
            self.queue += encode(ERROR, bytes([ERR_COMMAND]))
            self.errors += 1

    def deadline_s(self) -> float | None:
        """When the watchdog fires unless a frame comes (None while every motor is off)."""
        if not self.motors_on() or self.last_rx_s is None:
            return None
        return self.last_rx_s + self.watchdog_s

    def check(self) -> bool:
        """The firmware loop's watchdog test; True when it just turned the motors off."""
        deadline = self.deadline_s()
        now = self.clock()
        if deadline is None or now < deadline - 1e-9 or self.last_rx_s is None:
            return False
        self._set([0] * self.tactors, now)
        self.trips.append(Trip(self.last_rx_s, now, self.wake_late_s))
        self.queue += encode(WATCHDOG)
        return True

    def answers(self) -> bytes:
        self.check()
        return super().answers()

    def carrier(self, tactor: int, t_s: float) -> int:
        """The drive of ``tactor`` at ``t_s`` (0 or 1), as the firmware's 8 kHz timer makes the 250 Hz carrier."""
        step = int(t_s * CARRIER_HZ * 32) % 32
        return int(step < carrier_on_steps(self.raw[tactor]))


class BoardPty(PtyTwin):
    """A `BoardTwin` behind a pseudo-terminal; the server wakes at the watchdog deadline. ``realtime``: its thread
    asks for real-time priority (where the OS grants it), as the board is a microcontroller no other program
    preempts; ``realtime_granted`` says whether it got it."""

    twin: BoardTwin

    def __init__(self, twin: BoardTwin, realtime: bool = False) -> None:
        self.realtime, self.realtime_granted = realtime, False
        super().__init__(twin)

    def _serve(self) -> None:
        if self.realtime:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))    # 0: this thread, on Linux
                self.realtime_granted = True
            except (AttributeError, OSError):
                pass
        while not self._stop.is_set():
            timeout = PTY_POLL_S
            deadline = self.twin.deadline_s()
            if deadline is not None:
                timeout = max(0.0, min(timeout, deadline - self.twin.clock()))
            wake_at_s = self.twin.clock() + timeout
            ready = self._receive(timeout)
            self.twin.wake_late_s = 0.0 if ready else max(0.0, self.twin.clock() - wake_at_s)
            self._send(self.twin.answers())
