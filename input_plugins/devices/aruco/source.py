"""``aruco_markers``: ArUco markers seen by a webcam, each marker's 6-DOF pose, a table marker and a pointer on it.

Rig snippet (rigs/aruco-simulated.yaml runs the simulated one)::

    - type: aruco_markers
      capture: "0"                  # an OpenCV device index, a device path, a video file or a folder of images
      camera: webcam.yaml           # python -m input_plugins.aruco calibrate ... --out webcam.yaml
      marker_mm: 50                 # the markers' side (the black square)
      marker_sizes_mm: {0: 80}      # markers of another size, by id
      table_id: 0                   # the marker lying on the table: the AR world's origin
      pointer_id: 1                 # the marker on a stick
      pointer_tip_mm: [0, -120, 0]  # the stick's tip in the pointer marker's frame (x right, y up, z out of it)
    - type: aruco_markers
      simulated: true               # no camera: a rendered table marker and a pointer circling over it

What it emits (the bus publishes each under its name):

- ``aruco.<id>.pose``: (x, y, z) m and (h, p, r) deg of every marker seen, in the camera frame (OpenCV axes: x
  right, y down, z forward; heading about z, pitch about x, roll about y, as ``target.<name>.pose``);
- ``aruco.table.pose``: the camera's pose in the table marker's frame (x, y, z m, h, p, r deg), when it is seen;
- ``aruco.camera_from_table``: the 4×4 rigid transform table mm -> camera mm (a list of lists), when it is seen;
- ``aruco.pointer.pose``: the pointer's tip (x, y, z m) and its marker's (h, p, r deg) in the table frame, when
  both markers are seen in the same image;
- ``aruco.frame``: ``{"image": (H, W, 3) uint8 BGR, "K": 3×3 list, "dist": list, "frame": int}``, every image (for
  the AR view). In-process only: it is published straight onto the context's bus rather than emitted, so the session
  recording and a TCP client (which tap what nodes emit) never carry images; the bus sink's ``rename`` and
  ``prefix`` do not apply to it. A fresh array each frame, never written to afterwards.

Capture and detection run in the node's own thread, so a slow camera never holds up the graph's poll; the poll
only hands on what the thread has finished. A device is free running; a video, a folder and the simulation are
triggered at ``rate_hz`` on the graph's clock (a stepped clock steps them: the same frames on any machine). At most
`MAX_IN_FLIGHT` frames wait for the thread; a frame due while it is that far behind is skipped and counted. A camera
that cannot be opened, stops delivering or stays silent for ``silent_s`` makes the node lost (the graph reopens it
with backoff); an image that does not decode, or is of another size than the camera file says, is dropped and
counted, and the node goes on.
"""
from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.aruco.detect import Detector, load_camera
from input_plugins.aruco.markers import DEFAULT_DICTIONARY, ArucoError, MarkerPose, invert, pose_signal
from input_plugins.devices.aruco.capture import (
    DeviceReader,
    FolderReader,
    Reader,
    SimulatedReader,
    SimulatedTable,
    VideoReader,
    simulated_camera,
    video_devices,
)
from input_plugins.node import NodeError, Param, Source
from input_plugins.sample import Sample
from mocap.optical.cameras import Camera

log = logging.getLogger(__name__)

MAX_IN_FLIGHT = 2            # triggered frames waiting for the capture thread
MAX_RESULTS = 4              # finished frames waiting for the poll; older ones are dropped (counted)
MAX_FRAMES_PER_POLL = 6      # after a stall, trigger at most this many frames, then skip ahead
POSE_UNIT = "m, deg"
FRAME = "aruco.frame"


