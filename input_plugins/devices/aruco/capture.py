"""Where ``aruco_markers`` gets its images: a camera (OpenCV device), a video file, a folder of images, or the
simulated table scene. Each reader's ``read`` runs in the node's capture thread, never in the graph's poll.

- `DeviceReader`: free running, ``read`` blocks until the camera delivers; a camera that stops delivering raises
  ``OSError`` (the node is then lost and reopened with backoff);
- `VideoReader`, `FolderReader`, `SimulatedReader`: triggered, one image per frame the node asks for (on the
  graph's clock, so a stepped clock steps them); ``read`` returns None for a frame that cannot be decoded (dropped
  and counted by the node).
"""
from __future__ import annotations

import glob
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from input_plugins.aruco.markers import rigid
from input_plugins.aruco.render import Look, PlacedMarker, render_markers
from mocap.optical.cameras import Camera, look_at

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def video_devices() -> list[str]:
    """This machine's video devices (Linux: /dev/video*; elsewhere [], probe by index)."""
    return sorted(glob.glob("/dev/video*")) if sys.platform.startswith("linux") else []


class Reader:
    free_running = False
    description = ""

    def read(self, frame: int, time_s: float) -> np.ndarray | None:
        raise NotImplementedError

    def close(self) -> None:
        """Let the device or file go."""


class DeviceReader(Reader):
    """A webcam through ``cv2.VideoCapture``, asked for the camera file's image size."""

    free_running = True

    def __init__(self, device: int | str, width: int, height: int) -> None:
        import cv2
        self.device = device
        self.capture = cv2.VideoCapture(device)
        if not self.capture.isOpened():
            self.capture.release()
            raise OSError(f"aruco_markers: camera {device!r} cannot be opened; fix: check `capture:` (present here: "
                          f"{', '.join(video_devices()) or 'no video devices'})")
        self.capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self.capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self.description = f"camera {device!r}"

    def read(self, frame: int, time_s: float) -> np.ndarray | None:
        ok, image = self.capture.read()
        if not ok or image is None:
            raise OSError(f"aruco_markers: camera {self.device!r} gave no frame (unplugged?)")
        return np.asarray(image)

    def close(self) -> None:
        self.capture.release()


class VideoReader(Reader):
    """A video file, one frame per trigger, from the start again at its end with ``loop``."""

    def __init__(self, path: Path, loop: bool) -> None:
        import cv2
        self.cv2, self.path, self.loop = cv2, path, loop
        self.capture = cv2.VideoCapture(str(path))
        if not self.capture.isOpened():
            self.capture.release()
            raise OSError(f"aruco_markers: {path}: not a video OpenCV can read; fix: give a video file "
                          "(mp4, avi, ...), a folder of images or a camera index")
        self.finished = False
        self.description = f"video {path}"

    def read(self, frame: int, time_s: float) -> np.ndarray | None:
        if self.finished:
            return None
        ok, image = self.capture.read()
        if not ok and self.loop:
            self.capture.set(self.cv2.CAP_PROP_POS_FRAMES, 0)
            ok, image = self.capture.read()
        if not ok:
            self.finished = True
            return None
        return np.asarray(image)

    def close(self) -> None:
        self.capture.release()


class FolderReader(Reader):
    """The images of a folder in name order; an image that does not decode gives None (dropped and counted)."""

    def __init__(self, folder: Path, loop: bool) -> None:
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not self.files:
            raise OSError(f"aruco_markers: {folder}: no images ({', '.join(IMAGE_SUFFIXES)}); fix: give a folder of "
                          "images, a video file or a camera index")
        self.loop, self.index = loop, 0
        self.finished = False
        self.description = f"folder {folder} ({len(self.files)} images)"

    def read(self, frame: int, time_s: float) -> np.ndarray | None:
        import cv2
        if self.index >= len(self.files):
            if not self.loop:
                self.finished = True
                return None
            self.index = 0
        path = self.files[self.index]
        self.index += 1
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        return None if image is None else np.asarray(image)


def simulated_camera() -> Camera:
    """The simulated webcam: 640×480, f = 600 px (a 56° lens), slight barrel distortion."""
    return Camera("simulated_webcam", 640, 480, K=np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]]),
                  dist=np.array([-0.04, 0.01, 0.0, 0.0, 0.0]), R=np.eye(3), t=np.zeros(3))


@dataclass(frozen=True)
class SimulatedTable:
    """The simulated scene, in the table marker's frame (mm; x right, y away from the camera, z up out of the table):
    the webcam 420 mm back and 400 mm up, looking at a point 60 mm beyond the marker and 60 mm up; a pointer marker
    on a stick circling over the table, facing the camera, its tip below it."""
    table_id: int = 0
    pointer_id: int = 1
    table_mm: float = 80.0
    pointer_mm: float = 50.0
    period_s: float = 8.0

    def camera_from_table(self) -> np.ndarray:
        rotation, translation = look_at(np.array([0.0, -420.0, 400.0]), np.array([0.0, 60.0, 60.0]))
        return rigid(rotation, translation)

    def pointer_in_table(self, time_s: float) -> np.ndarray:
        """The pointer marker's pose in the table frame at ``time_s`` (4×4, pointer mm -> table mm)."""
        phase = 2.0 * math.pi * time_s / self.period_s
        position = np.array([110.0 * math.cos(phase), 80.0 + 50.0 * math.sin(phase),
                             120.0 + 20.0 * math.sin(2 * phase)])
        # Standing up and leaning back towards the camera (z out of the marker, towards it), turning a little.
        rotation = Rotation.from_euler("zx", [12.0 * math.sin(phase), 65.0], degrees=True).as_matrix()
        return rigid(rotation, position)

    def markers(self, time_s: float) -> list[PlacedMarker]:
        camera_from_table = self.camera_from_table()
        pointer = camera_from_table @ self.pointer_in_table(time_s)
        return [PlacedMarker(self.table_id, self.table_mm, camera_from_table[:3, :3], camera_from_table[:3, 3]),
                PlacedMarker(self.pointer_id, self.pointer_mm, pointer[:3, :3], pointer[:3, 3])]


class SimulatedReader(Reader):
    """Renders the simulated table at the frame's time, with sensor noise and a little blur."""

    def __init__(self, camera: Camera, scene: SimulatedTable, dictionary: str, seed: int) -> None:
        self.camera, self.scene, self.dictionary = camera, scene, dictionary
        self.rng = np.random.default_rng(seed)
        self.look = Look(background=150.0, noise_sd=2.0, blur_px=0.4, supersample=2)     # 1: jagged edges, poses off
        self.description = "simulated table"

    def read(self, frame: int, time_s: float) -> np.ndarray | None:
        rng = np.random.default_rng([int(self.rng.integers(1 << 30)), frame])
        return render_markers(self.camera, self.scene.markers(time_s), self.dictionary, self.look, rng=rng)
