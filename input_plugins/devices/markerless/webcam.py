"""The webcam cell's worker: OpenCV capture (a device index or a video file), MediaPipe Pose, poses in the lab.

`WebcamWorker` runs capture and detection in its own thread (MediaPipe's "full" model takes 30-60 ms a frame on
one core, longer than a game frame) and hands out finished `mocap.markerless.pose.PoseMessage`s through ``read()``,
which never blocks. One person per camera: the legacy MediaPipe pose solution follows one person. A frame where
nobody is found gives a message with no people (the node clears this cell).

Where the person is in the lab
------------------------------
MediaPipe's world landmarks are metres with the origin at the middle of the hips and the camera's axes (x right,
y down, z away); they say how the body is shaped and turned, not where it is. The worker anchors them (``anchor``):

- ``pnp`` (the default): the hips' position in the camera frame is the translation that best projects the world
  landmarks onto the image landmarks through the camera's K (a linear least-squares fit, weighted by visibility:
  the distance comes from the person's apparent size against MediaPipe's metric body). Works sitting or standing,
  feet in view or not; a person much taller or shorter than MediaPipe's average body is placed proportionally too
  far or too near (about 10 % for 10 % of height) -- a bias in distance, not in the angles the games use;
- ``floor``: the hips lie on the ray through their pixel, at the distance that puts the lowest visible heel or toe
  on the lab's floor (z = 0). Free of the body-size bias, but only for a standing person whose feet are seen, and
  only as good as the camera's height and pitch; when the feet are not seen it falls back to ``pnp``.

The camera frame then goes into the lab by the camera's extrinsics: ``position_m``, ``yaw_deg``, ``pitch_deg`` of
the cell (the sensor convention of `input_plugins.devices.markerless.cells.lab_from_sensor`: x along the view, y
left, z up; yaw 180 faces a patient who faces +x), or, with ``pose_from_camera_file``, the camera file's R, t (lab
mm -> camera, as `input_plugins.devices.markerless.charuco_extrinsics` writes it). K and the lens distortion come
from ``camera`` (a camera file, ``python -m input_plugins.aruco calibrate``); without one, a pinhole with
``fov_h_deg`` across the image.

Options (the webcam cell's rig entry)::

    - cell: webcam_front
      type: webcam
      device: "0"                  # an OpenCV device index, a /dev/video path or a video file
      position_m: [2.2, 0.0, 1.2]  # the camera in the lab
      yaw_deg: 180.0               # looking back at the patient, who faces +x
      pitch_deg: -8.0
      camera: webcam.yaml          # K, dist (optional)

>>> worker_options()["anchor"], worker_options()["fov_h_deg"]
('pnp', 60.0)
>>> K = pinhole_K(640, 480, 60.0)
>>> round(float(K[0, 0]), 1)
554.3
>>> cam_to_lab = camera_to_lab_from_pose([2.0, 0.0, 1.0], 180.0, 0.0)   # OpenCV camera axes -> lab
>>> (cam_to_lab @ [0.0, 0.0, 2.0, 1.0]).round(6).tolist()              # 2 m ahead: the lab's origin, 1 m up
[0.0, 0.0, 1.0, 1.0]
"""
from __future__ import annotations

import glob
import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocap.markerless.joints import INDEX
from mocap.markerless.pose import PersonPose, PoseMessage

log = logging.getLogger(__name__)

MAX_QUEUED = 8                 # finished poses waiting for read(); a live camera drops the oldest beyond this
MIN_DEPTH_M = 0.3              # an anchor nearer the camera than this is a failed fit (the frame says nobody)
MAX_DEPTH_M = 12.0
FLOOR_JOINTS = ("heel_l", "heel_r", "foot_l", "foot_r")
_SENSOR_FROM_OPENCV = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])   # forward=z, left=-x, up=-y

