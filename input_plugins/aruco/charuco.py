"""A camera's intrinsics (K, dist) from images of a ChArUco board, written as a camera file.

A ChArUco board is a chessboard with an ArUco marker in each white square: the markers say which corner is which,
so a view that shows only part of the board still counts. Print one (``board_image``), photograph it from 10-20
directions filling the picture, and run ``python -m input_plugins.aruco calibrate FOLDER --board 7x5 --square-mm 30
--marker-mm 22 --out camera.yaml``. The file is `mocap.optical.cameras`'s, with R = I and t = 0 (a webcam's own
frame) and a ``calibration`` report (RMS reprojection error, views used).

The board's frame is OpenCV's: origin at its top-left chessboard corner, x along the columns, y down the rows, z
into the board. ``--board COLSxROWS`` counts squares (``cv2.aruco.CharucoBoard((cols, rows), ...)``).

>>> board = make_board(5, 7, square_mm=30.0, marker_mm=22.0)
>>> board.getChessboardSize(), len(board.getChessboardCorners())
((5, 7), 24)
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from input_plugins.aruco.detect import as_grey, load_image
from input_plugins.aruco.markers import DEFAULT_DICTIONARY, ArucoError, dictionary_of
from mocap.optical.cameras import Camera, save_cameras

MIN_VIEWS = 5                  # fewer views leave K poorly determined (the focal length trades with distance)
MIN_CORNERS = 6                # a view with fewer chessboard corners adds more noise than constraint
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
BOARD_PX_PER_SQUARE = 100      # board_image's resolution


def make_board(cols: int, rows: int, square_mm: float, marker_mm: float,
               dictionary: str = DEFAULT_DICTIONARY) -> cv2.aruco.CharucoBoard:
    """The board: ``cols`` × ``rows`` squares of ``square_mm``, markers of ``marker_mm`` in the white ones."""
    if cols < 3 or rows < 3:
        raise ArucoError(f"board: {cols}x{rows} squares; fix: give at least 3x3 (e.g. 7x5)")
    if not 0 < marker_mm < square_mm:
        raise ArucoError(f"board: marker {marker_mm:g} mm in a {square_mm:g} mm square; fix: the marker must be "
                         "smaller than the square (typically 0.7 of it)")
    bits = dictionary_of(dictionary)
    markers = (cols * rows) // 2
    if markers > int(np.asarray(bits.bytesList).shape[0]):
        raise ArucoError(f"board: {cols}x{rows} needs {markers} markers, {dictionary} has fewer; fix: give a "
                         "larger dictionary (e.g. DICT_4X4_100) or a smaller board")
    return cv2.aruco.CharucoBoard((int(cols), int(rows)), float(square_mm), float(marker_mm), bits)


def parse_board(text: str) -> tuple[int, int]:
    """``"7x5"`` -> (7, 5) (columns, rows of squares)."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ArucoError(f"--board: {text!r} is not COLSxROWS; fix: give the squares across and down, e.g. 7x5")
    return int(parts[0]), int(parts[1])


