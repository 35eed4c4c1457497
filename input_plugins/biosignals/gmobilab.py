"""g.tec g.MOBIlab amplifier over a serial port (or Bluetooth serial), publishing raw EMG blocks.

Facts from ``../shared/reference/DEVICES.md`` section 1 (two independent drivers agree): 57600 baud
8N1 without flow control, flushed and sent a break before it answers; select channels with ``c``,
a mask (ch1 = 0x80 ... ch8 = 0x01) and a space, answered by the byte 0x63; ``a`` starts and ``b`` stops
streaming (neither answered); frames are one int16 per selected channel with no header, sync word or
checksum, at a fixed 256 Hz.

**Not confirmed** (so kept in one small function each): the byte order (little-endian is implied by
both drivers copying into native shorts on x86) and the scaling. :func:`counts_to_uv` uses TOBI's
sensitivity / 2^17 microvolts per count with the EMG sensitivity of 5000 uV; calibrate against a known
signal before trusting absolute microvolts. Without a sync word a lost byte shifts every channel: the
driver resynchronises by stopping, flushing and selecting again when a value sits on the rail for a
whole block on every channel, which a real signal never does. A single lost byte that shifts the frames
cannot be detected this way (the protocol offers nothing to detect it with); a reopen reselects and so
realigns.

Rig snippet::

    - type: emg_filter
      rate_hz: 256
      inputs:
        - type: gmobilab
          port: /dev/rfcomm0
          channels: [5, 6]        # the EMG inputs of the "multi" type
"""
from __future__ import annotations

import time

import numpy as np

from input_plugins.node import NodeError, Param, Source
from input_plugins.sample import ChannelInfo, Sample

BAUD = 57600
RATE_HZ = 256.0
SELECT_ACK = 0x63
ANSWER_TIMEOUT_S = 1.0
EMG_SENSITIVITY_UV = 5000.0
SILENCE_S = 1.0          # no byte for this long while streaming: the device is lost (and reopened)


def channel_mask(channels: list[int]) -> int:
    """ch1 = 0x80 ... ch8 = 0x01."""
    if not channels or any(not 1 <= c <= 8 for c in channels) or len(set(channels)) != len(channels):
        raise ValueError(f"channels must be distinct numbers 1..8, not {channels}")
    mask = 0
    for c in channels:
        mask |= 0x80 >> (c - 1)
    return mask


def counts_to_uv(counts: np.ndarray, sensitivity_uv: float = EMG_SENSITIVITY_UV) -> np.ndarray:
    """Raw counts to microvolts. UNCONFIRMED scaling (TOBI's formula); see the module docstring."""
    return np.asarray(counts, dtype=float) * sensitivity_uv / (2 * 2 ** 16)


class FrameParser:
    """Bytes -> (frames, channels) int16; keeps a partial frame for the next call."""

    def __init__(self, channels: int) -> None:
        self.channels = channels
        self._buffer = b""

    def feed(self, data: bytes) -> np.ndarray:
        self._buffer += data
        frame_bytes = 2 * self.channels
        whole = len(self._buffer) - len(self._buffer) % frame_bytes
        frames = np.frombuffer(self._buffer[:whole], dtype="<i2").reshape(-1, self.channels)
        self._buffer = self._buffer[whole:]
        return frames

    def reset(self) -> None:
        self._buffer = b""


def serial_probe() -> str:
    """What ``python -m input_plugins list`` says of a serial amplifier (shared by the serial drivers)."""
    try:
        import serial  # noqa: F401
    except ImportError:
        return "library missing: pyserial"
    return "usable when its serial port is given (no auto-detection)"


def read_or_lost(source, port, size: int, now_s: float, silence_s: float = SILENCE_S) -> bytes:
    """Bytes from a serial amplifier; a device silent for ``silence_s`` raises ConnectionError, so the graph
    marks it lost (and reopens it with backoff) and the game logs the gap: nothing is invented to fill it."""
    data = port.read(size)
    if data:
        source._last_data_s = now_s
    elif getattr(source, "_last_data_s", None) is None:
        source._last_data_s = now_s
    elif now_s - source._last_data_s > silence_s:
        raise ConnectionError(f"{source.type_name}: no data from {source.config['port']} for {silence_s:g} s")
    return data


def open_port(port: str):
    """The serial port (a function of its own so tests can put a fake device behind it)."""
    import serial
    return serial.serial_for_url(port, baudrate=BAUD, bytesize=8, parity="N", stopbits=1, timeout=0,
                                 xonxoff=False, rtscts=False)


class GMobilabSource(Source):
    type_name = "gmobilab"
    description = "g.tec g.MOBIlab amplifier over serial: raw EMG blocks at 256 Hz (emg.raw)"
    params = {"port": Param(str, "", "serial port, e.g. /dev/ttyUSB0 or /dev/rfcomm0", required=True),
              "channels": Param(list, [5, 6], "input numbers 1..8, in output order"),
              "sensitivity_uv": Param(float, EMG_SENSITIVITY_UV, "input range used by counts_to_uv"),
              "stream": Param(str, "emg.raw", "output stream name")}

    @classmethod
    def probe(cls) -> str:
        return serial_probe()

    def open(self) -> None:
        try:
            self.mask = channel_mask(list(self.config["channels"]))
        except ValueError as exc:
            raise NodeError(f"gmobilab: {exc}") from exc
        try:
            self.port = open_port(self.config["port"])
        except Exception as exc:
            raise NodeError(f"gmobilab: cannot open {self.config['port']}: {exc}") from exc
        self.parser = FrameParser(len(self.config["channels"]))
        self.resyncs = 0
        self._last_data_s = None
        self._select_and_start()

    def _select_and_start(self) -> None:
        port = self.port
        port.reset_input_buffer()     # the drivers' termios workaround: flush and break before talking
        port.send_break(0.05)
        port.write(bytes([ord("c"), self.mask, ord(" ")]))
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        answer = b""
        while not answer and time.monotonic() < deadline:
            answer = port.read(1)
            if not answer:
                time.sleep(0.005)
        if answer != bytes([SELECT_ACK]):
            raise NodeError(f"gmobilab: channel selection on {self.config['port']} was answered with "
                            f"{answer.hex() or 'nothing'} instead of 63; is it a g.MOBIlab, switched on?")
        port.write(b"a")
        self.parser.reset()

    def poll(self, now_s: float) -> None:
        data = read_or_lost(self, self.port, 4096, now_s)
        if not data:
            return
        frames = self.parser.feed(data)
        if not len(frames):
            return
        if len(frames) >= 8 and np.all((frames == 32767) | (frames == -32768)):
            # Every channel on the rail for a whole block: the framing slipped. Stop, flush, select again.
            self.dropped += len(frames)
            self.resyncs += 1
            self.port.write(b"b")
            self._select_and_start()
            return
        uv = counts_to_uv(frames, self.config["sensitivity_uv"])
        # Stamped with the arrival of the block's last frame; the radio's own delay is not known (the
        # protocol carries no device time), so it is not corrected for.
        info = tuple(ChannelInfo(f"ch{c}", "uV", "EMG") for c in self.config["channels"])
        self.emit(Sample(now_s, self.config["stream"], uv.tolist(), "uV", info))

    def close(self) -> None:
        port = getattr(self, "port", None)
        if port is not None:
            try:
                port.write(b"b")
            finally:
                port.close()
                self.port = None
