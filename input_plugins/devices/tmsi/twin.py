"""A TMSi Mobi's twin: answers the start-up requests as the amplifier does and streams VLDelta blocks.

The twin has two EMG channels (24-bit signed, 1 count = 0.0715 µV) and the sawtooth (16-bit), a base rate of
2048 Hz and 8 samples of each channel per block: 256 blocks a second. Channel 1 carries a 60 Hz sine of 20000
counts (1.43 mV), channel 2 half of it. Faults are asked for by name: ``refuse`` (a block type answered with
"bad data"), ``silent``, ``lose_block`` and ``corrupt_block`` (a block number).

In memory, as the driver's port (tests)::

    twin = TmsiTwin(lose_block=6)
    monkeypatch.setattr(driver, "open_port", lambda port: twin)

Behind a pseudo-terminal, paced by the wall clock, opened with pyserial (what ``twin: true`` does)::

    port = PtyTwinPort(TmsiTwin(), baudrate=115200)     # port.name is the pty's path

>>> twin = TmsiTwin()
>>> _ = twin.write(codec.frontend_info_request())
>>> codec.parse_frontend_info(codec.parse_blocks(twin.read(4096))[0][0].payload).base_sample_rate
2048
"""
from __future__ import annotations

import struct

import numpy as np

from input_plugins.devices.tmsi import codec
from input_plugins.devices.tmsi.codec import ChannelDescriptor, VLDeltaInfo, build_block
from input_plugins.devices.twin import SerialTwin

BASE_HZ = 2048
SAMPLES = 8                   # samples of each EMG channel per block
SERIAL_NUMBER = 123456
CHANNELS = (ChannelDescriptor("EMG1", 1, 2, 0x0118, 7.15e-8, 0.0, 1, 0),
            ChannelDescriptor("EMG2", 1, 2, 0x0118, 7.15e-8, 1e-6, 1, 0),
            ChannelDescriptor("ZAAG", 10, 0, 0x0010, 1.0, 0.0, 0, 0))
INFO = VLDeltaInfo(0, 0, SAMPLES - 1, (0, 0, SAMPLES - 1))
SIGNAL_HZ = 60.0
SIGNAL_COUNTS = 20000


def words(*values: int) -> bytes:
    return struct.pack(f"<{len(values)}H", *values)


