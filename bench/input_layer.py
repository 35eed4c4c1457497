"""Input-layer benchmark: latency from a source sample to the game-visible signal, and throughput.

- ``in_process``: a source's emit through the bus sink until the bus holds the value, against a bare
  dictionary store measured in the same run (the floor).
- ``tcp``: a separate process serves samples through the real tcp_server; this process receives them
  with tcp_client into the bus; against bare timestamps over a plain loopback socket (the floor).
- ``throughput``: flat out, samples per second through the graph into the bus, and over TCP; and the
  rig of the issue (10 sources at 60 Hz plus two 2048 Hz EMG streams) run at real time over TCP,
  checking that nothing is lost and the server's backlog stays bounded.

Goals: in-process <= 0.2 ms median, TCP <= 1 ms median, >= 50 000 samples/s, no unbounded queues.
"""
from __future__ import annotations

import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from input_plugins.bus import SignalBus
from input_plugins.graph import Graph
from input_plugins.node import Context, Sink, Source
from input_plugins.plugins.bus_sink import BusSink
from input_plugins.sample import Sample
from input_plugins.tcp import TcpClientSource, TcpServerSink

ROOT = Path(__file__).resolve().parent.parent


def _stats_ms(values_s) -> dict:
    ms = np.asarray(values_s) * 1000
    return {"median_ms": round(float(np.median(ms)), 4), "p99_ms": round(float(np.percentile(ms, 99)), 4),
            "n": int(len(ms))}


class _Manual(Source):
    type_name = "bench_source"


def in_process(n: int = 20000) -> dict:
    context = Context(bus=SignalBus())
    source, sink = _Manual({}, context), BusSink({}, context)
    sink.add_input(source)
    bus, latencies, floor = context.bus, [], []
    store = {}
    for i in range(n):
        t0 = time.perf_counter()
        source.emit(Sample(t0, "gait.speed_kmh", float(i), "km/h"))
        assert bus.value("gait.speed_kmh") == float(i)
        latencies.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        store["gait.speed_kmh"] = (float(i), t0)
        floor.append(time.perf_counter() - t0)
    result = _stats_ms(latencies)
    result["floor_median_ms"] = _stats_ms(floor)["median_ms"]
    result["ratio_to_floor"] = round(result["median_ms"] / max(result["floor_median_ms"], 1e-6), 1)
    return result


