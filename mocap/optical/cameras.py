"""Calibrated cameras and the camera file: OpenCV conventions, millimetres.

A `Camera` maps world points (mm, z up) into its image: ``x_cam = R @ X + t``, then the pinhole ``K`` and the
lens distortion ``dist`` (OpenCV's k1 k2 p1 p2 k3, or the rational model's eight). Pixel coordinates are OpenCV's:
the centre of the top-left pixel is (0, 0), u to the right, v down.

>>> import numpy as np
>>> cam = Camera("cam1", 640, 480, K=np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]),
...              dist=np.array([-0.1, 0.01, 0, 0, 0]), R=np.eye(3), t=np.array([0.0, 0.0, 2000.0]))
>>> cam.centre_mm
array([    0.,     0., -2000.])
>>> px = cam.project(np.array([[0.0, 0, 0], [400, 300, 0], [0, 0, -3000]]))
>>> px.round(2)
array([[320.  , 240.  ],
       [419.38, 314.53],
       [   nan,    nan]])
>>> cam.undistort_px(px[:2]).round(6)               # back to the ideal pinhole pixels
array([[320., 240.],
       [420., 315.]])
>>> cam.in_view(px).tolist()
[True, True, False]

The camera file round-trips; a bad one is refused with the file, the field and the fix:

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "cams.yaml"
>>> save_cameras(path, [cam], extra={"units": "mm"})
>>> load_cameras(path)[0].name
'cam1'
>>> _ = path.write_text(path.read_text().replace("R:\\n  - [1.0", "R:\\n  - [-1.0"))   # R's first row flipped
>>> load_cameras(path)
Traceback (most recent call last):
...
mocap.optical.cameras.CameraFileError: .../cams.yaml: cameras[0].R: not a rotation (det -1.000000, \
orthogonality error 0); fix: give R as a proper rotation (orthonormal rows, det +1), e.g. from cv2.Rodrigues, \
with at least 7 significant digits
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from durable.atomic import atomic_write_text

ROTATION_TOLERANCE = 1e-6      # |R R^T - I| and |det R - 1|: a YAML round trip keeps 1e-16, hand-typed R 1e-4
CAMERA_KEYS = ("name", "width", "height", "K", "dist", "R", "t")
MAX_IMAGE_PX = 65536          # width or height: larger is a typing error (and no image buffer would hold it)
UNDISTORT_ITERATIONS = 8       # Newton steps: ~1e-12 px for |k1| <= 0.3 over the whole image


class CameraFileError(ValueError):
    """A camera file that cannot be used; the message names the file, the field and the fix."""

    def __init__(self, path: Path | str, field: str, problem: str, fix: str) -> None:
        self.path, self.field, self.problem, self.fix = str(path), field, problem, fix
        super().__init__(f"{path}: {field}: {problem}; fix: {fix}")


@dataclass
class Camera:
    """One calibrated camera (see the module docstring for the conventions)."""
    name: str
    width: int                 # px
    height: int                # px
    K: np.ndarray              # (3, 3) px
    dist: np.ndarray           # (5,) k1 k2 p1 p2 k3, or (8,) with the rational k4 k5 k6
    R: np.ndarray              # (3, 3) world -> camera
    t: np.ndarray              # (3,) mm, world -> camera

    def __post_init__(self) -> None:
        self.width, self.height = int(self.width), int(self.height)
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        dist = np.asarray(self.dist, dtype=float).ravel()
        self.dist = np.concatenate([dist, np.zeros(5 - len(dist))]) if len(dist) < 5 else dist
        self.R = np.asarray(self.R, dtype=float).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=float).reshape(3)

    @property
    def centre_mm(self) -> np.ndarray:
        """The optical centre in world coordinates (mm)."""
        return np.asarray(-self.R.T @ self.t)

    @property
    def size(self) -> tuple[int, int]:
        """(height, width): a numpy image's shape."""
        return self.height, self.width

    def projection(self) -> np.ndarray:
        """The 3×4 pinhole projection ``K [R | t]`` (no distortion: it maps to undistorted pixels)."""
        return np.asarray(self.K @ np.hstack([self.R, self.t[:, None]]))

    def to_camera_mm(self, points_mm: np.ndarray) -> np.ndarray:
        """World points (n, 3) mm in the camera frame (z along the optical axis)."""
        return np.asarray(np.atleast_2d(points_mm) @ self.R.T + self.t)

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Distorted pixel coordinates (n, 2) of world points (n, 3) mm, as ``cv2.projectPoints``; points on or
        behind the camera's plane (and NaN points) give NaN."""
        cam = self.to_camera_mm(points_mm)
        z = cam[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            ahead = z > 1e-9
            safe_z = np.where(ahead, z, 1.0)
            xy = cam[:, :2] / safe_z[:, None]
        out = self._distorted_px(xy[:, 0], xy[:, 1])
        out[~ahead] = np.nan
        return out

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised ideal -> normalised distorted coordinates (OpenCV's model)."""
        d = self.dist
        r2 = x * x + y * y
        radial = 1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))
        if len(d) >= 8:
            radial = radial / (1 + r2 * (d[5] + r2 * (d[6] + r2 * d[7])))
        xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x)
        yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y
        return xd, yd

    def _distorted_px(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        xd, yd = self._distort(x, y)
        k = self.K
        return np.stack([k[0, 0] * xd + k[0, 1] * yd + k[0, 2], k[1, 1] * yd + k[1, 2]], axis=1)

    def normalised(self, px: np.ndarray) -> np.ndarray:
        """Distorted pixels (n, 2) -> ideal normalised image coordinates (x/z, y/z) (n, 2): the distortion
        inverted by Newton's method (to ~1e-12, tighter than ``cv2.undistortPoints``' five fixed-point steps)."""
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        k = self.K
        yd = (px[:, 1] - k[1, 2]) / k[1, 1]
        xd = (px[:, 0] - k[0, 2] - k[0, 1] * yd) / k[0, 0]
        if not self.dist.any():
            return np.stack([xd, yd], axis=1)
        x, y = xd.copy(), yd.copy()
        h = 1e-7
        for _ in range(UNDISTORT_ITERATIONS):
            fx, fy = self._distort(x, y)
            rx, ry = fx - xd, fy - yd
            # A forward-difference Jacobian: the model is smooth, and one code path serves 5 and 8 coefficients.
            ax, ay = self._distort(x + h, y)
            bx, by = self._distort(x, y + h)
            j11, j21, j12, j22 = (ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h
            det = j11 * j22 - j12 * j21
            with np.errstate(invalid="ignore", divide="ignore"):
                x = x - (j22 * rx - j12 * ry) / det
                y = y - (-j21 * rx + j11 * ry) / det
        return np.stack([x, y], axis=1)

    def undistort_px(self, px: np.ndarray) -> np.ndarray:
        """Distorted pixels (n, 2) -> ideal pinhole pixels (n, 2) (``cv2.undistortPoints`` with ``P=K``)."""
        n = self.normalised(px)
        k = self.K
        return np.stack([k[0, 0] * n[:, 0] + k[0, 1] * n[:, 1] + k[0, 2], k[1, 1] * n[:, 1] + k[1, 2]], axis=1)

    def in_view(self, px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Bool mask (n,): the pixel lies inside the image, ``margin_px`` in from its edges (NaN: False)."""
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            return np.asarray((px[:, 0] >= margin_px - 0.5) & (px[:, 0] <= self.width - 0.5 - margin_px)
                              & (px[:, 1] >= margin_px - 0.5) & (px[:, 1] <= self.height - 0.5 - margin_px))

    def to_dict(self) -> dict[str, Any]:
        """The camera file's entry for this camera (plain lists, full precision)."""
        return {"name": self.name, "width": self.width, "height": self.height,
                "K": self.K.tolist(), "dist": self.dist.tolist(), "R": self.R.tolist(), "t": self.t.tolist()}


def look_at(eye_mm: np.ndarray, target_mm: np.ndarray, up: Sequence[float] = (0.0, 0.0, 1.0)
            ) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` of a camera at ``eye_mm`` looking at ``target_mm`` with the image's "up" (−v) towards ``up``.

    >>> R, t = look_at(np.array([0.0, -3000, 1000]), np.array([0.0, 0, 1000]))
    >>> (R @ np.array([0.0, 0, 1000]) + t).round(6).tolist()    # the target on the optical axis, 3 m away
    [0.0, 0.0, 3000.0]
    """
    eye, target = np.asarray(eye_mm, dtype=float), np.asarray(target_mm, dtype=float)
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=float))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("look_at: the viewing direction is parallel to up; choose another up vector")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    return rotation, -rotation @ eye


# --- the camera file -----------------------------------------------------------------------------------------------

def load_cameras(path: Path | str) -> list[Camera]:
    """The cameras of a camera file, validated (`CameraFileError` names the file, the field and the fix)."""
    return load_camera_file(path)[0]


def load_camera_file(path: Path | str) -> tuple[list[Camera], dict[str, Any]]:
    """The cameras and the file's other top-level keys (``units``, ``calibration``, ``extrinsics`` ...), so a
    tool that rewrites the file keeps them (pass them back as ``save_cameras(..., extra=...)``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CameraFileError(path, "(file)", "no such file", "give the path of a camera file (YAML, see "
                              "`python -m mocap.optical simulate` for an example)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CameraFileError(path, "(file)", f"cannot be read ({exc})", "give a readable UTF-8 YAML file") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        raise CameraFileError(path, where, f"not valid YAML ({getattr(exc, 'problem', exc)})",
                              "correct the YAML syntax there") from None
    if not isinstance(doc, dict) or "cameras" not in doc:
        raise CameraFileError(path, "cameras", "missing", "the file needs a top-level list `cameras: [{name, width, "
                              "height, K, dist, R, t}, ...]`")
    units = doc.get("units", "mm")
    if units != "mm":
        raise CameraFileError(path, "units", f"{units!r} is not supported",
                              "give t in millimetres and write `units: mm` (or leave units out)")
    entries = doc["cameras"]
    if not isinstance(entries, list) or not entries:
        raise CameraFileError(path, "cameras", "not a non-empty list", "list one mapping per camera")
    calibration = doc.get("calibration")
    if calibration is not None and not isinstance(calibration, dict):
        raise CameraFileError(path, "calibration", f"a {type(calibration).__name__}, not a mapping",
                              "give the calibration's report as a mapping (key: value), or leave it out")
    cameras = [_camera_from(path, f"cameras[{i}]", entry) for i, entry in enumerate(entries)]
    seen: dict[str, int] = {}
    for i, cam in enumerate(cameras):
        if cam.name in seen:
            raise CameraFileError(path, f"cameras[{i}].name", f"{cam.name!r} repeats cameras[{seen[cam.name]}]",
                                  "give every camera its own name (it is also its frame folder's name)")
        seen[cam.name] = i
    extra = {k: v for k, v in doc.items() if k != "cameras"}
    return cameras, extra


def _camera_from(path: Path, where: str, entry: Any) -> Camera:
    if not isinstance(entry, dict):
        raise CameraFileError(path, where, "not a mapping", f"give {{{', '.join(CAMERA_KEYS)}}}")
    unknown = sorted(set(map(str, entry)) - set(CAMERA_KEYS))     # str: YAML keys may be numbers
    if unknown:
        raise CameraFileError(path, f"{where}.{unknown[0]}", "unknown key",
                              f"a camera has only {', '.join(CAMERA_KEYS)} (a misspelling?)")
    for key in CAMERA_KEYS:
        if key not in entry:
            raise CameraFileError(path, f"{where}.{key}", "missing", _FIX[key])
    name = entry["name"]
    if (isinstance(name, bool) or not isinstance(name, str | int) or not str(name).strip() or "/" in str(name)
            or str(name) in (".", "..")):
        raise CameraFileError(path, f"{where}.name", f"{name!r} is not a usable name", _FIX["name"])
    size = {}
    for key in ("width", "height"):
        value = entry[key]
        if isinstance(value, bool) or not isinstance(value, int) or not 0 < value <= MAX_IMAGE_PX:
            raise CameraFileError(path, f"{where}.{key}", f"{value!r} is not a positive whole number up to "
                                  f"{MAX_IMAGE_PX}", _FIX[key])
        size[key] = value
    K = _matrix(path, f"{where}.K", entry["K"], (3, 3))
    if abs(K[1, 0]) > 1e-9 or abs(K[2, 0]) > 1e-9 or abs(K[2, 1]) > 1e-9 or abs(K[2, 2] - 1) > 1e-9:
        raise CameraFileError(path, f"{where}.K", "not upper triangular with K[2][2] = 1", _FIX["K"])
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CameraFileError(path, f"{where}.K", f"focal lengths must be positive (fx {K[0, 0]:g}, fy {K[1, 1]:g})",
                              _FIX["K"])
    dist = _matrix(path, f"{where}.dist", entry["dist"], None)
    if dist.ndim != 1 or len(dist) not in (4, 5, 8):
        raise CameraFileError(path, f"{where}.dist", f"{dist.size} coefficients", _FIX["dist"])
    R = _matrix(path, f"{where}.R", entry["R"], (3, 3))
    orthogonality = float(np.abs(R @ R.T - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if orthogonality > ROTATION_TOLERANCE or abs(det - 1) > ROTATION_TOLERANCE:
        raise CameraFileError(path, f"{where}.R",
                              f"not a rotation (det {det:.6f}, orthogonality error {orthogonality:.2g})", _FIX["R"])
    t = _matrix(path, f"{where}.t", entry["t"], (3,))
    return Camera(str(name), size["width"], size["height"], K, dist, R, t)


def _matrix(path: Path, where: str, value: Any, shape: tuple[int, ...] | None) -> np.ndarray:
    try:
        if not _numbers_only(value):
            raise TypeError(value)           # "1.5" or true: numpy would take them as numbers
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise CameraFileError(path, where, "not a list of numbers", _FIX[where.rsplit(".", 1)[1]]) from None
    if shape is not None and array.shape != shape:
        raise CameraFileError(path, where, f"shape {array.shape}, expected {shape}", _FIX[where.rsplit(".", 1)[1]])
    if not np.isfinite(array).all():
        raise CameraFileError(path, where, "holds a non-finite number", _FIX[where.rsplit(".", 1)[1]])
    return array


def _numbers_only(value: Any) -> bool:
    """Numbers, or lists of them (however nested): no strings, booleans or mappings."""
    if isinstance(value, list | tuple):
        return all(_numbers_only(v) for v in value)
    return isinstance(value, int | float) and not isinstance(value, bool)


_FIX = {
    "name": "give a non-empty name without '/', not '.' or '..' (it names the camera's frame folder)",
    "width": "give the image width in pixels",
    "height": "give the image height in pixels",
    "K": "give K as 3 rows [[fx, s, cx], [0, fy, cy], [0, 0, 1]] in pixels, fx and fy positive",
    "dist": "give 4, 5 or 8 OpenCV coefficients [k1, k2, p1, p2, k3(, k4, k5, k6)]; [0, 0, 0, 0, 0] for none",
    "R": "give R as a proper rotation (orthonormal rows, det +1), e.g. from cv2.Rodrigues, "
         "with at least 7 significant digits",
    "t": "give t as [x, y, z] in mm, world to camera (x_cam = R X + t)",
}


def save_cameras(path: Path | str, cameras: Sequence[Camera], extra: dict[str, Any] | None = None) -> None:
    """Write a camera file atomically (the old one kept as ``.previous``); ``extra`` top-level keys (``units``,
    ``calibration``, ...) follow the cameras. Numbers keep full precision, so R stays a rotation."""
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise ValueError(f"save_cameras: camera names repeat ({', '.join(names)}); give each camera its own name")
    doc: dict[str, Any] = {"units": "mm"}
    doc.update(_plain(extra or {}))
    doc["cameras"] = [c.to_dict() for c in cameras]
    # The cameras first, where a reader looks; the rest (a calibration report) after.
    ordered = {"cameras": doc.pop("cameras"), **doc}
    atomic_write_text(Path(path), yaml.safe_dump(ordered, sort_keys=False, width=120, default_flow_style=None))


def _plain(value: Any) -> Any:
    """numpy values to plain Python, so yaml.safe_dump takes a report built from arrays."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value
