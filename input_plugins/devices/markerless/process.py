"""A cell or a node in its own process, and the parent's two ends of it (a process, or the same worker in-process).

The parent binds two loopback sockets per child and starts

    python -m input_plugins.devices.markerless.process '<spec as JSON>'

which connects a PULL to the parent's trigger endpoint and a PUSH to its data endpoint (both explicit
``tcp://127.0.0.1:PORT``: no discovery, no multicast; see `input_plugins.devices.markerless.wire` for what
travels). The spec's ``role`` is ``cell`` (one sensor: `CellWorker`) or ``node`` (a merge of its own children,
which it starts the same way: `NodeWorker` over `input_plugins.devices.markerless.tree.TreeNode`). A triggered
child answers every ``trigger`` with one ``pose``; a free-running one sends as its device delivers. The process
exits on ``stop``, and by itself within half a second when its parent is gone (it checks ``os.getppid()``), so a
killed game leaves no sensor process behind, and a killed node takes its cells with it.

`ChildProcess` is the parent's end; `InProcessChild` runs the same worker in the caller's process (tests, one
core); both speak the same wire format. A restarted child reconnects to the same endpoints (the parent keeps its
sockets), so a rig with fixed ports keeps them.

>>> child = InProcessChild({"role": "cell", "cell": "k1", "type": "no_such_sensor"})
>>> [wire.decode(m)["message"] for m in child.receive()]
["cell k1: type 'no_such_sensor' is not a cell; fix: one of kinect_live, kinect_recording, ..."]
"""
from __future__ import annotations

import atexit
import json
import logging
import os
import signal
import subprocess
import sys
import time
import weakref
from typing import Any

from input_plugins.devices.markerless import wire

log = logging.getLogger(__name__)

PARENT_CHECK_S = 0.5            # how often a child looks whether its parent still lives
TRIGGER_HWM = 32                # triggers queued for a slow child before new ones are skipped
DATA_HWM = 300                  # poses queued for a slow parent (10 s at 30 Hz)
FREE_RUNNING_IDLE_S = 0.002     # a free-running cell with nothing new waits this long before asking again


def child_name(spec: dict[str, Any]) -> str:
    return str(spec.get("cell") or spec.get("node") or "?")


class CellWorker:
    """What a cell process does, without the process: the cell, its poses as wire messages."""

    role = "cell"

    def __init__(self, spec: dict[str, Any]) -> None:
        from input_plugins.devices.markerless.cells import make_cell
        self.name = child_name(spec)
        cell_spec = {k: v for k, v in spec.items() if k not in _LINK_KEYS}
        self.cell = make_cell(cell_spec)
        self.triggered = bool(self.cell.triggered)

    def hello(self) -> bytes:
        return wire.encode_hello(self.name, os.getpid(), self.role, self.triggered)

    def on_trigger(self, message: dict[str, Any]) -> list[bytes]:
        if not self.triggered:
            return []
        try:
            pose = self.cell.observe(message)
        except Exception as exc:        # the sensor failed: the parent marks the cell lost and restarts it
            return [wire.encode_error(self.name, f"{exc.__class__.__name__}: {exc}")]
        if pose is None:
            return []
        sent_s = time.monotonic()
        return [wire.encode_pose(self.name, int(message["frame"]), sent_s, sent_s, pose.to_wire())]

    def poll(self, timeout_s: float) -> list[bytes]:
        """Free-running cells: what the device delivered (waits up to ``timeout_s`` when nothing is new)."""
        if self.triggered:
            return []
        try:
            poses = self.cell.read()
        except Exception as exc:
            return [wire.encode_error(self.name, f"{exc.__class__.__name__}: {exc}")]
        if not poses and timeout_s > 0:
            time.sleep(min(timeout_s, FREE_RUNNING_IDLE_S))
        out = []
        for pose in poses:
            sent_s = time.monotonic()
            out.append(wire.encode_pose(self.name, -1, sent_s, sent_s, pose.to_wire()))
        return out

    def sockets(self) -> list[Any]:
        return []

    def close(self) -> None:
        self.cell.close()


