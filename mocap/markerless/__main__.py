"""Command line for recorded markerless data.

    python -m mocap.markerless detect IMAGE [--out OUT.json]
    python -m mocap.markerless fuse CELL.csv [CELL.csv ...] --out FUSED.csv [--method thesis|best] [--rate-hz HZ]
    python -m mocap.markerless align CELL_A.csv CELL_B.csv

`detect` runs MediaPipe Pose on one image (`mocap.markerless.mediapipe_pose.detect_image`) and writes
``{"width", "height", "people": [{"keypoints": {name: [x_px, y_px, confidence]}}]}`` (stdout, or ``--out``).
`fuse` merges cells recorded as long CSV (`mocap.markerless.csv_io`; times need not line up: every cell is
interpolated to one clock at ``--rate-hz``, by default the finest frame rate of the cells) with the filtered fuser
(``best``, default) or the thesis's merge, writes the fused person(s) in the same format (a ``person`` column
when more than one) and prints one JSON summary. `align` prints the rigid transform taking B's frame to A's
from the joints both saw (`mocap.markerless.extrinsics`). Progress goes to stderr; bad files exit with status 2
and a message naming the file, the line and the fix.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mocap.markerless.csv_io import CellCsvError, CellRecording, read_long_csv, write_long_csv
from mocap.markerless.extrinsics import ExtrinsicsError, estimate_extrinsics
from mocap.markerless.joints import JOINTS
from mocap.markerless.pose import PersonPose


class UsageError(ValueError):
    """A problem with the command line or the inputs, reported as one line on stderr (exit status 2)."""


def _detect(args: argparse.Namespace) -> int:
    try:
        from mocap.markerless.mediapipe_pose import detect_image
    except ImportError as error:
        raise UsageError(f"detect needs MediaPipe ({error}); fix: install it as the README says "
                         f"(pip install --no-deps mediapipe==0.10.14 absl-py attrs flatbuffers "
                         f"'protobuf>=4.25.3,<5')") from None
    image = Path(args.image)
    if not image.is_file():
        raise UsageError(f"{image}: no such image; fix: give the path of a JPEG or PNG file")
    try:
        result = detect_image(image)
    except ValueError as error:                  # mediapipe_pose.DetectError: names the file or setting and the fix
        raise UsageError(str(error)) from None
    text = json.dumps(result)
    if args.out:
        Path(args.out).write_text(text + "\n")
        print(json.dumps({"out": args.out, "people": len(result.get("people", []))}))
    else:
        print(text)
    return 0


def _clock(cells: Sequence[CellRecording], rate_hz: float | None) -> np.ndarray:
    spans = [c for c in cells if len(c.times_s)]
    if not spans:
        return np.zeros(0)
    rate = rate_hz or max(1.0 / c.frame_period_s() for c in spans)
    start = min(float(c.times_s[0]) for c in spans)
    end = max(float(c.times_s[-1]) for c in spans)
    return np.asarray(start + np.arange(int(np.floor((end - start) * rate + 1e-6)) + 1) / rate)


def fuse_recordings(cells: Sequence[CellRecording], method: str = "best", rate_hz: float | None = None,
                    progress: bool = False) -> tuple[np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]], float]:
    """(clock (T,), {global id: ((T, J, 3), (T, J))}, median merge ms per frame) of the cells on one clock."""
    from mocap.markerless.fusion import FilteredFuser, ThesisFuser
    clock = _clock(cells, rate_hz)
    rate = 1.0 / float(np.median(np.diff(clock))) if len(clock) > 1 else 30.0
    fuser: FilteredFuser | ThesisFuser = FilteredFuser(rate_hz=rate) if method == "best" else ThesisFuser(rate)
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    spent: list[float] = []
    steps: Any = clock
    if progress:
        from tqdm import tqdm
        steps = tqdm(clock, desc=f"fuse ({method})", unit="frame", file=sys.stderr, leave=False)
    for k, t in enumerate(steps):
        messages = [m for m in (c.message_at(float(t)) for c in cells) if m is not None]
        began = time.perf_counter()
        people: list[PersonPose] = fuser.update(float(t), messages)
        spent.append(time.perf_counter() - began)
        for person in people:
            if person.person_id not in out:
                out[person.person_id] = (np.full((len(clock), len(JOINTS), 3), np.nan),
                                         np.zeros((len(clock), len(JOINTS))))
            out[person.person_id][0][k] = person.positions_m
            out[person.person_id][1][k] = person.confidence
    return clock, out, float(np.median(spent) * 1000) if spent else 0.0


def _fuse(args: argparse.Namespace) -> int:
    cells = [read_long_csv(path) for path in args.cells]
    names = [c.name for c in cells]
    if len(set(names)) < len(names):                      # two files of one name: keep them apart
        for k, c in enumerate(cells):
            c.path = str(Path(c.path).with_name(f"{k}_{Path(c.path).name}"))
    clock, people, merge_ms = fuse_recordings(cells, args.method, args.rate_hz, progress=True)
    ids = sorted(people)
    times = np.concatenate([clock] * len(ids)) if ids else np.zeros(0)
    positions = np.concatenate([people[i][0] for i in ids]) if ids else np.zeros((0, len(JOINTS), 3))
    confidence = np.concatenate([people[i][1] for i in ids]) if ids else np.zeros((0, len(JOINTS)))
    person_col = [i for i in ids for _ in clock] if len(ids) > 1 else None
    order = np.argsort(times, kind="stable")
    rows = write_long_csv(args.out, times[order], positions[order], confidence[order],
                          [person_col[k] for k in order] if person_col is not None else None)
    summary = {
        "method": args.method, "out": args.out, "rows": rows, "frames": int(len(clock)),
        "rate_hz": round(1.0 / float(np.median(np.diff(clock))), 3) if len(clock) > 1 else None,
        "time_s": [round(float(clock[0]), 6), round(float(clock[-1]), 6)] if len(clock) else None,
        "people": len(ids), "merge_ms_per_frame": round(merge_ms, 4),
        "cells": [{"file": c.path, "frames": int(len(c.times_s)), "rows": c.rows, "people": len(c.people),
                   "ignored_joints": c.ignored} for c in cells],
        "joints_fused": {str(i): int((people[i][1] > 0).any(axis=0).sum()) for i in ids},
    }
    print(json.dumps(summary))
    return 0


def _track(cell: CellRecording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cell's person with the most joints seen (align assumes one person walked through both views)."""
    if not cell.people:
        raise UsageError(f"{cell.path}: no joint rows; fix: record a person walking through the view")
    pid = max(cell.people, key=lambda p: float((cell.people[p][1] > 0).sum()))
    return cell.times_s, cell.people[pid][0], cell.people[pid][1]


