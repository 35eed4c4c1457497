"""Points of interest of a session as C3D, for clinical tools (reference 6.8), written with ezc3d.

``pois.c3d`` is built from the session's ``signals.csv`` (the wrists' columns, :data:`POIS`): when the session
closes, and again for a session a crash cut off (`profiles.session_log.recover_session`), so either way the file
holds the whole session, and the game keeps no copy of it in memory. The C3D is written to a temporary file and
renamed over ``pois.c3d`` (`durable.atomic_write_file`): a reader never meets half a C3D.

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "pois.c3d"
>>> t = np.linspace(0, 1, 31)
>>> write_points_c3d(path, ["LWRI"], t, np.zeros((31, 1, 3)), rate_hz=60)
61
"""
from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from durable import FILE_MODE, atomic_write_file
from mocap.io import write_c3d

#: C3D label -> the bus signal of its position (metres, game axes) in signals.csv
POIS = [("LWRI", "hand.left.pos_m"), ("RWRI", "hand.right.pos_m")]
AXES = ("x", "y", "z")
#: a point missing for longer than this is written as missing, not bridged by interpolation
MAX_GAP_S = 0.25
STAMP_S = 1e-3       # signals.csv stamps are rounded to 0.1 ms: a grid point this close to a sample is on it


def write_points_c3d(path: Path, labels: Sequence[str], times_s: np.ndarray, positions_m: np.ndarray,
                     rate_hz: float = 60.0, max_gap_s: float = MAX_GAP_S) -> int:
    """Resample ``positions_m`` (frames, points, 3) at ``rate_hz`` and write millimetres; returns frames.

    A gap of up to ``max_gap_s`` between a point's samples is interpolated; inside a longer gap, before its first
    sample and after its last, the point is written as C3D's missing marker (residual -1). Raises ValueError for
    fewer than two frames.
    """
    times = np.asarray(times_s, dtype=float)
    positions = np.asarray(positions_m, dtype=float)
    if len(times) < 2:
        raise ValueError("a C3D needs at least two frames")
    grid = np.arange(times[0], times[-1] + STAMP_S, 1.0 / rate_hz)
    resampled_mm = np.full((len(grid), len(labels), 3), np.nan)
    for p in range(len(labels)):
        valid = np.all(np.isfinite(positions[:, p, :]), axis=1)
        if valid.sum() < 2:
            continue
        seen = times[valid]
        covered = _covered(grid, seen, max_gap_s)
        for axis in range(3):
            resampled_mm[covered, p, axis] = np.interp(grid[covered], seen, positions[valid, p, axis]) * 1000.0
    atomic_write_file(Path(path), lambda tmp: write_c3d(tmp, labels, resampled_mm, rate_hz))
    Path(path).chmod(FILE_MODE)       # a patient's data, like every other file of the session
    return len(grid)


def _covered(grid: np.ndarray, seen: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Which grid times lie on a sample or between two samples at most ``max_gap_s`` apart."""
    after = np.clip(np.searchsorted(seen, grid, side="right"), 1, len(seen) - 1)
    before_s, after_s = seen[after - 1], seen[after]
    inside = (grid >= seen[0] - STAMP_S) & (grid <= seen[-1] + STAMP_S)
    return inside & ((after_s - before_s <= max_gap_s + STAMP_S) | (np.abs(grid - before_s) <= STAMP_S)
                     | (np.abs(grid - after_s) <= STAMP_S))


def read_pois(signals_csv: Path) -> tuple[np.ndarray, np.ndarray]:
    """The times (s) and the :data:`POIS` positions (frames, points, 3; metres, NaN where missing) of a
    ``signals.csv``. The last row, if a kill tore it (no newline), is skipped, so is a row whose time is not a
    number or does not advance; a cell that is not a number counts as missing. Raises ValueError naming the file
    when its header lacks a POI column.

    Parsed by pandas' C reader (statsmodels' own dependency): an hour's table (216 000 rows) in well under a
    second, where the csv module takes several."""
    import pandas as pd  # here: a second to import, and only a session's end or a recovery needs it

    path = Path(signals_csv)
    with open(path, encoding="utf-8", newline="") as handle:
        header = next(csv.reader([handle.readline()]), None)
    if not header or header[0] != "time_s":
        raise ValueError(f"{path}: not a signals table (the first column must be time_s)")
    names = [cell.split(" [", 1)[0] for cell in header]
    columns = [0]
    for _, signal in POIS:
        for axis in AXES:
            name = f"{signal}.{axis}"
            if name not in names:
                raise ValueError(f"{path}: no column {name!r}; pois.c3d cannot be built from it")
            columns.append(names.index(name))
    # Empty cells are NaN; a column holding something that is not a number comes back as text, coerced to NaN.
    table = pd.read_csv(path, usecols=columns, on_bad_lines="skip", engine="c", low_memory=False)
    table = table[[header[c] for c in columns]]
    values = np.column_stack([pd.to_numeric(table[name], errors="coerce").to_numpy(dtype=float)
                              for name in table.columns]) if len(table) else np.zeros((0, len(columns)))
    if len(values) and not _ends_with_newline(path):
        values = values[:-1]
    times = values[:, 0]
    earlier_max = np.maximum.accumulate(np.concatenate([[-math.inf], times[:-1]])) if len(times) else times
    keep = np.isfinite(times) & (times > earlier_max)
    return times[keep], values[keep, 1:].reshape(int(keep.sum()), len(POIS), 3)


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as handle:
        handle.seek(-1, 2)
        return handle.read(1) == b"\n"


def write_pois_c3d(folder: Path, rate_hz: float = 60.0) -> int:
    """Build ``folder/pois.c3d`` from ``folder/signals.csv``; returns the frames written.

    Raises ValueError (no usable table, fewer than two frames) or OSError (unreadable, unwritable); ``pois.c3d``
    is then left as it was."""
    folder = Path(folder)
    times, positions = read_pois(folder / "signals.csv")
    return write_points_c3d(folder / "pois.c3d", [label for label, _ in POIS], times, positions, rate_hz)
