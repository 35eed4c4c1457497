"""The upper-trapezius EMG measures of reference 7.2.3, over RMS envelopes (numpy only).

Pure arithmetic on envelopes already cleaned and rectified (``input_plugins.biosignals.filters.emg_envelope``
or the ``emg.<muscle>.rms_uv`` bus signals). They live here, at the bottom of the layers, because two layers
use them: the input layer's offline processing (``input_plugins.biosignals.filters`` re-exports them) and the
mini-game API (``services.emg``), which may not import the input layer's internals.

>>> import numpy as np
>>> rms = np.array([40.0, 30.0, 12.0, 8.0, 5.0, 4.0])     # uV, after a reach, sampled at 2 Hz
>>> relaxation_time_s(rms, rate_hz=2.0, end_index=1, threshold=10.0)
1.0
>>> relative_rest_time(rms, threshold=10.0)
0.5
>>> cocontraction(np.array([40.0, 60.0]), np.array([10.0, 15.0]))
0.25
"""
from __future__ import annotations

import numpy as np


def relaxation_time_s(rms: np.ndarray, rate_hz: float, end_index: int, threshold: float) -> float | None:
    """Seconds from ``end_index`` (the end of a movement) until the RMS first falls below ``threshold``."""
    after = np.flatnonzero(np.asarray(rms)[end_index:] < threshold)
    return None if len(after) == 0 else float(after[0] / rate_hz)


def relative_rest_time(rms: np.ndarray, threshold: float) -> float:
    """Fraction of the time the RMS is below ``threshold`` (e.g. 0.5 % of the maximal EMG)."""
    rms = np.asarray(rms)
    return float(np.mean(rms < threshold)) if len(rms) else 0.0


def cocontraction(active_rms: np.ndarray, other_rms: np.ndarray) -> float:
    """Co-contraction during a one-arm elevation: the other side's mean activity over the active side's."""
    active = float(np.mean(active_rms))
    return 0.0 if active == 0 else float(np.mean(other_rms)) / active
