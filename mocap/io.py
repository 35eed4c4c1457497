"""Marker files in and out: C3D through ezc3d, TRC as text. Everything inside the engine is millimetres.

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "two.c3d"
>>> write_c3d(path, ["A", "B"], np.zeros((10, 2, 3)) + 5.0, rate_hz=60.0)
>>> data = read_points(path)
>>> data.points_mm.shape, data.rate_hz, data.labels
((10, 2, 3), 60.0, ['A', 'B'])
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# POINT channels that C3D's own parameters declare to be model outputs (angles in degrees, forces, moments, powers,
# modelled points such as a centre of mass), not markers. Vicon Nexus lists them in POINT:TYPE_GROUPS; older
# files only carry the groups themselves.
NOT_MARKER_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS", "MODELED_MARKERS")
UNIT_SCALE_TO_MM = {"mm": 1.0, "millimeters": 1.0, "millimetres": 1.0, "cm": 10.0, "m": 1000.0,
                    "meters": 1000.0, "metres": 1000.0}


class MocapInputError(ValueError):
    """A marker file we cannot use; the message names the file, the problem and what to do instead."""


@dataclass
class PointData:
    """3D points per frame: ``points_mm`` (frames, channels, 3), NaN where a channel is empty."""
    path: Path
    rate_hz: float
    labels: list[str]
    points_mm: np.ndarray
    units: str = "mm"
    not_markers: tuple[str, ...] = ()     # channels the file declares to be model outputs; left out of points_mm

    @property
    def frames(self) -> int:
        return self.points_mm.shape[0]


def read_points(path: Path | str) -> PointData:
    """Read a C3D or TRC file; raises `MocapInputError` with the reason and the fix when it cannot."""
    path = Path(path)
    if not path.exists():
        raise MocapInputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".c3d":
        return _read_c3d(path)
    if suffix == ".trc":
        return _read_trc(path)
    raise MocapInputError(f"{path}: not a marker file we read (.{suffix.lstrip('.')}); export the trial as C3D "
                          "or TRC from the tracker's software")


def _scale_for(path: Path, units: str) -> float:
    key = units.strip().lower()
    if key not in UNIT_SCALE_TO_MM:
        raise MocapInputError(f"{path}: point units {units!r} are not a length we know (mm, cm, m); re-export the "
                              "trial in millimetres")
    return UNIT_SCALE_TO_MM[key]


def _read_c3d(path: Path) -> PointData:
    import ezc3d
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as error:   # ezc3d raises plain RuntimeError/ios errors for anything malformed
        raise MocapInputError(f"{path}: not a readable C3D file ({error}); export it again from the tracker") \
            from error
    params = c3d["parameters"]["POINT"]
    units = params.get("UNITS", {}).get("value", ["mm"])
    units = units[0] if len(units) else "mm"
    scale = _scale_for(path, units)
    raw = np.asarray(c3d["data"]["points"], dtype=float)       # (4, points, frames)
    if raw.ndim != 3 or raw.shape[1] == 0:
        raise MocapInputError(f"{path}: the C3D holds no 3D points (POINT:USED is 0); record markers, not only "
                              "analog channels")
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)[0]   # (points, frames)
    points = np.transpose(raw[:3], (2, 1, 0)) * scale
    missing = (residuals.T < 0) | ~np.isfinite(points).all(axis=2) | (np.abs(points).sum(axis=2) == 0)
    points[missing] = np.nan
    labels = [str(label) for label in params["LABELS"]["value"]][:points.shape[1]]
    rate = float(params["RATE"]["value"][0])
    if rate <= 0:
        raise MocapInputError(f"{path}: POINT:RATE is {rate}; the file needs its frame rate in Hz")
    outputs = _model_outputs(params)
    # Channels past the last label (a file may label fewer than it stores) are kept, and stay unlabelled.
    keep = [k for k in range(points.shape[1]) if k >= len(labels) or labels[k].strip() not in outputs]
    dropped = tuple(label for label in labels if label.strip() in outputs)
    return PointData(path, rate, [labels[k] for k in keep if k < len(labels)], points[:, keep], units, dropped)


def _model_outputs(params: dict) -> set[str]:
    """Labels of the POINT channels the file declares to be angles, forces, moments, powers or modelled points.

    A tracker delivers markers only; a file exported after modelling also stores its results as "points", and an
    angle in degrees read as a position in millimetres is a marker that jumps around the origin.
    """
    declared = params.get("TYPE_GROUPS", {}).get("value", [])
    groups = set(NOT_MARKER_GROUPS) | {str(g).strip() for g in declared[::2]}
    outputs: set[str] = set()
    for group in groups:
        outputs |= {str(label).strip() for label in params.get(group, {}).get("value", []) if str(label).strip()}
    return outputs


def _read_trc(path: Path) -> PointData:
    lines = path.read_text(errors="replace").splitlines()
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise MocapInputError(f"{path}: not a TRC file (the first line must start with 'PathFileType'); export "
                              "the trial as TRC or C3D")
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    # A short value line leaves the last keys out; the check below names what is missing.
    header = dict(zip((k.strip() for k in keys), (v.strip() for v in values), strict=False))
    try:
        rate = float(header.get("DataRate") or header["CameraRate"])
        markers = int(header["NumMarkers"])
    except (KeyError, ValueError) as error:
        raise MocapInputError(f"{path}: line 3 lacks DataRate or NumMarkers ({error}); the TRC header is "
                              "incomplete") from error
    scale = _scale_for(path, header.get("Units", "mm"))
    labels = [name.strip() for name in lines[3].split("\t")[2::3] if name.strip()][:markers]
    rows = []
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")
        values_row = np.full(markers * 3, np.nan)
        for k, cell in enumerate(cells[2:2 + markers * 3]):
            try:
                values_row[k] = float(cell) if cell.strip() else np.nan
            except ValueError as error:
                raise MocapInputError(f"{path}:{number}: {cell!r} is not a number (column {k + 3})") from error
        rows.append(values_row)
    if not rows:
        raise MocapInputError(f"{path}: the TRC has a header but no frames")
    points = np.array(rows).reshape(len(rows), markers, 3) * scale
    return PointData(path, rate, labels, points, header.get("Units", "mm"))


def write_c3d(path: Path | str, labels: Sequence[str], points_mm: np.ndarray, rate_hz: float) -> None:
    """Write points (frames, points, 3) in millimetres; NaN becomes C3D's missing marker (residual -1)."""
    import ezc3d
    points = np.asarray(points_mm, dtype=float)
    frames, count, _ = points.shape
    out = np.ones((4, count, frames))
    out[:3] = np.transpose(points, (2, 1, 0))
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(rate_hz)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = out
    c3d.write(str(path))


def write_trc(path: Path | str, labels: Sequence[str], points_mm: np.ndarray, rate_hz: float) -> None:
    """Write a TRC (tab-separated, millimetres) that OpenSim and our reader accept."""
    points = np.asarray(points_mm, dtype=float)
    frames, count, _ = points.shape
    head = [f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
            f"{rate_hz:g}\t{rate_hz:g}\t{frames}\t{count}\tmm\t{rate_hz:g}\t1\t{frames}",
            "Frame#\tTime\t" + "\t".join(f"{name}\t\t" for name in labels),
            "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(count))]
    body = []
    for f in range(frames):
        cells = ["" if not np.isfinite(v) else f"{v:.3f}" for v in points[f].ravel()]
        body.append(f"{f + 1}\t{f / rate_hz:.5f}\t" + "\t".join(cells))
    Path(path).write_text("\n".join(head + body) + "\n")