class NodeWorker:
    """What a node process does: its children (cells or nodes) merged frame by frame and sent upward."""

    role = "node"
    triggered = True

    def __init__(self, spec: dict[str, Any]) -> None:
        from input_plugins.devices.markerless.tree import TreeNode
        self.name = child_name(spec)
        self.node = TreeNode.from_spec(spec)
        self.node.open()

    def hello(self) -> bytes:
        return wire.encode_hello(self.name, os.getpid(), self.role, True)

    def on_trigger(self, message: dict[str, Any], raw: bytes | None = None) -> list[bytes]:
        self.node.trigger_wire(message, raw)
        return self.poll(0.0)

    def poll(self, timeout_s: float) -> list[bytes]:
        out = []
        for merged in self.node.pump(timeout_s):
            out.append(wire.encode_pose(self.name, merged.frame, time.monotonic(), merged.origin_s,
                                        merged.message.to_wire()))
        return out

    def sockets(self) -> list[Any]:
        return self.node.sockets()

    def close(self) -> None:
        self.node.close()


_LINK_KEYS = {"role", "process", "port", "trigger", "data", "parent_pid", "remote", "bind"}


def make_worker(spec: dict[str, Any]) -> CellWorker | NodeWorker:
    return NodeWorker(spec) if spec.get("role") == "node" else CellWorker(spec)


def _parent_alive(parent_pid: int) -> bool:
    # Orphans are adopted by init (or a subreaper): the parent id changes the moment the parent dies. A child
    # started by hand on another machine (``parent_pid`` 0) has no parent to watch: it runs until told to stop.
    return parent_pid == 0 or os.getppid() == parent_pid