OPTIONS: dict[str, Any] = {
    "cell": "webcam",
    "device": "0",                    # OpenCV device index, device path or video file
    "width": 640, "height": 480,      # asked of a device (a video keeps its own size)
    "model_complexity": 1,
    "mirror": False,                  # the device delivers mirror images (a "selfie" feed): flipped back first
    "position_m": [0.0, 0.0, 1.3], "yaw_deg": 0.0, "pitch_deg": 0.0,
    "camera": "",                     # camera file (K, dist); empty: a pinhole of fov_h_deg
    "fov_h_deg": 60.0,
    "pose_from_camera_file": False,   # place the camera by the camera file's R, t instead of position/yaw/pitch
    "anchor": "pnp",                  # pnp | floor (see the module docstring)
    "rate_hz": 0.0,                   # a video file's frame rate; 0: the file's own (30 when it does not say)
    "realtime": True,                 # a video file is played at its frame rate (False: as fast as detection goes)
    "loop": False,                    # a video file starts again at its end
    "min_detection_confidence": 0.5,
    "min_tracking_confidence": 0.5,
}


def worker_options() -> dict[str, Any]:
    """The options and their defaults."""
    return {k: (list(v) if isinstance(v, list) else v) for k, v in OPTIONS.items()}


def video_devices() -> list[str]:
    """This machine's video devices (Linux: /dev/video*; elsewhere [], probe by index)."""
    return sorted(glob.glob("/dev/video*")) if sys.platform.startswith("linux") else []


def probe() -> str:
    """Whether the webcam cell can work here, honestly: what is missing and how to get it."""
    try:
        import cv2  # noqa: F401
    except ImportError as error:
        return f"unavailable: OpenCV is not installed ({error}); fix: pip install opencv-python-headless"
    from mocap.markerless.mediapipe_pose import mediapipe_missing
    missing = mediapipe_missing()
    if missing is not None:
        return f"unavailable: {missing}"
    devices = video_devices()
    if devices:
        return f"usable: mediapipe; camera: {len(devices)} video devices ({', '.join(devices)}); video files"
    return "usable for video files; camera: device not found (no /dev/video*)"


