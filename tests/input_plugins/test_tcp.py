"""The TCP bridge on loopback: samples arrive, garbage is dropped, clients reconnect, the game is driven."""
import contextlib
import json
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from input_plugins.bus import SignalBus
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.sample import Sample
from input_plugins.tcp import MAX_BACKLOG_BYTES, TcpClientSource, TcpServerSink, parse_address
from input_plugins.wire import encode, hello, sample_message
from tests.conftest import ROOT, run_game

LOWER_FOR_S = 0.3     # wall seconds the fed hand stays down after a lift: many game frames on any machine
LIFT_RETRY_S = 3.0    # a lift the game has not counted by then is lowered and tried again


def wait_for(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def client_graph(port):
    context = Context(bus=SignalBus())
    client = TcpClientSource({"port": port}, context)
    graph = bus_graph([client], context)
    graph.open()
    return graph, client, context.bus


def test_samples_cross_loopback():
    server = TcpServerSink({"port": 0}, Context())
    server.open()
    graph, client, bus = client_graph(server.address[1])
    try:
        assert client.wait_connected()
        assert wait_for(lambda: server.client_count == 1)
        server.on_sample(Sample(time.monotonic(), "gait.speed_kmh", 4.2, "km/h"))
        assert wait_for(lambda: bus.value("gait.speed_kmh") == 4.2)
        assert bus.get("gait.speed_kmh").unit == "km/h"
        assert bus.age_s("gait.speed_kmh") < 0.5
    finally:
        graph.close()
        server.close()


class HandMadeServer:
    """A loopback server that sends whatever bytes a test gives it."""

    def __init__(self, chunks):
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.chunks = chunks
        self.connections = 0
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self):
        self.listener.settimeout(5)
        while True:
            try:
                sock, _ = self.listener.accept()
            except OSError:
                return
            self.connections += 1
            with sock:
                for chunk in self.chunks:
                    sock.sendall(chunk)
                    time.sleep(0.01)
                time.sleep(0.3)

    def close(self):
        self.listener.close()


def test_garbage_frames_are_dropped_and_counted_the_good_ones_arrive():
    good = [encode(sample_message(Sample(time.monotonic(), "reach.left.height_m", float(i)))) for i in range(3)]
    chunks = [encode(hello("signals")), good[0], b"\x00\x00\x00\x02\xc1\xc1",
              encode({"t": "x", "s": "y", "v": 1}), good[1][:5], good[1][5:], good[2]]
    server = HandMadeServer(chunks)
    graph, client, bus = client_graph(server.port)
    try:
        assert wait_for(lambda: bus.value("reach.left.height_m") == 2.0)
        assert client.dropped == 2
    finally:
        graph.close()
        server.close()


def test_a_wrong_hello_is_refused_and_retried():
    server = HandMadeServer([encode({"magupta": "signals", "version": 99})])
    graph, client, bus = client_graph(server.port)
    try:
        assert wait_for(lambda: "version 99" in client.last_error)
        assert client.lost
        assert wait_for(lambda: server.connections >= 2, timeout_s=4)
    finally:
        graph.close()
        server.close()


def test_lost_framing_resets_the_connection():
    server = HandMadeServer([encode(hello("signals")), b"\xff\xff\xff\xff" + b"x" * 10])
    graph, client, _ = client_graph(server.port)
    try:
        assert wait_for(lambda: "exceeds" in client.last_error)
    finally:
        graph.close()
        server.close()


def test_a_client_that_does_not_read_is_disconnected_not_buffered_forever():
    server = TcpServerSink({"port": 0}, Context())
    server.open()
    lazy = socket.create_connection(("127.0.0.1", server.address[1]))
    lazy.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        assert wait_for(lambda: server.client_count == 1)
        big = Sample(0.0, "pose", {f"segment{i}": [1.0, 2.0, 3.0] for i in range(200)})
        for _ in range(4000):
            server.on_sample(big)
            if server.client_count == 0:
                break
        assert server.client_count == 0 and server.disconnected_slow == 1
        assert MAX_BACKLOG_BYTES < 64 << 20
    finally:
        lazy.close()
        server.close()


@pytest.mark.parametrize("text,expected", [("127.0.0.1:5757", ("127.0.0.1", 5757)), (":80", ("127.0.0.1", 80)),
                                           ("9", ("127.0.0.1", 9))])
def test_addresses(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["localhost", "1.2.3.4:99999", "host:port"])
def test_bad_addresses(text):
    with pytest.raises(ValueError):
        parse_address(text)


