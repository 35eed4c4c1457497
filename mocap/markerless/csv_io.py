"""The long CSV of a cell's recording: one row per joint seen per frame, ``time_s,joint,x_m,y_m,z_m,confidence``.

A row missing means "not seen". Joint names may be canonical (`mocap.markerless.joints.JOINTS`), COCO,
MediaPipe or Kinect v2 names (matched by name; names none of them knows are listed in `CellRecording.ignored`,
not fatal). An optional ``person`` column (an integer) holds several people per frame. Times need not be evenly
spaced, nor shared with other cells: `CellRecording.message_at` interpolates the cell to any time.

A bad file raises `CellCsvError` with the file, the line and the fix.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "cell.csv"
>>> _ = path.write_text("time_s,joint,x_m,y_m,z_m,confidence\\n0.0,pelvis,0,0,1,1\\n0.1,pelvis,0.1,0,1,1\\n"
...                     "0.1,left_wrist,0.3,0.2,1.1,0.5\\n0.1,tail,0,0,0,1\\n")
>>> cell = read_long_csv(path)
>>> cell.times_s.tolist(), cell.ignored, cell.message_at(0.05).people[0].joint("pelvis")[0].tolist()
([0.0, 0.1], ['tail'], [0.05, 0.0, 1.0])
>>> write_long_csv(path.with_name("out.csv"), cell.times_s, cell.people[0][0], cell.people[0][1])
3
>>> _ = path.write_text("time_s,joint,x_m,y_m,z_m,confidence\\n0.0,pelvis,0,zero,1,1\\n")
>>> read_long_csv(path)
Traceback (most recent call last):
...
mocap.markerless.csv_io.CellCsvError: .../cell.csv: line 2: y_m is 'zero', not a number; fix: write metres as \
a decimal number (a point, not a comma), or leave the row out when the joint is not seen
"""
from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from durable.atomic import atomic_write_text
from mocap.markerless.joints import INDEX, JOINTS, from_names, unknown_names
from mocap.markerless.pose import PersonPose, PoseMessage

COLUMNS = ("time_s", "joint", "x_m", "y_m", "z_m", "confidence")
HEADER_FIX = "the first line must be the header time_s,joint,x_m,y_m,z_m,confidence (and optionally person)"


class CellCsvError(ValueError):
    """A cell CSV we cannot read: the file, the line and the fix."""

    def __init__(self, path: Path | str, line: int | None, problem: str, fix: str) -> None:
        self.path, self.line, self.problem, self.fix = str(path), line, problem, fix
        where = f"{path}: line {line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}; fix: {fix}")


@dataclass
class CellRecording:
    """One cell's frames: times (T,) sorted, and per person (T, J, 3) positions / (T, J) confidences."""
    path: str
    times_s: np.ndarray
    people: dict[int, tuple[np.ndarray, np.ndarray]]
    ignored: list[str] = field(default_factory=list)
    rows: int = 0

    @property
    def name(self) -> str:
        return Path(self.path).stem

    def frame_period_s(self) -> float:
        """The median spacing of the frames (1/30 s for a single frame)."""
        return float(np.median(np.diff(self.times_s))) if len(self.times_s) > 1 else 1 / 30

    def message_at(self, time_s: float, max_gap_s: float | None = None) -> PoseMessage | None:
        """The cell as it would have reported at ``time_s``: each joint interpolated between the frames around it
        (seen in both), else the nearer frame's within half a gap; None when no frame lies within ``max_gap_s``
        (default 2.5 frame periods: the cell was not running then)."""
        gap = 2.5 * self.frame_period_s() if max_gap_s is None else max_gap_s
        t = self.times_s
        if len(t) == 0:
            return None
        hi = int(np.searchsorted(t, time_s, side="left"))
        lo = max(hi - 1, 0)
        hi = min(hi, len(t) - 1)
        if hi < len(t) and t[hi] == time_s:
            lo = hi
        near = lo if abs(time_s - t[lo]) <= abs(t[hi] - time_s) else hi
        if abs(time_s - t[near]) > gap:
            return None
        bracket = t[lo] <= time_s <= t[hi] and t[hi] - t[lo] <= gap
        people: list[PersonPose] = []
        for pid, (positions, confidence) in sorted(self.people.items()):
            if bracket and hi != lo:
                f = (time_s - t[lo]) / (t[hi] - t[lo])
                both = (confidence[lo] > 0) & (confidence[hi] > 0)
                p = np.where(both[:, None], positions[lo] * (1 - f) + positions[hi] * f, np.nan)
                c = np.where(both, np.minimum(confidence[lo], confidence[hi]), 0.0)
                only = ~both & (confidence[near] > 0) & (abs(time_s - t[near]) <= gap / 2)
                p[only], c[only] = positions[near][only], confidence[near][only]
            else:
                p, c = positions[near].copy(), confidence[near].copy()
            if (c > 0).any():
                people.append(PersonPose(pid, p, c))
        return PoseMessage(self.name, float(time_s), int(near), people)


