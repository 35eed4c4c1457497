"""``optical_cameras`` with ``source: uvc``: IR-filtered USB cameras (PS3 Eye class) through OpenCV's capture.

::

    - type: optical_cameras
      source: uvc
      cameras: lab/cameras.yaml      # names, image sizes and the calibration (python -m mocap.optical calibrate)
      devices: [0, 1, /dev/video4]   # per camera in the file: an OpenCV index or a device path (default 0, 1, ...)
      exposure: 20                   # as the driver counts it; -1 leaves the camera's own setting
      gain: 0

Each camera runs free in its own process (``cv2.VideoCapture``), finds its blobs and stamps each frame with
CLOCK_MONOTONIC when it was read, so the reconstruction matches the cameras' frames by time (within half a
period): unsynchronised UVC cameras have no common frame index. Exposure and gain are set where the driver allows;
what the driver reports back is logged, since many UVC drivers accept a value and ignore it. An image of another
size than the camera file's is an error that names the camera, both sizes and the fix.
"""
from __future__ import annotations

import glob
import logging
import sys
import time
from typing import Any

import numpy as np

from input_plugins.devices.optical.cameras import OpticalCameras
from input_plugins.devices.optical.process import Shot
from input_plugins.node import NodeError

log = logging.getLogger(__name__)

V4L2_MANUAL_EXPOSURE = 1          # CAP_PROP_AUTO_EXPOSURE on V4L2: 1 manual, 3 aperture priority (auto)


def video_devices() -> list[str]:
    """The video devices this machine has (Linux: /dev/video*); elsewhere [] (probe by index instead)."""
    return sorted(glob.glob("/dev/video*")) if sys.platform.startswith("linux") else []


def device_of(value: Any) -> int | str:
    """An OpenCV index (int, or a string of digits) or a device path."""
    if isinstance(value, int) or (isinstance(value, str) and value.isdigit()):
        return int(value)
    return str(value)


class UvcGrabber:
    """One UVC camera, read as fast as it delivers."""

    free_running = True

    def __init__(self, camera: Any, spec: dict[str, Any]) -> None:
        import cv2
        self.cv2 = cv2
        self.camera = camera
        self.device = device_of(spec.get("device", 0))
        self.capture = cv2.VideoCapture(self.device)
        if not self.capture.isOpened():
            raise OSError(f"camera {camera.name}: device {self.device!r} cannot be opened; fix: check `devices:` "
                          f"(present here: {', '.join(video_devices()) or 'none found'})")
        self.capture.set(cv2.CAP_PROP_FRAME_WIDTH, camera.width)
        self.capture.set(cv2.CAP_PROP_FRAME_HEIGHT, camera.height)
        self.settings = self._settings(float(spec.get("exposure", -1.0)), float(spec.get("gain", -1.0)))
        self.frame = 0

    def _settings(self, exposure: float, gain: float) -> dict[str, Any]:
        """Set what was asked; return what the driver reports back (None: the driver has no such control)."""
        cv2, capture, out = self.cv2, self.capture, {}
        if exposure >= 0:
            capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, V4L2_MANUAL_EXPOSURE)
            capture.set(cv2.CAP_PROP_EXPOSURE, exposure)
        if gain >= 0:
            capture.set(cv2.CAP_PROP_GAIN, gain)
        for name, prop, wanted in (("exposure", cv2.CAP_PROP_EXPOSURE, exposure), ("gain", cv2.CAP_PROP_GAIN, gain)):
            reported = float(capture.get(prop))
            out[name] = reported if reported != -1 else None
            if wanted >= 0 and (out[name] is None or abs(reported - wanted) > 1e-6):
                log.warning("camera %s: %s %g asked, the driver reports %s (it may not allow setting it)",
                            self.camera.name, name, wanted, out[name])
        return out

    def grab(self, trigger: dict[str, Any] | None) -> Shot:
        ok, image = self.capture.read()
        time_s = time.monotonic()
        if not ok or image is None:
            raise OSError(f"camera {self.camera.name}: device {self.device!r} gave no frame (unplugged?)")
        if image.ndim == 3:
            image = self.cv2.cvtColor(image, self.cv2.COLOR_BGR2GRAY)
        if image.dtype != np.uint8:
            image = (np.asarray(image, dtype=np.uint16) // 256).astype(np.uint8) if image.dtype == np.uint16 \
                else np.asarray(image).astype(np.uint8)
        if image.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"camera {self.camera.name}: images are {image.shape[1]}×{image.shape[0]}, the camera "
                             f"file says {self.camera.width}×{self.camera.height}; fix: set the camera's mode to "
                             "that size, or calibrate at the size it delivers")
        self.frame += 1
        return Shot(self.frame, time_s, image=image)

    def close(self) -> None:
        self.capture.release()


class UvcCameras(OpticalCameras):
    source_kind = "uvc"
    match = "time"
    triggered = False

    @classmethod
    def probe(cls) -> str:
        try:
            import cv2
        except ImportError:
            return "library missing: cv2 (pip install opencv-python-headless)"
        devices = video_devices()
        if sys.platform.startswith("linux") and not devices:
            return "device not found (no /dev/video*)"
        capture = cv2.VideoCapture(devices[0] if devices else 0)
        try:
            if not capture.isOpened():
                return f"device not found ({devices[0] if devices else 'index 0'} cannot be opened)"
        finally:
            capture.release()
        return f"usable ({len(devices) or 'some'} video devices)"

    def prepare(self) -> list[dict[str, Any]]:
        from mocap.optical.cameras import CameraFileError, load_camera_file
        if not self.config["cameras"]:
            raise NodeError("optical_cameras: source uvc needs `cameras:` (the camera file: names, sizes, "
                            "calibration); fix: python -m mocap.optical calibrate ... --out cameras.yaml")
        try:
            self.cameras, extra = load_camera_file(self.config["cameras"])
        except CameraFileError as error:
            raise NodeError(f"optical_cameras: {error}") from error
        self.calibration = {"source": self.config["cameras"], **(extra.get("calibration") or {})}
        devices = self.config["devices"] or list(range(len(self.cameras)))
        if len(devices) != len(self.cameras):
            raise NodeError(f"optical_cameras: devices {devices} are {len(devices)}, the camera file "
                            f"{self.config['cameras']} has {len(self.cameras)} cameras; fix: one device per camera, "
                            "in the file's order")
        return [{"source": "uvc", "index": i, "camera": cam.to_dict(), "device": devices[i],
                 "exposure": self.config["exposure"], "gain": self.config["gain"]}
                for i, cam in enumerate(self.cameras)]
