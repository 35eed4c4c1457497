"""The vibrotactor board (our frame protocol, `haptics.devices.board_protocol`) over a serial port, a Bluetooth
serial port (rfcomm) or, with ``twin: true``, its twin behind a pseudo-terminal.

On ``open`` it asks the board's VERSION (protocol, tactor count, carrier, watchdog) and refuses a board that speaks
another protocol or has fewer tactors than the rig says. Every change goes out as one SET frame with every
tactor's intensity; ``tick`` repeats it every KEEPALIVE_MS so the board's 100 ms watchdog never trips while the
host lives, PINGs once a second and counts the board's answers: a board silent for SILENCE_S is lost.

>>> board = VibrotactorBoard("sleeve", 4, config={"port": ""}, twin=True)
>>> board.open(); board.version.firmware, board.version.carrier_hz
('magupta-vibrotactor-twin 1.0', 250)
>>> board.send({0: 0.0, 1: 1.0, 2: 0.0, 3: 0.0})
>>> import time; deadline = time.monotonic() + 2
>>> while board.board_twin.levels != [0.0, 1.0, 0.0, 0.0] and time.monotonic() < deadline:
...     time.sleep(0.002)
>>> board.board_twin.levels
[0.0, 1.0, 0.0, 0.0]
>>> board.close()
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

from haptics.devices.base import DeviceError, HapticDevice, Param
from haptics.devices.board_protocol import (
    ERROR,
    KEEPALIVE_MS,
    PING,
    PONG,
    PROTOCOL_VERSION,
    SET,
    STOP_ALL,
    VERSION,
    VERSION_REPLY,
    WATCHDOG,
    FrameParser,
    VersionInfo,
    decode_version_reply,
    encode,
    levels_to_payload,
)
from haptics.devices.board_twin import BoardPty, BoardTwin
from haptics.safety import SafetyLimits
from input_plugins.devices.serial_port import SerialPort, open_serial, serial_probe

HANDSHAKE_S = 1.0            # how long open waits for the VERSION reply
PING_S = 1.0
SILENCE_S = 3.0              # no answer to PINGs for this long: the board is lost (Bluetooth out of range)


class VibrotactorBoard(HapticDevice):
    type_name = "vibrotactor_board"
    description = "our twelve-tactor board (haptics/firmware/vibrotactor_board), serial or Bluetooth serial"
    default_tactors = 12
    max_tactors = 16
    params = {
        "port": Param(str, "", "serial port: /dev/ttyACM0, /dev/rfcomm0, COM5 (not needed with twin: true)"),
        "baud": Param(int, 115200, "the firmware's baud rate"),
        "keepalive_ms": Param(float, float(KEEPALIVE_MS), "repeat the state this often (< 100 ms: the watchdog)"),
    }

    def __init__(self, name: str = "", tactor_count: int = 0, limits: SafetyLimits | None = None,
                 config: Mapping[str, Any] | None = None, twin: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name, tactor_count, limits, config, twin)
        if not twin and not self.config["port"]:
            raise ValueError("port is required (e.g. /dev/ttyACM0 or /dev/rfcomm0), or twin: true for the twin")
        if not 5.0 <= float(self.config["keepalive_ms"]) <= 80.0:
            raise ValueError(f"keepalive_ms {self.config['keepalive_ms']} must be within 5..80 (the board's "
                             f"watchdog stops the motors after 100 ms of silence)")
        self.clock = clock
        self.port: SerialPort | None = None
        self.pty: BoardPty | None = None
        self.board_twin: BoardTwin | None = None
        self.parser = FrameParser()
        self.version: VersionInfo | None = None
        self._payload = bytes(self.tactor_count)
        self._last_write_s = 0.0
        self._last_ping_s = 0.0
        self._last_answer_s = 0.0
        self._ping_seq = 0
        self.answers = {"pong": 0, "watchdog": 0, "error": 0}
        self.bytes_written = 0

    # --- life cycle ------------------------------------------------------------------------------------------
    def open(self) -> None:
        if self.twin:
            if self.board_twin is None:
                self.board_twin = BoardTwin(self.tactor_count)
            self.pty = BoardPty(self.board_twin)
            path = self.pty.port
        else:
            path = self.config["port"]
        try:
            self.port = open_serial(path, baudrate=int(self.config["baud"]))
        except Exception as exc:
            self._stop_pty()
            raise DeviceError(f"{self.name}: cannot open {path}: {exc}") from exc
        try:
            self.version = self._handshake()
        except Exception:
            self.close()
            raise
        now = self.clock()
        self._last_answer_s = self._last_ping_s = now
        self.parser = FrameParser()
        self._write(encode(STOP_ALL), now)
        self.is_open = True

    def _handshake(self) -> VersionInfo:
        assert self.port is not None
        self.port.reset_input_buffer()
        self.port.write(encode(VERSION))
        parser = FrameParser()
        deadline = self.clock() + HANDSHAKE_S
        while self.clock() < deadline:
            for cmd, payload in parser.feed(self.port.read(256)):
                if cmd == VERSION_REPLY:
                    info = decode_version_reply(payload)
                    if info.protocol != PROTOCOL_VERSION:
                        raise DeviceError(f"{self.name}: the board speaks protocol {info.protocol}, this host "
                                          f"{PROTOCOL_VERSION}: flash haptics/firmware/vibrotactor_board")
                    if info.tactors < self.tactor_count:
                        raise DeviceError(f"{self.name}: the board drives {info.tactors} tactors, the rig says "
                                          f"tactors: {self.tactor_count}; lower it to {info.tactors}")
                    return info
            time.sleep(0.002)
        raise DeviceError(f"{self.name}: no VERSION answer within {HANDSHAKE_S:g} s on "
                          f"{self.pty.port if self.pty else self.config['port']} (is it the vibrotactor firmware, "
                          f"at {self.config['baud']} baud?)")

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.write(encode(STOP_ALL))
            except Exception:
                pass
            try:
                self.port.close()
            except Exception:
                pass
            self.port = None
        self._stop_pty()
        self.is_open = False

    def _stop_pty(self) -> None:
        if self.pty is not None:
            self.pty.stop()
            self.pty = None

    # --- the wire ----------------------------------------------------------------------------------------------
    def _write(self, frame: bytes, now: float) -> None:
        if self.port is None:
            raise DeviceError(f"{self.name}: not open")
        try:
            self.port.write(frame)
        except Exception as exc:
            raise DeviceError(f"{self.name}: write failed: {exc}") from exc
        self._last_write_s = now
        self.bytes_written += len(frame)

    def send(self, intensities: dict[int, float]) -> None:
        levels = [float(intensities.get(t, 0.0)) for t in range(self.tactor_count)]
        self._payload = levels_to_payload(levels)
        self._write(encode(SET, self._payload), self.clock())
        self.frames += 1

    def all_off(self) -> None:
        self._payload = bytes(self.tactor_count)
        now = self.clock()
        self._write(encode(STOP_ALL), now)
        self._write(encode(SET, self._payload), now)

    def tick(self, now_s: float) -> None:
        now = self.clock()
        if now - self._last_write_s >= float(self.config["keepalive_ms"]) / 1000.0:
            self._write(encode(SET, self._payload), now)
        if now - self._last_ping_s >= PING_S:
            self._ping_seq = (self._ping_seq + 1) & 0xFF
            self._write(encode(PING, bytes([self._ping_seq])), now)
            self._last_ping_s = now
        self._read(now)
        if now - self._last_answer_s > SILENCE_S:
            raise DeviceError(f"{self.name}: no answer from the board for {SILENCE_S:g} s")

    def _read(self, now: float) -> None:
        if self.port is None:
            return
        try:
            data = self.port.read(256)
        except Exception as exc:
            raise DeviceError(f"{self.name}: read failed: {exc}") from exc
        for cmd, _ in self.parser.feed(data):
            self._last_answer_s = now
            if cmd == PONG:
                self.answers["pong"] += 1
            elif cmd == WATCHDOG:
                self.answers["watchdog"] += 1
            elif cmd == ERROR:
                self.answers["error"] += 1

    def next_tick_s(self) -> float:
        return self._last_write_s + float(self.config["keepalive_ms"]) / 1000.0

    @classmethod
    def probe(cls) -> str:
        return serial_probe()

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out.update({"bytes": self.bytes_written, "answers": dict(self.answers), "bad_crc": self.parser.bad_crc,
                    "firmware": self.version.firmware if self.version else None})
        return out
