"""One camera, optionally in its own process: grab an image, find its blobs (the camera-side 2D), send them on.

The parent (`input_plugins.devices.optical.cameras`) binds two loopback sockets per camera and starts

    python -m input_plugins.devices.optical.process '<spec as JSON>'

which connects a PULL to the parent's trigger endpoint and a PUSH to its data endpoint (both explicit
``tcp://127.0.0.1:PORT``; see `input_plugins.devices.optical.messages` for what travels). A triggered camera
(simulated, folder) answers every ``frame`` message with one ``blobs`` message; a free-running one (uvc) sends
as fast as its device delivers. The process exits on ``stop``, and by itself within half a second when its parent
is gone (it checks ``os.getppid()``), so a killed game leaves no camera behind. `CameraProcess` is the parent's
end; `InProcessCamera` runs the same `CameraWorker` in the caller's process (tests, benchmarks, one core).

>>> worker = CameraWorker({"source": "simulated", "index": 0, "camera": None, "images": False, "seed": 0})
Traceback (most recent call last):
...
ValueError: camera spec: no camera (a dict of name, width, height, K, dist, R, t)
"""
from __future__ import annotations

import atexit
import importlib
import json
import logging
import os
import subprocess
import sys
import time
import weakref
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from input_plugins.devices.optical import messages

log = logging.getLogger(__name__)

PARENT_CHECK_S = 0.5            # how often a camera process looks whether its parent still lives
TRIGGER_HWM = 16                # triggers queued for a slow camera before new ones are skipped
DATA_HWM = 240                  # blob messages queued for a slow reconstruction (4 s at 60 Hz)
GRABBERS = {"simulated": "input_plugins.devices.optical.simulated:SimulatedGrabber",
            "folder": "input_plugins.devices.optical.folder:FolderGrabber",
            "uvc": "input_plugins.devices.optical.uvc:UvcGrabber"}


@dataclass
class Shot:
    """One exposure: an image to find blobs in, or (simulated without images) the blob centres themselves."""
    frame: int
    time_s: float
    image: np.ndarray | None = None
    centres_px: np.ndarray | None = None


class Grabber(Protocol):
    free_running: bool

    def grab(self, trigger: dict[str, Any] | None) -> Shot:
        """The shot for ``trigger`` (triggered cameras), or the next one the device gives (``trigger`` None)."""

    def close(self) -> None:
        """Release the device."""


def camera_from_dict(doc: Any) -> Any:
    """A `mocap.optical.cameras.Camera` from its camera-file entry (the dict a spec carries)."""
    if not isinstance(doc, dict):
        raise ValueError("camera spec: no camera (a dict of name, width, height, K, dist, R, t)")
    from mocap.optical.cameras import CAMERA_KEYS, Camera
    return Camera(**{key: doc[key] for key in CAMERA_KEYS})


class CameraWorker:
    """What a camera process does, without the process: the grabber, the 2D, the messages."""

    def __init__(self, spec: dict[str, Any]) -> None:
        self.spec = spec
        self.index = int(spec.get("index", 0))
        self.camera = camera_from_dict(spec.get("camera"))
        self.name = self.camera.name
        module_name, _, class_name = GRABBERS[spec["source"]].partition(":")
        grabber_class = getattr(importlib.import_module(module_name), class_name)
        self.grabber: Grabber = grabber_class(self.camera, spec)
        from mocap.optical import kernels
        from mocap.optical.blobs import BlobOptions, reflection_mask
        # The 2D's compiled kernels loaded (or compiled, once per machine) before the hello, while the parent waits
        # for every camera to open (startup_s), not on the first frame, where the silence would lose the camera.
        kernels.warm_up()
        self.options = BlobOptions(**spec.get("blob_options", {}))
        background = getattr(self.grabber, "background", None)
        if callable(background):
            # The thesis' calibration step: frames with no markers in view mask the room's static reflections.
            images = background()
            if images:
                self.options = BlobOptions(**spec.get("blob_options", {}),
                                           mask=reflection_mask(images, self.options))

    @property
    def free_running(self) -> bool:
        return bool(self.grabber.free_running)

    def hello(self) -> bytes:
        return messages.encode_hello(self.name, self.index, os.getpid(), int(self.camera.width),
                                     int(self.camera.height))

    def handle(self, trigger: dict[str, Any] | None) -> bytes:
        """The ``blobs`` message for one shot (``error`` when the device fails)."""
        try:
            shot = self.grabber.grab(trigger)
        except Exception as exc:   # the device went away or a file is unreadable: the parent marks the camera lost
            return messages.encode_error(self.name, self.index, f"{exc.__class__.__name__}: {exc}")
        started = time.perf_counter()
        if shot.centres_px is not None:
            centres, areas = shot.centres_px, np.zeros(len(shot.centres_px))
        elif shot.image is not None:
            from mocap.optical.blobs import detect_blobs
            blobs = detect_blobs(shot.image, self.options)
            centres, areas = blobs.centres_px, blobs.areas_px
        else:
            centres, areas = np.zeros((0, 2)), np.zeros(0)
        ms_2d = (time.perf_counter() - started) * 1000
        return messages.encode_blobs(self.name, self.index, shot.frame, shot.time_s, centres, areas, ms_2d)

    def close(self) -> None:
        self.grabber.close()


def _parent_alive(parent_pid: int) -> bool:
    # Orphans are adopted by init (or a subreaper): the parent id changes the moment the parent dies.
    return os.getppid() == parent_pid


