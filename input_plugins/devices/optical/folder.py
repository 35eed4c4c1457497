"""``optical_cameras`` with ``source: folder``: recorded frames played as live cameras.

::

    - type: optical_cameras
      source: folder
      path: session/frames           # DIR/<camera name>/<frame:06d>.png, 8-bit grey (mocap.optical.frames)
      cameras: session/cameras.yaml  # the names (= the folders) and the calibration
      rate_hz: 60
      loop: true

The frames folder is checked when the node opens (`mocap.optical.frames.FrameFolder`: a missing camera folder
or images of the wrong size are errors naming the folder, the size and the fix; a frame missing in one camera is
skipped). Each camera process then reads its own camera's images, one per trigger at ``rate_hz``, and finds their
blobs, so a recorded session runs through the same processes, 2D and reconstruction as live cameras — the
optical counterpart of ``marker_source`` with ``source: file``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.devices.optical import messages
from input_plugins.devices.optical.cameras import OpticalCameras
from input_plugins.devices.optical.process import Shot
from input_plugins.node import NodeError


class FolderGrabber:
    """One camera's images from the frames folder: the one the trigger names."""

    free_running = False

    def __init__(self, camera: Any, spec: dict[str, Any]) -> None:
        from mocap.optical.frames import FrameFolder
        self.camera = camera
        self.folder = FrameFolder(Path(spec["path"]), [camera])

    def grab(self, trigger: dict[str, Any] | None) -> Shot:
        if trigger is None:
            raise ValueError("a folder camera is triggered; it has no frames of its own")
        image = self.folder.read(int(trigger.get("image", trigger["frame"])))[0]
        return Shot(trigger["frame"], trigger["time_s"], image=np.asarray(image))

    def close(self) -> None:
        pass


class FolderCameras(OpticalCameras):
    source_kind = "folder"

    def prepare(self) -> list[dict[str, Any]]:
        from mocap.optical.cameras import CameraFileError, load_camera_file
        from mocap.optical.frames import FrameFolder, FrameFolderError
        c = self.config
        if not c["path"] or not c["cameras"]:
            raise NodeError("optical_cameras: source folder needs `path:` (the frames folder) and `cameras:` (its "
                            "camera file); fix: python -m mocap.optical simulate --out DIR writes both")
        try:
            self.cameras, extra = load_camera_file(c["cameras"])
            folder = FrameFolder(Path(c["path"]), self.cameras)
        except (CameraFileError, FrameFolderError) as error:
            raise NodeError(f"optical_cameras: {error}") from error
        self.calibration = {"source": c["cameras"], **(extra.get("calibration") or {})}
        self.images = [int(i) for i in folder.indices]
        if not self.images:
            raise NodeError(f"optical_cameras: {c['path']}: no frame is present in every camera's folder; fix: "
                            "record into DIR/<camera name>/<frame:06d>.png")
        self.finished = False
        return [{"source": "folder", "index": i, "camera": cam.to_dict(), "path": c["path"]}
                for i, cam in enumerate(self.cameras)]

    def trigger(self, frame: int, time_s: float) -> bytes | None:
        if frame >= len(self.images) and not self.config["loop"]:
            self.finished = True
            return None
        # The folder's frame number rides along; `frame` stays the running trigger count, so a looped folder's
        # frames never look like late copies of the first pass to the reconstruction.
        return messages.encode_frame(frame, time_s, image=self.images[frame % len(self.images)])