class _Arrivals(Sink):
    type_name = "bench_arrivals"

    def __init__(self, *args, expected: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        self.latencies, self.values, self.expected = [], [], expected
        self.done = threading.Event()

    def on_sample(self, sample):
        self.latencies.append(time.monotonic() - sample.time_s)
        self.values.append(sample.value)
        if len(self.values) >= self.expected:
            self.done.set()


def _feeder(mode: str, count: int, rate_hz: float):
    port_file = Path(tempfile.mkdtemp()) / "port"
    process = subprocess.Popen([sys.executable, "-m", "bench.tcp_feeder", str(port_file), mode, str(count),
                                str(rate_hz)], cwd=ROOT)
    deadline = time.monotonic() + 20
    while not (port_file.exists() and port_file.read_text()) and time.monotonic() < deadline:
        time.sleep(0.01)
    return process, int(port_file.read_text())


def _receive(count: int, rate_hz: float) -> tuple[_Arrivals, float, TcpClientSource]:
    process, port = _feeder("graph", count, rate_hz)
    context = Context(bus=SignalBus())
    client = TcpClientSource({"port": port}, context)
    arrivals = _Arrivals({}, context, expected=count)
    bus_sink = BusSink({}, context)
    bus_sink.add_input(client)
    arrivals.add_input(client)
    graph = Graph([bus_sink, arrivals])
    started = time.monotonic()
    graph.open()
    arrivals.done.wait(timeout=120)
    elapsed = time.monotonic() - started
    graph.close()
    process.wait(timeout=30)
    return arrivals, elapsed, client


def _raw_floor(count: int, rate_hz: float) -> list[float]:
    process, port = _feeder("raw", count, rate_hz)
    sock = socket.create_connection(("127.0.0.1", port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    latencies, buffer = [], b""
    while len(latencies) < count:
        buffer += sock.recv(4096)
        while len(buffer) >= 8:
            (sent,) = struct.unpack(">d", buffer[:8])
            buffer = buffer[8:]
            latencies.append(time.monotonic() - sent)
    sock.sendall(b"x")
    sock.close()
    process.wait(timeout=30)
    return latencies


def tcp(count: int = 3000, rate_hz: float = 500.0) -> dict:
    arrivals, _, client = _receive(count, rate_hz)
    result = _stats_ms(arrivals.latencies[100:])          # skip the connection's warm-up
    result["lost"] = count - len(arrivals.values)
    result["dropped"] = client.dropped
    floor = _stats_ms(_raw_floor(count, rate_hz)[100:])
    result["floor_median_ms"] = floor["median_ms"]
    result["ratio_to_floor"] = round(result["median_ms"] / max(floor["median_ms"], 1e-6), 2)
    return result


class _Burst(Source):
    type_name = "bench_burst"

    def poll(self, now_s):
        for i in range(1000):
            self.emit(Sample(now_s, "emg.trapezius_left.rms_uv", float(i), "uV"))


def throughput_in_process(seconds: float = 2.0) -> dict:
    context = Context(bus=SignalBus())
    sink = BusSink({}, context)
    sources = [_Burst({}, context) for _ in range(12)]
    for source in sources:
        sink.add_input(source)
    graph = Graph([sink])
    graph.open()
    started = time.perf_counter()
    while time.perf_counter() - started < seconds:
        graph.poll()
    elapsed = time.perf_counter() - started
    total = sum(s.emitted for s in sources)
    return {"samples_per_s": int(total / elapsed)}


def throughput_tcp(count: int = 200_000) -> dict:
    arrivals, elapsed, client = _receive(count, 0)
    return {"samples_per_s": int(len(arrivals.values) / elapsed), "received": len(arrivals.values),
            "lost": count - len(arrivals.values), "dropped": client.dropped}


def realtime_mix(seconds: float = 3.0) -> dict:
    """The issue's rig at real time over TCP: 10 sources at 60 Hz and two EMG streams at 2048 Hz."""
    server = TcpServerSink({"port": 0}, Context())
    server.open()
    context = Context(bus=SignalBus())
    client = TcpClientSource({"port": server.address[1]}, context)
    bus_sink = BusSink({}, context)
    bus_sink.add_input(client)
    graph = Graph([bus_sink])
    graph.open()
    client.wait_connected()
    streams = [(f"source{i}.value", 60.0) for i in range(10)] + [("emg.raw_left", 2048.0), ("emg.raw_right", 2048.0)]
    sent, max_backlog = 0, 0
    started = time.monotonic()
    next_due = {name: started for name, _ in streams}
    while (now := time.monotonic()) - started < seconds:
        for name, rate in streams:
            while next_due[name] <= now:
                server.on_sample(Sample(next_due[name], name, float(sent)))
                next_due[name] += 1.0 / rate
                sent += 1
        server.poll(now)
        with server._lock:
            max_backlog = max([max_backlog] + [len(c.backlog) for c in server._clients])
        time.sleep(0.001)
    time.sleep(0.3)
    received = client.emitted
    graph.close()
    server.close()
    return {"offered_samples_per_s": int(sent / seconds), "sent": sent, "received": received,
            "lost": sent - received, "max_server_backlog_bytes": max_backlog}


def run() -> dict:
    results = {"in_process_latency": in_process(), "tcp_latency": tcp(),
               "throughput_in_process": throughput_in_process(), "throughput_tcp": throughput_tcp(),
               "realtime_mix_over_tcp": realtime_mix()}
    results["goals"] = {
        "in_process_median_ms<=0.2": results["in_process_latency"]["median_ms"] <= 0.2,
        "tcp_median_ms<=1": results["tcp_latency"]["median_ms"] <= 1.0,
        "in_process_samples_per_s>=50000": results["throughput_in_process"]["samples_per_s"] >= 50_000,
        "tcp_samples_per_s>=50000": results["throughput_tcp"]["samples_per_s"] >= 50_000,
        "mix_nothing_lost": results["realtime_mix_over_tcp"]["lost"] == 0,
    }
    return results


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
