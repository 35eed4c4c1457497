"""Points of interest of a session as C3D, for clinical tools (reference 6.8), written with ezc3d.

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "pois.c3d"
>>> t = np.linspace(0, 1, 31)
>>> write_points_c3d(path, ["LWRI"], t, np.zeros((31, 1, 3)), rate_hz=60)
61
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mocap.io import write_c3d


def write_points_c3d(path: Path, labels: Sequence[str], times_s: np.ndarray, positions_m: np.ndarray,
                     rate_hz: float = 60.0) -> int:
    """Resample ``positions_m`` (frames, points, 3) at ``rate_hz`` and write millimetres; returns frames.

    Frames where a point was missing (NaN) are written as C3D's missing marker (residual -1).
    """
    times = np.asarray(times_s, dtype=float)
    positions = np.asarray(positions_m, dtype=float)
    if len(times) < 2:
        raise ValueError("a C3D needs at least two frames")
    grid = np.arange(times[0], times[-1] + 1e-9, 1.0 / rate_hz)
    resampled_mm = np.full((len(grid), len(labels), 3), np.nan)
    for p in range(len(labels)):
        for axis in range(3):
            series = positions[:, p, axis]
            valid = np.isfinite(series)
            if valid.sum() >= 2:
                resampled_mm[:, p, axis] = np.interp(grid, times[valid], series[valid]) * 1000.0
    write_c3d(path, labels, resampled_mm, rate_hz)
    Path(path).chmod(0o600)       # a patient's data, like every other file of the session
    return len(grid)
