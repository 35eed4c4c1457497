"""ArUco markers in an image, and each marker's 6-DOF pose in the camera frame.

The corners come from OpenCV's ``ArucoDetector`` with sub-pixel corner refinement, on the image as the camera took
it (distorted). The pose: ``solvePnP`` with ``SOLVEPNP_IPPE_SQUARE`` (the planar square's closed form, which
undistorts the corners through the camera's K and dist), then refined by Levenberg-Marquardt on the reprojection
error (``solvePnPRefineLM``). Of IPPE's two mirror solutions the better-fitting one is kept, as OpenCV does; a
marker seen nearly front on can flip between them when the corners are noisy (the refinement starts from both and
keeps the lower error).

>>> import numpy as np
>>> from mocap.optical.cameras import Camera
>>> from input_plugins.aruco.render import Look, PlacedMarker, render_markers
>>> camera = Camera("webcam", 640, 480, K=[[600.0, 0, 319.5], [0, 600, 239.5], [0, 0, 1]], dist=[0, 0, 0, 0, 0],
...                 R=np.eye(3), t=np.zeros(3))
>>> tilted = Rotation.from_euler("x", 150, degrees=True).as_matrix()    # 30 degrees off front on
>>> image = render_markers(camera, [PlacedMarker(7, 100.0, tilted, np.array([20.0, -10.0, 600.0]))])
>>> [pose] = detect_markers(image, camera, marker_mm=100.0)
>>> pose.id, np.round(pose.translation_mm).tolist()
(7, [20.0, -10.0, 600.0])
>>> bool(pose.reprojection_px < 0.2)
True
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from input_plugins.aruco.markers import (
    DEFAULT_DICTIONARY,
    ArucoError,
    MarkerPose,
    dictionary_of,
    marker_corners_mm,
)
from mocap.optical.cameras import Camera, CameraFileError, load_camera_file

__all__ = ["Detector", "MarkerPose", "detect_markers", "load_camera", "load_image", "Rotation"]

MarkerSizes = float | Mapping[int, float]


def load_camera(path: Path | str, index: int = 0) -> Camera:
    """Camera ``index`` of a camera file (`mocap.optical.cameras`); a bad file raises `ArucoError` naming the file,
    the field and the fix."""
    try:
        cameras, _ = load_camera_file(path)
    except CameraFileError as error:
        raise ArucoError(str(error)) from None
    if not 0 <= index < len(cameras):
        raise ArucoError(f"{path}: cameras[{index}]: missing (the file has {len(cameras)}); fix: give an index "
                         f"below {len(cameras)}")
    return cameras[index]


def load_image(path: Path | str) -> np.ndarray:
    """An image file as OpenCV reads it (BGR, or grey as stored); `ArucoError` names the file when it cannot."""
    import cv2
    path = Path(path)
    if not path.is_file():
        raise ArucoError(f"{path}: (file): no such image; fix: give the path of a PNG or JPEG image")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise ArucoError(f"{path}: (file): not an image OpenCV can read (corrupt or not PNG/JPEG/...); "
                         "fix: give a readable image file")
    return np.asarray(image)


def as_grey(image: np.ndarray, where: str = "image") -> np.ndarray:
    """An 8-bit grey image from grey, BGR or BGRA (8 or 16 bit); `ArucoError` for anything else."""
    import cv2
    array = np.asarray(image)
    if array.dtype == np.uint16:
        array = (array // 256).astype(np.uint8)
    if array.dtype != np.uint8:
        raise ArucoError(f"{where}: pixels of type {array.dtype}, not 8- or 16-bit; fix: give an 8-bit image")
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim == 2:
        return array
    if array.ndim == 3 and array.shape[2] in (3, 4):
        return np.asarray(cv2.cvtColor(array, cv2.COLOR_BGR2GRAY if array.shape[2] == 3 else cv2.COLOR_BGRA2GRAY))
    raise ArucoError(f"{where}: shape {array.shape} is not a grey or colour image; fix: give (H, W) or (H, W, 3)")


class Detector:
    """Detection and pose for one camera and dictionary, built once (a live source reuses it every frame).

    ``marker_mm`` is one side length for every marker, or ``{id: mm}``; with a mapping, ids not in it are skipped
    unless it has a ``-1`` entry (the size of every other marker).
    """

    def __init__(self, camera: Camera, marker_mm: MarkerSizes, dictionary: str = DEFAULT_DICTIONARY,
                 refine: bool = True) -> None:
        import cv2
        self.cv2 = cv2
        self.camera = camera
        self.sizes = _sizes(marker_mm)
        self.refine = refine
        self.dictionary_name = dictionary
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        parameters.cornerRefinementWinSize = 5
        parameters.cornerRefinementMaxIterations = 50
        parameters.cornerRefinementMinAccuracy = 0.01
        bits = dictionary_of(dictionary)
        self.bits = int(bits.markerSize)
        self.detector = cv2.aruco.ArucoDetector(bits, parameters)
        self.K = np.asarray(camera.K, dtype=np.float64)
        self.dist = np.asarray(camera.dist, dtype=np.float64)
        self.criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 40, 1e-10)

    def size_of(self, marker_id: int) -> float | None:
        return self.sizes.get(marker_id, self.sizes.get(-1))

    def corners(self, image: np.ndarray) -> tuple[list[np.ndarray], list[int]]:
        """The markers' corners (each (4, 2), distorted pixels) and ids, as found."""
        grey = as_grey(image)
        if grey.shape != (self.camera.height, self.camera.width):
            raise ArucoError(f"image: {grey.shape[1]}×{grey.shape[0]} px, the camera {self.camera.name!r} is "
                             f"{self.camera.width}×{self.camera.height}; fix: use the camera file calibrated at this "
                             "image size (or resize the image)")
        corners, ids, _ = self.detector.detectMarkers(grey)
        if ids is None:
            return [], []
        return [np.asarray(c, dtype=np.float64).reshape(4, 2) for c in corners], [int(i) for i in ids.ravel()]

    def detect(self, image: np.ndarray) -> list[MarkerPose]:
        """Every marker of a known size found in ``image``, by id."""
        found = []
        grey: np.ndarray | None = None
        for corners, marker_id in zip(*self.corners(image), strict=True):
            size = self.size_of(marker_id)
            if size is None:
                continue
            if self.refine:
                grey = as_grey(image) if grey is None else grey
                corners = refine_by_edges(grey, corners, self.camera, self.bits)
            pose = self.pose(marker_id, corners, size)
            if pose is not None:
                found.append(pose)
        return sorted(found, key=lambda p: p.id)

    def pose(self, marker_id: int, corners_px: np.ndarray, marker_mm: float) -> MarkerPose | None:
        """The pose of one square marker from its four corners (None: the solver found none)."""
        cv2 = self.cv2
        obj = marker_corners_mm(marker_mm)
        img = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
        count, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, self.K, self.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        best: tuple[float, np.ndarray, np.ndarray] | None = None
        for rvec, tvec in zip(rvecs[:count], tvecs[:count], strict=True):
            rvec, tvec = np.asarray(rvec, np.float64).reshape(3, 1), np.asarray(tvec, np.float64).reshape(3, 1)
            if self.refine:
                rvec, tvec = cv2.solvePnPRefineLM(obj, img, self.K, self.dist, rvec, tvec, self.criteria)
            error = self._rms(obj, img, rvec, tvec)
            if tvec[2, 0] > 0 and (best is None or error < best[0]):
                best = (error, rvec, tvec)
        if best is None:
            return None
        error, rvec, tvec = best
        rotation, _ = cv2.Rodrigues(rvec)
        return MarkerPose(marker_id, np.asarray(rotation), tvec.ravel().copy(), error, corners_px.copy())

    def _rms(self, obj: np.ndarray, img: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> float:
        projected, _ = self.cv2.projectPoints(obj, rvec, tvec, self.K, self.dist)
        return float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))


