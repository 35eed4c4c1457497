"""The TMSi driver against the amplifier's twin, which speaks the block protocol: start-up, VLDelta streaming,
lost and corrupt blocks, refusals, silence, and the stop on close; in memory and behind a pseudo-terminal."""
import struct
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.biosignals.nodes import EmgFilterNode
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices.tmsi import codec as tmsi
from input_plugins.devices.tmsi import driver as tmsi_driver
from input_plugins.devices.tmsi.codec import Block, decode_channel_data
from input_plugins.devices.tmsi.twin import BASE_HZ, CHANNELS, INFO, SAMPLES, TmsiTwin, id_data, vldelta_block, words
from input_plugins.graph import Graph
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import BusSink


def graph_with(twin, monkeypatch, **config):
    monkeypatch.setattr(tmsi_driver, "open_port", lambda port: twin)
    monkeypatch.setattr(tmsi_driver, "ANSWER_TIMEOUT_S", 0.05)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = tmsi_driver.TmsiSource({"port": "twin", **config}, context)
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
    assert device.serial_number == 123456 and device.description == "Mobi-8 (twin)"
    assert [c.name for c in device.channels] == ["EMG1", "EMG2", "ZAAG"]
    assert device.channels[0].bits == 24 and device.channels[0].signed
    assert device.channels[0].a == pytest.approx(7.15e-8) and device.channels[2].kind == "ZAAG"


def test_vldelta_round_trip_recovers_every_sample():
    samples = [[5, 7, 3, -200, -201, 1000, 999, 0], [0, 0, -1, -1, 20000, 19999, 3, 3], [14]]
    block = tmsi.parse_blocks(vldelta_block(samples))[0][0]
    assert decode_channel_data(block, CHANNELS, INFO) == samples


def test_an_overflow_code_reads_as_none_never_as_a_number():
    payload = (-(1 << 23)).to_bytes(3, "little", signed=True) + (5).to_bytes(3, "little", signed=True) + words(0)
    assert decode_channel_data(Block(0x01, payload), CHANNELS, INFO) == [[None], [5], [0]]


def test_start_up_sequence_then_streaming_in_microvolts(monkeypatch):
    twin = TmsiTwin()
    graph, source, context = graph_with(twin, monkeypatch, channels=[0, 1], latency_s=0.03)
    graph.open()
    assert not source.lost, source.last_error
    types = [tmsi.parse_blocks(w)[0][0].type for w in twin.written]
    assert types[:2] == [0x03, 0x02] and types[-2:] == [0x30, 0x02] and 0x22 in types
    first_write = tmsi.parse_blocks(twin.written[1])[0][0]
    assert struct.unpack_from("<H", first_write.payload, 4)[0] & 0x03 == 0x03     # storage off, no data
    assert twin.mode & 0x01 == 0                                                   # and then started
    assert source.rate_hz == BASE_HZ
    run(graph, context)
    raw = context.bus.value("emg.raw")
    assert len(raw[0]) == 2 and source.emitted >= 20
    expected = [v * 7.15e-8 * 1e6 for v in twin.signal((twin.block - 1) * SAMPLES)]
    assert [row[0] for row in raw] == pytest.approx(expected)
    assert context.bus.value("emg.a") > context.bus.value("emg.b") > 0
    assert source.lost_blocks == 0
    graph.close()
    stop = tmsi.parse_blocks(twin.written[-1])[0][0]
    assert stop.type == 0x02 and struct.unpack_from("<H", stop.payload, 4)[0] == 0x01


def test_samples_are_stamped_on_arrival_minus_the_latency(monkeypatch):
    twin = TmsiTwin(blocks_per_read=1)
    graph, source, context = graph_with(twin, monkeypatch, latency_s=0.05)
    graph.open()
    stamped = []
    original = source.emit
    source.emit = lambda sample: (stamped.append(sample.time_s), original(sample))
    run(graph, context, polls=3)
    assert stamped and stamped[-1] == pytest.approx(context.clock() - 0.05)


def test_lost_blocks_are_counted_from_the_sawtooth(monkeypatch):
    twin = TmsiTwin(lose_block=6)
    graph, source, context = graph_with(twin, monkeypatch)
    graph.open()
    run(graph, context)
    assert source.lost_blocks == 1 and not source.lost


def test_a_corrupt_block_is_dropped_and_counted(monkeypatch):
    twin = TmsiTwin(corrupt_block=5)
    graph, source, context = graph_with(twin, monkeypatch)
    graph.open()
    run(graph, context)
    assert source.dropped >= 1 and source.emitted >= 18 and not source.lost


@pytest.mark.parametrize("twin,reason", [
    (TmsiTwin(refuse=0x02), "configuring was refused: bad data"),
    (TmsiTwin(silent=True), "no FrontendInfo"),
])
def test_a_device_that_refuses_or_is_silent_is_lost_with_a_reason(monkeypatch, twin, reason):
    graph, source, _ = graph_with(twin, monkeypatch)
    graph.open()
    assert source.lost and reason in source.last_error


def test_a_channel_that_does_not_exist_lists_the_real_ones(monkeypatch):
    graph, source, _ = graph_with(TmsiTwin(), monkeypatch, channels=[0, 7])
    graph.open()
    assert source.lost and "[7] do not exist" in source.last_error and "EMG1" in source.last_error


def test_a_device_that_stops_sending_is_lost(monkeypatch, caplog):
    twin = TmsiTwin()
    graph, source, context = graph_with(twin, monkeypatch)
    graph.open()
    run(graph, context, polls=2)
    twin.silent = True
    for _ in range(30):
        context.clock.advance(0.1)
        graph.poll()
    assert source.lost and "tmsi: no data from twin for 1 s" in caplog.text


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


def poll_until(graph, predicate, stall_guard_s=20.0):
    """Poll the graph on the wall clock until ``predicate`` holds; the limit only guards against a stall."""
    deadline = time.monotonic() + stall_guard_s
    while not predicate() and time.monotonic() < deadline:
        graph.poll()
        time.sleep(0.005)
    return predicate()


def test_the_twin_rig_runs_the_real_driver_over_a_pseudo_terminal():
    from input_plugins.registry import Registry
    from input_plugins.rig import RIGS_DIR, load_rig
    bus = SignalBus()
    graph = load_rig(RIGS_DIR / "tmsi_twin.yaml", Registry.discover(), Context(bus=bus))
    graph.open()
    source = next(node for node in graph.nodes if node.type_name == "tmsi")
    try:
        assert not source.lost, source.last_error
        assert source.port.name.startswith("/dev/pts/") and source.rate_hz == BASE_HZ
        assert poll_until(graph, lambda: source.emitted >= 40)
        assert bus.value("emg.trapezius_left.rms_uv") is not None
    finally:
        graph.close()
    assert source.port is None


def test_a_port_or_the_twin_is_required():
    from input_plugins.node import NodeError
    with pytest.raises(NodeError, match="parameter 'port' is required"):
        tmsi_driver.TmsiSource({})
    assert tmsi_driver.TmsiSource({"twin": True}).config["port"] == ""


def test_the_twin_answers_a_request_split_across_reads():
    twin = TmsiTwin()
    request = tmsi.frontend_info_request()
    twin.write(request[:3])
    assert twin.read(4096) == b""
    twin.write(request[3:])
    assert tmsi.parse_blocks(twin.read(4096))[0][0].type == 0x02 and twin.bad_requests == 0