@contextlib.contextmanager
def served(rig: str, seconds: int):
    """``python -m input_plugins run RIG --serve`` in a subprocess, and a client graph on its bus; yields (bus,
    the process) and leaves the process's stdout in ``process.out`` once it has stopped."""
    process = subprocess.Popen([sys.executable, "-m", "input_plugins", "run", rig, "--serve", "127.0.0.1:0",
                                "--autopilot", "--quiet", "--seconds", str(seconds)], cwd=ROOT,
                               stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        line = process.stderr.readline()
        port = int(re.search(r":(\d+)$", line.strip()).group(1))
        graph, client, bus = client_graph(port)
        try:
            yield bus, process
        finally:
            graph.close()
    finally:
        process.terminate()
        process.out, _ = process.communicate(timeout=10)


def test_the_cli_serves_a_rig_to_a_client():
    with served("rigs/simulated-direct.yaml", 20) as (bus, process):
        assert wait_for(lambda: bus.value("gait.speed_kmh") is not None and bus.value("pose") is not None)
        assert wait_for(lambda: (bus.value("reach.left.height_m") or 0) > 1.5, timeout_s=8)
    summary = json.loads(process.out.strip().splitlines()[-1])
    assert any(n["type"] == "tcp_server" for n in summary["nodes"])


def test_the_default_rig_serves_tracked_signals_and_the_skeleton_over_tcp():
    """Through the wire: the simulated tracker's calibrated skeleton, its live posture and tracked signals."""
    with served("rigs/simulated.yaml", 30) as (bus, _):
        assert wait_for(lambda: bus.value("mocap.pose") is not None, timeout_s=20)
        assert wait_for(lambda: bus.value("gait.speed_kmh") is not None, timeout_s=10)
        skeleton = bus.value("mocap.skeleton")
        assert skeleton["format"] == "magupta-skeleton" and len(skeleton["segments"]) == 15
        assert set(bus.value("mocap.pose")["joints"]) == {s["name"] for s in skeleton["segments"]}
        # One frame's share of labelled markers (some are hidden by the body at times): a well-labelled frame
        # arrives, on a live clock, whatever the machine's speed.
        assert wait_for(lambda: (bus.value("mocap.labelled") or 0) > 0.8, timeout_s=10)


def _lanterns_lit(data_dir: Path) -> int:
    """Lifts the game has counted so far, read from its session log (each event is flushed as it happens)."""
    sessions = data_dir / "patients" / "demo" / "sessions"
    events = next(sessions.glob("*/events.jsonl"), None) if sessions.is_dir() else None
    if events is None:
        return 0
    return sum('"kind": "movement"' in line for line in events.read_text().splitlines())


@pytest.mark.autoplay
def test_hand_made_packets_drive_the_game(tmp_path):
    """As the original was tested: a fake input process lifts the hands; the game plays Lantern Lift.

    The feeder follows the game, not a clock: it holds the left hand up until the game logs the lift, then
    lowers it for a moment so the next lift counts (a lowering the game missed is simply tried again). So the
    test passes on a machine of any speed; the game's own budget is ``--seconds`` of game time."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    stop = threading.Event()

    def feed():
        listener.settimeout(60)
        sock, _ = listener.accept()
        sock.sendall(encode(hello("signals")))
        lit, lowered_until, raised_at = 0, 0.0, time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            counted = _lanterns_lit(tmp_path)
            if counted > lit or now - raised_at > LIFT_RETRY_S:
                lit, lowered_until, raised_at = counted, now + LOWER_FOR_S, now + LOWER_FOR_S
            height = 0.8 if now < lowered_until else 2.1
            frames = [encode(sample_message(Sample(now, "reach.left.height_m", height, "m"))),
                      encode(sample_message(Sample(now, "reach.right.height_m", 0.8, "m"))),
                      b"\x00\x00\x00\x01\xc1"]                      # and some garbage now and then
            try:
                sock.sendall(b"".join(frames))
            except OSError:
                return
            time.sleep(0.01)
        sock.close()

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        result = run_game("--headless", "--autoplay", "--connect", f"127.0.0.1:{port}", "--play", "lantern_lift",
                          "--data-dir", str(tmp_path), "--seconds", "900")
    finally:
        stop.set()
        listener.close()
    assert result.returncode == 0, result.stderr[-2000:]
    session = next((tmp_path / "patients" / "demo" / "sessions").iterdir())
    events = [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]
    assert not [e for e in events if e["kind"] in ("stopped", "stalled")], "the scripted run stalled"
    end = next(e for e in events if e["kind"] == "minigame_end")
    assert end["success"] is True
    reaches = [e for e in events if e["kind"] == "movement"]
    assert reaches and all(r["arm"] == "left" for r in reaches)
