"""What detection, rendering and calibration share: the dictionaries, a marker's corners, poses and their signals.

A marker's own frame is OpenCV's (``SOLVEPNP_IPPE_SQUARE``): origin at its centre, x to the right of the printed
marker, y up it, z out of the paper towards whoever looks at it. Its corners, in the order
``ArucoDetector.detectMarkers`` returns them (clockwise from the top-left):

>>> marker_corners_mm(100.0).tolist()
[[-50.0, 50.0, 0.0], [50.0, 50.0, 0.0], [50.0, -50.0, 0.0], [-50.0, -50.0, 0.0]]

Dictionaries are named as OpenCV names them; a wrong name is refused with the names known:

>>> dictionary_of("DICT_4X4_50").markerSize
4
>>> dictionary_of("DICT_4x4_50")                    # doctest: +ELLIPSIS
Traceback (most recent call last):
...
input_plugins.aruco.markers.ArucoError: dictionary: 'DICT_4x4_50' is not an OpenCV ArUco dictionary; fix: give \
one of DICT_4X4_50, DICT_4X4_100, ... (DICT_4X4_50, ..., DICT_ARUCO_MIP_36H12)

A pose as the bus carries it, (x, y, z) m and (heading, pitch, roll) deg, the convention of ``pointer.pose`` and
``target.<name>.pose`` (intrinsic z-x-y Euler angles):

>>> import numpy as np
>>> pose_signal(np.eye(3), np.array([100.0, -20.0, 500.0]))
(0.1, -0.02, 0.5, 0.0, 0.0, 0.0)
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

DEFAULT_DICTIONARY = "DICT_4X4_50"


class ArucoError(ValueError):
    """An image, camera file, board or argument that cannot be used; the message names what and the fix."""


def dictionary_names() -> list[str]:
    """OpenCV's predefined dictionaries, smallest first (``DICT_4X4_50`` ... ``DICT_APRILTAG_36h11``)."""
    names = [n for n in dir(cv2.aruco) if n.startswith("DICT_")]
    # One spelling per dictionary (OpenCV has both DICT_APRILTAG_16h5 and DICT_APRILTAG_16H5), in id order.
    by_id: dict[int, str] = {}
    for name in sorted(names, key=lambda n: (n != n.upper(), n)):
        by_id.setdefault(int(getattr(cv2.aruco, name)), name)
    return [by_id[k] for k in sorted(by_id)]


def dictionary_of(name: str) -> cv2.aruco.Dictionary:
    """The ``cv2.aruco.Dictionary`` called ``name`` (e.g. ``DICT_4X4_50``); `ArucoError` names the known ones."""
    value = getattr(cv2.aruco, name, None) if isinstance(name, str) and name.startswith("DICT_") else None
    if not isinstance(value, int):
        known = dictionary_names()
        raise ArucoError(f"dictionary: {name!r} is not an OpenCV ArUco dictionary; fix: give one of "
                         f"{', '.join(known[:2])}, ... ({', '.join(known)})")
    return cv2.aruco.getPredefinedDictionary(value)


def dictionary_size(dictionary: cv2.aruco.Dictionary) -> int:
    """How many markers a dictionary holds (its largest id + 1)."""
    return int(np.asarray(dictionary.bytesList).shape[0])


def marker_corners_mm(marker_mm: float) -> np.ndarray:
    """(4, 3) corners of a square marker of side ``marker_mm`` in its own frame (module docstring)."""
    h = float(marker_mm) / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class MarkerPose:
    """One marker seen in one image: its pose in the camera frame (OpenCV axes: x right, y down, z forward).

    ``x_cam = rotation @ x_marker + translation_mm`` takes a point of the marker (mm, its frame) into the camera's.
    """
    id: int
    rotation: np.ndarray          # (3, 3) marker -> camera
    translation_mm: np.ndarray    # (3,) the marker's centre in the camera frame, mm
    reprojection_px: float        # RMS distance of its four corners from the pose's projection
    corners_px: np.ndarray        # (4, 2) the refined corners as detected (distorted pixels)

    def to_json(self) -> dict[str, object]:
        """The CLI's entry: ``{"id", "rotation", "translation_mm", "reprojection_px"}`` (plain numbers)."""
        return {"id": int(self.id), "rotation": [[round(float(v), 9) for v in row] for row in self.rotation],
                "translation_mm": [round(float(v), 4) for v in self.translation_mm],
                "reprojection_px": round(float(self.reprojection_px), 4)}

    def matrix(self) -> np.ndarray:
        """The 4×4 rigid transform marker mm -> camera mm."""
        return rigid(self.rotation, self.translation_mm)


def rigid(rotation: np.ndarray, translation_mm: np.ndarray) -> np.ndarray:
    """The 4×4 homogeneous transform of ``x -> rotation @ x + translation_mm``."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = np.asarray(translation_mm, dtype=float).reshape(3)
    return out


def invert(transform: np.ndarray) -> np.ndarray:
    """The inverse of a 4×4 rigid transform (exact: the rotation's transpose)."""
    rotation, translation = transform[:3, :3], transform[:3, 3]
    return rigid(rotation.T, -rotation.T @ translation)


def pose_signal(rotation: np.ndarray, translation_mm: np.ndarray) -> tuple[float, ...]:
    """(x, y, z) m and (heading, pitch, roll) deg: heading about z, pitch about x, roll about y (intrinsic z-x-y,
    as ``target.<name>.pose``), in whatever frame ``rotation`` and ``translation_mm`` are given."""
    heading, pitch, roll = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_euler("ZXY", degrees=True)
    values = (*(np.asarray(translation_mm, dtype=float).reshape(3) / 1000.0), heading, pitch, roll)
    return tuple(round(float(v), 6) + 0.0 for v in values)      # + 0.0: no -0.0 on the bus


def rotation_from_rotvec_deg(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """A rotation from a Rodrigues vector given in degrees (the CLI's ``--pose x,y,z,rx,ry,rz``)."""
    return np.asarray(Rotation.from_rotvec(np.radians([rx_deg, ry_deg, rz_deg])).as_matrix())


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation that takes ``b`` onto ``a`` (deg)."""
    cos = (np.trace(np.asarray(a) @ np.asarray(b).T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