def board_image(board: cv2.aruco.CharucoBoard, margin_px: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The board's picture (uint8, `BOARD_PX_PER_SQUARE` px a square, white margin) and the 3×3 map from its pixel
    centres to the board's frame (mm), for printing or for `input_plugins.aruco.render.render_planar`."""
    cols, rows = board.getChessboardSize()
    px = BOARD_PX_PER_SQUARE
    picture = board.generateImage((cols * px, rows * px), marginSize=0, borderBits=1)
    picture = cv2.copyMakeBorder(picture, margin_px, margin_px, margin_px, margin_px, cv2.BORDER_CONSTANT, value=255)
    mm_per_px = board.getSquareLength() / px
    offset = (margin_px - 0.5) * mm_per_px
    return np.asarray(picture), np.array([[mm_per_px, 0.0, -offset], [0.0, mm_per_px, -offset], [0.0, 0.0, 1.0]])


@dataclass
class View:
    """One image's chessboard corners: board points (n, 3) mm and their pixels (n, 2)."""
    name: str
    object_mm: np.ndarray
    image_px: np.ndarray


@dataclass
class Calibration:
    camera: Camera
    rms_px: float
    views: list[str]
    rejected: dict[str, str] = field(default_factory=dict)     # image -> why it was not used
    per_view_rms_px: dict[str, float] = field(default_factory=dict)

    def report(self) -> dict[str, Any]:
        return {"method": "charuco", "rms_px": round(self.rms_px, 4), "views_used": len(self.views),
                "views_rejected": len(self.rejected), "rejected": self.rejected,
                "per_view_rms_px": {k: round(v, 4) for k, v in self.per_view_rms_px.items()},
                "K": self.camera.K.tolist(), "dist": self.camera.dist.tolist(),
                "width": self.camera.width, "height": self.camera.height}


def find_corners(image: np.ndarray, board: cv2.aruco.CharucoBoard, name: str = "image") -> View | str:
    """The board's corners in one image, or why there are too few (a sentence)."""
    detector = cv2.aruco.CharucoDetector(board)
    corners, ids, _, marker_ids = detector.detectBoard(as_grey(image, name))
    markers = 0 if marker_ids is None else len(marker_ids)
    count = 0 if ids is None else len(ids)
    if count < MIN_CORNERS:
        return f"{count} chessboard corners found ({markers} markers), at least {MIN_CORNERS} needed"
    if board.checkCharucoCornersCollinear(ids):
        return f"its {count} corners lie on one line"
    object_mm, image_px = board.matchImagePoints(corners, ids)  # type: ignore[call-overload]  # (n, 1, 2) corners
    return View(name, np.asarray(object_mm, np.float64).reshape(-1, 3), np.asarray(image_px, np.float64).reshape(-1, 2))


def calibrate(views: Sequence[View], size: tuple[int, int], name: str = "webcam",
              rejected: dict[str, str] | None = None) -> Calibration:
    """K and dist (k1 k2 p1 p2 k3) from the views of one camera of ``size`` (width, height)."""
    rejected = dict(rejected or {})
    if len(views) < MIN_VIEWS:
        why = "; ".join(f"{k}: {v}" for k, v in list(rejected.items())[:5])
        raise ArucoError(f"calibrate: {len(views)} usable views of the board, at least {MIN_VIEWS} needed"
                         f"{' (' + why + ')' if why else ''}; fix: take more photographs of the board from different "
                         "directions, the whole board sharp and well lit, or check --board, --square-mm, --marker-mm "
                         "and --dictionary against the printed board")
    width, height = size
    objects = [v.object_mm.astype(np.float32) for v in views]
    images = [v.image_px.astype(np.float32).reshape(-1, 1, 2) for v in views]
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(objects, images, (width, height), None, None,  # type: ignore
                                                    criteria=criteria)
    per_view = {}
    for view, rvec, tvec in zip(views, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(view.object_mm, rvec, tvec, K, dist)
        per_view[view.name] = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - view.image_px) ** 2, axis=1))))
    K = np.asarray(K, dtype=float)
    K[0, 1] = K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    K[2, 2] = 1.0
    camera = Camera(name, width, height, K, np.asarray(dist, dtype=float).ravel()[:5], np.eye(3), np.zeros(3))
    return Calibration(camera, float(rms), [v.name for v in views], rejected, per_view)


def image_files(folder: Path | str) -> list[Path]:
    """The images in ``folder``, by name; `ArucoError` when it is missing or holds none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ArucoError(f"{folder}: (folder): no such folder; fix: give the folder of the board's photographs")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if not files:
        raise ArucoError(f"{folder}: (folder): no images ({', '.join(IMAGE_SUFFIXES)}); fix: put the board's "
                         "photographs there")
    return files


def calibrate_folder(folder: Path | str, board: cv2.aruco.CharucoBoard, name: str = "webcam",
                     progress: Callable[[Iterable[Path]], Iterable[Path]] = lambda files: files) -> Calibration:
    """Every image of ``folder``: its corners, then the calibration. Unreadable images, images of another size
    than the first, and views with too few corners are left out and listed in ``rejected``."""
    views, rejected = [], {}
    size: tuple[int, int] | None = None
    for path in progress(image_files(folder)):
        try:
            image = load_image(path)
        except ArucoError as error:
            rejected[path.name] = str(error).split(": ", 2)[-1]
            continue
        shape = (int(image.shape[1]), int(image.shape[0]))
        if size is None:
            size = shape
        elif shape != size:
            rejected[path.name] = f"{shape[0]}×{shape[1]} px, the first image is {size[0]}×{size[1]}"
            continue
        found = find_corners(image, board, path.name)
        if isinstance(found, str):
            rejected[path.name] = found
        else:
            views.append(found)
    return calibrate(views, size or (0, 0), name, rejected)


def write_camera_file(path: Path | str, calibration: Calibration) -> None:
    """The camera file (atomically, the old one kept as ``.previous``), with the calibration's report."""
    save_cameras(path, [calibration.camera], extra={"calibration": {
        k: v for k, v in calibration.report().items() if k not in ("K", "dist", "width", "height", "per_view_rms_px")}})
