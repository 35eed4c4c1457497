"""A camera's pose in the lab from a ChArUco board it sees (5.4.1): millimetres and degrees, for the rig file.

The board (`input_plugins.aruco.charuco.make_board`: its frame is OpenCV's, origin at the top-left chessboard
corner, x along the columns, y down the rows, z into the board) lies at a known place in the lab -- flat on the
floor (`board_on_floor`) or standing upright (`board_upright`) -- and the camera's intrinsics are known (a camera
file from ``python -m input_plugins.aruco calibrate``). Every image's chessboard corners (the markers say which
corner is which, so a partly hidden board still counts) go into one pose fit (``cv2.solvePnP``, then
Levenberg-Marquardt refinement over all images together: the camera and the board stand still while they are
taken). The result `Extrinsics` gives:

- ``R``, ``t_mm``: lab mm -> camera (the camera file's convention, `mocap.optical.cameras`); `write_camera_file`
  stores them so the webcam cell can use them (``pose_from_camera_file: true``);
- ``position_mm`` and ``yaw_deg``, ``pitch_deg``, ``roll_deg``: the camera in the lab in the cells' convention
  (`input_plugins.devices.markerless.cells.lab_from_sensor`: yaw about z, 0 looking along +x; pitch positive up;
  roll right-handed about the view, positive lifting the image's left side) -- the rig entry's ``position_m``,
  ``yaw_deg``, ``pitch_deg`` (a cell has no roll: a camera mounted level has |roll| below a degree or two);
- ``rms_px`` (reprojection error), ``corners`` and ``views`` used, and ``distance_mm`` to the board.

>>> import numpy as np
>>> board = make_board(7, 5, square_mm=100.0, marker_mm=75.0)
>>> floor = board_on_floor([0.0, 0.0, 0.0], yaw_deg=0.0)
>>> (floor @ [100.0, 100.0, 0.0, 1.0]).round(6).tolist()      # one square along x and one down the rows: -y
[100.0, -100.0, 0.0, 1.0]
>>> yaw, pitch, roll = sensor_angles_deg(np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
>>> round(yaw, 6), round(pitch, 6), round(roll, 6)             # an OpenCV camera looking along -x, level
(180.0, 0.0, 0.0)
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from input_plugins.aruco.charuco import find_corners, make_board
from input_plugins.aruco.markers import ArucoError
from mocap.optical.cameras import Camera, save_cameras

MIN_CORNERS = 8                     # fewer corners over all images leave the pose poorly determined
__all__ = ["Extrinsics", "ExtrinsicsError", "board_on_floor", "board_upright", "camera_extrinsics", "make_board",
           "sensor_angles_deg", "write_camera_file"]


class ExtrinsicsError(ValueError):
    """The images do not give a pose; the text says why and what to do."""


@dataclass
class Extrinsics:
    camera: Camera                  # K, dist as given; R, t the fit (lab mm -> camera)
    rms_px: float
    corners: int
    views: list[str]
    rejected: dict[str, str] = field(default_factory=dict)

    @property
    def R(self) -> np.ndarray:
        return self.camera.R

    @property
    def t_mm(self) -> np.ndarray:
        return self.camera.t

    @property
    def position_mm(self) -> np.ndarray:
        return self.camera.centre_mm

    @property
    def angles_deg(self) -> tuple[float, float, float]:
        return sensor_angles_deg(self.camera.R.T)

    def report(self, board_origin_mm: Sequence[float] | None = None) -> dict[str, Any]:
        """Plain numbers: the rig entry's pose (m, deg), R/t (mm), the fit's quality."""
        yaw, pitch, roll = self.angles_deg
        position = self.position_mm
        out: dict[str, Any] = {
            "camera": self.camera.name, "position_mm": [round(float(v), 1) for v in position],
            "position_m": [round(float(v) / 1000.0, 4) for v in position],
            "yaw_deg": round(yaw, 2), "pitch_deg": round(pitch, 2), "roll_deg": round(roll, 2),
            "R": np.round(self.camera.R, 9).tolist(), "t_mm": [round(float(v), 2) for v in self.camera.t],
            "rms_px": round(self.rms_px, 3), "corners": self.corners, "views": self.views, "rejected": self.rejected}
        if board_origin_mm is not None:
            out["distance_mm"] = round(float(np.linalg.norm(position - np.asarray(board_origin_mm, float))), 1)
        return out


def board_on_floor(origin_mm: Sequence[float], yaw_deg: float = 0.0) -> np.ndarray:
    """4×4 board mm -> lab mm for a board lying printed side up, its top-left corner at ``origin_mm``, its columns
    (x) along ``yaw_deg`` about the lab's z (its rows then run to the right of that direction)."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    x, z = np.array([c, s, 0.0]), np.array([0.0, 0.0, -1.0])      # z into the board: into the floor
    return _rigid(np.column_stack([x, np.cross(z, x), z]), origin_mm)


