"""Place a sensor in the rig from a person walking through its view and a placed neighbour's (reference 5.4.1).

Both cells record the same calibration walk in their own frames (long CSV, as `python -m mocap.markerless align`
reads); the rigid fit takes B's frame into A's, A's rig entry places A in the lab, so B's pose in the lab follows,
and ``--write`` stores it in B's rig entry (``position_m``, ``yaw_deg``, ``pitch_deg``), keeping the file's
comments and layout, atomically, the previous file kept beside it as ``.previous``::

    python -m input_plugins.devices.markerless.place rigs/wide-area-simulated.yaml kinect_b b.csv kinect_c c.csv
    python -m input_plugins.devices.markerless.place rigs/my-lab.yaml kinect_b b.csv kinect_c c.csv --write

One JSON object on stdout: the fit (rms, inliers), B's pose before and after, and the roll the rig cannot hold
(a sensor is assumed level across its view; a large roll means it is not, or the walk was too short).

>>> import numpy as np
>>> from input_plugins.devices.markerless.geometry import lab_from_sensor
>>> pose_of(lab_from_sensor([3.0, 1.25, 1.3], 180.0, -10.0))
{'position_m': [3.0, 1.25, 1.3], 'yaw_deg': 180.0, 'pitch_deg': -10.0, 'roll_deg': 0.0}
>>> text = "tree:\\n  - cell: k1   # left\\n    type: simulated_depth_sensor\\n    yaw_deg: 0\\n"
>>> print(set_cell_pose(text, "k1", {"position_m": [1.0, 2.0, 1.3], "yaw_deg": 90.0, "pitch_deg": 0.0}), end="")
tree:
  - cell: k1   # left
    type: simulated_depth_sensor
    position_m: [1.0, 2.0, 1.3]
    pitch_deg: 0.0
    yaw_deg: 90.0
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from durable.atomic import atomic_write_text
from input_plugins.devices.markerless.geometry import lab_from_sensor
from mocap.markerless.csv_io import CellCsvError, read_long_csv
from mocap.markerless.extrinsics import ExtrinsicsError, estimate_extrinsics

POSE_KEYS = ("position_m", "yaw_deg", "pitch_deg")


class PlaceError(ValueError):
    """The rig or the recordings cannot place the sensor; the text names the file, the field and the fix."""


def pose_of(lab_from_b: np.ndarray) -> dict[str, Any]:
    """Position, yaw and pitch (degrees, up positive) of a 4×4 sensor-to-lab transform, and the roll left over."""
    rotation = lab_from_b[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, float(rotation[2, 0]))))
    yaw = math.atan2(float(rotation[1, 0]), float(rotation[0, 0]))
    level = lab_from_sensor([0.0, 0.0, 0.0], math.degrees(yaw), math.degrees(pitch))[:3, :3]
    roll_vector = level.T @ rotation                      # what is left: a turn about the sensor's view axis
    roll = math.atan2(float(roll_vector[2, 1]), float(roll_vector[1, 1]))
    return {"position_m": [round(float(v), 4) for v in lab_from_b[:3, 3]],
            "yaw_deg": round(math.degrees(yaw) % 360.0, 2) % 360.0,
            "pitch_deg": round(math.degrees(pitch), 2) + 0.0, "roll_deg": round(math.degrees(roll), 2) + 0.0}


def _cells(node: Any) -> Iterator[dict[str, Any]]:
    """Every ``cell:`` entry anywhere in a rig document."""
    if isinstance(node, dict):
        if "cell" in node:
            yield node
        for value in node.values():
            yield from _cells(value)
    elif isinstance(node, list):
        for value in node:
            yield from _cells(value)


def cell_entry(rig_path: Path, document: Any, name: str) -> dict[str, Any]:
    found = [c for c in _cells(document) if c.get("cell") == name]
    if not found:
        known = sorted(str(c.get("cell")) for c in _cells(document))
        raise PlaceError(f"{rig_path}: no cell named {name!r} in its tree (cells: {', '.join(known) or 'none'}); "
                         f"fix: give the name of a `- cell:` entry")
    return found[0]


def set_cell_pose(text: str, name: str, pose: dict[str, Any]) -> str:
    """The rig text with cell ``name``'s pose keys set (replaced where present, added after its first line where
    not); every other line, comments included, unchanged."""
    lines = text.splitlines(keepends=True)
    start = next((k for k, line in enumerate(lines)
                  if re.match(rf"^(\s*)-\s+cell:\s*['\"]?{re.escape(name)}['\"]?\s*(#.*)?$", line)), None)
    if start is None:
        raise PlaceError(f"cell {name!r}: no `- cell: {name}` line to write its pose under; fix: write the cell's "
                         f"entry in block style (one key per line)")
    dash = len(lines[start]) - len(lines[start].lstrip())
    indent = " " * (dash + 2)
    end = start + 1
    while end < len(lines) and (not lines[end].strip() or len(lines[end]) - len(lines[end].lstrip()) > dash):
        end += 1
    values = {"position_m": "[" + ", ".join(repr(float(v)) for v in pose["position_m"]) + "]",
              "yaw_deg": repr(float(pose["yaw_deg"])), "pitch_deg": repr(float(pose["pitch_deg"]))}
    missing = dict(values)
    for k in range(start + 1, end):
        match = re.match(rf"^{indent}({'|'.join(POSE_KEYS)}):\s*([^#\n]*?)(\s*#.*)?$", lines[k].rstrip("\n"))
        if match and match.group(1) in missing:
            key = match.group(1)
            lines[k] = f"{indent}{key}: {missing.pop(key)}{match.group(3) or ''}\n"
    after = start + 1
    while after < end and lines[after].startswith(indent) and re.match(rf"^{indent}type:", lines[after]):
        after += 1
    lines[after:after] = [f"{indent}{key}: {value}\n" for key, value in missing.items()]
    return "".join(lines)


def place(rig_path: Path, cell_a: str, csv_a: Path, cell_b: str, csv_b: Path, write: bool = False,
          min_confidence: float = 0.8) -> dict[str, Any]:
    try:
        text = rig_path.read_text(encoding="utf-8")
        document = yaml.safe_load(text)
    except (OSError, yaml.YAMLError) as error:
        raise PlaceError(f"{rig_path}: cannot read the rig ({error}); fix: give a rig file (rigs/*.yaml)") from None
    entry_a, entry_b = cell_entry(rig_path, document, cell_a), cell_entry(rig_path, document, cell_b)
    try:
        lab_from_a = lab_from_sensor(entry_a["position_m"], float(entry_a.get("yaw_deg", 0.0)),
                                     float(entry_a.get("pitch_deg", 0.0)))
    except (KeyError, TypeError, ValueError):
        raise PlaceError(f"{rig_path}: cell {cell_a!r} needs position_m [x, y, z] (m) and yaw_deg, pitch_deg to "
                         f"place its neighbour; fix: place it first (a ChArUco board, or by tape measure)") from None
    a, b = read_long_csv(csv_a), read_long_csv(csv_b)
    tracks = []
    for cell in (a, b):
        if not cell.people:
            raise PlaceError(f"{cell.path}: no joint rows; fix: record the calibration walk in this cell")
        person = max(cell.people, key=lambda p: float((cell.people[p][1] > 0).sum()))
        tracks.append((cell.times_s, cell.people[person][0], cell.people[person][1]))
    try:
        fit = estimate_extrinsics(*tracks[0], *tracks[1], min_confidence=min_confidence)
    except ExtrinsicsError as error:
        raise PlaceError(f"{csv_a} and {csv_b}: {error}") from None
    a_from_b = np.eye(4)
    a_from_b[:3, :3], a_from_b[:3, 3] = fit.rotation, fit.translation_m
    pose = pose_of(lab_from_a @ a_from_b)
    before = {key: entry_b.get(key) for key in POSE_KEYS}
    out: dict[str, Any] = {"rig": str(rig_path), "placed_from": cell_a, "cell": cell_b, "fit": fit.to_json(),
                           "before": before, "after": pose, "written": False}
    if write:
        new_text = set_cell_pose(text, cell_b, pose)
        check = cell_entry(rig_path, yaml.safe_load(new_text), cell_b)
        if any(not np.allclose(np.asarray(check[key], dtype=float), np.asarray(pose[key], dtype=float))
               for key in POSE_KEYS):
            raise PlaceError(f"{rig_path}: cell {cell_b!r}'s entry could not be rewritten in place (flow style?); "
                             f"the file is unchanged; fix: write these values by hand: {pose}")
        atomic_write_text(rig_path, new_text)
        out["written"] = True
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m input_plugins.devices.markerless.place",
                                     description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("rig", type=Path)
    parser.add_argument("cell_a", help="the placed cell (its rig entry has position_m, yaw_deg, pitch_deg)")
    parser.add_argument("csv_a", type=Path)
    parser.add_argument("cell_b", help="the cell to place")
    parser.add_argument("csv_b", type=Path)
    parser.add_argument("--write", action="store_true", help="store B's pose in the rig file")
    parser.add_argument("--min-confidence", type=float, default=0.8)
    args = parser.parse_args(argv)
    try:
        print(json.dumps(place(args.rig, args.cell_a, args.csv_a, args.cell_b, args.csv_b, args.write,
                               args.min_confidence)))
    except (PlaceError, CellCsvError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
