"""Points of interest of a session as C3D, for clinical tools (reference 6.8), written with ezc3d.

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "pois.c3d"
>>> t = np.linspace(0, 1, 31)
>>> write_points_c3d(path, ["LWRI"], t, np.zeros((31, 1, 3)), rate_hz=60)
61
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def write_points_c3d(path: Path, labels: Sequence[str], times_s: np.ndarray, positions_m: np.ndarray,
                     rate_hz: float = 60.0) -> int:
    """Resample ``positions_m`` (frames, points, 3) at ``rate_hz`` and write millimetres; returns frames.

    Frames where a point was missing (NaN) are written as C3D's missing marker (residual -1).
    """
    import ezc3d
    times = np.asarray(times_s, dtype=float)
    positions = np.asarray(positions_m, dtype=float)
    if len(times) < 2:
        raise ValueError("a C3D needs at least two frames")
    grid = np.arange(times[0], times[-1] + 1e-9, 1.0 / rate_hz)
    out = np.zeros((4, len(labels), len(grid)))
    for p in range(len(labels)):
        for axis in range(3):
            series = positions[:, p, axis]
            valid = np.isfinite(series)
            out[axis, p] = np.interp(grid, times[valid], series[valid]) * 1000.0 if valid.sum() >= 2 else np.nan
        out[3, p] = 1.0
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(rate_hz)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = out
    c3d.write(str(path))
    Path(path).chmod(0o600)       # a patient's data, like every other file of the session
    return len(grid)
