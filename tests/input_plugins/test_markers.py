"""Marker sources and the tracker node in the input graph, over loopback only."""
import socket
import threading
import time

import numpy as np
import pytest

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.graph import Graph
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import BusSink
from input_plugins.plugins.markers import MarkerSource, MocapTrackerNode, SimulatedMarkers
from input_plugins.plugins.simulated import SimulatedPatientNode
from mocap.io import write_c3d
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.stream import (NATNET_CONNECT, NATNET_HEADER, NATNET_KEEP_ALIVE, QTM_COMMAND, QTM_HEADER, encode_frame,
                          frame_for_tcp, natnet_frame, natnet_server_info, qtm_data_packet, qtm_packet)

LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.0)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walk")
    trial = simulate_trial(seed=41, motion="walk", seconds=12.0, speed_kmh=3.0, artefacts=LAB)
    write_c3d(folder / "walk.c3d", [f"M{c}" for c in range(trial.points_mm.shape[1])], trial.points_mm, 60.0)
    truth_skeleton(trial.body, trial.layout).save(folder / "skeleton.yaml")
    return folder, trial


def _graph(source, clock, **tracker):
    context = Context(clock=clock, bus=SignalBus(clock))
    sink = BusSink({}, context)
    if tracker is not None:
        node = MocapTrackerNode(tracker, context)
        node.add_input(source)
        sink.add_input(node)
    graph = Graph([sink])
    graph.open()
    return graph, context.bus


def test_a_file_plays_through_the_tracker_into_game_signals(walk):
    folder, _ = walk
    clock = SteppedClock()
    source = MarkerSource({"source": "file", "path": str(folder / "walk.c3d"), "loop": False})
    graph, bus = _graph(source, clock, skeleton=str(folder / "skeleton.yaml"))
    for _ in range(12 * 60):
        clock.advance(1 / 60)
        graph.poll()
    assert source.frames_in == 720
    assert bus.value("gait.speed_kmh") == pytest.approx(3.0, abs=0.05)
    assert bus.value("mocap.labelled") > 0.9 and bus.value("mocap.tracking") is True
    assert set(bus.value("mocap.pose")["joints"]) >= {"head", "hand_l", "foot_r"}
    assert bus.value("head.rotation_deg") == pytest.approx(0.0, abs=3.0)


def test_an_unreadable_file_or_skeleton_is_a_clear_node_error(tmp_path):
    (tmp_path / "bad.c3d").write_bytes(b"not a c3d")
    with pytest.raises(NodeError, match="bad.c3d"):
        MarkerSource({"source": "file", "path": str(tmp_path / "bad.c3d")}).open()
    with pytest.raises(NodeError, match="no such skeleton"):
        MocapTrackerNode({"skeleton": str(tmp_path / "none.yaml")}).open()
    from mocap.io import write_trc
    write_trc(tmp_path / "empty.trc", ["A"], np.zeros((0, 1, 3)), 60.0)
    with pytest.raises(NodeError, match="empty.trc: the TRC has a header but no frames"):
        MarkerSource({"source": "file", "path": str(tmp_path / "empty.trc")}).open()
    with pytest.raises(NodeError, match="not one of"):
        MarkerSource({"source": "carrier pigeon"}).open()


def test_udp_frames_arrive_and_garbage_is_counted(walk):
    _, trial = walk
    clock = SteppedClock()
    source = MarkerSource({"source": "udp", "port": 0})
    received = []
    source.connect(received.append)
    source.open()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(5):
            sender.sendto(encode_frame(k, k / 60, trial.points_mm[k]), source.address)
        sender.sendto(b"garbage", source.address)
        sender.sendto(encode_frame(9, 0.0, trial.points_mm[9])[:-1], source.address)
        time.sleep(0.05)
        source.poll(clock())
    finally:
        sender.close()
        source.close()
    assert len(received) == 5 and source.dropped == 2
    assert received[0].stream == "mocap.points" and received[0].value.shape[1] == 3


def test_a_silent_udp_stream_is_lost_and_reopened_by_the_graph():
    clock = SteppedClock()
    source = MarkerSource({"source": "udp", "port": 0, "stall_s": 0.5}, Context(clock=clock))
    graph = Graph([source])
    graph.open()
    for _ in range(60):
        clock.advance(1 / 60)
        graph.poll()
    assert source.lost and "no frame" in source.last_error
    for _ in range(120):
        clock.advance(1 / 60)
        graph.poll()
    assert source.retry_at_s > 0           # retried with backoff; reopening a UDP socket works without a sender
    graph.close()


class _FakeServer:
    """A loopback TCP server that sends ``payload`` to the first client, then keeps the line open."""

    def __init__(self, payload_for) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.received = b""
        self.payload_for = payload_for
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        client, _ = self.listener.accept()
        client.settimeout(2.0)
        with client:
            for chunk in self.payload_for(self):
                client.sendall(chunk)
                time.sleep(0.01)
            try:
                while True:
                    data = client.recv(4096)
                    if not data:
                        break
                    self.received += data
            except OSError:
                pass

    def close(self) -> None:
        self.listener.close()


