"""A folder of recorded camera frames: ``DIR/<camera name>/<frame:06d>.png``, 8-bit grey, the same frame number
meaning the same instant in every camera.

>>> import tempfile, pathlib
>>> import numpy as np
>>> root = pathlib.Path(tempfile.mkdtemp())
>>> for index in (0, 1, 2):
...     for name in ("cam1", "cam2"):
...         if (index, name) != (1, "cam2"):          # cam2 dropped frame 1
...             _ = write_frame(root, name, index, np.full((4, 6), 10 * index, dtype=np.uint8))
>>> folder = FrameFolder(root, ["cam1", "cam2"])
>>> folder.indices, folder.frames, folder.skipped
([0, 2], 2, 1)
>>> [image.shape for image in folder.read(2)], int(folder.read(2)[1][0, 0])
([(4, 6), (4, 6)], 20)
>>> FrameFolder(root, ["cam1", "cam3"])
Traceback (most recent call last):
...
mocap.optical.frames.FrameFolderError: .../cam3: camera 'cam3': no such folder (found: cam1, cam2); fix: record \
camera cam3's frames into that folder as <frame:06d>.png, or correct the camera's name in the camera file
"""
from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from mocap.optical.cameras import Camera

FRAME_NAME = re.compile(r"^(\d{6,})\.png$")
PNG_COMPRESSION = 1            # noisy IR frames barely compress: the fastest level, Huffman coding only, is the
PNG_STRATEGY = 2               # smallest (Z_HUFFMAN_ONLY: 0.3 MB a 1280×1024 frame against 0.45 MB filtered)


class FrameFolderError(ValueError):
    """A frames folder that cannot be used; the message names the file or folder, what is wrong and the fix."""

    def __init__(self, path: Path | str, problem: str, fix: str) -> None:
        self.path, self.problem, self.fix = str(path), problem, fix
        super().__init__(f"{path}: {problem}; fix: {fix}")


def frame_path(root: Path | str, camera_name: str, index: int) -> Path:
    """Where frame ``index`` of ``camera_name`` lives."""
    return Path(root) / camera_name / f"{int(index):06d}.png"


class FrameFolder:
    """The frames of ``cameras`` (names, or `Camera` objects whose image size the frames must have) under
    ``path``. ``indices`` are the frame numbers present in every camera's folder; a frame missing from some camera
    is skipped and counted (``skipped``, ``skipped_indices``), not fatal. ``read(index)`` takes a frame number."""

    def __init__(self, path: Path | str, cameras: Sequence[str | Camera]) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise FrameFolderError(self.path, "no such folder", "give the folder that holds one sub-folder per "
                                   "camera (DIR/<camera name>/<frame:06d>.png)")
        if not cameras:
            raise FrameFolderError(self.path, "no cameras given", "give the cameras' names (from the camera file)")
        self.camera_names = [c.name if isinstance(c, Camera) else str(c) for c in cameras]
        self._expected: list[tuple[int, ...] | None] = [
            (c.height, c.width) if isinstance(c, Camera) else None for c in cameras]
        self._from_file = [isinstance(c, Camera) for c in cameras]
        per_camera: list[set[int]] = []
        for name in self.camera_names:
            folder = self.path / name
            if not folder.is_dir():
                found = sorted(p.name for p in self.path.iterdir() if p.is_dir())
                raise FrameFolderError(folder, f"camera {name!r}: no such folder (found: {', '.join(found) or 'none'})",
                                       f"record camera {name}'s frames into that folder as <frame:06d>.png, or "
                                       "correct the camera's name in the camera file")
            try:
                names = os.listdir(folder)
            except OSError as exc:
                raise FrameFolderError(folder, f"camera {name!r}: the folder cannot be listed ({exc.strerror})",
                                       "give this user read and execute permission on the folder") from None
            # Only the names frame_path() gives: 0000001.png would be listed as frame 1 but read as 000001.png.
            numbers = {int(m.group(1)) for m in map(FRAME_NAME.match, names)
                       if m and m.group(0) == f"{int(m.group(1)):06d}.png"}
            if not numbers:
                raise FrameFolderError(folder, f"camera {name!r}: no frames (<frame:06d>.png)",
                                       "record the camera's frames there as 000000.png, 000001.png, ...")
            per_camera.append(numbers)
        common = set.intersection(*per_camera)
        every = set.union(*per_camera)
        self.indices: list[int] = sorted(common)
        self.skipped_indices: list[int] = sorted(every - common)

    @property
    def frames(self) -> int:
        """How many frames every camera has."""
        return len(self.indices)

    @property
    def skipped(self) -> int:
        """How many frame numbers are missing from at least one camera (skipped)."""
        return len(self.skipped_indices)

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self) -> Iterator[tuple[int, list[np.ndarray]]]:
        """(frame number, images in camera order) for every complete frame."""
        for index in self.indices:
            yield index, self.read(index)

    def read(self, index: int) -> list[np.ndarray]:
        """Frame number ``index`` of every camera: (h, w) uint8 images in camera order. Images of a size other
        than the camera's (or than that camera's first frame, when only names were given) are refused."""
        images = []
        for c, name in enumerate(self.camera_names):
            path = frame_path(self.path, name, index)
            try:
                image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            except cv2.error:
                image = None
            if image is None:
                if not path.exists():
                    raise FrameFolderError(path, f"frame {index} of camera {name!r} is missing",
                                           "read only the frames in FrameFolder.indices (present in every camera)")
                raise FrameFolderError(path, "cannot be read as an image", "re-record the frame or delete it")
            image = _grey8(path, image)
            expected = self._expected[c]
            if expected is None:
                self._expected[c] = image.shape
            elif image.shape != expected:
                source = "the camera file" if self._from_file[c] else "its first frame"
                raise FrameFolderError(path, f"size {image.shape[1]}×{image.shape[0]}, expected "
                                       f"{expected[1]}×{expected[0]} (camera {name!r} in {source})",
                                       "record every frame of a camera at the resolution its camera file gives "
                                       "(or recalibrate the camera at the new resolution)")
            images.append(image)
        return images


def _grey8(path: Path, image: np.ndarray) -> np.ndarray:
    if image.dtype != np.uint8:
        raise FrameFolderError(path, f"{image.dtype} pixels", "save the frames as 8-bit grey PNGs")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3, 4)):
        raise FrameFolderError(path, f"an image of shape {image.shape}", "save the frames as 8-bit grey PNGs")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3:
        # An IR camera recorded through a colour pipeline: the channels carry the same light.
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return np.asarray(image)


def encode_png(image: np.ndarray) -> bytes:
    """An (h, w) uint8 image as PNG bytes."""
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"a frame must be an (h, w) uint8 image, got {image.dtype} {image.shape}; fix: convert it "
                         "to 8-bit grey first")
    ok, buffer = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION,
                                                 cv2.IMWRITE_PNG_STRATEGY, PNG_STRATEGY])
    if not ok:
        raise ValueError("PNG encoding failed")
    return bytes(buffer.tobytes())


def write_frame(path_dir: Path | str, camera_name: str, index: int, image: np.ndarray | bytes) -> Path:
    """Write frame ``index`` of ``camera_name`` (an (h, w) uint8 image, or PNG bytes from `encode_png`) into
    the folder layout, atomically: a temporary file beside it renamed over it, so a reader never sees half a
    frame. (Not fsynced: frames are bulk data that a crash makes you re-record, not a patient's record.)"""
    data = image if isinstance(image, bytes) else encode_png(image)
    path = frame_path(path_dir, camera_name, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