def _align(args: argparse.Namespace) -> int:
    a, b = read_long_csv(args.cell_a), read_long_csv(args.cell_b)
    try:
        fit = estimate_extrinsics(*_track(a), *_track(b), min_confidence=args.min_confidence)
    except ExtrinsicsError as error:
        raise UsageError(f"{args.cell_a} and {args.cell_b}: {error}") from None
    print(json.dumps(fit.to_json()))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mocap.markerless", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    detect = sub.add_parser("detect", help="MediaPipe Pose keypoints of one image as JSON")
    detect.add_argument("image")
    detect.add_argument("--out")
    fuse = sub.add_parser("fuse", help="merge cells' long CSVs into one")
    fuse.add_argument("cells", nargs="+")
    fuse.add_argument("--out", required=True)
    fuse.add_argument("--method", choices=("thesis", "best"), default="best")
    fuse.add_argument("--rate-hz", type=float, default=None)
    align = sub.add_parser("align", help="the rigid transform from cell B's frame to cell A's")
    align.add_argument("cell_a")
    align.add_argument("cell_b")
    align.add_argument("--min-confidence", type=float, default=0.8)
    args = parser.parse_args(argv)
    try:
        return {"detect": _detect, "fuse": _fuse, "align": _align}[args.command](args)
    except (UsageError, CellCsvError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())