def id_data(channels: tuple[ChannelDescriptor, ...] = CHANNELS, description: str = "Mobi-8 (twin)") -> bytes:
    """A device record laid out as the reference decoder reads it (pointers in words from the start)."""
    record_words = 9
    table = record_words
    strings_at = table + 6 * len(channels)

    def string(text: str) -> bytes:
        body = text.encode() + b"\x00" * (2 - len(text) % 2)
        return words(len(body) // 2 + 1) + body
    blob = b""
    pointers = []
    names = [string(c.name) for c in channels]
    types = [words(9, c.type, c.subtype, c.format) + struct.pack("<ffBb", c.a, c.b, c.unit_id, c.exponent)
             for c in channels]
    at = strings_at
    for part in [string(description)] + names + types:
        pointers.append(at)
        blob += part
        at += len(part) // 2
    description_at, name_at, type_at = pointers[0], pointers[1:1 + len(channels)], pointers[1 + len(channels):]
    record = words(record_words, 0) + struct.pack("<I", SERIAL_NUMBER) + words(7, description_at, len(channels), 6,
                                                                               table)
    entries = b"".join(words(type_at[k], name_at[k]) + struct.pack("<ff", 1.0, 0.0) for k in range(len(channels)))
    return record + entries + blob + b"\xff\xff"


def encode_delta(delta: int) -> tuple[int, int]:
    """(bits, count) of one delta in the variable-length code (LSB first): a 4-bit length, then the value."""
    if delta == 0:
        return 0 | (0 << 4), 6
    if delta == -1:
        return 0 | (3 << 4), 6
    for length in range(1, 16):
        raw = delta if delta > 0 else delta + (1 << length)
        if 0 <= raw < (1 << length) and bool(raw >> (length - 1)) == (delta > 0):
            return length | (raw << 4), 4 + length
    raise ValueError(f"a delta of {delta} does not fit 15 bits")


def _delta_order(info: VLDeltaInfo, count: int) -> list[tuple[int, int]]:
    """(channel, sample) of every delta in the order the stream carries them (round-robin, dividers in phase)."""
    wanted = [info.samples_per_block(j) for j in range(count)]
    period = [max(wanted) // w for w in wanted]
    order: list[tuple[int, int]] = []
    taken, j, cycle = [0] * count, 0, 1
    while len(order) < sum(w - 1 for w in wanted):
        while taken[j] + 1 >= wanted[j] or cycle % period[j] != 0:
            j += 1
            if j == count:
                j, cycle = 0, cycle + 1
        taken[j] += 1
        order.append((j, taken[j]))
        j += 1
        if j == count:
            j, cycle = 0, cycle + 1
    return order


def vldelta_block(samples: list[list[int]], channels: tuple[ChannelDescriptor, ...] = CHANNELS,
                  info: VLDeltaInfo = INFO) -> bytes:
    """A VLDeltaData block for per-channel raw samples (the sawtooth has one per block)."""
    payload = b""
    for descriptor, series in zip(channels, samples, strict=True):
        payload += int(series[0]).to_bytes(descriptor.bits // 8, "little", signed=True)
    bits, count = 0, 0
    for channel, k in _delta_order(info, len(channels)):
        code, n = encode_delta(int(samples[channel][k] - samples[channel][k - 1]))
        bits |= code << count
        count += n
    payload += bits.to_bytes((count + 15) // 16 * 2, "little")
    return build_block(0x2F, payload)


def frontend_payload(mode: int = 0x03, setting: int = 0) -> bytes:
    """FrontendInfo: 3 user channels, the rate setting, the mode, the serial number, ..., base rate 2048 Hz."""
    return words(3, setting, mode, 0, SERIAL_NUMBER & 0xFFFF, SERIAL_NUMBER >> 16, 2, 0, 1, 1, 64, 64, 3, BASE_HZ)


class TmsiTwin(SerialTwin):
    """A Mobi: start-up answers, then VLDelta blocks of a known signal while mode bit 0 is clear."""

    rate_hz = BASE_HZ / SAMPLES

    def __init__(self, refuse: int | None = None, silent: bool = False, lose_block: int | None = None,
                 corrupt_block: int | None = None, blocks_per_read: int = 4) -> None:
        super().__init__()
        self.mode, self.setting = 0x03, 0
        self.refuse, self.silent, self.lose, self.corrupt = refuse, silent, lose_block, corrupt_block
        self.units_per_read, self.block, self.id = blocks_per_read, 0, id_data()
        self.bad_requests = 0          # host bytes that were no block (dropped and counted, as the device does)
        self._tail = b""               # a request split across reads, waiting for its end

    @property
    def streaming(self) -> bool:
        return not self.silent and not self.mode & codec.MODE_NO_DATA

    def receive(self, data: bytes) -> None:
        if self.silent:
            return
        blocks, self._tail, dropped = codec.parse_blocks(self._tail + data)
        self.bad_requests += dropped
        for block in blocks:
            self._answer(block)

    def _answer(self, block: codec.Block) -> None:
        if block.type == self.refuse:
            self.queue += build_block(0x00, words(block.type, 3))       # "bad data"
        elif block.type == 0x03:
            self.queue += build_block(0x02, frontend_payload(self.mode, self.setting))
        elif block.type == 0x02 and len(block.payload) >= 6:
            self.mode, self.setting = struct.unpack_from("<H", block.payload, 4)[0], block.payload[2]
            self.queue += build_block(0x00, words(0x02, 0))
        elif block.type == 0x22 and len(block.payload) >= 4:
            start, count = struct.unpack_from("<HH", block.payload)
            self.queue += build_block(0x23, self.id[2 * start:2 * (start + count)])
        elif block.type == 0x30:
            self.queue += build_block(0x31, words(INFO.config, INFO.length, INFO.transmit_divider,
                                                  *INFO.sample_dividers))

    def signal(self, first_sample: int) -> list[int]:
        """Channel 1's raw counts for the block starting at ``first_sample``."""
        t = (first_sample + np.arange(SAMPLES)) / BASE_HZ
        return [int(v) for v in (SIGNAL_COUNTS * np.sin(2 * np.pi * SIGNAL_HZ * t)).astype(int)]

    def stream(self, units: int) -> bytes:
        out = b""
        for _ in range(units):
            first = self.signal(self.block * SAMPLES)
            block = vldelta_block([first, [v // 2 for v in first], [(2 * self.block) % 65536]])
            if self.block == self.corrupt:
                block = block[:-1] + bytes([block[-1] ^ 0xFF])
            if self.block != self.lose:
                out += block
            self.block += 1
        return out

