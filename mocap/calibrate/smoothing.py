"""Zero-phase low-pass filtering of marker trajectories before calibration.

A gym motion lives below 2 Hz and a tracker's noise is white, so a 6 Hz Butterworth filter run forwards and
backwards (`scipy.signal.sosfiltfilt`) keeps the motion and removes most of the noise, as biomechanics software
does before fitting joints. Each uninterrupted run of a track is filtered on its own; runs too short to filter
are left as they are.

>>> import numpy as np
>>> t = np.arange(600) / 60.0
>>> clean = np.stack([100 * np.sin(t), 0 * t, 0 * t], axis=1)[:, None, :]
>>> noisy = clean + np.random.default_rng(0).normal(size=clean.shape)
>>> smooth = smooth_tracks(noisy, 60.0)
>>> bool(np.std(smooth - clean) < 0.5 * np.std(noisy - clean))
True
"""
from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt

CUTOFF_HZ = 6.0     # the usual cut-off for marker data of slow movements (Winter 2009, ch. 2)
ORDER = 2


def smooth_tracks(tracks_mm: np.ndarray, rate_hz: float, cutoff_hz: float = CUTOFF_HZ) -> np.ndarray:
    """Low-pass every run of every track in (frames, tracks, 3); NaN stays NaN."""
    if cutoff_hz >= rate_hz / 2:
        return tracks_mm.copy()
    sos = butter(ORDER, cutoff_hz, fs=rate_hz, output="sos")
    pad = 3 * (2 * len(sos) + 1)
    out = tracks_mm.copy()
    for k in range(tracks_mm.shape[1]):
        present = np.isfinite(tracks_mm[:, k, 0])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], present.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            if stop - start > pad:
                out[start:stop, k] = sosfiltfilt(sos, tracks_mm[start:stop, k], axis=0)
    return out