def pinhole_K(width: int, height: int, fov_h_deg: float) -> np.ndarray:
    """An ideal camera's K: ``fov_h_deg`` across ``width`` px, square pixels, the centre in the middle."""
    focal = (width / 2.0) / math.tan(math.radians(fov_h_deg) / 2.0)
    return np.array([[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def camera_to_lab_from_pose(position_m: Sequence[float], yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """4×4: OpenCV camera axes (x right, y down, z along the view; m) -> lab m, for a camera placed as a cell."""
    from input_plugins.devices.markerless.geometry import lab_from_sensor
    lab_from = lab_from_sensor(list(position_m), float(yaw_deg), float(pitch_deg))
    out = np.eye(4)
    out[:3, :3] = lab_from[:3, :3] @ _SENSOR_FROM_OPENCV
    out[:3, 3] = lab_from[:3, 3]
    return out.round(12) + 0.0


def camera_to_lab_from_file(R: np.ndarray, t_mm: np.ndarray) -> np.ndarray:
    """4×4: OpenCV camera axes (m) -> lab (m) from a camera file's world (lab mm) -> camera R, t."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ np.asarray(t_mm, dtype=float).reshape(3) / 1000.0
    return out


def anchor_pnp(world_m: np.ndarray, normalised: np.ndarray, weights: np.ndarray) -> np.ndarray | None:
    """The hips' position (camera frame, m) that projects ``world_m`` (n, 3; camera axes, hip-centred) onto the
    ideal normalised image points (n, 2), weighted; None when fewer than 4 points or the fit is degenerate.

    >>> body = np.array([[0.0, -0.5, 0.0], [0.2, 0.0, 0.05], [-0.2, 0.0, -0.05], [0.1, 0.4, 0.0], [-0.1, 0.4, 0.1]])
    >>> truth = np.array([0.3, -0.1, 3.0])
    >>> seen = (body + truth)[:, :2] / (body + truth)[:, 2:]
    >>> anchor_pnp(body, seen, np.ones(5)).round(6).tolist()
    [0.3, -0.1, 3.0]
    """
    ok = np.isfinite(world_m).all(axis=1) & np.isfinite(normalised).all(axis=1) & (weights > 0)
    if ok.sum() < 4:
        return None
    P, uv, w = world_m[ok], normalised[ok], np.sqrt(weights[ok])
    # (P + t)_x - u (P + t)_z = 0 and (P + t)_y - v (P + t)_z = 0: linear in t.
    rows_x = np.column_stack([np.ones(len(P)), np.zeros(len(P)), -uv[:, 0]])
    rows_y = np.column_stack([np.zeros(len(P)), np.ones(len(P)), -uv[:, 1]])
    A = np.vstack([rows_x * w[:, None], rows_y * w[:, None]])
    b = np.concatenate([(uv[:, 0] * P[:, 2] - P[:, 0]) * w, (uv[:, 1] * P[:, 2] - P[:, 1]) * w])
    solution, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    if rank < 3 or not np.isfinite(solution).all():
        return None
    return np.asarray(solution)


def anchor_floor(world_m: np.ndarray, hips_normalised: np.ndarray, feet: Sequence[int], weights: np.ndarray,
                 cam_to_lab: np.ndarray, floor_m: float = 0.0) -> np.ndarray | None:
    """The hips' position (camera frame, m) on the ray through their image point at the distance that puts the
    lowest seen foot joint (``feet`` rows of ``world_m``) on the floor; None when no foot is seen or the ray
    cannot reach it."""
    seen = [k for k in feet if weights[k] > 0.5 and np.isfinite(world_m[k]).all()]
    if not seen or not np.isfinite(hips_normalised).all():
        return None
    ray = np.array([hips_normalised[0], hips_normalised[1], 1.0])
    rotation, origin = cam_to_lab[:3, :3], cam_to_lab[:3, 3]
    # Height of foot k in the lab at depth s along the ray: origin_z + (R (s ray + P_k))_z; the lowest is floor_m.
    ray_up = float((rotation @ ray)[2])
    if abs(ray_up) < 1e-6:
        return None
    lowest = min(float((rotation @ world_m[k])[2]) for k in seen)
    depth = (floor_m - origin[2] - lowest) / ray_up
    return depth * ray if depth > 0 else None


@dataclass
class _Source:
    capture: Any
    description: str
    free_running: bool
    rate_hz: float


class WebcamWorker:
    """Capture + MediaPipe in a thread; ``read()`` returns the poses finished since the last call.

    ``read`` raises ``OSError`` once the device failed (unplugged, stopped delivering) or the video could not be
    read: the cell's process reports it and its parent restarts it with backoff. ``finished`` is True at the end of
    a video played without ``loop``."""

    def __init__(self, options: dict[str, Any] | None = None) -> None:
        self.options = self._check(dict(options or {}))
        from mocap.markerless.mediapipe_pose import MediapipeMissing, PoseDetector
        try:
            self.detector = PoseDetector("video", int(self.options["model_complexity"]),
                                         float(self.options["min_detection_confidence"]),
                                         float(self.options["min_tracking_confidence"]))
        except MediapipeMissing as error:
            raise OSError(f"webcam {self.options['cell']}: {error}") from None
        self.name = str(self.options["cell"])
        try:
            self.camera = self._camera()
            self.source = self._open()
        except BaseException:
            self.detector.close()
            raise
        self.frames = 0            # images captured
        self.detected = 0          # ... where a person was found
        self.dropped = 0           # poses dropped because read() was not called often enough (live camera only)
        self.finished = False
        self.error = ""
        self._queue: queue.Queue[PoseMessage] = queue.Queue(maxsize=MAX_QUEUED)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"webcam-{self.name}", daemon=True)
        self._thread.start()

    # --- configuration -------------------------------------------------------------------------------------------
    def _check(self, given: dict[str, Any]) -> dict[str, Any]:
        unknown = sorted(set(given) - set(OPTIONS))
        if unknown:
            raise ValueError(f"webcam: unknown option {unknown[0]!r}; known: {', '.join(sorted(OPTIONS))}")
        options = {**worker_options(), **given}
        cell = options["cell"]
        if options["anchor"] not in ("pnp", "floor"):
            raise ValueError(f"webcam {cell}: anchor {options['anchor']!r}; fix: give 'pnp' (the person's size) "
                             "or 'floor' (feet on the floor)")
        try:
            position = np.asarray(options["position_m"], dtype=float).reshape(3)
            float(options["yaw_deg"]), float(options["pitch_deg"])
        except (TypeError, ValueError):
            raise ValueError(f"webcam {cell}: position_m {options['position_m']!r}, yaw_deg, pitch_deg; fix: give "
                             "[x, y, z] metres and angles in degrees") from None
        if not np.isfinite(position).all():
            raise ValueError(f"webcam {cell}: position_m {options['position_m']!r} is not finite")
        fov = float(options["fov_h_deg"])
        if not 10.0 <= fov <= 170.0:
            raise ValueError(f"webcam {cell}: fov_h_deg {fov:g}; fix: give the lens's horizontal field of view, "
                             "e.g. 60")
        if float(options["rate_hz"]) < 0:
            raise ValueError(f"webcam {cell}: rate_hz {options['rate_hz']!r}; fix: give frames per second, or 0 "
                             "for the video's own")
        if options["pose_from_camera_file"] and not options["camera"]:
            raise ValueError(f"webcam {cell}: pose_from_camera_file needs `camera:` (the file with R, t); fix: "
                             "give the camera file or place the camera by position_m, yaw_deg, pitch_deg")
        return options

    def _camera(self) -> dict[str, Any]:
        path = str(self.options["camera"])
        if not path:
            return {"K": None, "dist": np.zeros(5), "size": None,
                    "cam_to_lab": camera_to_lab_from_pose(self.options["position_m"], self.options["yaw_deg"],
                                                          self.options["pitch_deg"])}
        from mocap.optical.cameras import CameraFileError, load_cameras
        try:
            camera = load_cameras(path)[0]
        except (CameraFileError, OSError) as error:
            raise ValueError(f"webcam {self.options['cell']}: {error}") from None
        cam_to_lab = camera_to_lab_from_file(camera.R, camera.t) if self.options["pose_from_camera_file"] else \
            camera_to_lab_from_pose(self.options["position_m"], self.options["yaw_deg"], self.options["pitch_deg"])
        return {"K": camera.K, "dist": camera.dist, "size": (camera.width, camera.height), "cam_to_lab": cam_to_lab}

    def _open(self) -> _Source:
        import cv2
        device = str(self.options["device"]).strip()
        cell = self.options["cell"]
        if device.isdigit() or device.startswith("/dev/"):
            capture = cv2.VideoCapture(int(device) if device.isdigit() else device)
            if not capture.isOpened():
                capture.release()
                raise OSError(f"webcam {cell}: camera {device!r} cannot be opened; fix: check `device:` (present "
                              f"here: {', '.join(video_devices()) or 'no video devices'})")
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, int(self.options["width"]))
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, int(self.options["height"]))
            return _Source(capture, f"camera {device!r}", True, 0.0)
        path = Path(device)
        if not path.is_file():
            raise OSError(f"webcam {cell}: device {device!r}: no such camera or video file; fix: give an OpenCV "
                          "device index (0), a /dev/video path or a video file")
        capture = cv2.VideoCapture(str(path))
        if not capture.isOpened():
            capture.release()
            raise OSError(f"webcam {cell}: {path}: not a video OpenCV can read; fix: give an mp4/avi file or a "
                          "camera index")
        rate = float(self.options["rate_hz"]) or float(capture.get(cv2.CAP_PROP_FPS) or 0.0) or 30.0
        return _Source(capture, f"video {path}", False, rate)

    # --- the thread ----------------------------------------------------------------------------------------------
    def _run(self) -> None:
        import cv2
        source = self.source
        start = time.monotonic()
        index = 0
        while not self._stop.is_set():
            try:
                ok, image = source.capture.read()
                if not ok and not source.free_running and self.options["loop"] and index > 0:
                    source.capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    ok, image = source.capture.read()
                if not ok or image is None:
                    if source.free_running:
                        raise OSError(f"webcam {self.name}: {source.description} gave no frame (unplugged?)")
                    if index == 0:
                        raise OSError(f"webcam {self.name}: {source.description} holds no frame OpenCV can decode")
                    self.finished = True
                    return
                if source.free_running:
                    time_s = time.monotonic()
                else:
                    video_s = index / source.rate_hz
                    if self.options["realtime"]:
                        # A file plays at its own rate, so a replay looks (and is timed) like the live camera.
                        delay = start + video_s - time.monotonic()
                        if delay > 0 and self._stop.wait(delay):
                            return
                        time_s = start + video_s
                    else:
                        time_s = video_s
                if self.options["mirror"]:
                    image = cv2.flip(image, 1)
                message = self.pose(np.asarray(image), time_s, index)
                index += 1
                self._put(message, drop_oldest=source.free_running)
            except Exception as exc:         # the device is gone or the file is broken: read() says so
                self.error = str(exc) if isinstance(exc, OSError) else f"{exc.__class__.__name__}: {exc}"
                return

    def _put(self, message: PoseMessage, drop_oldest: bool) -> None:
        while not self._stop.is_set():
            try:
                self._queue.put(message, timeout=0.1)
                return
            except queue.Full:
                if drop_oldest:              # a live camera does not wait: the newest pose matters
                    try:
                        self._queue.get_nowait()
                        self.dropped += 1
                    except queue.Empty:
                        pass
                # a video waits for the reader: nothing of a recording is lost

    def pose(self, image_bgr: np.ndarray, time_s: float, frame: int) -> PoseMessage:
        """One image -> its PoseMessage in the lab (also usable without the thread, e.g. on single images)."""
        self.frames += 1
        detection = self.detector.detect(image_bgr)
        if detection is None:
            return PoseMessage(self.name, float(time_s), int(frame), [])
        height, width = image_bgr.shape[:2]
        K = self.camera["K"]
        if K is None or self.camera["size"] != (width, height):
            if K is not None:
                log.warning("webcam %s: image %dx%d, the camera file says %s: using a %g° pinhole", self.name,
                            width, height, self.camera["size"], self.options["fov_h_deg"])
                self.camera["K"], self.camera["size"] = None, (width, height)
            K = pinhole_K(width, height, float(self.options["fov_h_deg"]))
            dist = np.zeros(5)
        else:
            dist = self.camera["dist"]
        placed = self.place(detection.image_px[:, :2], detection.world_m, detection.visibility, K, dist)
        if placed is None:
            return PoseMessage(self.name, float(time_s), int(frame), [])
        positions, confidence = placed
        self.detected += 1
        return PoseMessage(self.name, float(time_s), int(frame), [PersonPose(0, positions, confidence)])

    def place(self, image_px: np.ndarray, world_m: np.ndarray, visibility: np.ndarray, K: np.ndarray,
              dist: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """MediaPipe's 33 landmarks (px, world m) -> canonical joints in the lab (J, 3) m and confidences (J,);
        None when the anchor cannot be found (too few landmarks, or a fit nearer than 0.3 m or beyond 12 m)."""
        from mocap.markerless.joints import from_mediapipe
        normalised = _normalise(image_px, K, dist)
        world, confidence = from_mediapipe(world_m, visibility)
        seen_image, _ = from_mediapipe(np.column_stack([normalised, np.zeros(len(normalised))]), visibility)
        cam_to_lab = self.camera["cam_to_lab"]
        hips = None
        if self.options["anchor"] == "floor":
            hips = anchor_floor(world, seen_image[INDEX["pelvis"], :2], [INDEX[j] for j in FLOOR_JOINTS],
                                confidence, cam_to_lab)
        if hips is None:
            hips = anchor_pnp(world_m, normalised, visibility)
        if hips is None or not MIN_DEPTH_M <= hips[2] <= MAX_DEPTH_M:
            return None
        camera_points = world + hips
        lab = camera_points @ cam_to_lab[:3, :3].T + cam_to_lab[:3, 3]
        lab[confidence <= 0] = np.nan
        return lab, confidence

    # --- the cell's side -----------------------------------------------------------------------------------------
    def read(self) -> list[PoseMessage]:
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                break
        if not out and self.error:
            raise OSError(self.error)
        return out

    def stats(self) -> dict[str, Any]:
        return {"cell": self.name, "source": self.source.description, "frames": self.frames,
                "detected": self.detected, "dropped": self.dropped, "finished": self.finished, "error": self.error}

    def close(self) -> None:
        self._stop.set()
        thread = self._thread
        if thread.is_alive() and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        try:
            self.source.capture.release()
        except Exception as exc:            # a vanished device may fail to close; it is gone either way
            log.warning("webcam %s: closing %s: %s", self.name, self.source.description, exc)
        self.detector.close()


def _normalise(image_px: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) -> ideal normalised image coordinates (n, 2), the lens distortion removed."""
    if np.any(dist):
        import cv2
        points = np.asarray(image_px, dtype=np.float64).reshape(-1, 1, 2)
        return np.asarray(cv2.undistortPoints(points, K, dist)).reshape(-1, 2)
    return np.column_stack([(image_px[:, 0] - K[0, 2]) / K[0, 0], (image_px[:, 1] - K[1, 2]) / K[1, 1]])

