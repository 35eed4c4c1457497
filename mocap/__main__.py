"""Command line of the motion-capture engine.

    python -m mocap simulate --out PREFIX [--seed N --motion gym|free|walk|reach|head --seconds S --markers 36
                                           --marker-set full|upper|arm --noise-mm 1 --occlusion 0.08 --ghosts 2]
    python -m mocap calibrate TRIAL.c3d [MORE.c3d ...] --out SKELETON.yaml [--labelled OUT.c3d] [--up z|y|x]
    python -m mocap track SKELETON.yaml TRIAL.c3d --out LABELLED.c3d [--bvh OUT.bvh] [--csv OUT.csv]
                          [--virtual-set helen_hayes|upper_body]

`simulate` writes PREFIX.c3d (anonymous, shuffled channels) and PREFIX.truth.npz / PREFIX.truth.yaml.
`calibrate` calibrates every trial, keeps the one with the lowest error (formula 4.2), prints one JSON object on
stdout and writes the skeleton only when the calibration is good enough; progress goes to stderr.
`track` plays the trial through the live tracking code frame by frame and prints one JSON object: frames, ms per
frame (median, p99), the fraction of markers labelled, re-initialisations.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def _simulate(args: argparse.Namespace) -> int:
    from mocap.simulate.markers import Artefacts
    from mocap.simulate.trial import save_trial, simulate_trial
    artefacts = Artefacts(noise_sd_mm=args.noise_mm, occlusion_fraction=args.occlusion, ghosts_per_s=args.ghosts,
                          soft_tissue_mm=args.soft_tissue_mm)
    try:
        trial = simulate_trial(args.seed, args.motion, args.seconds, args.rate, args.markers, args.marker_set,
                               artefacts, speed_kmh=args.speed_kmh,
                               still_joints=tuple(j.strip() for j in args.still_joints.split(",") if j.strip()))
    except ValueError as error:
        print(f"simulate: {error}", file=sys.stderr)
        return 2
    c3d, npz, yml = save_trial(trial, Path(args.out))
    print(json.dumps({"c3d": str(c3d), "truth": [str(npz), str(yml)], "frames": int(trial.points_mm.shape[0]),
                      "channels": int(trial.points_mm.shape[1]), "markers": len(trial.layout.names),
                      "height_m": round(trial.body.height_m, 3), "motion": trial.motion.label}))
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from mocap.calibrate.pipeline import CalibrationOptions, calibrate
    from mocap.io import MocapInputError, read_points, write_c3d
    started = time.perf_counter()
    bar = tqdm(total=100, unit="%", file=sys.stderr, leave=False, bar_format="{desc} {percentage:3.0f}%|{bar}|")

    def progress(stage: str, fraction: float) -> None:
        bar.set_description_str(f"{current}: {stage:<24}", refresh=False)
        bar.n = round(100 * fraction)
        bar.refresh()
    options = CalibrationOptions(rigid_mm=args.rigid_mm, up=AXES[args.up], facing=AXES[args.facing],
                                 max_error_mm2=args.max_error_mm2, progress=progress, use_labels=args.use_labels,
                                 allow_unnamed=args.allow_unnamed)
    results, unreadable = [], []
    for path in args.trials:
        current = Path(path).name
        try:
            data = read_points(path)
        except MocapInputError as error:
            unreadable.append(str(error))     # the other trials are still calibrated
            tqdm.write(f"{error}", file=sys.stderr)
            continue
        bar.reset()
        results.append(calibrate(data, options))
    bar.close()
    if not results:
        print(json.dumps({"ok": False, "error": "; ".join(unreadable)}))
        return 2
    usable = [r for r in results if r.ok]
    best = min(usable or results, key=lambda r: r.error_mm2)
    summary = best.summary()
    summary["chosen_trial"] = best.source
    summary["trials"] = [r.summary() for r in results]
    summary["unreadable"] = unreadable
    summary["seconds"] = round(time.perf_counter() - started, 2)
    summary["joints"] = best.joints
    if best.ok and best.skeleton is not None:
        best.skeleton.save(Path(args.out))
        summary["skeleton"] = str(args.out)
        if args.labelled:
            names, points = best.labelled_points()
            write_c3d(args.labelled, names, points, best.rate_hz)
            summary["labelled"] = str(args.labelled)
    print(json.dumps(summary, default=_json_default))
    return 0 if best.ok else 1


def _track(args: argparse.Namespace) -> int:
    from mocap.io import MocapInputError, read_points, write_c3d
    from mocap.poi import add_virtual_marker_set
    from mocap.skeleton import SkeletonFileError, load_skeleton
    from mocap.track.export import Recording, labelled_points, write_bvh, write_csv
    from mocap.track.session import TrackingSession
    try:
        skeleton = load_skeleton(args.skeleton)
        for marker_set in args.virtual_set or []:
            add_virtual_marker_set(skeleton, marker_set)
        data = read_points(args.trial)
        session = TrackingSession(skeleton, data.rate_hz, source=str(args.skeleton))
    except (SkeletonFileError, MocapInputError, ValueError) as error:
        print(json.dumps({"ok": False, "error": str(error)}))
        return 2
    recording = Recording(session.model, skeleton, data.rate_hz)
    from tqdm import tqdm
    frames = tqdm(data.points_mm, desc=Path(args.trial).name, unit="frame", file=sys.stderr, leave=False,
                  mininterval=0.5)
    for k, points in enumerate(frames):     # the file's labels are never used: points are anonymous
        time_s = k / data.rate_hz
        recording.add(time_s, *session.feed(time_s, points))
    names, points = labelled_points(recording)
    write_c3d(args.out, names, points, data.rate_hz)
    summary = {"ok": True, "trial": str(args.trial), "skeleton": str(args.skeleton), **session.summary(),
               "out": str(args.out)}
    if args.bvh:
        write_bvh(args.bvh, recording)
        summary["bvh"] = str(args.bvh)
    if args.csv:
        write_csv(args.csv, recording)
        summary["csv"] = str(args.csv)
    print(json.dumps(summary, default=_json_default))
    return 0


def _json_default(value: object) -> int | float:
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    raise TypeError(type(value))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mocap", description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    sim = commands.add_parser("simulate", help="a random subject with ground truth, as C3D")
    sim.add_argument("--out", required=True, help="prefix of the files to write")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--motion", default="gym", choices=("gym", "free", "walk", "reach", "head"))
    sim.add_argument("--seconds", type=float, default=20.0)
    sim.add_argument("--rate", type=float, default=60.0, help="frames per second")
    sim.add_argument("--markers", type=int, default=36)
    sim.add_argument("--marker-set", default="full", choices=("full", "upper", "arm"))
    sim.add_argument("--noise-mm", type=float, default=1.0)
    sim.add_argument("--soft-tissue-mm", type=float, default=0.0)
    sim.add_argument("--occlusion", type=float, default=0.08, help="fraction of marker-frames hidden")
    sim.add_argument("--ghosts", type=float, default=2.0, help="ghost markers per second")
    sim.add_argument("--speed-kmh", type=float, default=3.0, help="treadmill speed for --motion walk")
    sim.add_argument("--still-joints", default="", help="joints that never move, comma-separated (knee_l,wrist_r)")
    sim.set_defaults(run=_simulate)
    cal = commands.add_parser("calibrate", help="a skeleton from unlabelled gym-motion trials")
    cal.add_argument("trials", nargs="+", help="C3D or TRC files; the best is chosen")
    cal.add_argument("--out", required=True, help="skeleton YAML to write")
    cal.add_argument("--labelled", help="also write the chosen trial with the markers it found, as C3D")
    cal.add_argument("--use-labels", action="store_true",
                     help="take the file's labels as marker identities (and names); otherwise they are ignored")
    cal.add_argument("--up", default="z", choices=tuple(AXES), help="the vertical axis of the recording")
    cal.add_argument("--facing", default="x", choices=tuple(AXES), help="where the subject faces (sides hint)")
    cal.add_argument("--rigid-mm", type=float, default=None, help="SD of distance still rigid (default: 3x noise)")
    cal.add_argument("--max-error-mm2", type=float, default=250.0, help="refuse above this formula 4.2 error")
    cal.add_argument("--allow-unnamed", action="store_true",
                     help="keep a skeleton that matches no template (bones numbered, unusable by the game)")
    cal.set_defaults(run=_calibrate)
    trk = commands.add_parser("track", help="label a trial with a calibrated skeleton, frame by frame")
    trk.add_argument("skeleton", help="skeleton YAML from `calibrate`")
    trk.add_argument("trial", help="C3D or TRC file of unlabelled (or ignored) points")
    trk.add_argument("--out", required=True, help="labelled C3D to write")
    trk.add_argument("--bvh", help="also write the motion as BVH")
    trk.add_argument("--csv", help="also write joint angles and movement parameters as CSV")
    trk.add_argument("--virtual-set", action="append", choices=("helen_hayes", "upper_body"),
                     help="add a virtual marker set's markers under their clinical names (repeatable)")
    trk.set_defaults(run=_track)
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
