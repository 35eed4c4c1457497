"""Command line of the optical front end: camera frames to 3D points, wand calibration, a simulated session.

    python -m mocap.optical simulate --cameras N --out DIR [--seconds S --rate HZ --seed K --width W --height H
                                     --markers M --motion gym|walk|... --lframe-frames N]
    python -m mocap.optical calibrate WAND_DIR --wand-mm L [--intrinsics CAMERAS.yaml | --fov-deg DEG]
                                      --out CAMERAS.yaml [--floor LFRAME_DIR --solve-intrinsics --background DIR]
    python -m mocap.optical reconstruct CAMERAS.yaml FRAMES_DIR --rate HZ --out POINTS.c3d [--background DIR
                                        --no-tracking]
    python -m mocap.optical check CAMERAS.yaml FRAMES_DIR [--background DIR --max-frames N]

Try every step without hardware::

    python -m mocap.optical simulate --cameras 4 --out /tmp/lab
    python -m mocap.optical calibrate /tmp/lab/wand --wand-mm 500 --intrinsics /tmp/lab/intrinsics.yaml \\
        --out /tmp/lab/calibrated.yaml --floor /tmp/lab/lframe --background /tmp/lab/background
    python -m mocap.optical reconstruct /tmp/lab/calibrated.yaml /tmp/lab/frames --rate 60 \\
        --out /tmp/lab/points.c3d --background /tmp/lab/background
    python -m mocap.optical check /tmp/lab/calibrated.yaml /tmp/lab/frames --background /tmp/lab/background

Each prints one JSON object on stdout; progress goes to stderr (tqdm). Bad input (a camera file with a
non-rotation R, a camera missing from the frames folder, frames of another size, wand frames that do not
calibrate) exits with status 2 and one line on stderr naming the file, the field and the fix, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any


def _simulate(args: argparse.Namespace) -> dict[str, Any]:
    from mocap.optical.simulate import write_simulation
    from mocap.optical.wand import wand_spacing
    return write_simulation(args.out, cameras=args.cameras, seconds=args.seconds, rate_hz=args.rate, seed=args.seed,
                            width=args.width, height=args.height, motion=args.motion, markers=args.markers,
                            l_frame_shots=args.lframe_frames, progress=True,
                            wand_mm=wand_spacing(args.wand_mm, "--wand-mm"))


def _calibrate(args: argparse.Namespace) -> dict[str, Any]:
    from mocap.optical.wand import calibrate_folder
    return calibrate_folder(args.wand_dir, args.wand_mm, args.intrinsics, args.out,
                            solve_intrinsics=args.solve_intrinsics, floor_dir=args.floor,
                            background_dir=args.background, progress=True, fov_deg=args.fov_deg)


def _reconstruct(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from mocap.optical.reconstruct import ReconstructOptions, reconstruct_folder
    bars: list[Any] = []       # made at the first frame, so bad input leaves stderr with its one line

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(tqdm(total=total, desc="reconstruct", unit="frame", file=sys.stderr, leave=False))
        bars[0].update(done - bars[0].n)
    options = ReconstructOptions(max_epipolar_px=args.max_epipolar_px, max_reprojection_px=args.max_reprojection_px,
                                 min_views=args.min_views)
    try:
        return reconstruct_folder(args.cameras, args.frames_dir, args.rate, args.out, options=options,
                                  background_dir=args.background, progress=progress, track=not args.no_tracking)
    finally:
        for bar in bars:
            bar.close()


def _check(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from mocap.optical.check import check_folder
    bars: list[Any] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(tqdm(total=total, desc="check", unit="frame", file=sys.stderr, leave=False))
        bars[0].update(done - bars[0].n)
    try:
        return check_folder(args.cameras, args.frames_dir, background_dir=args.background,
                            max_frames=args.max_frames, progress=progress)
    finally:
        for bar in bars:
            bar.close()


def _positive(kind: Callable[[str], Any]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"{text}: must be positive")
        return value
    return parse


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m mocap.optical", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser(
        "simulate", help="write a simulated session: camera files, frames, wand, truth",
        description="Write a simulated session. Noisy IR images barely compress: about 0.3 MB and 0.05-0.1 s an "
        "image at 1280x1024, so a run is (seconds x rate x 2 + 61) x cameras images: the default 2 s at 60 Hz, "
        "4 cameras, is ~1200 images, ~0.35 GB, about a minute; 5 s ~0.8 GB. Smaller --width/--height or "
        "fewer --seconds make it smaller.")
    sim.add_argument("--cameras", type=_positive(int), default=4, help="how many cameras (default 4)")
    sim.add_argument("--out", required=True, help="the folder to write")
    sim.add_argument("--seconds", type=_positive(float), default=2.0,
                     help="seconds of subject, and as many of wand (default 2; 4 cameras at 60 Hz, 1280x1024: "
                     "~0.17 GB a second on top of ~0.07 GB of L-frame)")
    sim.add_argument("--rate", type=_positive(float), default=60.0, help="frames per second (Hz)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--width", type=_positive(int), default=1280, help="image width (px)")
    sim.add_argument("--height", type=_positive(int), default=1024, help="image height (px)")
    sim.add_argument("--markers", type=_positive(int), default=40)
    sim.add_argument("--wand-mm", default="500",
                     help="the simulated wand: a length (two markers, default 500) or two spacings (three markers, "
                     "e.g. 150,350)")
    sim.add_argument("--motion", default="gym", help="gym, free, walk, reach or head (mocap.simulate)")
    sim.add_argument("--lframe-frames", type=_positive(int), default=60,
                     help="still L-frame frames, each with fresh noise (default 60: the calibration averages them)")
    sim.set_defaults(run=_simulate)

    cal = commands.add_parser("calibrate", help="wand calibration: extrinsics (and intrinsics) from wand frames")
    cal.add_argument("wand_dir", help="wand frames: WAND_DIR/<camera>/<frame:06d>.png")
    cal.add_argument("--wand-mm", required=True,
                     help="a two-marker wand: the distance between its markers (mm), e.g. 500; a three-marker "
                     "wand: its two unequal spacings from one end, e.g. 150,350")
    cal.add_argument("--intrinsics", default=None,
                     help="camera file with each camera's K and dist; without it K and dist are solved from the "
                     "wand (cameras: WAND_DIR's sub-folders), starting from a --fov-deg lens")
    cal.add_argument("--fov-deg", type=_positive(float), default=65.0,
                     help="without --intrinsics: the lenses' nominal horizontal field of view (default 65)")
    cal.add_argument("--out", required=True, help="the calibrated camera file to write")
    cal.add_argument("--floor", default=None, help="L-frame frames (same layout) that put the floor at z = 0")
    cal.add_argument("--solve-intrinsics", action="store_true", help="refine f, cx, cy, k1, k2 as well")
    cal.add_argument("--background", default=None,
                     help="frames of the empty room (same layout): its static reflections are masked")
    cal.set_defaults(run=_calibrate)

    rec = commands.add_parser("reconstruct", help="frames of calibrated cameras -> unlabelled 3D points (C3D)")
    rec.add_argument("cameras", help="the camera file (YAML)")
    rec.add_argument("frames_dir", help="frames: FRAMES_DIR/<camera>/<frame:06d>.png")
    rec.add_argument("--rate", type=_positive(float), required=True, help="frames per second (Hz)")
    rec.add_argument("--out", required=True, help="the C3D to write (channels P001 ...)")
    rec.add_argument("--background", default=None, help="frames of the empty room, to mask static reflections")
    rec.add_argument("--max-epipolar-px", type=_positive(float), default=2.0)
    rec.add_argument("--max-reprojection-px", type=_positive(float), default=1.5)
    rec.add_argument("--min-views", type=int, choices=(2, 3, 4), default=2)
    rec.add_argument("--no-tracking", action="store_true",
                     help="every frame alone (by default each frame is helped by the points of the frames before)")
    rec.set_defaults(run=_reconstruct)

    chk = commands.add_parser(
        "check", help="name a camera bumped since calibration (its reprojection error against the others rose)",
        description="Reconstruct frames of a session (or a wand waved again) with the camera file and judge each "
        "camera against the triangulation of the others: a camera whose error is above 3 x its calibration's "
        "reprojection error (the file's calibration: report) and above 0.5 px is named. Exit status 1 when one is.")
    chk.add_argument("cameras", help="the calibrated camera file (YAML)")
    chk.add_argument("frames_dir", help="frames: FRAMES_DIR/<camera>/<frame:06d>.png")
    chk.add_argument("--background", default=None, help="frames of the empty room, to mask static reflections")
    chk.add_argument("--max-frames", type=_positive(int), default=200,
                     help="the first N frames are read (default 200)")
    chk.set_defaults(run=_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from mocap.optical.cameras import CameraFileError
    from mocap.optical.frames import FrameFolderError
    from mocap.optical.wand import WandCalibrationError

    args = _parser().parse_args(argv)
    try:
        result = args.run(args)
    except (CameraFileError, FrameFolderError, WandCalibrationError) as error:
        print(f"{args.command}: {error}", file=sys.stderr)
        return 2
    except ValueError as error:          # a value the command refused (a rate, a count), said with its fix
        print(f"{args.command}: {error}", file=sys.stderr)
        return 2
    except OSError as error:             # a folder that cannot be written, a disk full
        print(f"{args.command}: {error.filename or ''}: {error.strerror or error}; fix: check the path and that "
              "it can be written", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 1 if args.command == "check" and result.get("bumped") else 0


if __name__ == "__main__":
    sys.exit(main())