def _poll_until(source, clock, predicate, seconds=3.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not predicate():
        clock.advance(1 / 60)
        source.poll(clock())
        time.sleep(0.005)


def _client_of(server, kind):
    source = MarkerSource({"source": kind, "port": server.port})
    received = []
    source.connect(received.append)
    source.open()
    return source, received


def test_tcp_stream_with_junk_is_resynchronised(walk):
    _, trial = walk
    frames = [frame_for_tcp(encode_frame(k, k / 60, trial.points_mm[k])) for k in range(6)]
    server = _FakeServer(lambda s: [frames[0], b"junk!", *frames[1:]])
    clock = SteppedClock()
    source, received = _client_of(server, "tcp")
    try:
        _poll_until(source, clock, lambda: len(received) == 6)
    finally:
        source.close()
        server.close()
    assert len(received) == 6


def test_qualisys_session_greets_asks_for_unlabelled_points_and_reads_frames(walk):
    _, trial = walk

    def script(server):
        yield qtm_packet(QTM_COMMAND, b"QTM RT Interface connected\0")
        time.sleep(0.1)
        for k in range(4):
            yield qtm_data_packet(k, k * 16667, trial.points_mm[k][np.isfinite(trial.points_mm[k, :, 0])])
        yield QTM_HEADER.pack(3, 99)                               # a corrupt size: dropped, counted
    server = _FakeServer(script)
    clock = SteppedClock()
    source, received = _client_of(server, "qualisys")
    try:
        _poll_until(source, clock, lambda: len(received) == 4 and source.dropped == 1)
    finally:
        source.close()
        time.sleep(0.1)
        server.close()
    assert len(received) == 4 and source.dropped == 1
    assert b"Version 1.25" in server.received and b"StreamFrames AllFrames 3DNoLabels" in server.received
    assert b"StreamFrames Stop" in server.received


def test_natnet_unicast_session_connects_learns_the_version_and_reads_frames(walk):
    _, trial = walk
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)       # Motive's command port, on loopback
    server.bind(("127.0.0.1", 0))
    server.settimeout(3.0)
    heard = []

    def serve():
        try:
            packet, client = server.recvfrom(4096)
            heard.append(NATNET_HEADER.unpack_from(packet)[0])
            server.sendto(natnet_frame(0, np.zeros((2, 3)), (3, 1)), client)   # before ServerInfo: unparseable
            server.sendto(natnet_server_info((3, 1)), client)
            for k in range(5):
                seen = trial.points_mm[k][np.isfinite(trial.points_mm[k, :, 0])]
                server.sendto(natnet_frame(k + 1, seen / 1000, (3, 1)), client)
            server.sendto(natnet_frame(9, np.zeros((3, 3)), (3, 1))[:-70], client)  # cut short: dropped
            while True:
                packet, _ = server.recvfrom(4096)
                heard.append(NATNET_HEADER.unpack_from(packet)[0])
        except OSError:
            pass
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    clock = SteppedClock()
    source = MarkerSource({"source": "natnet", "port": server.getsockname()[1], "stall_s": 5.0})
    received = []
    source.connect(received.append)
    source.open()
    try:
        _poll_until(source, clock, lambda: len(received) == 5 and source.dropped == 2)
        for _ in range(70):                                          # over a second: a keep-alive goes out
            clock.advance(1 / 60)
            source.poll(clock())
        time.sleep(0.1)
    finally:
        source.close()
        server.close()
    assert len(received) == 5 and source.dropped == 2 and source.frames_before_server_info == 1
    first = trial.points_mm[0][np.isfinite(trial.points_mm[0, :, 0])]
    np.testing.assert_allclose(received[0].value, first, atol=0.01)
    assert heard[0] == NATNET_CONNECT and NATNET_KEEP_ALIVE in heard[1:]


def test_the_simulated_tracker_feeds_real_tracking_and_goes_silent_when_unplugged():
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock), autopilot=False)
    patient = SimulatedPatientNode({"publish_body": False}, context)
    markers = SimulatedMarkers({}, context)
    markers.add_input(patient)
    tracker = MocapTrackerNode({}, context)
    tracker.add_input(markers)
    sink = BusSink({}, context)
    sink.add_input(tracker)
    graph = Graph([sink])
    graph.open()
    patient._held = frozenset({"reach_left"})        # the left-arm key held for two seconds
    for _ in range(120):
        clock.advance(1 / 60)
        graph.poll()
    bus = context.bus
    assert bus.value("mocap.skeleton")["template"] == "full_body"
    assert bus.value("reach.left.height_m") > 1.9 and bus.value("reach.right.height_m") < 1.0
    assert bus.value("pose") is None                  # the truth stays under sim.*; the game sees the tracker
    patient.connected = False
    before = tracker.session.frames
    for _ in range(30):
        clock.advance(1 / 60)
        graph.poll()
    assert tracker.session.frames - before <= 7       # 0.1 s: the simulated tracker sees nobody


def test_a_malformed_skeleton_sample_is_counted_and_the_tracker_waits_for_a_good_one():
    from input_plugins.sample import Sample
    tracker = MocapTrackerNode({})
    tracker.open()
    tracker.on_sample(Sample(0.0, "mocap.skeleton", {"format": "something else"}))
    tracker.on_sample(Sample(0.0, "mocap.points", np.zeros((5, 3))))
    assert tracker.session is None and tracker.dropped == 2 and "format" in tracker.last_error
