"""The g.MOBIlab driver against the amplifier's twin: in memory as its port, and behind a pseudo-terminal."""

import numpy as np
import pytest

from input_plugins.biosignals.nodes import EmgFilterNode
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices.gmobilab import driver as gmobilab
from input_plugins.devices.gmobilab.codec import FrameParser, channel_mask, counts_to_uv
from input_plugins.devices.gmobilab.driver import GMobilabSource
from input_plugins.devices.gmobilab.twin import GMobilabTwin
from input_plugins.graph import Graph
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import BusSink
from tests.input_plugins.twin_rigs import poll_twin_rig


def graph_with(twin, monkeypatch, channels=(5, 6)):
    monkeypatch.setattr(gmobilab, "open_port", lambda port: twin)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = GMobilabSource({"port": "twin", "channels": list(channels)}, context)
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
    twin = GMobilabTwin(split_read=2)
    graph, source, context = graph_with(twin, monkeypatch)
    graph.open()
    assert not source.lost
    assert twin.written[:2] == [bytes([0x63, 0x0C, 0x20]), b"a"]
    for _ in range(10):
        context.clock.advance(0.125)
        graph.poll()
    raw = context.bus.value("emg.raw")
    assert len(raw[0]) == 2 and source.emitted >= 9
    assert context.bus.value("emg.b") > context.bus.value("emg.a") > 0        # channel 6 has twice the signal
    graph.close()
    assert twin.written[-1] == b"b"


@pytest.mark.parametrize("answer,problem", [(b"\x00", "answered with 00"), (b"", "nothing")])
def test_a_device_that_does_not_answer_is_lost_with_a_reason(monkeypatch, answer, problem):
    graph, source, _ = graph_with(GMobilabTwin(split_read=2, answer=answer), monkeypatch)
    graph.open()
    assert source.lost and problem in source.last_error


def test_slipped_framing_is_resynchronised_and_counted(monkeypatch):
    twin = GMobilabTwin(split_read=2, rail_after=4)
    graph, source, context = graph_with(twin, monkeypatch)
    graph.open()
    for _ in range(8):
        context.clock.advance(0.125)
        graph.poll()
    assert source.resyncs == 1 and source.dropped == 16
    assert twin.written.count(b"b") == 1 and twin.written.count(b"a") == 2
    assert not source.lost


def test_bad_channels_and_a_missing_port(monkeypatch):
    source = GMobilabSource({"port": "twin", "channels": [9]}, Context())
    graph = Graph([source])
    graph.open()
    assert source.lost and "1..8" in source.last_error
    source = GMobilabSource({"port": "/dev/does-not-exist"}, Context())
    graph = Graph([source])
    graph.open()
    assert source.lost and "cannot open /dev/does-not-exist" in source.last_error


def test_a_device_that_stops_sending_is_lost_then_reopened(monkeypatch):
    twin = GMobilabTwin(split_read=2)
    graph, source, context = graph_with(twin, monkeypatch)
    graph.open()
    context.clock.advance(0.1)
    graph.poll()
    twin.is_streaming = False                     # the amplifier goes quiet (battery, radio)
    for _ in range(12):
        context.clock.advance(0.1)
        graph.poll()
    assert source.lost and "no data" in source.last_error
    for _ in range(10):                        # the graph reopens it: select and start again
        context.clock.advance(0.1)
        graph.poll()
    assert not source.lost and twin.is_streaming


def test_the_twin_rig_runs_the_real_driver_over_a_pseudo_terminal():
    def check(source, bus):
        assert source.emitted >= 10 and source.resyncs == 0
        assert bus.value("emg.trapezius_right.rms_uv") > bus.value("emg.trapezius_left.rms_uv") > 0

    poll_twin_rig("gmobilab_twin.yaml", "gmobilab", lambda source: source.emitted, 10, check)


def test_the_twin_reads_commands_however_the_tty_cuts_them():
    twin = GMobilabTwin(frames_per_read=4)
    twin.receive(b"c")                          # the selection split across two reads
    twin.receive(bytes([0x0C]) + b" a")         # ... and the start arriving with its end
    assert twin.channels == 2 and twin.read(1) == b"c" and twin.is_streaming
    twin.receive(b"b?")
    assert not twin.is_streaming and twin.bad_bytes == 1
