"""The One-Euro filter (Casiez, Roussel & Vogel, CHI 2012): low lag when the hand moves, smooth when it holds still.

A first-order low-pass whose cutoff rises with the speed: ``fc = min_cutoff_hz + beta_s_per_m * |dx/dt|``. At
rest the hand's tremor (8-12 Hz, 1-2 mm) is cut at ``min_cutoff_hz``; a fast reach raises the cutoff so the pointer
does not trail behind. The speed itself is low-passed at ``d_cutoff_hz``::

    >>> f = OneEuroFilter(min_cutoff_hz=1.0, beta_s_per_m=0.0)
    >>> f([0.0, 0.0, 0.0], 0.0).tolist(), f([1.0, 0.0, 0.0], 0.1).round(3).tolist()
    ([0.0, 0.0, 0.0], [0.386, 0.0, 0.0])

A NaN sample (a lost joint) comes out as NaN and restarts the filter, so the pointer never blends a stale position
into a new one; a time that does not advance returns the last output.
"""
from __future__ import annotations

import math

import numpy as np


def _alpha(cutoff_hz: float | np.ndarray, dt_s: float) -> float | np.ndarray:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt_s)


class OneEuroFilter:
    """Filter a (3,) position sampled at irregular times."""

    def __init__(self, min_cutoff_hz: float = 1.5, beta_s_per_m: float = 5.0, d_cutoff_hz: float = 1.0) -> None:
        for name, value in (("min_cutoff_hz", min_cutoff_hz), ("d_cutoff_hz", d_cutoff_hz)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"OneEuroFilter {name} must be a positive number of hertz, got {value!r}")
        if not (math.isfinite(beta_s_per_m) and beta_s_per_m >= 0):
            raise ValueError(f"OneEuroFilter beta_s_per_m must be zero or more, got {beta_s_per_m!r}")
        self.min_cutoff_hz, self.beta_s_per_m, self.d_cutoff_hz = min_cutoff_hz, beta_s_per_m, d_cutoff_hz
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._dx = np.zeros(3)
        self._t = -math.inf

    def __call__(self, x: np.ndarray | list[float], t_s: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if not (np.isfinite(x).all() and math.isfinite(t_s)):
            self.reset()
            return np.full(3, np.nan)
        if self._x is None or t_s < self._t:           # first sample, or the clock went back: start again
            self._x, self._dx, self._t = x.copy(), np.zeros(3), t_s
            return x.copy()
        dt = t_s - self._t
        if dt <= 0:
            return self._x.copy()
        dx = (x - self._x) / dt
        self._dx = self._dx + _alpha(self.d_cutoff_hz, dt) * (dx - self._dx)
        cutoff = self.min_cutoff_hz + self.beta_s_per_m * float(np.linalg.norm(self._dx))
        self._x = self._x + _alpha(cutoff, dt) * (x - self._x)
        self._t = t_s
        return self._x.copy()
