"""Smoothness of one movement from its speed profile: SPARC and the log dimensionless jerk (Balasubramanian et al.,
"On the analysis of movement smoothness", J NeuroEng Rehabil 2015). Both are closer to 0 for smoother movement.

>>> import numpy as np
>>> t = np.linspace(0, 1, 61)
>>> smooth = 30 * t**2 * (1 - t)**2                     # minimum-jerk speed profile
>>> shaky = smooth * (1 + 0.3 * np.sin(2 * np.pi * 8 * t))
>>> sparc(smooth, 60.0) > sparc(shaky, 60.0), log_dimensionless_jerk(smooth, 60.0) > log_dimensionless_jerk(shaky, 60.0)
(True, True)
>>> round(sparc(smooth, 60.0), 2)
-1.4
"""
from __future__ import annotations

import numpy as np


def sparc(speed: np.ndarray, rate_hz: float, padding: int = 4, cutoff_hz: float = 10.0,
          amplitude_threshold: float = 0.05) -> float:
    """Spectral arc length of a speed profile (the paper's defaults: 4x zero padding, 10 Hz, threshold 0.05)."""
    speed = np.asarray(speed, dtype=float)
    if len(speed) < 3 or not np.isfinite(speed).all() or speed.max() <= 0:
        return float("nan")
    n = int(2 ** np.ceil(np.log2(len(speed)) + padding))
    frequency = np.arange(n) * rate_hz / n
    magnitude = np.abs(np.fft.fft(speed, n))
    magnitude /= magnitude.max()
    band = frequency <= cutoff_hz
    frequency, magnitude = frequency[band], magnitude[band]
    above = np.flatnonzero(magnitude >= amplitude_threshold)
    frequency, magnitude = frequency[above[0]:above[-1] + 1], magnitude[above[0]:above[-1] + 1]
    d_frequency = np.diff(frequency) / (frequency[-1] - frequency[0])
    return float(-np.sum(np.sqrt(d_frequency ** 2 + np.diff(magnitude) ** 2)))


def log_dimensionless_jerk(speed: np.ndarray, rate_hz: float) -> float:
    """-ln(duration^3 / peak_speed^2 * integral of the speed's second derivative squared)."""
    speed = np.asarray(speed, dtype=float)
    if len(speed) < 5 or not np.isfinite(speed).all() or speed.max() <= 0:
        return float("nan")
    dt = 1.0 / rate_hz
    jerk = np.gradient(np.gradient(speed, dt), dt)
    duration = (len(speed) - 1) * dt
    integral = float(np.sum(jerk ** 2) * dt)
    return float(-np.log(duration ** 3 / speed.max() ** 2 * max(integral, 1e-12)))
