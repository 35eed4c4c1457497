"""The g.MOBIlab driver against a fake amplifier on a fake serial port."""
import numpy as np
import pytest

from input_plugins.biosignals import gmobilab
from input_plugins.biosignals.gmobilab import FrameParser, GMobilabSource, channel_mask, counts_to_uv
from input_plugins.biosignals.nodes import EmgFilterNode
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.graph import Graph
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import BusSink


class FakeMobilab:
    """Answers channel selection with 0x63 and streams int16 frames after 'a', as the device does."""

    def __init__(self, answer=b"\x63", frames_per_read=32, rail_after=None):
        self.answer, self.frames_per_read, self.rail_after = answer, frames_per_read, rail_after
        self.written, self.queue, self.streaming, self.reads, self.n = [], b"", False, 0, 0
        self.channels = 0

    def reset_input_buffer(self):
        self.queue = b""

    def send_break(self, duration):
        pass

    def write(self, data):
        self.written.append(bytes(data))
        if data[:1] == b"c":
            self.channels = bin(data[1]).count("1")
            self.queue += self.answer
        elif data == b"a":
            self.streaming = True
        elif data == b"b":
            self.streaming = False

    def read(self, size):
        if self.queue:
            out, self.queue = self.queue[:size], self.queue[size:]
            return out
        if not self.streaming:
            return b""
        self.reads += 1
        if self.rail_after is not None and self.reads == self.rail_after and not getattr(self, "held", b""):
            return np.full((16, self.channels), 32767, dtype="<i2").tobytes()
        t = (self.n + np.arange(self.frames_per_read)) / 256.0
        self.n += self.frames_per_read
        frames = np.stack([1000 * np.sin(2 * np.pi * 40 * t) * (c + 1) for c in range(self.channels)], axis=1)
        data = frames.astype("<i2").tobytes()
        if self.reads == 2:            # a frame split across two reads: the rest comes with the next one
            data, self.held = data[:-3], data[-3:]
        elif getattr(self, "held", b""):
            data, self.held = self.held + data, b""
        return data

    def close(self):
        pass


def graph_with(fake, monkeypatch, channels=(5, 6)):
    monkeypatch.setattr(gmobilab, "open_port", lambda port: fake)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = GMobilabSource({"port": "fake", "channels": list(channels)}, context)
    emg = EmgFilterNode({"rate_hz": 256.0, "highpass_hz": 10.0, "channels": ["emg.a", "emg.b"]}, context)
    emg.add_input(source)
    sink = BusSink({}, context)
    sink.add_input(source)
    sink.add_input(emg)
    return Graph([sink]), source, context


def test_mask_and_scaling():
    assert channel_mask([1]) == 0x80 and channel_mask([8]) == 0x01 and channel_mask([5, 6]) == 0x0C
    with pytest.raises(ValueError):
        channel_mask([0])
    assert counts_to_uv(np.array([2 ** 17])) == pytest.approx([5000.0])


def test_frames_split_across_reads_are_reassembled():
    parser = FrameParser(2)
    data = np.arange(20, dtype="<i2").tobytes()
    assert parser.feed(data[:7]).shape == (1, 2)
    assert parser.feed(data[7:]).tolist()[-1] == [18, 19]


def test_selects_starts_streams_and_stops(monkeypatch):
    fake = FakeMobilab()
    graph, source, context = graph_with(fake, monkeypatch)
    graph.open()
    assert not source.lost
    assert fake.written[:2] == [bytes([0x63, 0x0C, 0x20]), b"a"]
    for _ in range(10):
        context.clock.advance(0.125)
        graph.poll()
    raw = context.bus.value("emg.raw")
    assert len(raw[0]) == 2 and source.emitted >= 9
    assert context.bus.value("emg.b") > context.bus.value("emg.a") > 0        # channel 6 has twice the signal
    graph.close()
    assert fake.written[-1] == b"b"


@pytest.mark.parametrize("answer,problem", [(b"\x00", "answered with 00"), (b"", "nothing")])
def test_a_device_that_does_not_answer_is_lost_with_a_reason(monkeypatch, answer, problem):
    graph, source, _ = graph_with(FakeMobilab(answer=answer), monkeypatch)
    graph.open()
    assert source.lost and problem in source.last_error


def test_slipped_framing_is_resynchronised_and_counted(monkeypatch):
    fake = FakeMobilab(rail_after=4)
    graph, source, context = graph_with(fake, monkeypatch)
    graph.open()
    for _ in range(8):
        context.clock.advance(0.125)
        graph.poll()
    assert source.resyncs == 1 and source.dropped == 16
    assert fake.written.count(b"b") == 1 and fake.written.count(b"a") == 2
    assert not source.lost


def test_bad_channels_and_a_missing_port(monkeypatch):
    source = GMobilabSource({"port": "fake", "channels": [9]}, Context())
    graph = Graph([source])
    graph.open()
    assert source.lost and "1..8" in source.last_error
    source = GMobilabSource({"port": "/dev/does-not-exist"}, Context())
    graph = Graph([source])
    graph.open()
    assert source.lost and "cannot open /dev/does-not-exist" in source.last_error


def test_a_device_that_stops_sending_is_lost_then_reopened(monkeypatch):
    fake = FakeMobilab()
    graph, source, context = graph_with(fake, monkeypatch)
    graph.open()
    context.clock.advance(0.1)
    graph.poll()
    fake.streaming = False                     # the amplifier goes quiet (battery, radio)
    for _ in range(12):
        context.clock.advance(0.1)
        graph.poll()
    assert source.lost and "no data" in source.last_error
    for _ in range(10):                        # the graph reopens it: select and start again
        context.clock.advance(0.1)
        graph.poll()
    assert not source.lost and fake.streaming
