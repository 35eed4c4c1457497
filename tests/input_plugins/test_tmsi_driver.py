"""The TMSi driver against a fake amplifier that speaks the block protocol: start-up, VLDelta streaming,
lost and corrupt blocks, refusals, silence, and the stop on close."""
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.biosignals import tmsi, tmsi_driver
from input_plugins.biosignals.nodes import EmgFilterNode
from input_plugins.biosignals.tmsi import Block, ChannelDescriptor, VLDeltaInfo, build_block, decode_channel_data
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.graph import Graph
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import BusSink

BASE_HZ, SAMPLES = 2048, 8
# Two EMG channels (24-bit signed, 1 count = 0.0715 µV as a = 7.15e-8 V) and the sawtooth (16-bit).
CHANNELS = (ChannelDescriptor("EMG1", 1, 2, 0x0118, 7.15e-8, 0.0, 1, 0),
            ChannelDescriptor("EMG2", 1, 2, 0x0118, 7.15e-8, 1e-6, 1, 0),
            ChannelDescriptor("ZAAG", 10, 0, 0x0010, 1.0, 0.0, 0, 0))
INFO = VLDeltaInfo(0, 0, SAMPLES - 1, (0, 0, SAMPLES - 1))


def _words(*values):
    return struct.pack(f"<{len(values)}H", *values)