def serve(spec: dict[str, Any]) -> int:
    """The camera process's loop (``python -m input_plugins.devices.optical.process SPEC``)."""
    import zmq
    context = zmq.Context()
    trigger = context.socket(zmq.PULL)
    data = context.socket(zmq.PUSH)
    for sock in (trigger, data):
        sock.setsockopt(zmq.LINGER, 0)
    data.setsockopt(zmq.SNDHWM, DATA_HWM)
    trigger.connect(spec["trigger"])
    data.connect(spec["data"])
    parent_pid = int(spec["parent_pid"])
    worker: CameraWorker | None = None
    dropped = 0

    def send(wire: bytes) -> None:
        nonlocal dropped
        try:
            data.send(wire, zmq.NOBLOCK)
        except zmq.Again:
            dropped += 1          # the reconstruction is not reading: drop rather than block the camera

    try:
        try:
            worker = CameraWorker(spec)
        except Exception as exc:
            name = (spec.get("camera") or {}).get("name", "?") if isinstance(spec.get("camera"), dict) else "?"
            send(messages.encode_error(str(name), int(spec.get("index", 0)), f"{exc.__class__.__name__}: {exc}"))
            _wait_for_stop(trigger, parent_pid)
            return 1
        send(worker.hello())
        checked = time.monotonic()
        while True:
            if time.monotonic() - checked > PARENT_CHECK_S:
                checked = time.monotonic()
                if not _parent_alive(parent_pid):
                    return 0
            if worker.free_running:
                if trigger.poll(0) and _is_stop(trigger.recv()):
                    return 0
                send(worker.handle(None))
                continue
            if not trigger.poll(int(PARENT_CHECK_S * 1000)):
                continue
            try:
                message = messages.decode(trigger.recv())
            except messages.MessageError:
                continue
            if message["kind"] == "stop":
                return 0
            if message["kind"] == "frame":
                send(worker.handle(message))
    finally:
        if worker is not None:
            worker.close()
        trigger.close()
        data.close()
        context.term()


def _is_stop(wire: bytes) -> bool:
    try:
        return messages.decode(wire)["kind"] == "stop"
    except messages.MessageError:
        return False


def _wait_for_stop(trigger: Any, parent_pid: int) -> None:
    """A camera that failed to open stays until told (so the parent reads its error), or its parent dies."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and _parent_alive(parent_pid):
        if trigger.poll(int(PARENT_CHECK_S * 1000)) and _is_stop(trigger.recv()):
            return


# --- the parent's end ------------------------------------------------------------------------------------------
_LIVE: weakref.WeakSet[CameraProcess] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    """An interpreter that exits without closing its graph still takes its cameras with it."""
    for camera in list(_LIVE):
        camera.close()


class CameraProcess:
    """A camera process and the parent's two sockets to it (trigger PUSH, data PULL, both bound here).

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
        try:
            if port:
                self.trigger.bind(f"tcp://127.0.0.1:{port}")
                self.data.bind(f"tcp://127.0.0.1:{port + 1}")
                trigger_port, data_port = port, port + 1
            else:
                trigger_port = self.trigger.bind_to_random_port("tcp://127.0.0.1")
                data_port = self.data.bind_to_random_port("tcp://127.0.0.1")
        except zmq.ZMQError as exc:
            self.trigger.close()
            self.data.close()
            raise OSError(f"optical camera: cannot bind tcp://127.0.0.1:{port or 'free port'}: {exc}; "
                          f"fix: choose another `port:` or 0 for free ports") from exc
        self.endpoints = (f"tcp://127.0.0.1:{trigger_port}", f"tcp://127.0.0.1:{data_port}")
        full = {**spec, "trigger": self.endpoints[0], "data": self.endpoints[1], "parent_pid": os.getpid()}
        self.process: subprocess.Popen[bytes] | None = subprocess.Popen(
            [sys.executable, "-m", "input_plugins.devices.optical.process", json.dumps(full)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        self.pid = self.process.pid
        _LIVE.add(self)

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def send(self, wire: bytes) -> bool:
        """Hand the camera a trigger; False when it is not connected yet or too far behind (the trigger is skipped)."""
        try:
            self.trigger.send(wire, self._zmq.NOBLOCK)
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

    def close(self) -> None:
        process, self.process = self.process, None
        if process is not None:
            self.send(messages.encode_stop())
            try:
                process.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                process.terminate()
                try:
                    process.wait(timeout=1.0)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        for sock in (self.trigger, self.data):
            if not sock.closed:
                sock.close()
        _LIVE.discard(self)


class InProcessCamera:
    """The same worker in the caller's process: a trigger is answered at once (through the same wire format)."""

    def __init__(self, spec: dict[str, Any]) -> None:
        self.worker: CameraWorker | None = None
        self._outbox: list[bytes] = []
        self.pid = os.getpid()
        try:
            self.worker = CameraWorker(spec)
            self._outbox.append(self.worker.hello())
        except Exception as exc:
            camera = spec.get("camera")
            name = str(camera.get("name", "?")) if isinstance(camera, dict) else "?"
            self._outbox.append(messages.encode_error(name, int(spec.get("index", 0)),
                                                      f"{exc.__class__.__name__}: {exc}"))

    @property
    def alive(self) -> bool:
        return self.worker is not None

    def send(self, wire: bytes) -> bool:
        if self.worker is None:
            return False
        message = messages.decode(wire)
        if message["kind"] == "frame" and not self.worker.free_running:
            self._outbox.append(self.worker.handle(message))
        return True

    def receive(self, timeout_s: float = 0.0) -> list[bytes]:
        if self.worker is not None and self.worker.free_running:
            self._outbox.append(self.worker.handle(None))
        out, self._outbox = self._outbox, []
        return out

    def close(self) -> None:
        worker, self.worker = self.worker, None
        if worker is not None:
            worker.close()


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m input_plugins.devices.optical.process '<spec JSON>' (started by optical_cameras)",
              file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.WARNING)
    return serve(json.loads(argv[0]))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
