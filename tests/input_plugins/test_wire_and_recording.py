"""The wire format and recordings: round trips, garbage dropped and counted, crashes lose <= 1 s."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.recording import Recorder, ReplaySource, read_recording
from input_plugins.sample import ChannelInfo, Sample
from input_plugins.wire import (
    MAX_FRAME_BYTES,
    Desynchronised,
    FrameDecoder,
    WireError,
    encode,
    hello,
    message_sample,
    sample_message,
)
from tests.conftest import ROOT

SAMPLES = [Sample(1.0, "gait.speed_kmh", 3.5, "km/h"),
           Sample(1.1, "hand.left.pos_m", (0.1, 0.2, 1.5), "m"),
           Sample(1.2, "speech.command", "left"),
           Sample(1.3, "pose", {"head": [1.0, 2.0, 3.0]}, "deg"),
           Sample(1.4, "emg.raw", (1.0, 2.0), "uV", (ChannelInfo("L", "uV", "EMG"), ChannelInfo("R", "uV", "EMG")))]


def test_samples_survive_the_wire():
    decoder = FrameDecoder()
    data = b"".join(encode(sample_message(s)) for s in SAMPLES)
    out = [message_sample(m) for m in decoder.feed(data)]
    assert out == SAMPLES


def test_frames_split_anywhere_reassemble():
    data = b"".join(encode(sample_message(s)) for s in SAMPLES)
    for cut in range(1, len(data)):
        decoder = FrameDecoder()
        messages = decoder.feed(data[:cut]) + decoder.feed(data[cut:])
        assert [message_sample(m) for m in messages] == SAMPLES


@pytest.mark.parametrize("message,problem", [
    ([1, 2], "not a map"), ({"t": 1.0, "s": "x"}, "lacks field"), ({"t": "now", "s": "x", "v": 1}, "finite"),
    ({"t": float("nan"), "s": "x", "v": 1}, "finite"), ({"t": 1.0, "s": "", "v": 1}, "stream name"),
    ({"t": 1.0, "s": "x", "v": 1, "u": 5}, "string"), ({"t": 1.0, "s": "x", "v": 1, "c": [[1]]}, "label"),
])
def test_malformed_messages_are_refused(message, problem):
    with pytest.raises(WireError, match=problem):
        message_sample(message)


def test_garbage_payload_is_dropped_and_counted_and_the_stream_goes_on():
    decoder = FrameDecoder()
    garbage = b"\x00\x00\x00\x03\xc1\xc1\xc1"          # 0xc1 is never valid msgpack
    good = encode(sample_message(SAMPLES[0]))
    messages = decoder.feed(good + garbage + good)
    assert len(messages) == 2 and decoder.dropped == 1


def test_an_impossible_length_means_desynchronised():
    decoder = FrameDecoder()
    with pytest.raises(Desynchronised):
        decoder.feed((MAX_FRAME_BYTES + 1).to_bytes(4, "big") + b"xx")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_never_crash_the_decoder(data):
    decoder = FrameDecoder()
    try:
        messages = decoder.feed(data)
    except Desynchronised:
        return
    for message in messages:
        try:
            message_sample(message)
        except WireError:
            pass


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1e6), st.text(min_size=1, max_size=20),
                          st.one_of(st.floats(allow_nan=False), st.integers(-10**6, 10**6), st.text(max_size=10))),
                max_size=20))
def test_any_sample_round_trips(rows):
    samples = [Sample(t, s, v) for t, s, v in rows]
    decoder = FrameDecoder()
    assert [message_sample(m) for m in decoder.feed(b"".join(encode(sample_message(x)) for x in samples))] == samples


def test_record_and_replay_as_fast_as_possible(tmp_path):
    path = tmp_path / "run.mgrec"
    recorder = Recorder(path, rig="test")
    for s in SAMPLES:
        recorder.write(s)
    recorder.close()
    samples, dropped = read_recording(path)
    assert samples == SAMPLES and dropped == 0
    clock = SteppedClock(100.0)
    context = Context(clock=clock, bus=SignalBus(clock))
    source = ReplaySource({"path": str(path), "speed": 0}, context)
    graph = bus_graph([source], context)
    graph.open()
    graph.poll()
    assert source.finished and source.emitted == len(SAMPLES)
    assert context.bus.value("speech.command") == "left"
    assert context.bus.age_s("gait.speed_kmh") == 0.0     # re-stamped: fresh in the replaying process


def test_replay_keeps_the_recorded_timing(tmp_path):
    path = tmp_path / "timed.mgrec"
    recorder = Recorder(path)
    for i in range(11):
        recorder.write(Sample(50.0 + i * 0.1, "gait.speed_kmh", float(i)))
    recorder.close()
    clock = SteppedClock(0.0)
    context = Context(clock=clock, bus=SignalBus(clock))
    source = ReplaySource({"path": str(path), "speed": 1.0}, context)
    source.open()
    seen = []
    source.connect(lambda s: seen.append((round(clock(), 2), s.value)))
    for _ in range(12):
        source.poll(clock())
        clock.advance(0.1)
    assert seen[0] == (0.0, 0.0) and seen[5][1] == 5.0 and abs(seen[5][0] - 0.5) < 0.11
    assert source.finished


def test_a_torn_last_frame_is_ignored(tmp_path):
    path = tmp_path / "torn.mgrec"
    recorder = Recorder(path)
    for s in SAMPLES[:3]:
        recorder.write(s)
    recorder.close()
    with open(path, "ab") as handle:
        handle.write(encode(sample_message(SAMPLES[3]))[:-3])
    samples, dropped = read_recording(path)
    assert samples == SAMPLES[:3] and dropped == 1


@pytest.mark.parametrize("content,problem", [(b"", "empty"),
                                             (encode({"magupta": "signals", "version": 1}), "recording"),
                                             (encode(hello("recording", version=9)), "version")])
def test_bad_recordings_are_refused_clearly(tmp_path, content, problem):
    path = tmp_path / "bad.mgrec"
    path.write_bytes(content)
    with pytest.raises(NodeError, match=problem) as error:
        read_recording(path)
    assert str(path) in str(error.value)


def test_a_killed_recorder_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mgrec"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from input_plugins.recording import Recorder
        from input_plugins.sample import Sample
        recorder = Recorder({str(path)!r})
        print("ready", flush=True)
        i = 0
        while True:
            recorder.write(Sample(time.monotonic(), "tick", i))
            i += 1
            time.sleep(0.002)
    """)
    writer = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    writer.stdout.readline()
    started = time.monotonic()
    time.sleep(1.5)
    os.kill(writer.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    writer.wait()
    samples, _ = read_recording(path)
    values = [s.value for s in samples]
    assert values == list(range(len(values)))
    assert samples[-1].time_s > killed_at - 1.0 - 0.2
    assert samples[0].time_s >= started - 1.0


def test_msgpack_is_the_real_encoding():
    frame = encode({"a": 1})
    assert msgpack.unpackb(frame[4:]) == {"a": 1}


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_as_a_recording_are_refused_cleanly(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "r.mgrec"
    path.write_bytes(encode(hello("recording")) + data)
    try:
        samples, dropped = read_recording(path)
    except NodeError as error:
        assert str(path) in str(error)
