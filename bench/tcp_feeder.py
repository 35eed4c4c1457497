"""A separate process that serves samples over TCP for the input-layer benchmark.

    python -m bench.tcp_feeder PORT_FILE MODE COUNT RATE_HZ

MODE ``graph`` sends through the real TcpServerSink; ``raw`` sends bare 8-byte timestamps over a plain
socket, the floor the bridge is compared with. Timestamps are time.monotonic(), which every process on
the machine shares.
"""
from __future__ import annotations

import socket
import struct
import sys
import time
from pathlib import Path

from input_plugins.node import Context
from input_plugins.sample import Sample
from input_plugins.tcp import TcpServerSink


def main(port_file: str, mode: str, count: int, rate_hz: float) -> None:
    period = 1.0 / rate_hz if rate_hz > 0 else 0.0
    if mode == "raw":
        listener = socket.create_server(("127.0.0.1", 0))
        Path(port_file).write_text(str(listener.getsockname()[1]))
        conn, _ = listener.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for _ in range(count):
            conn.sendall(struct.pack(">d", time.monotonic()))
            if period:
                time.sleep(period)
        conn.recv(1)
        return
    server = TcpServerSink({"port": 0}, Context())
    server.open()
    Path(port_file).write_text(str(server.address[1]))
    while server.client_count == 0:
        time.sleep(0.01)
    time.sleep(0.2)
    for i in range(count):
        server.on_sample(Sample(time.monotonic(), "emg.trapezius_left.rms_uv", float(i), "uV"))
        if period:
            time.sleep(period)
        elif i % 256 == 0:
            server.poll(0.0)
    deadline = time.monotonic() + 10
    while server.client_count and time.monotonic() < deadline:
        server.poll(0.0)
        time.sleep(0.01)
    server.close()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