def board_upright(origin_mm: Sequence[float], facing_yaw_deg: float) -> np.ndarray:
    """4×4 board mm -> lab mm for a board standing vertically (rows running down), printed side facing
    ``facing_yaw_deg`` about the lab's z, its top-left corner at ``origin_mm``."""
    c, s = math.cos(math.radians(facing_yaw_deg)), math.sin(math.radians(facing_yaw_deg))
    z = -np.array([c, s, 0.0])                                     # into the board: away from where it faces
    y = np.array([0.0, 0.0, -1.0])
    return _rigid(np.column_stack([np.cross(y, z), y, z]), origin_mm)


def _rigid(rotation: np.ndarray, origin_mm: Sequence[float]) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = np.where(np.abs(rotation) < 1e-15, 0.0, rotation)
    out[:3, 3] = np.asarray(origin_mm, dtype=float).reshape(3)
    return out + 0.0


def sensor_angles_deg(lab_from_camera: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) degrees of an OpenCV camera (x right, y down, z along the view) whose axes in the lab are
    the columns of ``lab_from_camera``, in the cells' convention (sensor x forward, y left, z up)."""
    rotation = np.asarray(lab_from_camera, dtype=float)
    forward, left = rotation[:, 2], -rotation[:, 0]
    yaw = math.degrees(math.atan2(forward[1], forward[0]))
    pitch = math.degrees(math.asin(float(np.clip(forward[2], -1.0, 1.0))))
    # Roll: the image's up against the up a level camera with this view would have (forward × left_level).
    level_left = np.cross([0.0, 0.0, 1.0], forward)
    if np.linalg.norm(level_left) < 1e-9:
        return yaw + 0.0, pitch + 0.0, 0.0                          # looking straight up or down: no roll defined
    level_left /= np.linalg.norm(level_left)
    level_up = np.cross(forward, level_left)
    roll = math.degrees(math.atan2(float(left @ level_up), float(left @ level_left)))
    return round(yaw, 12) + 0.0, round(pitch, 12) + 0.0, round(roll, 12) + 0.0


def camera_extrinsics(images: Sequence[np.ndarray | Path | str], camera: Camera, board: cv2.aruco.CharucoBoard,
                      board_to_lab_mm: np.ndarray, names: Sequence[str] | None = None) -> Extrinsics:
    """The camera's pose from ``images`` of ``board`` (which sits in the lab at ``board_to_lab_mm``, 4×4)."""
    from input_plugins.aruco.detect import load_image
    board_to_lab = np.asarray(board_to_lab_mm, dtype=float)
    if board_to_lab.shape != (4, 4) or not np.allclose(board_to_lab[:3, :3] @ board_to_lab[:3, :3].T, np.eye(3),
                                                        atol=1e-6):
        raise ExtrinsicsError("board_to_lab_mm: not a 4×4 rigid transform; fix: give the board's pose in the lab, "
                              "e.g. board_on_floor([x, y, 0], yaw_deg) or board_upright([x, y, z], facing_yaw_deg)")
    objects, pixels, used, rejected = [], [], [], {}
    for k, item in enumerate(images):
        name = (names[k] if names is not None else
                (Path(item).name if isinstance(item, str | Path) else f"image {k}"))
        try:
            image = load_image(item) if isinstance(item, str | Path) else np.asarray(item)
        except ArucoError as error:
            rejected[name] = str(error)
            continue
        if (image.shape[1], image.shape[0]) != (camera.width, camera.height):
            rejected[name] = (f"{image.shape[1]}×{image.shape[0]} px, the camera file says "
                              f"{camera.width}×{camera.height}")
            continue
        found = find_corners(image, board, name)
        if isinstance(found, str):
            rejected[name] = found
            continue
        objects.append(found.object_mm)
        pixels.append(found.image_px)
        used.append(name)
    count = sum(len(o) for o in objects)
    if count < MIN_CORNERS:
        why = "; ".join(f"{k}: {v}" for k, v in list(rejected.items())[:4])
        raise ExtrinsicsError(f"camera {camera.name}: {count} board corners in {len(used)} images, at least "
                              f"{MIN_CORNERS} needed{' (' + why + ')' if why else ''}; fix: show the camera the "
                              "whole board, flat, sharp and well lit, and check the board's size and dictionary")
    board_points = np.vstack(objects)
    lab_points = board_points @ board_to_lab[:3, :3].T + board_to_lab[:3, 3]
    image_points = np.vstack(pixels)
    # One pose for all images: the points in the lab frame directly give R, t (lab mm -> camera).
    ok, rvec, tvec = cv2.solvePnP(lab_points.astype(np.float64), image_points.astype(np.float64), camera.K,
                                  camera.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ExtrinsicsError(f"camera {camera.name}: the pose fit did not converge; fix: take the images with the "
                              "board larger in the picture and less oblique")
    rvec, tvec = cv2.solvePnPRefineLM(lab_points, image_points, camera.K, camera.dist, rvec, tvec)
    projected, _ = cv2.projectPoints(lab_points, rvec, tvec, camera.K, camera.dist)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image_points) ** 2, axis=1))))
    R = cv2.Rodrigues(rvec)[0]
    fitted = Camera(camera.name, camera.width, camera.height, camera.K, camera.dist, R, np.asarray(tvec).reshape(3))
    return Extrinsics(fitted, rms, count, used, rejected)


