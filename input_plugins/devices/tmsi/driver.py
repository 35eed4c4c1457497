"""TMSi Mobi / Porti / Mobita amplifier: start-up, acquisition and timestamps over serial, Bluetooth or TCP.

The codec is `input_plugins.devices.tmsi.codec`; this node talks to the device with this start-up sequence:
FrontendInfo is requested and written back with storage off and no data (mode |= 3) and the rate setting;
IDData is read until a block ends FF FF and parsed into channel descriptors; VLDeltaInfo gives the samples
per block of every channel; acquisition starts when mode bit 0 is cleared and stops with mode = 0x01. A
KeepAlive goes out every second while streaming.

Samples are scaled with each channel's a, b, unit and exponent to microvolts, and stamped on the input
layer's clock at the arrival of the block *minus* ``latency_s`` (the radio's transmission delay, which the
protocol does not carry: measure it once with a tap on an electrode, the default is 0). The sawtooth
channel steps 2*2^setting per block; a different step means blocks were lost: they are counted
(``lost_blocks``) and logged with their time, never filled in. A corrupt block (checksum, truncated bit
stream) is dropped and counted; a device that stops sending for a second is lost and reopened by the graph.

**UNCONFIRMED** (no amplifier here): the IDData read continuation (each reply's payload is taken as the
next words from the requested address), the VLDelta sign rule (``tmsi._delta_value``) and the KeepAlive
period. The rest is tested on byte fixtures built from the documented layouts.

Rig snippet::

    - type: emg_filter
      rate_hz: 2048
      inputs:
        - type: tmsi
          port: /dev/rfcomm0            # or socket://192.168.1.20:4242 for a Mobita
          channels: [0, 1]              # device channel numbers, in output order

With ``twin: true`` instead of a port, the driver starts the amplifier's twin (`input_plugins.devices.tmsi.twin`)
behind a pseudo-terminal and runs the same start-up and decoding against it (rigs/tmsi_twin.yaml).
"""
from __future__ import annotations

import logging
import time

from input_plugins.devices.serial_port import PtyTwinPort, SerialAmplifier, SerialPort, Silence, open_serial
from input_plugins.devices.tmsi import codec as tmsi
from input_plugins.devices.tmsi.twin import TmsiTwin
from input_plugins.node import NodeError, Param
from input_plugins.sample import ChannelInfo, Sample

log = logging.getLogger(__name__)

ANSWER_TIMEOUT_S = 1.0
SILENCE_S = 1.0
KEEP_ALIVE_S = 1.0
MAX_ID_READS = 64            # 64 x 0x80 words is far more than any device record
BAUD = 115200                # the Bluetooth serial port ignores it; a USB-serial adapter needs one


def open_port(port: str) -> SerialPort:
    """Serial, Bluetooth serial or ``socket://host:port`` (a function of its own so tests can put a twin there)."""
    return open_serial(port, baudrate=BAUD)


def open_twin() -> SerialPort:
    """The amplifier's twin behind a pseudo-terminal (``twin: true``)."""
    return PtyTwinPort(TmsiTwin(), baudrate=BAUD)