class ArucoMarkerSource(Source):
    type_name = "aruco_markers"
    description = ("ArUco markers seen by a webcam, a video, a folder of images or simulated: aruco.<id>.pose, "
                   "aruco.table.pose, aruco.pointer.pose, aruco.frame")
    params = {
        "capture": Param(str, "0", "an OpenCV device index, a device path, a video file or a folder of images"),
        "simulated": Param(bool, False, "render a table marker and a pointer on a stick moving over it (no camera)"),
        "camera": Param(str, "", "camera file (python -m input_plugins.aruco calibrate); simulated: empty = the "
                                 "simulated 640x480 webcam"),
        "marker_mm": Param(float, 50.0, "every marker's side (the black square), mm"),
        "marker_sizes_mm": Param(dict, {}, "id -> side (mm) of markers of another size, e.g. {0: 80}"),
        "dictionary": Param(str, DEFAULT_DICTIONARY, "the markers' OpenCV dictionary"),
        "table_id": Param(int, 0, "the marker lying on the table (the AR world's origin); -1: none"),
        "pointer_id": Param(int, 1, "the marker on the pointer's stick; -1: none"),
        "pointer_tip_mm": Param(list, [0.0, -120.0, 0.0], "the pointer's tip in its marker's frame (x right, y up, "
                                                          "z out of the marker), mm"),
        "rate_hz": Param(float, 30.0, "video, folder, simulated: frames per second (a camera runs at its own rate)"),
        "loop": Param(bool, True, "video, folder: start again at the end"),
        "frames": Param(bool, True, "publish aruco.frame (the image, for the AR view)"),
        "silent_s": Param(float, 3.0, "a camera that delivers nothing this long is lost"),
        "seed": Param(int, 0, "simulated: the sensor noise"),
    }

    def __init__(self, config: dict[str, Any] | None = None, context: Any = None) -> None:
        super().__init__(config, context)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._triggers: queue.Queue[tuple[int, float]] = queue.Queue(maxsize=MAX_IN_FLIGHT)
        self._results: deque[tuple[int, float, np.ndarray, list[MarkerPose]]] = deque()
        self._lock = threading.Lock()
        self._error = ""
        self.reader: Reader | None = None
        self.frames_done = 0
        self.frames_published = 0
        self.corrupt_frames = 0
        self.skipped_frames = 0
        self.stale_results = 0
        self.last_problem = ""

    # --- configuration ----------------------------------------------------------------------------------------
    @classmethod
    def probe(cls) -> str:
        try:
            import cv2
            if not hasattr(cv2.aruco, "ArucoDetector"):
                raise AttributeError("ArucoDetector")
        except (ImportError, AttributeError):
            return "library missing: cv2.aruco (pip install opencv-python-headless)"
        devices = video_devices()
        camera = f"camera: usable ({len(devices)} video devices)" if devices else \
            "camera: device not found (no /dev/video*)"
        return f"simulated, video, folder: usable; {camera}"

    def _check_config(self) -> tuple[Camera, dict[int, float], np.ndarray]:
        config = self.config
        try:
            sizes = {int(k): float(v) for k, v in config["marker_sizes_mm"].items()}
        except (TypeError, ValueError):
            raise NodeError(f"aruco_markers: marker_sizes_mm {config['marker_sizes_mm']!r}; fix: map marker ids to "
                            "sizes in mm, e.g. {0: 80}") from None
        sizes[-1] = float(config["marker_mm"])
        for key, value in sizes.items():
            if not np.isfinite(value) or value <= 0:
                name = "marker_mm" if key == -1 else f"marker_sizes_mm[{key}]"
                raise NodeError(f"aruco_markers: {name} {value:g}; fix: give the marker's side in mm")
        tip = config["pointer_tip_mm"]
        if not (isinstance(tip, list) and len(tip) == 3 and all(isinstance(v, int | float) and not isinstance(v, bool)
                                                                  for v in tip)):
            raise NodeError(f"aruco_markers: pointer_tip_mm {tip!r}; fix: give [x, y, z] mm in the pointer marker's "
                            "frame, e.g. [0, -120, 0] for a tip 120 mm below its centre")
        if not np.isfinite(config["rate_hz"]) or config["rate_hz"] <= 0:
            raise NodeError(f"aruco_markers: rate_hz {config['rate_hz']:g}; fix: give frames per second, e.g. 30")
        if config["camera"]:
            try:
                camera = load_camera(config["camera"])
            except ArucoError as error:
                raise NodeError(f"aruco_markers: {error}") from None
        elif config["simulated"]:
            camera = simulated_camera()
        else:
            raise NodeError("aruco_markers: `camera:` is needed (the camera file: K, dist, image size); fix: python "
                            "-m input_plugins.aruco calibrate FOLDER ... --out camera.yaml, or `simulated: true`")
        return camera, sizes, np.array(tip, dtype=float)

    def _reader(self, camera: Camera, sizes: dict[int, float]) -> Reader:
        config = self.config
        if config["simulated"]:
            scene = SimulatedTable(config["table_id"], config["pointer_id"],
                                   sizes.get(config["table_id"], sizes[-1]), sizes.get(config["pointer_id"], sizes[-1]))
            self.scene = scene
            return SimulatedReader(camera, scene, config["dictionary"], config["seed"])
        capture = str(config["capture"]).strip()
        if capture.isdigit():
            return DeviceReader(int(capture), camera.width, camera.height)
        path = Path(capture)
        if path.is_dir():
            return FolderReader(path, config["loop"])
        if capture.startswith("/dev/"):
            return DeviceReader(capture, camera.width, camera.height)
        if not path.is_file():
            raise NodeError(f"aruco_markers: capture {capture!r}: no such file, folder or device; fix: give an "
                            "OpenCV device index (0), a device path, a video file or a folder of images")
        return VideoReader(path, config["loop"])

    # --- life cycle -------------------------------------------------------------------------------------------
    def open(self) -> None:
        self.close()
        camera, sizes, self.tip_mm = self._check_config()
        self.camera = camera
        try:
            self.detector = Detector(camera, sizes, self.config["dictionary"])
        except ArucoError as error:
            raise NodeError(f"aruco_markers: {error}") from None
        self.reader = self._reader(camera, sizes)
        self._error = ""
        self._stop = threading.Event()
        self._triggers = queue.Queue(maxsize=MAX_IN_FLIGHT)
        self._results = deque()
        self._last_s: float | None = None
        self._frame = 0
        self._last_frame_wall = time.monotonic()
        self._K = camera.K.tolist()
        self._dist = camera.dist.tolist()
        self._thread = threading.Thread(target=self._run, args=(self.reader, self._stop, self._triggers),
                                        name="aruco-capture", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)
        reader, self.reader = self.reader, None
        if reader is not None:
            try:
                reader.close()
            except Exception as exc:                # a vanished device may fail to close; it is gone either way
                log.warning("aruco_markers: closing %s: %s", reader.description, exc)

    # --- the capture thread -----------------------------------------------------------------------------------
    def _run(self, reader: Reader, stop: threading.Event, triggers: queue.Queue[tuple[int, float]]) -> None:
        frame = 0                # the images this reader delivered since the node opened (``aruco.frame``'s number)
        while not stop.is_set():
            try:
                if reader.free_running:
                    image = reader.read(frame, 0.0)
                    time_s = self.context.clock()
                else:
                    try:
                        _, time_s = triggers.get(timeout=0.05)
                    except queue.Empty:
                        continue
                    image = reader.read(frame, time_s)
                if image is None:
                    if not getattr(reader, "finished", False):
                        self._corrupt(f"frame {frame} could not be decoded")
                        frame += 1
                    continue
                frame += 1
                try:
                    poses = self.detector.detect(image)
                except ArucoError as error:
                    self._corrupt(f"frame {frame - 1}: {error}")
                    continue
                with self._lock:
                    self._results.append((frame - 1, time_s, image, poses))
                    while len(self._results) > MAX_RESULTS:
                        self._results.popleft()
                        self.stale_results += 1
            except Exception as exc:                 # the device is gone: the poll reports it, the graph reopens
                self._error = f"{exc.__class__.__name__}: {exc}" if not isinstance(exc, OSError) else str(exc)
                return

    def _corrupt(self, why: str) -> None:
        with self._lock:
            self.dropped += 1
            self.corrupt_frames += 1
            self.last_problem = why
        if self.corrupt_frames == 1 or self.corrupt_frames % 100 == 0:
            log.warning("aruco_markers: %s (dropped; %d so far)", why, self.corrupt_frames)

    # --- the graph's poll -------------------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        reader = self.reader
        if reader is not None and not reader.free_running and not self._error:
            self._trigger_due(now_s)
        with self._lock:
            results, self._results = list(self._results), deque()
        for frame, time_s, image, poses in results:       # what the camera gave before it went
            self._publish(frame, time_s, image, poses)
        if self._error:
            raise ConnectionError(self._error)
        if results:
            self._last_frame_wall = time.monotonic()
        elif reader is not None and reader.free_running and \
                time.monotonic() - self._last_frame_wall > self.config["silent_s"]:
            raise ConnectionError(f"aruco_markers: {reader.description} delivered nothing for "
                                  f"{self.config['silent_s']:g} s")

    def _trigger_due(self, now_s: float) -> None:
        period = 1.0 / self.config["rate_hz"]
        if self._last_s is None:
            self._last_s = now_s - period
        steps = int((now_s - self._last_s) / period + 1e-9)
        for _ in range(min(steps, MAX_FRAMES_PER_POLL)):
            self._last_s += period
            try:
                self._triggers.put_nowait((self._frame, self._last_s))
            except queue.Full:
                self.skipped_frames += 1           # the thread is behind: this frame is not taken at all
            self._frame += 1
        if steps > MAX_FRAMES_PER_POLL:
            self._last_s = now_s

    def _publish(self, frame: int, time_s: float, image: np.ndarray, poses: list[MarkerPose]) -> None:
        self.frames_done += 1
        by_id = {pose.id: pose for pose in poses}
        for pose in poses:
            self.emit(Sample(time_s, f"aruco.{pose.id}.pose", pose_signal(pose.rotation, pose.translation_mm),
                             POSE_UNIT))
        table = by_id.get(self.config["table_id"])
        if table is not None:
            camera_from_table = table.matrix()
            table_from_camera = invert(camera_from_table)
            self.emit(Sample(time_s, "aruco.camera_from_table", np.round(camera_from_table, 9).tolist(), "mm"))
            self.emit(Sample(time_s, "aruco.table.pose",
                             pose_signal(table_from_camera[:3, :3], table_from_camera[:3, 3]), POSE_UNIT))
            pointer = by_id.get(self.config["pointer_id"])
            if pointer is not None and pointer.id != table.id:
                table_from_pointer = table_from_camera @ pointer.matrix()
                tip = table_from_pointer[:3, :3] @ self.tip_mm + table_from_pointer[:3, 3]
                self.emit(Sample(time_s, "aruco.pointer.pose", pose_signal(table_from_pointer[:3, :3], tip),
                                 POSE_UNIT))
        bus = self.context.bus
        if self.config["frames"] and bus is not None:
            # Straight onto this process's bus, not emitted: a recording or a TCP client taps what nodes emit, and
            # an image 20 times a second is not a signal to record or send.
            colour = image if image.ndim == 3 and image.shape[2] == 3 else _bgr(image)
            bus.publish(FRAME, {"image": colour, "K": self._K, "dist": self._dist, "frame": int(frame)}, "", time_s)
            self.frames_published += 1

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out.update({"frames": self.frames_done, "frames_published": self.frames_published,
                    "corrupt_frames": self.corrupt_frames,
                    "skipped_frames": self.skipped_frames, "stale_results": self.stale_results,
                    "last_problem": self.last_problem,
                    "capture": self.reader.description if self.reader is not None else ""})
        return out


def _bgr(image: np.ndarray) -> np.ndarray:
    import cv2
    if image.ndim == 2:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGRA2BGR))