def serve(spec: dict[str, Any]) -> int:
    """The child process's loop (``python -m input_plugins.devices.markerless.process SPEC``)."""
    import zmq
    context = zmq.Context()
    trigger = context.socket(zmq.PULL)
    data = context.socket(zmq.PUSH)
    for sock in (trigger, data):
        sock.setsockopt(zmq.LINGER, 0)
    data.setsockopt(zmq.SNDHWM, DATA_HWM)
    trigger.connect(spec["trigger"])
    data.connect(spec["data"])
    parent_pid = int(spec.get("parent_pid", 0))
    worker: CellWorker | NodeWorker | None = None
    name = child_name(spec)

    def send(messages: list[bytes]) -> None:
        for message in messages:
            try:
                data.send(message, zmq.NOBLOCK)
            except zmq.Again:
                pass              # the parent is not reading: drop rather than block the sensor

    try:
        try:
            worker = make_worker(spec)
        except Exception as exc:
            send([wire.encode_error(name, f"{exc.__class__.__name__}: {exc}" if not isinstance(exc, ValueError)
                                    else str(exc))])
            _wait_for_stop(trigger, parent_pid)
            return 1
        send([worker.hello()])
        poller = zmq.Poller()
        poller.register(trigger, zmq.POLLIN)
        for sock in worker.sockets():
            poller.register(sock, zmq.POLLIN)
        checked = time.monotonic()
        free = not worker.triggered
        while True:
            if time.monotonic() - checked > PARENT_CHECK_S:
                checked = time.monotonic()
                if not _parent_alive(parent_pid):
                    return 0
            wait_ms = 0 if free else int(_poll_wait_s(worker) * 1000)
            events = dict(poller.poll(wait_ms))
            if trigger in events:
                while True:
                    try:
                        raw = trigger.recv(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    try:
                        message = wire.decode(raw)
                    except wire.WireError:
                        continue
                    if message["kind"] == "stop":
                        return 0
                    if message["kind"] == "trigger":
                        send(worker.on_trigger(message, raw) if isinstance(worker, NodeWorker)
                             else worker.on_trigger(message))
            send(worker.poll(0.01 if free else 0.0))
    finally:
        if worker is not None:
            worker.close()
        trigger.close()
        data.close()
        context.term()


def _poll_wait_s(worker: CellWorker | NodeWorker) -> float:
    if isinstance(worker, NodeWorker):
        return min(PARENT_CHECK_S, worker.node.next_deadline_s())
    return PARENT_CHECK_S


def _wait_for_stop(trigger: Any, parent_pid: int) -> None:
    """A child that failed to open stays until told (so the parent reads its error), or its parent dies."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and _parent_alive(parent_pid):
        if trigger.poll(int(PARENT_CHECK_S * 1000)):
            try:
                if wire.decode(trigger.recv())["kind"] == "stop":
                    return
            except wire.WireError:
                continue


# --- the parent's end ------------------------------------------------------------------------------------------
_LIVE: weakref.WeakSet[ChildProcess] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    """An interpreter that exits without closing its graph still takes its children with it."""
    for child in list(_LIVE):
        child.close()


class ChildProcess:
    """A child process and the parent's two sockets to it (trigger PUSH, data PULL, both bound here).

    ``port`` 0 binds free loopback ports; otherwise the trigger is on ``port`` and the data on ``port + 1``.
    """

    def __init__(self, spec: dict[str, Any], port: int = 0) -> None:
        import zmq
        self._zmq = zmq
        context: Any = zmq.Context.instance()
        self.trigger = context.socket(zmq.PUSH)
        self.data = context.socket(zmq.PULL)
        for sock in (self.trigger, self.data):
            sock.setsockopt(zmq.LINGER, 0)
        self.trigger.setsockopt(zmq.SNDHWM, TRIGGER_HWM)
        self.name = child_name(spec)
        address = self._address()
        try:
            if port:
                self.trigger.bind(f"{address}:{port}")
                self.data.bind(f"{address}:{port + 1}")
                trigger_port, data_port = port, port + 1
            else:
                trigger_port = self.trigger.bind_to_random_port(address)
                data_port = self.data.bind_to_random_port(address)
        except zmq.ZMQError as exc:
            self.trigger.close()
            self.data.close()
            raise OSError(f"markerless {self.name}: cannot bind {address}:{port or 'free port'}: {exc}; "
                          f"fix: choose another `port:` or 0 for free ports") from exc
        self.endpoints = (f"{address}:{trigger_port}", f"{address}:{data_port}")
        self.spec = {**spec, "trigger": self.endpoints[0], "data": self.endpoints[1], "parent_pid": os.getpid()}
        self.process: subprocess.Popen[bytes] | None = None
        self.pid = 0
        self.start()
        _LIVE.add(self)

    def _address(self) -> str:
        return "tcp://127.0.0.1"

    def start(self) -> None:
        """(Re)start the process; it connects to the same endpoints."""
        self.process = subprocess.Popen(
            [sys.executable, "-m", "input_plugins.devices.markerless.process", json.dumps(self.spec)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        self.pid = self.process.pid

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def socket(self) -> Any:
        return self.data

    def send(self, message: bytes) -> bool:
        """Hand the child a trigger; False when it is not connected yet or too far behind (the trigger is skipped)."""
        try:
            self.trigger.send(message, self._zmq.NOBLOCK)
            return True
        except self._zmq.Again:
            return False

    def receive(self, timeout_s: float = 0.0) -> list[bytes]:
        """Every message waiting (after up to ``timeout_s`` for the first)."""
        out: list[bytes] = []
        if timeout_s > 0 and not self.data.poll(int(timeout_s * 1000)):
            return out
        while True:
            try:
                out.append(self.data.recv(self._zmq.NOBLOCK))
            except self._zmq.Again:
                return out

    def stop_process(self) -> None:
        """End the process (stop, then terminate, then kill); the sockets stay for a restart."""
        process, self.process = self.process, None
        if process is None:
            return
        if process.poll() is None:
            self.send(wire.encode_stop())
            try:
                process.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                process.terminate()
                try:
                    process.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        else:
            process.wait()

    def close(self) -> None:
        self.stop_process()
        for sock in (self.trigger, self.data):
            if not sock.closed:
                sock.close()
        _LIVE.discard(self)


class RemoteChild(ChildProcess):
    """A child on another machine (a node in another room's PC, 5.4.3.2 a): the parent binds its two sockets on
    ``bind`` (``port``, ``port + 1``) and starts nothing; the child is started there by hand, with those endpoints
    and ``parent_pid`` 0, and ZeroMQ reconnects it whenever either side restarts::

        python -m input_plugins.devices.markerless.process '{"role": "node", "node": "room_b", "children": [...],
            "trigger": "tcp://ROOT_HOST:5800", "data": "tcp://ROOT_HOST:5801", "parent_pid": 0}'
    """

    def __init__(self, spec: dict[str, Any], port: int, bind: str = "127.0.0.1") -> None:
        self._bind = bind
        super().__init__(spec, port)

    def _address(self) -> str:
        return f"tcp://{self._bind}"

    def start(self) -> None:
        self.pid = 0                  # nothing to start here; the child connects when it runs

    @property
    def alive(self) -> bool:
        return True                   # unknowable from here: its silence tells

    def stop_process(self) -> None:
        pass                          # it is run (and stopped) on its own machine


class InProcessChild:
    """The same worker in the caller's process: a trigger is answered at once (through the same wire format)."""

    def __init__(self, spec: dict[str, Any]) -> None:
        self.spec = spec
        self.name = child_name(spec)
        self.worker: CellWorker | NodeWorker | None = None
        self._outbox: list[bytes] = []
        self.pid = os.getpid()
        self.start()

    def start(self) -> None:
        try:
            self.worker = make_worker(self.spec)
            self._outbox.append(self.worker.hello())
        except Exception as exc:
            self._outbox.append(wire.encode_error(self.name, str(exc) if isinstance(exc, ValueError)
                                                  else f"{exc.__class__.__name__}: {exc}"))

    @property
    def alive(self) -> bool:
        return self.worker is not None

    def socket(self) -> Any:
        return None

    def send(self, message: bytes) -> bool:
        if self.worker is None:
            return False
        decoded = wire.decode(message)
        if decoded["kind"] == "trigger":
            if isinstance(self.worker, NodeWorker):
                self._outbox.extend(self.worker.on_trigger(decoded, message))
            else:
                self._outbox.extend(self.worker.on_trigger(decoded))
        return True

    def receive(self, timeout_s: float = 0.0) -> list[bytes]:
        if self.worker is not None:
            self._outbox.extend(self.worker.poll(timeout_s if not self._outbox else 0.0))
        out, self._outbox = self._outbox, []
        return out

    def stop_process(self) -> None:
        worker, self.worker = self.worker, None
        if worker is not None:
            worker.close()

    def close(self) -> None:
        self.stop_process()


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m input_plugins.devices.markerless.process '<spec JSON>' (started by markerless_root)",
              file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.WARNING)
    # Ctrl-C in a terminal reaches the whole process group: the parent decides (it stops its children, or dies and
    # they follow within half a second), so a child does not print a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        spec = json.loads(argv[0])
    except json.JSONDecodeError as error:
        print(f"markerless process: the spec is not JSON ({error}); fix: pass one JSON object", file=sys.stderr)
        return 2
    missing = [key for key in ("role", "trigger", "data") if not isinstance(spec, dict) or key not in spec]
    if missing:
        print(f"markerless process: the spec lacks {', '.join(missing)}; fix: give role (cell | node), trigger and "
              "data (tcp://HOST:PORT, the parent's endpoints) and parent_pid (0: none)", file=sys.stderr)
        return 2
    return serve(spec)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
