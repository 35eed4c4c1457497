"""The TCP bridge: run the input graph in its own process and serve its samples to the game.

    python -m input_plugins run rigs/simulated.yaml --serve 127.0.0.1:5757
    python main.py --connect 127.0.0.1:5757

The server binds to 127.0.0.1 unless told otherwise. Each client first receives a hello frame, then
every sample (:mod:`input_plugins.wire`). A client that cannot keep up is disconnected once its backlog
passes :data:`MAX_BACKLOG_BYTES`, so no queue grows without bound. The client reconnects with backoff,
drops and counts malformed frames, and resets the connection when the framing is lost.

Rig snippets::

    graph:                          # in the device process
      type: tcp_server
      port: 5757
      inputs: [...]

    graph:                          # in the game (what --connect builds)
      type: bus
      inputs:
        - type: tcp_client
          port: 5757
"""
from __future__ import annotations

import logging
import socket
import threading

from input_plugins.node import BACKOFF_MAX_S, BACKOFF_START_S, Param, Sink, Source
from input_plugins.sample import Sample
from input_plugins.wire import FrameDecoder, WireError, check_hello, encode, hello, message_sample, sample_message

log = logging.getLogger(__name__)
MAX_BACKLOG_BYTES = 4 << 20
RESTAMP_IF_OFF_BY_S = 1.0   # a sender clock this far from ours is another machine's: stamp on receipt


def parse_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """'127.0.0.1:5757' or ':5757' or '5757' -> (host, port); a clear error otherwise."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"{text!r} is not HOST:PORT (e.g. 127.0.0.1:5757)") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"port {number} is out of range 0..65535")
    return host or default_host, number


class _Client:
    def __init__(self, sock: socket.socket, address: tuple[str, int]) -> None:
        self.sock, self.address = sock, address
        self.backlog = bytearray()


class TcpServerSink(Sink):
    type_name = "tcp_server"
    description = "serves every sample to TCP clients (the game's --connect)"
    params = {"host": Param(str, "127.0.0.1", "address to bind; keep 127.0.0.1 unless the game is elsewhere"),
              "port": Param(int, 5757, "TCP port (0 = any free port)")}

    def open(self) -> None:
        self._lock = threading.Lock()
        self._clients: list[_Client] = []
        self.disconnected_slow = 0
        self._listener = socket.create_server((self.config["host"], self.config["port"]))
        self.address = self._listener.getsockname()[:2]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept_loop, name="tcp-server-accept", daemon=True)
        self._thread.start()

    def _accept_loop(self) -> None:
        self._listener.settimeout(0.2)
        while not self._stop.is_set():
            try:
                sock, address = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setblocking(False)
            client = _Client(sock, address)
            client.backlog += encode(hello("signals"))
            with self._lock:
                self._clients.append(client)
                self._flush(client)     # the hello goes out at once, before any sample
            log.info("tcp_server: client %s connected", address)

    def on_sample(self, sample: Sample) -> None:
        frame = encode(sample_message(sample))
        with self._lock:
            for client in list(self._clients):
                client.backlog += frame
                self._flush(client)

    def _flush(self, client: _Client) -> None:
        try:
            sent = client.sock.send(client.backlog)
            del client.backlog[:sent]
        except BlockingIOError:
            pass
        except OSError:
            self._drop(client)
            return
        if len(client.backlog) > MAX_BACKLOG_BYTES:
            log.warning("tcp_server: client %s too slow, disconnected", client.address)
            self.disconnected_slow += 1
            self._drop(client)

    def _drop(self, client: _Client) -> None:
        try:
            client.sock.close()
        finally:
            if client in self._clients:
                self._clients.remove(client)

    def poll(self, now_s: float) -> None:
        with self._lock:
            for client in list(self._clients):
                if client.backlog:
                    self._flush(client)

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    def close(self) -> None:
        listener = getattr(self, "_listener", None)
        if listener is None:
            return
        self._stop.set()
        listener.close()
        self._thread.join(timeout=1.0)
        with self._lock:
            for client in list(self._clients):
                self._drop(client)
        del self._listener


class TcpClientSource(Source):
    type_name = "tcp_client"
    description = "samples from a tcp_server in another process (reconnects by itself)"
    params = {"host": Param(str, "127.0.0.1", "server address"),
              "port": Param(int, 5757, "server port"),
              "restamp": Param(bool, False, "stamp samples with our clock on receipt")}

    def open(self) -> None:
        self._stop = threading.Event()
        self.connected = threading.Event()
        self.reconnects = 0
        self._thread = threading.Thread(target=self._run, name="tcp-client", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        backoff = BACKOFF_START_S
        while not self._stop.is_set():
            try:
                self._session()
                backoff = BACKOFF_START_S
            except (OSError, WireError) as exc:
                self.lost, self.last_error = True, f"{exc.__class__.__name__}: {exc}"
                self.connected.clear()
                self._stop.wait(backoff)
                backoff = min(BACKOFF_MAX_S, backoff * 2)
                self.reconnects += 1

    def _session(self) -> None:
        address = (self.config["host"], self.config["port"])
        with socket.create_connection(address, timeout=2.0) as sock:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(0.25)
            decoder = FrameDecoder()
            greeted = False
            clock = self.context.clock
            while not self._stop.is_set():
                try:
                    data = sock.recv(1 << 16)
                except TimeoutError:
                    continue
                if not data:
                    raise ConnectionResetError("server closed the connection")
                try:
                    messages = decoder.feed(data)
                finally:
                    self.dropped += decoder.dropped
                    decoder.dropped = 0
                for message in messages:
                    if not greeted:
                        check_hello(message, "signals")
                        greeted = True
                        self.lost, self.last_error = False, ""
                        self.connected.set()
                        continue
                    try:
                        sample = message_sample(message)
                    except WireError:
                        self.dropped += 1
                        continue
                    now = clock()
                    if self.config["restamp"] or abs(sample.time_s - now) > RESTAMP_IF_OFF_BY_S:
                        sample = Sample(now, sample.stream, sample.value, sample.unit, sample.channels)
                    self.emit(sample)

    def wait_connected(self, timeout_s: float = 5.0) -> bool:
        return self.connected.wait(timeout_s)

    def close(self) -> None:
        thread = getattr(self, "_thread", None)
        if thread is not None:
            self._stop.set()
            thread.join(timeout=1.0)
            del self._thread