def id_data() -> bytes:
    """A device record laid out as the reference decoder reads it (pointers in words from the start)."""
    record_words = 9
    table = record_words
    strings_at = table + 6 * len(CHANNELS)

    def string(text: str) -> bytes:
        body = text.encode() + b"\x00" * (2 - len(text) % 2)
        return _words(len(body) // 2 + 1) + body
    blob = b""
    pointers = []
    description = string("Mobi-8 (fake)")
    names = [string(c.name) for c in CHANNELS]
    types = [_words(9, c.type, c.subtype, c.format) + struct.pack("<ffBb", c.a, c.b, c.unit_id, c.exponent)
             for c in CHANNELS]
    at = strings_at
    for part in [description] + names + types:
        pointers.append(at)
        blob += part
        at += len(part) // 2
    description_at, name_at, type_at = pointers[0], pointers[1:1 + len(CHANNELS)], pointers[1 + len(CHANNELS):]
    record = _words(record_words, 0) + struct.pack("<I", 123456) + _words(7, description_at, len(CHANNELS), 6,
                                                                          table)
    entries = b"".join(_words(type_at[k], name_at[k]) + struct.pack("<ff", 1.0, 0.0) for k in range(len(CHANNELS)))
    return record + entries + blob + b"\xff\xff"


def encode_delta(d: int) -> tuple[int, int]:
    """(bits, count) of one delta in the documented variable-length code (LSB first)."""
    if d == 0:
        return 0 | (0 << 4), 6
    if d == -1:
        return 0 | (3 << 4), 6
    for length in range(1, 16):
        raw = d if d > 0 else d + (1 << length)
        if 0 <= raw < (1 << length) and bool(raw >> (length - 1)) == (d > 0):
            return length | (raw << 4), 4 + length
    raise ValueError(d)


def vldelta_block(samples: list[list[int]]) -> bytes:
    """A VLDeltaData block for per-channel raw samples (the sawtooth has one per block)."""
    payload = b""
    for c, series in zip(CHANNELS, samples):
        payload += int(series[0]).to_bytes(c.bits // 8, "little", signed=True)
    wanted = [INFO.samples_per_block(j) for j in range(len(CHANNELS))]
    period = [max(wanted) // w for w in wanted]
    order, taken, j, cycle = [], [0] * len(CHANNELS), 0, 1
    while len(order) < sum(w - 1 for w in wanted):
        while taken[j] + 1 >= wanted[j] or cycle % period[j] != 0:
            j += 1
            if j == len(CHANNELS):
                j, cycle = 0, cycle + 1
        taken[j] += 1
        order.append((j, taken[j]))
        j += 1
        if j == len(CHANNELS):
            j, cycle = 0, cycle + 1
    bits, count = 0, 0
    for channel, k in order:
        code, n = encode_delta(int(samples[channel][k] - samples[channel][k - 1]))
        bits |= code << count
        count += n
    payload += bits.to_bytes((count + 15) // 16 * 2, "little")
    return build_block(0x2F, payload)


def frontend_payload(mode=0x03, setting=0) -> bytes:
    return _words(3, setting, mode, 0, 123456 & 0xFFFF, 123456 >> 16, 2, 0, 1, 1, 64, 64, 3, BASE_HZ)


class FakeTmsi:
    """Answers the start-up requests as a Mobi does and streams VLDelta blocks of a known signal."""

    def __init__(self, refuse=None, silent=False, lose_block=None, corrupt_block=None, blocks_per_read=4):
        self.written, self.queue, self.mode, self.setting = [], b"", 0x03, 0
        self.refuse, self.silent, self.lose, self.corrupt = refuse, silent, lose_block, corrupt_block
        self.blocks_per_read, self.block, self.id = blocks_per_read, 0, id_data()

    def write(self, data):
        data = bytes(data)
        self.written.append(data)
        if self.silent:
            return
        (block,), _, _ = tmsi.parse_blocks(data)
        if block.type == self.refuse:
            self.queue += build_block(0x00, _words(block.type, 3))       # "bad data"
        elif block.type == 0x03:
            self.queue += build_block(0x02, frontend_payload(self.mode, self.setting))
        elif block.type == 0x02:
            self.mode, self.setting = struct.unpack_from("<H", block.payload, 4)[0], block.payload[2]
            self.queue += build_block(0x00, _words(0x02, 0))
        elif block.type == 0x22:
            start, words = struct.unpack("<HH", block.payload)
            self.queue += build_block(0x23, self.id[2 * start:2 * (start + words)])
        elif block.type == 0x30:
            self.queue += build_block(0x31, _words(INFO.config, INFO.length, INFO.transmit_divider,
                                                   *INFO.sample_dividers))

    def signal(self, n: int) -> list[int]:
        t = (n + np.arange(SAMPLES)) / BASE_HZ
        return (20000 * np.sin(2 * np.pi * 60 * t)).astype(int).tolist()

    def read(self, size):
        if self.queue:
            out, self.queue = self.queue[:size], self.queue[size:]
            return out
        if self.silent or self.mode & 0x01:
            return b""
        out = b""
        for _ in range(self.blocks_per_read):
            n = self.block * SAMPLES
            first = self.signal(n)
            block = vldelta_block([first, [v // 2 for v in first], [(2 * self.block) % 65536]])
            if self.block == self.corrupt:
                block = block[:-1] + bytes([block[-1] ^ 0xFF])
            if self.block != self.lose:
                out += block
            self.block += 1
        return out

    def close(self):
        pass


def graph_with(fake, monkeypatch, **config):
    monkeypatch.setattr(tmsi_driver, "open_port", lambda port: fake)
    monkeypatch.setattr(tmsi_driver, "ANSWER_TIMEOUT_S", 0.05)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = tmsi_driver.TmsiSource({"port": "fake", **config}, context)
    emg = EmgFilterNode({"rate_hz": 2048.0, "channels": ["emg.a", "emg.b"]}, context)
    emg.add_input(source)
    sink = BusSink({}, context)
    sink.add_input(source)
    sink.add_input(emg)
    return Graph([sink]), source, context


def run(graph, context, polls=20):
    for _ in range(polls):
        context.clock.advance(SAMPLES * 4 / BASE_HZ)
        graph.poll()


def test_id_data_gives_every_channel_descriptor():
    device = tmsi.parse_id_data(id_data())
    assert device.serial_number == 123456 and device.description == "Mobi-8 (fake)"
    assert [c.name for c in device.channels] == ["EMG1", "EMG2", "ZAAG"]
    assert device.channels[0].bits == 24 and device.channels[0].signed
    assert device.channels[0].a == pytest.approx(7.15e-8) and device.channels[2].kind == "ZAAG"


def test_vldelta_round_trip_recovers_every_sample():
    samples = [[5, 7, 3, -200, -201, 1000, 999, 0], [0, 0, -1, -1, 20000, 19999, 3, 3], [14]]
    block = tmsi.parse_blocks(vldelta_block(samples))[0][0]
    assert decode_channel_data(block, CHANNELS, INFO) == samples


def test_an_overflow_code_reads_as_none_never_as_a_number():
    payload = (-(1 << 23)).to_bytes(3, "little", signed=True) + (5).to_bytes(3, "little", signed=True) + _words(0)
    assert decode_channel_data(Block(0x01, payload), CHANNELS, INFO) == [[None], [5], [0]]


def test_start_up_sequence_then_streaming_in_microvolts(monkeypatch):
    fake = FakeTmsi()
    graph, source, context = graph_with(fake, monkeypatch, channels=[0, 1], latency_s=0.03)
    graph.open()
    assert not source.lost, source.last_error
    types = [tmsi.parse_blocks(w)[0][0].type for w in fake.written]
    assert types[:2] == [0x03, 0x02] and types[-2:] == [0x30, 0x02] and 0x22 in types
    first_write = tmsi.parse_blocks(fake.written[1])[0][0]
    assert struct.unpack_from("<H", first_write.payload, 4)[0] & 0x03 == 0x03     # storage off, no data
    assert fake.mode & 0x01 == 0                                                   # and then started
    assert source.rate_hz == BASE_HZ
    run(graph, context)
    raw = context.bus.value("emg.raw")
    assert len(raw[0]) == 2 and source.emitted >= 20
    expected = [v * 7.15e-8 * 1e6 for v in fake.signal((fake.block - 1) * SAMPLES)]
    assert [row[0] for row in raw] == pytest.approx(expected)
    assert context.bus.value("emg.a") > context.bus.value("emg.b") > 0
    assert source.lost_blocks == 0
    graph.close()
    stop = tmsi.parse_blocks(fake.written[-1])[0][0]
    assert stop.type == 0x02 and struct.unpack_from("<H", stop.payload, 4)[0] == 0x01


def test_samples_are_stamped_on_arrival_minus_the_latency(monkeypatch):
    fake = FakeTmsi(blocks_per_read=1)
    graph, source, context = graph_with(fake, monkeypatch, latency_s=0.05)
    graph.open()
    stamped = []
    original = source.emit
    source.emit = lambda sample: (stamped.append(sample.time_s), original(sample))
    run(graph, context, polls=3)
    assert stamped and stamped[-1] == pytest.approx(context.clock() - 0.05)


def test_lost_blocks_are_counted_from_the_sawtooth(monkeypatch):
    fake = FakeTmsi(lose_block=6)
    graph, source, context = graph_with(fake, monkeypatch)
    graph.open()
    run(graph, context)
    assert source.lost_blocks == 1 and not source.lost


def test_a_corrupt_block_is_dropped_and_counted(monkeypatch):
    fake = FakeTmsi(corrupt_block=5)
    graph, source, context = graph_with(fake, monkeypatch)
    graph.open()
    run(graph, context)
    assert source.dropped >= 1 and source.emitted >= 18 and not source.lost


@pytest.mark.parametrize("fake,words", [
    (FakeTmsi(refuse=0x02), "configuring was refused: bad data"),
    (FakeTmsi(silent=True), "no FrontendInfo"),
])
def test_a_device_that_refuses_or_is_silent_is_lost_with_a_reason(monkeypatch, fake, words):
    graph, source, _ = graph_with(fake, monkeypatch)
    graph.open()
    assert source.lost and words in source.last_error


def test_a_channel_that_does_not_exist_lists_the_real_ones(monkeypatch):
    graph, source, _ = graph_with(FakeTmsi(), monkeypatch, channels=[0, 7])
    graph.open()
    assert source.lost and "[7] do not exist" in source.last_error and "EMG1" in source.last_error


def test_a_device_that_stops_sending_is_lost(monkeypatch, caplog):
    fake = FakeTmsi()
    graph, source, context = graph_with(fake, monkeypatch)
    graph.open()
    run(graph, context, polls=2)
    fake.silent = True
    for _ in range(30):
        context.clock.advance(0.1)
        graph.poll()
    assert source.lost and "tmsi: no data from fake for 1 s" in caplog.text


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=80))
def test_random_payloads_decode_or_raise_value_error(payload):
    try:
        decode_channel_data(Block(0x2F, payload), CHANNELS, INFO)
    except ValueError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=120))
def test_random_id_data_parses_or_raises_value_error(data):
    try:
        tmsi.parse_id_data(data)
    except ValueError:
        pass