def write_camera_file(path: Path | str, extrinsics: Extrinsics, board_origin_mm: Sequence[float] | None = None
                      ) -> None:
    """The camera file with the fitted R, t (atomically, the old one kept as ``.previous``) and the report."""
    report = {k: v for k, v in extrinsics.report(board_origin_mm).items() if k not in ("R", "t_mm", "camera")}
    save_cameras(path, [extrinsics.camera], extra={"extrinsics": {"method": "charuco", **report}})


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m input_plugins.devices.markerless.charuco_extrinsics IMAGE... --camera CAM.yaml --board 7x5
    --square-mm 100 --marker-mm 75 (--floor X,Y,Z,YAW | --upright X,Y,Z,FACING) [--out PLACED.yaml]``: the report
    as JSON on stdout (the rig entry's ``position_m``, ``yaw_deg``, ``pitch_deg`` among it)."""
    import argparse
    import json
    import sys

    from input_plugins.aruco.charuco import parse_board
    from input_plugins.aruco.detect import load_camera
    from input_plugins.aruco.markers import DEFAULT_DICTIONARY

    parser = argparse.ArgumentParser(prog="python -m input_plugins.devices.markerless.charuco_extrinsics",
                                     description="A camera's pose in the lab from images of a ChArUco board.")
    parser.add_argument("images", nargs="+", help="images of the board (camera and board still)")
    parser.add_argument("--camera", required=True, help="the camera file (K, dist): python -m input_plugins.aruco "
                                                        "calibrate ... --out camera.yaml")
    parser.add_argument("--board", default="7x5", help="squares across x down (default 7x5)")
    parser.add_argument("--square-mm", type=float, required=True)
    parser.add_argument("--marker-mm", type=float, required=True)
    parser.add_argument("--dictionary", default=DEFAULT_DICTIONARY)
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--floor", help="X,Y,Z,YAW: the board flat on the floor, its top-left corner at X,Y,Z mm, "
                                       "its columns along YAW degrees")
    where.add_argument("--upright", help="X,Y,Z,FACING: the board standing, its top-left corner at X,Y,Z mm, "
                                         "printed side facing FACING degrees")
    parser.add_argument("--out", help="write the camera file with the fitted R, t here")
    args = parser.parse_args(argv)
    try:
        text = args.floor or args.upright
        values = [float(v) for v in text.split(",")]
        if len(values) != 4:
            raise ValueError(text)
    except ValueError:
        parser.error(f"--floor/--upright {text!r}: give X,Y,Z,ANGLE (mm, mm, mm, degrees)")
    try:
        board = make_board(*parse_board(args.board), args.square_mm, args.marker_mm, args.dictionary)
        camera = load_camera(args.camera)
        placement = board_on_floor(values[:3], values[3]) if args.floor else board_upright(values[:3], values[3])
        extrinsics = camera_extrinsics(args.images, camera, board, placement)
    except (ArucoError, ExtrinsicsError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.out:
        write_camera_file(args.out, extrinsics, values[:3])
    print(json.dumps(extrinsics.report(values[:3])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
