"""Batched quaternion helpers (x, y, z, w), for merging joint orientations.

>>> import numpy as np
>>> a = np.array([[0.0, 0, 0, 1]])
>>> b = np.array([[0.0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]])       # 90° about z
>>> half = slerp(a, b, np.array([0.5]))[0]
>>> round(float(np.degrees(2 * np.arctan2(half[2], half[3]))), 6)
45.0
"""
from __future__ import annotations

import numpy as np


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation from ``a`` to ``b`` (n, 4) by ``t`` (n,); the shorter arc (q and -q are one
    rotation); a NaN row on one side gives the other side's row."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    t = np.asarray(t, dtype=float)[:, None]
    dot = np.einsum("ij,ij->i", a, b)[:, None]
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot)
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.arccos(np.clip(dot, -1.0, 1.0))
        sin = np.sin(theta)
        near = sin < 1e-6                           # nearly equal: the chord is the arc
        wa = np.where(near, 1 - t, np.sin((1 - t) * theta) / np.where(near, 1.0, sin))
        wb = np.where(near, t, np.sin(t * theta) / np.where(near, 1.0, sin))
        out = wa * a + wb * b
        out /= np.linalg.norm(out, axis=1, keepdims=True)
    out = np.where(np.isnan(a).any(axis=1, keepdims=True), b, out)
    out = np.where(np.isnan(b).any(axis=1, keepdims=True), a, out)
    return np.asarray(out)