def _number(path: Path, line: int, name: str, text: str, fix: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CellCsvError(path, line, f"{name} is {text!r}, not a number", fix) from None
    if not math.isfinite(value):
        raise CellCsvError(path, line, f"{name} is {text!r}", fix)
    return value


def read_long_csv(path: Path | str) -> CellRecording:
    """A cell's long CSV (see the module docstring); `CellCsvError` names the file, line and fix."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as error:
        raise CellCsvError(path, None, f"cannot be read ({error.strerror or error})",
                           "give the path of an existing cell CSV") from None
    except UnicodeDecodeError:
        raise CellCsvError(path, None, "is not UTF-8 text", "export the cell as a UTF-8 CSV file") from None
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or not any(h.strip() for h in header):
        raise CellCsvError(path, 1, "the file is empty", HEADER_FIX)
    names = [h.strip() for h in header]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise CellCsvError(path, 1, f"the header lacks {', '.join(missing)} (it has {', '.join(names)})", HEADER_FIX)
    col = {n: k for k, n in enumerate(names)}
    person_col = col.get("person")
    frames: dict[float, dict[int, dict[str, tuple[float, float, float, float]]]] = {}
    first_line: dict[tuple[float, int, str], int] = {}
    number_fix = "write metres as a decimal number (a point, not a comma), or leave the row out when the joint " \
                 "is not seen"
    rows = 0
    for line_no, row in enumerate(reader, start=2):
        if not row or not any(v.strip() for v in row):
            continue
        if len(row) != len(names):
            raise CellCsvError(path, line_no, f"{len(row)} fields, the header has {len(names)}",
                               "one value per header column, separated by commas (quote a name with a comma)")
        time_s = _number(path, line_no, "time_s", row[col["time_s"]].strip(),
                         "write the frame's time in seconds as a decimal number")
        joint = row[col["joint"]].strip()
        if not joint:
            raise CellCsvError(path, line_no, "the joint name is empty", "name the joint (e.g. pelvis, left_wrist)")
        x, y, z = (_number(path, line_no, c, row[col[c]].strip(), number_fix) for c in ("x_m", "y_m", "z_m"))
        conf = _number(path, line_no, "confidence", row[col["confidence"]].strip(),
                       "give the confidence as a number from 0 to 1")
        if not 0.0 <= conf <= 1.0:
            raise CellCsvError(path, line_no, f"confidence {conf:g} is outside 0..1",
                               "scale the confidence to 0..1 (0: not seen, 0.5: inferred, 1: tracked)")
        person = 0
        if person_col is not None:
            text_id = row[person_col].strip()
            try:
                person = int(text_id)
            except ValueError:
                raise CellCsvError(path, line_no, f"person is {text_id!r}, not an integer",
                                   "number the people seen by this cell 0, 1, 2, … (or drop the column)") from None
        key = (time_s, person, joint)
        if key in first_line:
            raise CellCsvError(path, line_no, f"joint {joint} of person {person} at time_s {time_s:g} is given "
                               f"twice (first on line {first_line[key]})", "keep one row per joint per frame")
        first_line[key] = line_no
        frames.setdefault(time_s, {}).setdefault(person, {})[joint] = (x, y, z, conf)
        rows += 1
    all_names = {j for f in frames.values() for p in f.values() for j in p}
    ignored = unknown_names(all_names)
    if rows and len(ignored) == len(all_names):
        raise CellCsvError(path, None, f"no joint name is known (it has {', '.join(sorted(all_names)[:6])}…)",
                           "name joints as mocap.markerless.joints.JOINTS (pelvis, wrist_l, …), COCO (left_wrist), "
                           "MediaPipe or Kinect v2 (WristLeft)")
    times = np.array(sorted(frames))
    ids = sorted({pid for f in frames.values() for pid in f})
    people = {pid: (np.full((len(times), len(JOINTS), 3), np.nan), np.zeros((len(times), len(JOINTS))))
              for pid in ids}
    canonical = all(j in INDEX for j in all_names)
    for k, t in enumerate(times):
        for pid, named in frames[float(t)].items():
            positions, confidence = people[pid]
            if canonical:
                for name, (x, y, z, c) in named.items():
                    if c > 0:
                        positions[k, INDEX[name]] = (x, y, z)
                        confidence[k, INDEX[name]] = c
            else:
                positions[k], confidence[k] = from_names(named)
    return CellRecording(str(path), times, people, ignored, rows)


def write_long_csv(path: Path | str, times_s: ArrayLike, positions_m: ArrayLike, confidence: ArrayLike,
                   person_ids: Sequence[int] | None = None) -> int:
    """Write frames (T,) / (T, J, 3) / (T, J) in canonical joints (a row per joint seen); with ``person_ids``
    (T,) a ``person`` column. Returns the number of rows. Written atomically (all or nothing)."""
    t = np.asarray(times_s, dtype=float).reshape(-1)
    p = np.asarray(positions_m, dtype=float).reshape(len(t), len(JOINTS), 3)
    c = np.asarray(confidence, dtype=float).reshape(len(t), len(JOINTS))
    header = list(COLUMNS) + (["person"] if person_ids is not None else [])
    lines = [",".join(header)]
    seen = (c > 0) & np.isfinite(p).all(axis=2)
    for k, j in zip(*np.nonzero(seen), strict=True):
        x, y, z = p[k, j]
        line = f"{t[k]:.6f},{JOINTS[j]},{x:.5f},{y:.5f},{z:.5f},{c[k, j]:.3f}"
        if person_ids is not None:
            line += f",{int(person_ids[k])}"
        lines.append(line)
    atomic_write_text(Path(path), "\n".join(lines) + "\n", keep_previous=False)
    return len(lines) - 1
