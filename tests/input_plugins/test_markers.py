"""Marker sources and the tracker node in the input graph, against the senders' twins, over loopback only."""
import socket
import time

import numpy as np
import pytest

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices.markers.file import FileMarkers
from input_plugins.devices.markers.points import encode_frame, frame_for_tcp
from input_plugins.devices.markers.source import MarkerSource
from input_plugins.devices.markers.stream import TcpMarkers, UdpMarkers
from input_plugins.devices.markers.twin import PointsTcpTwin
from input_plugins.devices.natnet.codec import NATNET_CONNECT, NATNET_KEEP_ALIVE, natnet_frame, natnet_server_info
from input_plugins.devices.natnet.source import NatNetMarkers
from input_plugins.devices.natnet.twin import NatNetTwin
from input_plugins.devices.qtm.codec import QTM_HEADER, qtm_data_packet
from input_plugins.devices.qtm.source import QtmMarkers
from input_plugins.devices.qtm.twin import QtmTwin
from input_plugins.graph import Graph
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import BusSink
from input_plugins.plugins.simulated import SimulatedPatientNode
from input_plugins.plugins.tracking import MocapTrackerNode, SimulatedMarkers
from mocap.io import write_c3d
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from tests.input_plugins.twin_rigs import poll_twin_rig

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


def _poll_until(source, clock, predicate, stall_guard_s=20.0):
    """Poll on the wall clock until ``predicate`` holds; the limit only guards against a stall."""
    deadline = time.monotonic() + stall_guard_s
    while time.monotonic() < deadline and not predicate():
        clock.advance(1 / 60)
        source.poll(clock())
        time.sleep(0.005)


def _client_of(twin, kind, **config):
    source = MarkerSource({"source": kind, "port": twin.port, **config})
    received = []
    source.connect(received.append)
    source.open()
    return source, received


def _seen(trial, k):
    return trial.points_mm[k][np.isfinite(trial.points_mm[k, :, 0])]


def test_marker_source_is_built_as_the_class_of_its_transport():
    kinds = {kind: type(MarkerSource({"source": kind})) for kind in ("file", "udp", "tcp", "qualisys", "natnet")}
    assert kinds == {"file": FileMarkers, "udp": UdpMarkers, "tcp": TcpMarkers, "qualisys": QtmMarkers,
                     "natnet": NatNetMarkers}
    assert all(cls.type_name == "marker_source" for cls in kinds.values())
    assert QtmMarkers({"port": 1}).config["source"] == "qualisys"


def test_tcp_stream_with_junk_is_resynchronised(walk):
    _, trial = walk
    frames = [frame_for_tcp(encode_frame(k, k / 60, trial.points_mm[k])) for k in range(6)]
    twin = PointsTcpTwin(script=[frames[0], b"junk!", *frames[1:]])
    clock = SteppedClock()
    source, received = _client_of(twin, "tcp")
    try:
        _poll_until(source, clock, lambda: len(received) == 6)
    finally:
        source.close()
        twin.close()
    assert len(received) == 6


def test_qualisys_session_greets_asks_for_unlabelled_points_and_reads_frames(walk):
    _, trial = walk
    script = [qtm_data_packet(k, k * 16667, _seen(trial, k)) for k in range(4)]
    twin = QtmTwin(script=script + [QTM_HEADER.pack(3, 99)])         # then a corrupt size: dropped, counted
    clock = SteppedClock()
    source, received = _client_of(twin, "qualisys")
    try:
        _poll_until(source, clock, lambda: len(received) == 4 and source.dropped == 1)
    finally:
        source.close()
        deadline = time.monotonic() + 5.0
        while "StreamFrames Stop" not in twin.commands and time.monotonic() < deadline:
            time.sleep(0.01)
        twin.close()
    assert len(received) == 4 and source.dropped == 1
    assert twin.commands[:2] == ["Version 1.25", "StreamFrames AllFrames 3DNoLabels"]
    assert "StreamFrames Stop" in twin.commands


def test_natnet_unicast_session_connects_learns_the_version_and_reads_frames(walk):
    _, trial = walk
    script = [natnet_frame(0, np.zeros((2, 3)), (3, 1)),               # before ServerInfo: unparseable
              natnet_server_info((3, 1))]
    script += [natnet_frame(k + 1, _seen(trial, k) / 1000, (3, 1)) for k in range(5)]
    script += [natnet_frame(9, np.zeros((3, 3)), (3, 1))[:-70]]      # cut short: dropped
    twin = NatNetTwin(script=script)
    clock = SteppedClock()
    source, received = _client_of(twin, "natnet", stall_s=5.0)
    try:
        _poll_until(source, clock, lambda: len(received) == 5 and source.dropped == 2)
        for _ in range(70):                                          # over a second: a keep-alive goes out
            clock.advance(1 / 60)
            source.poll(clock())
        deadline = time.monotonic() + 5.0
        while NATNET_KEEP_ALIVE not in twin.heard and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        source.close()
        twin.close()
    assert len(received) == 5 and source.dropped == 2 and source.frames_before_server_info == 1
    np.testing.assert_allclose(received[0].value, _seen(trial, 0), atol=0.01)
    assert twin.heard[0] == NATNET_CONNECT and NATNET_KEEP_ALIVE in twin.heard[1:]


def test_the_udp_twin_sends_magupta_points_to_the_bound_source():
    clock = SteppedClock()
    source = MarkerSource({"source": "udp", "twin": True})
    received = []
    source.connect(received.append)
    source.open()
    try:
        assert source.address[0] == "127.0.0.1" and source.address[1] != 5760
        _poll_until(source, clock, lambda: len(received) >= 5)
    finally:
        source.close()
    assert len(received) >= 5 and source.dropped == 0 and received[0].value.shape[1] == 3


@pytest.mark.parametrize("kind", ["tcp", "qualisys", "natnet"])
def test_every_network_transport_reads_its_twin(kind):
    clock = SteppedClock()
    source = MarkerSource({"source": kind, "twin": True})
    received = []
    source.connect(received.append)
    source.open()
    try:
        _poll_until(source, clock, lambda: len(received) >= 5)
    finally:
        source.close()
    assert len(received) >= 5 and source.dropped == 0
    assert 20 <= len(received[0].value) <= 40 and received[0].unit == "mm"


def test_the_twin_rig_tracks_the_simulated_walk_through_qtm():
    def check(source, bus):
        assert source.frames_in >= 30 and bus.value("mocap.points") is not None

    poll_twin_rig("qtm_twin.yaml", "marker_source", lambda source: source.frames_in, 30, check)


def test_a_file_has_no_twin(tmp_path):
    with pytest.raises(NodeError, match="needs no twin"):
        MarkerSource({"source": "file", "twin": True}).open()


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
