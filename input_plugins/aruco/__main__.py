"""``python -m input_plugins.aruco``: find markers in an image, calibrate a webcam from ChArUco photographs, render.

    python -m input_plugins.aruco detect IMAGE --camera CAMERA.yaml --marker-mm 50 [--dictionary DICT_4X4_50]
    python -m input_plugins.aruco calibrate FOLDER --board 7x5 --square-mm 30 --marker-mm 22 --out camera.yaml
    python -m input_plugins.aruco render --camera CAMERA.yaml --id 3 --marker-mm 50 --pose 0,0,500,180,0,0 --out m.png
    python -m input_plugins.aruco board --board 7x5 --square-mm 30 --marker-mm 22 --out board.png

``detect`` prints one JSON object, ``{"markers": [{"id", "rotation", "translation_mm", "reprojection_px"}]}``: each
marker's pose in the camera frame (OpenCV axes: x right, y down, z forward; ``x_cam = rotation @ x_marker +
translation_mm``), from the first camera of the camera file. ``calibrate`` shows its progress on stderr and prints a
JSON summary. ``render`` draws marker ``--id`` at ``--pose x,y,z (mm), rx,ry,rz`` (a rotation vector in degrees;
``180,0,0`` faces the camera). Bad arguments or files: exit status 2 and one line on stderr naming the file, the field
and the fix.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.aruco.markers import DEFAULT_DICTIONARY, ArucoError


def _detect(args: argparse.Namespace) -> dict[str, Any]:
    from input_plugins.aruco.detect import detect_markers, load_camera
    camera = load_camera(args.camera)
    poses = detect_markers(Path(args.image), camera, args.marker_mm, args.dictionary)
    return {"markers": [pose.to_json() for pose in poses]}


def _calibrate(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from input_plugins.aruco.charuco import calibrate_folder, make_board, parse_board, write_camera_file
    cols, rows = parse_board(args.board)
    board = make_board(cols, rows, args.square_mm, args.marker_mm, args.dictionary)
    result = calibrate_folder(args.folder, board, args.name,
                              progress=lambda files: tqdm(files, desc="calibrate", file=sys.stderr, leave=False))
    write_camera_file(args.out, result)
    return {**result.report(), "out": str(args.out)}


def _render(args: argparse.Namespace) -> dict[str, Any]:
    import cv2

    from input_plugins.aruco.detect import load_camera
    from input_plugins.aruco.markers import rotation_from_rotvec_deg
    from input_plugins.aruco.render import Look, PlacedMarker, faces_camera, render_markers
    camera = load_camera(args.camera)
    values = _numbers(args.pose, 6, "--pose", "x,y,z,rx,ry,rz (mm, then a rotation vector in degrees)")
    rotation = rotation_from_rotvec_deg(*values[3:])
    if not faces_camera(rotation, np.array(values[:3])):
        raise ArucoError(f"--pose {args.pose}: the marker turns its back to the camera (its +z points away), so "
                         "nothing would be seen; fix: turn it towards the camera, e.g. a rotation of 180,0,0")
    marker = PlacedMarker(args.id, args.marker_mm, rotation, np.array(values[:3]))
    look = Look(noise_sd=args.noise, blur_px=args.blur)
    image = render_markers(camera, [marker], args.dictionary, look, rng=np.random.default_rng(args.seed))
    _write_image(args.out, image, cv2)
    return {"out": str(args.out), "width": camera.width, "height": camera.height}


def _board(args: argparse.Namespace) -> dict[str, Any]:
    import cv2

    from input_plugins.aruco.charuco import BOARD_PX_PER_SQUARE, board_image, make_board, parse_board
    cols, rows = parse_board(args.board)
    board = make_board(cols, rows, args.square_mm, args.marker_mm, args.dictionary)
    image, _ = board_image(board, margin_px=BOARD_PX_PER_SQUARE // 2)
    _write_image(args.out, image, cv2)
    return {"out": str(args.out), "print_width_mm": round(image.shape[1] * args.square_mm / BOARD_PX_PER_SQUARE, 1)}


def _write_image(path: str, image: np.ndarray, cv2: Any) -> None:
    if not cv2.imwrite(str(path), image):
        raise ArucoError(f"{path}: (file): cannot be written; fix: give a writable path ending in .png or .jpg")


def _numbers(text: str, count: int, where: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not all(np.isfinite(values)):
        raise ArucoError(f"{where}: {text!r} is not {count} numbers; fix: give {what}")
    return values


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:          # one line and status 2, as for a bad file
        self.exit(2, f"{self.prog}: {message}; fix: see `{self.prog} --help`\n")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive size in mm")
    return value


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="python -m input_plugins.aruco", description=__doc__.split("\n")[0])
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)
    detect = sub.add_parser("detect", help="markers and their poses in one image (JSON)")
    detect.add_argument("image")
    detect.add_argument("--camera", required=True, help="camera file (YAML); its first camera is used")
    detect.add_argument("--marker-mm", type=_positive, required=True, help="the markers' side (the black square)")
    detect.add_argument("--dictionary", default=DEFAULT_DICTIONARY)
    calibrate = sub.add_parser("calibrate", help="a camera file from photographs of a ChArUco board")
    calibrate.add_argument("folder")
    calibrate.add_argument("--board", required=True, help="COLSxROWS squares, e.g. 7x5")
    calibrate.add_argument("--square-mm", type=_positive, required=True)
    calibrate.add_argument("--marker-mm", type=_positive, required=True)
    calibrate.add_argument("--dictionary", default=DEFAULT_DICTIONARY)
    calibrate.add_argument("--name", default="webcam", help="the camera's name in the file")
    calibrate.add_argument("--out", required=True)
    render = sub.add_parser("render", help="a synthetic image of one marker at a pose")
    render.add_argument("--camera", required=True)
    render.add_argument("--id", type=int, required=True)
    render.add_argument("--marker-mm", type=_positive, required=True)
    render.add_argument("--pose", required=True, help="x,y,z,rx,ry,rz: mm, then a rotation vector in degrees")
    render.add_argument("--dictionary", default=DEFAULT_DICTIONARY)
    render.add_argument("--noise", type=float, default=0.0, help="sensor noise, grey levels SD")
    render.add_argument("--blur", type=float, default=0.0, help="blur, px SD")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--out", required=True)
    board = sub.add_parser("board", help="a ChArUco board's image, to print")
    board.add_argument("--board", required=True)
    board.add_argument("--square-mm", type=_positive, required=True)
    board.add_argument("--marker-mm", type=_positive, required=True)
    board.add_argument("--dictionary", default=DEFAULT_DICTIONARY)
    board.add_argument("--out", required=True)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    commands = {"detect": _detect, "calibrate": _calibrate, "render": _render, "board": _board}
    try:
        result = commands[args.command](args)
    except ArucoError as error:
        print(f"aruco {args.command}: {error}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