class TmsiSource(SerialAmplifier):
    type_name = "tmsi"
    port: SerialPort | None = None
    _port_name = ""
    description = "TMSi Mobi/Porti/Mobita amplifier: EMG/ECG in microvolts at its sample rate (emg.raw)"
    params = {"port": Param(str, "", "serial port, /dev/rfcomm0, or socket://host:4242 (required unless twin)"),
              "twin": Param(bool, False, "talk to the amplifier's twin on a pseudo-terminal instead"),
              "channels": Param(list, [0, 1], "device channel numbers (0-based), in output order"),
              "rate_setting": Param(int, -1, "sample rate = base / 2^setting; -1 keeps the device's"),
              "latency_s": Param(float, 0.0, "transmission delay subtracted from arrival times"),
              "stream": Param(str, "emg.raw", "output stream name")}

    # --- start-up --------------------------------------------------------------------------------
    def open(self) -> None:
        name = "the twin" if self.config["twin"] else self.config["port"]
        try:
            self.port = open_twin() if self.config["twin"] else open_port(name)
        except Exception as exc:
            raise NodeError(f"tmsi: cannot open {name}: {exc}") from exc
        self._port_name = name
        self._buffer = b""
        self.lost_blocks = 0
        self.corrupt_blocks = 0
        self._last_saw: int | None = None
        self.info: tmsi.FrontendInfo | None = None
        self._silence = Silence(self.type_name, name, SILENCE_S)
        info_block = self._ask(tmsi.frontend_info_request(), 0x02, "FrontendInfo")
        try:
            info = self.info = tmsi.parse_frontend_info(info_block.payload)
        except ValueError as exc:
            raise NodeError(f"tmsi: {name} answered with a bad FrontendInfo: {exc}") from exc
        setting = self.config["rate_setting"] if self.config["rate_setting"] >= 0 else info.rate_setting
        self.setting = setting
        quiet = info.mode | tmsi.MODE_NO_DATA | tmsi.MODE_STORAGE_OFF
        self._acknowledged(tmsi.frontend_info_write(info, quiet, setting), "configuring")
        self.device = self._read_id_data()
        vld = self._ask(tmsi.build_block(0x30), 0x31, "VLDeltaInfo")
        try:
            self.vld = tmsi.parse_vldelta_info(vld.payload, len(self.device.channels))
        except ValueError as exc:
            raise NodeError(f"tmsi: bad VLDeltaInfo from {name}: {exc}") from exc
        self.selected = list(self.config["channels"])
        bad = [c for c in self.selected if not 0 <= c < len(self.device.channels)]
        if bad or not self.selected:
            raise NodeError(f"tmsi: channels {bad or self.selected} do not exist; {name} has "
                            f"{len(self.device.channels)}: " + ", ".join(
                                f"{k} {c.name} ({c.kind})" for k, c in enumerate(self.device.channels)))
        rates = {self.vld.samples_per_block(c) for c in self.selected}
        if len(rates) > 1:
            raise NodeError(f"tmsi: channels {self.selected} run at different rates; choose channels of one kind")
        self.rate_hz = info.base_sample_rate / 2 ** setting / (self.vld.sample_dividers[self.selected[0]] + 1)
        self._acknowledged(tmsi.frontend_info_write(info, quiet & ~tmsi.MODE_NO_DATA, setting), "starting")
        self._last_keep_alive = time.monotonic()

    def _read(self) -> list[tmsi.Block]:
        data = self._io().read(4096)
        if not data:
            time.sleep(0.002)
            return []
        blocks, self._buffer, dropped = tmsi.parse_blocks(self._buffer + data)
        self.dropped += dropped
        return blocks

    def _ask(self, request: bytes, answer_type: int, what: str) -> tmsi.Block:
        self._io().write(request)
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        while time.monotonic() < deadline:
            for block in self._read():
                if block.type == answer_type:
                    return block
                if block.type == 0x00 and tmsi.ack_error(block) != "ok":
                    raise NodeError(f"tmsi: {self._port_name} refused the {what} request: "
                                    f"{tmsi.ack_error(block)}")
        raise NodeError(f"tmsi: no {what} from {self._port_name} within {ANSWER_TIMEOUT_S:g} s; is it a TMSi "
                        "amplifier, switched on and paired?")

    def _acknowledged(self, request: bytes, what: str) -> None:
        ack = self._ask(request, 0x00, what)
        if tmsi.ack_error(ack) != "ok":
            raise NodeError(f"tmsi: {what} was refused: {tmsi.ack_error(ack)}")

    def _read_id_data(self) -> tmsi.InputDevice:
        data, address = b"", 0
        for _ in range(MAX_ID_READS):
            block = self._ask(tmsi.id_read_request(address), 0x23, "IDData")
            data += block.payload
            address += len(block.payload) // 2
            if tmsi.id_data_complete(block.payload) or not block.payload:
                try:
                    return tmsi.parse_id_data(data)
                except ValueError as exc:
                    raise NodeError(f"tmsi: the device record of {self._port_name} is unreadable: {exc}") \
                        from exc
        raise NodeError(f"tmsi: IDData from {self._port_name} never ended (FF FF) after {MAX_ID_READS} reads")

    # --- streaming -------------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        if time.monotonic() - self._last_keep_alive > KEEP_ALIVE_S:
            self._io().write(tmsi.keep_alive())
            self._last_keep_alive = time.monotonic()
        data = self._io().read(65536)
        self._silence.heard(data, now_s)
        if not data:
            return
        blocks, self._buffer, dropped = tmsi.parse_blocks(self._buffer + data)
        self.dropped += dropped
        for block in blocks:
            if block.type in (0x01, 0x2F):
                self._samples(block, now_s)

    def _samples(self, block: tmsi.Block, now_s: float) -> None:
        try:
            raw = tmsi.decode_channel_data(block, self.device.channels, self.vld)
        except ValueError as exc:
            self.corrupt_blocks += 1
            self.dropped += 1
            log.warning("tmsi: dropped a corrupt block: %s", exc)
            return
        self._check_sawtooth(raw, now_s)
        columns = []
        for c in self.selected:
            descriptor = self.device.channels[c]
            columns.append([None if v is None else descriptor.to_microvolts(v) for v in raw[c]])
        frames = [list(row) for row in zip(*columns, strict=True)]
        info = tuple(ChannelInfo(self.device.channels[c].name or f"ch{c}", "uV", self.device.channels[c].kind)
                     for c in self.selected)
        # Overflow (an electrode off, saturation) stays None: the filter's quality check reports it.
        self.emit(Sample(now_s - self.config["latency_s"], self.config["stream"], frames, "uV", info))

    def _check_sawtooth(self, raw: list[list[int | None]], now_s: float) -> None:
        saw = [k for k, c in enumerate(self.device.channels) if c.type == 10]
        value = raw[saw[-1]][0] if saw else None
        if value is None:
            return
        step = 2 * 2 ** self.setting
        if self._last_saw is not None:
            bits = self.device.channels[saw[-1]].bits
            moved = (value - self._last_saw) % (1 << bits)
            if moved != step and step:
                missing = max(0, moved // step - 1)
                self.lost_blocks += missing
                log.warning("tmsi: %d block(s) lost before t=%.3f s (sawtooth moved %d, expected %d)",
                            missing, now_s, moved, step)
        self._last_saw = value

    def _io(self) -> SerialPort:
        if self.port is None:
            raise ConnectionError(f"tmsi: {self._port_name} is closed")
        return self.port

    def close(self) -> None:
        port, self.port = self.port, None
        if port is None:
            return
        try:
            if self.info is not None:
                port.write(tmsi.frontend_info_write(self.info, tmsi.MODE_NO_DATA, self.setting))
        finally:
            port.close()
