"""g.tec g.MOBIlab amplifier over a serial port (or Bluetooth serial), publishing raw EMG blocks.

The protocol is in `input_plugins.devices.gmobilab.codec`. Without a sync word a lost byte shifts every channel:
the driver resynchronises by stopping, flushing and selecting again when a value sits on the rail for a whole
block on every channel, which a real signal never does. A single lost byte that shifts the frames cannot be
detected this way (the protocol offers nothing to detect it with); a reopen reselects and so realigns.

Rig snippet::

    - type: emg_filter
      rate_hz: 256
      inputs:
        - type: gmobilab
          port: /dev/rfcomm0
          channels: [5, 6]        # the EMG inputs of the "multi" type

``twin: true`` instead of a port runs the driver against the amplifier's twin on a pseudo-terminal
(rigs/gmobilab_twin.yaml).
"""
from __future__ import annotations

import time
from typing import Any

from input_plugins.devices.gmobilab.codec import (
    BAUD,
    EMG_SENSITIVITY_UV,
    SELECT_ACK,
    START,
    STOP,
    FrameParser,
    channel_mask,
    counts_to_uv,
    on_the_rail,
)
from input_plugins.devices.gmobilab.twin import GMobilabTwin
from input_plugins.devices.serial_port import PtyTwinPort, SerialAmplifier, SerialPort, Silence, open_serial
from input_plugins.node import NodeError, Param
from input_plugins.sample import ChannelInfo, Sample

ANSWER_TIMEOUT_S = 1.0
SILENCE_S = 1.0          # no byte for this long while streaming: the device is lost (and reopened)
SETTINGS: dict[str, Any] = {"baudrate": BAUD, "bytesize": 8, "parity": "N", "stopbits": 1, "xonxoff": False,
                            "rtscts": False}


def open_port(port: str) -> SerialPort:
    """The serial port (a function of its own so tests can put the twin behind it)."""
    return open_serial(port, **SETTINGS)


def open_twin() -> SerialPort:
    """The amplifier's twin behind a pseudo-terminal (``twin: true``)."""
    return PtyTwinPort(GMobilabTwin(), **SETTINGS)


class GMobilabSource(SerialAmplifier):
    type_name = "gmobilab"
    description = "g.tec g.MOBIlab amplifier over serial: raw EMG blocks at 256 Hz (emg.raw)"
    params = {"port": Param(str, "", "serial port, e.g. /dev/ttyUSB0 or /dev/rfcomm0 (required unless twin)"),
              "twin": Param(bool, False, "talk to the amplifier's twin on a pseudo-terminal instead"),
              "channels": Param(list, [5, 6], "input numbers 1..8, in output order"),
              "sensitivity_uv": Param(float, EMG_SENSITIVITY_UV, "input range used by counts_to_uv"),
              "stream": Param(str, "emg.raw", "output stream name")}
    port: SerialPort | None = None

    def open(self) -> None:
        try:
            self.mask = channel_mask(list(self.config["channels"]))
        except ValueError as exc:
            raise NodeError(f"gmobilab: {exc}") from exc
        self._port_name = "the twin" if self.config["twin"] else self.config["port"]
        try:
            self.port = open_twin() if self.config["twin"] else open_port(self.config["port"])
        except Exception as exc:
            raise NodeError(f"gmobilab: cannot open {self._port_name}: {exc}") from exc
        self.parser = FrameParser(len(self.config["channels"]))
        self.resyncs = 0
        self._silence = Silence(self.type_name, self._port_name, SILENCE_S)
        self._select_and_start()

    def _io(self) -> SerialPort:
        if self.port is None:
            raise ConnectionError(f"gmobilab: {self._port_name} is closed")
        return self.port

    def _select_and_start(self) -> None:
        port = self._io()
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
            raise NodeError(f"gmobilab: channel selection on {self._port_name} was answered with "
                            f"{answer.hex() or 'nothing'} instead of 63; is it a g.MOBIlab, switched on?")
        port.write(START)
        self.parser.reset()

    def poll(self, now_s: float) -> None:
        data = self._io().read(4096)
        self._silence.heard(data, now_s)
        if not data:
            return
        frames = self.parser.feed(data)
        if not len(frames):
            return
        if on_the_rail(frames):
            # Every channel on the rail for a whole block: the framing slipped. Stop, flush, select again.
            self.dropped += len(frames)
            self.resyncs += 1
            self._io().write(STOP)
            self._select_and_start()
            return
        uv = counts_to_uv(frames, self.config["sensitivity_uv"])
        # Stamped with the arrival of the block's last frame; the radio's own delay is not known (the
        # protocol carries no device time), so it is not corrected for.
        info = tuple(ChannelInfo(f"ch{c}", "uV", "EMG") for c in self.config["channels"])
        self.emit(Sample(now_s, self.config["stream"], uv.tolist(), "uV", info))

    def close(self) -> None:
        port, self.port = self.port, None
        if port is not None:
            try:
                port.write(STOP)
            finally:
                port.close()