def refine_by_edges(grey: np.ndarray, corners_px: np.ndarray, camera: Camera, bits: int) -> np.ndarray:
    """Corners from the marker's four outer edges: sub-pixel edge points along each side (the centroid of the
    intensity gradient across it, re-centred once), undistorted, a straight line fitted to each side, and adjacent
    lines intersected. OpenCV's ``cornerSubPix`` is built for chessboard saddles; on a black square's convex
    corners it pulls 0.2-0.3 px inwards, which is 1 % of the distance for a marker 30 px wide. ``grey`` is the
    8-bit image; a side with too few clean edge points leaves the corners as they were."""
    import cv2
    corners = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    ends = np.roll(corners, -1, axis=0)
    lengths = np.linalg.norm(ends - corners, axis=1)
    cells_px = lengths / (bits + 2)
    if cells_px.min() < 1.5:
        return corners
    halves = np.clip(0.45 * cells_px, 1.2, 8.0)                 # stays inside the one-bit black border
    # Only the marker's neighbourhood, as float: sampling between pixels needs more than 8 bits.
    x0, y0 = np.maximum(np.floor(corners.min(axis=0) - halves.max() - 3), 0).astype(int)
    x1, y1 = np.ceil(corners.max(axis=0) + halves.max() + 4).astype(int)
    patch = np.asarray(grey[y0:y1, x0:x1], dtype=np.float32)
    origin = np.array([x0, y0], dtype=np.float64)
    steps = 0.25
    width = int(np.ceil(halves.max() / steps)) * 2 + 1
    offsets = (np.arange(width) - width // 2) * steps                # the same samples for every side ...
    centre = corners.mean(axis=0)
    rows, normals, inside = [], [], []
    for i in range(4):
        direction = (ends[i] - corners[i]) / lengths[i]
        normal = np.array([direction[1], -direction[0]])
        if np.dot(normal, (corners[i] + ends[i]) / 2 - centre) < 0:
            normal = -normal                                        # outwards: dark inside, light outside
        count = int(np.clip(lengths[i], 8, 96))
        rows.append(corners[i] + np.outer(np.linspace(0.12, 0.88, count), ends[i] - corners[i]))
        normals.append(np.repeat(normal[None], count, axis=0))
        inside.append(np.full(count, halves[i]))
    along, normal_of, half_of = np.vstack(rows), np.vstack(normals), np.concatenate(inside)
    side_of = np.repeat(np.arange(4), [len(r) for r in rows])
    window = np.abs(offsets)[None, :] <= half_of[:, None]            # ... cut to each side's own half-width
    middle = (offsets[:-1] + offsets[1:]) / 2
    shift = np.zeros(len(along))
    good = np.zeros(len(along), dtype=bool)
    for _ in range(2):
        points = along[:, None, :] + (shift[:, None] + offsets[None, :])[:, :, None] * normal_of[:, None, :] - origin
        profile = cv2.remap(patch, points[..., 0].astype(np.float32), points[..., 1].astype(np.float32),
                            cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
        gradient = np.where(window[:, 1:] & window[:, :-1], np.diff(profile, axis=1), 0.0)
        gradient = np.clip(gradient - 0.2 * gradient.max(axis=1, keepdims=True), 0.0, None)
        weight = gradient.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            found = (gradient * middle).sum(axis=1) / weight
        last = np.where(window, np.arange(width)[None, :], -1).max(axis=1)
        first = np.where(window, np.arange(width)[None, :], width).min(axis=1)
        contrast = profile[np.arange(len(along)), last] - profile[np.arange(len(along)), first]
        good = np.isfinite(found) & (contrast > 8.0)
        for i in range(4):
            mine = side_of == i
            good[mine] &= contrast[mine] > 0.5 * np.median(contrast[mine])
        shift = np.where(good, shift + np.nan_to_num(found), shift)
    edge = camera.undistort_px(along + shift[:, None] * normal_of) if np.any(camera.dist) else along + \
        shift[:, None] * normal_of
    lines = []
    for i in range(4):
        mine = good & (side_of == i)
        line = _fit_line(edge[mine]) if mine.sum() >= 5 else None
        if line is None:
            return corners
        lines.append(line)
    refined = np.empty((4, 2))
    for i in range(4):
        point = _intersect(lines[(i - 1) % 4], lines[i])
        if point is None:
            return corners
        refined[i] = point
    distorted = _distort_px(camera, refined) if np.any(camera.dist) else refined
    # A refinement that moved a corner by more than half a bit is not one: keep the detector's corners.
    if not np.all(np.isfinite(distorted)) or np.abs(distorted - corners).max() > 0.5 * cells_px.min():
        return corners
    return distorted


def _fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Total least squares (point, unit direction), with one pass dropping points 3 robust SDs off the line."""
    keep = np.ones(len(points), dtype=bool)
    for _ in range(2):
        if keep.sum() < 5:
            return None
        mean = points[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(points[keep] - mean)
        direction = vt[0]
        residual = np.abs((points - mean) @ np.array([-direction[1], direction[0]]))
        spread = 1.4826 * float(np.median(residual[keep])) + 1e-3
        keep = residual < 3.0 * spread
    return mean, direction


def _intersect(p: tuple[np.ndarray, np.ndarray], q: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    (a, u), (b, v) = p, q
    matrix = np.column_stack([u, -v])
    if abs(np.linalg.det(matrix)) < 1e-9:
        return None
    s, _ = np.linalg.solve(matrix, b - a)
    return np.asarray(a + s * u)


def _distort_px(camera: Camera, ideal_px: np.ndarray) -> np.ndarray:
    """Ideal pinhole pixels back to the camera's distorted pixels (the inverse of ``Camera.undistort_px``)."""
    k = camera.K
    y = (ideal_px[:, 1] - k[1, 2]) / k[1, 1]
    x = (ideal_px[:, 0] - k[0, 2] - k[0, 1] * y) / k[0, 0]
    return np.asarray(camera._distorted_px(x, y))


def detect_markers(image: np.ndarray | Path | str, camera: Camera | Path | str, marker_mm: MarkerSizes,
                   dictionary: str = DEFAULT_DICTIONARY) -> list[MarkerPose]:
    """The markers in ``image`` (an array, grey or BGR, or an image file) seen by ``camera`` (a `Camera`, or a camera
    file whose first camera is used), each with its pose in the camera frame (OpenCV axes), sorted by id.
    A bad image or camera file raises `ArucoError` naming the file and field."""
    if not isinstance(camera, Camera):
        camera = load_camera(camera)
    where = "image"
    if not isinstance(image, np.ndarray):
        where = str(image)
        image = load_image(image)
    try:
        return Detector(camera, marker_mm, dictionary).detect(image)
    except ArucoError as error:
        message = str(error)
        raise ArucoError(f"{where}: {message[len('image: '):]}" if message.startswith("image: ") else message) \
            from None


def _sizes(marker_mm: Any) -> dict[int, float]:
    if isinstance(marker_mm, Mapping):
        sizes = {int(k): float(v) for k, v in marker_mm.items()}
    else:
        sizes = {-1: float(marker_mm)}
    for key, value in sizes.items():
        if not np.isfinite(value) or value <= 0:
            which = "marker_mm" if key == -1 else f"marker_mm[{key}]"
            raise ArucoError(f"{which}: {value:g} is not a positive size; fix: give the printed marker's side "
                             "in mm (the black square, without its white margin)")
    return sizes
