"""EMG and ECG processing as pure functions (NeuroKit2's habit: arrays in, arrays and an info dict out).

Every EMG step is causal (``sosfilt`` with explicit state, a trailing RMS window), so the streaming node
in :mod:`input_plugins.biosignals.nodes` produces exactly the same numbers block by block.

- ``emg_envelope``: Butterworth high-pass (second-order sections), optional mains notch, full-wave
  RMS over the last 128 samples (configurable), optional normalisation to a rest or reference level.
- ``ecg_r_peaks`` / ``heart_rate``: band-pass, slope energy, adaptive threshold, refractory period; robust
  to baseline drift and mains noise.
- ``relaxation_time_s``, ``relative_rest_time``, ``cocontraction``: the trapezius measures of 7.2.3
  (from :mod:`mocap.parameters.emg`, where the mini-game API finds them too).
- ``signal_quality``: electrode off, clipping, mains noise.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal as sps

from mocap.parameters.emg import cocontraction, relative_rest_time, relaxation_time_s  # noqa: F401

RMS_WINDOW = 128          # samples (reference 6.6.4)
HIGHPASS_HZ = 20.0        # surface EMG: movement artefact and ECG bleed lie below this
HIGHPASS_ORDER = 4


def emg_sos(rate_hz: float, highpass_hz: float = HIGHPASS_HZ, notch_hz: float | None = None,
            order: int = HIGHPASS_ORDER, notch_q: float = 30.0) -> np.ndarray:
    """The EMG cleaning filter as second-order sections: high-pass, then an optional mains notch."""
    if not 0 < highpass_hz < rate_hz / 2:
        raise ValueError(f"high-pass {highpass_hz} Hz must lie between 0 and half the rate ({rate_hz / 2} Hz)")
    sos = sps.butter(order, highpass_hz, btype="highpass", fs=rate_hz, output="sos")
    if notch_hz:
        if not 0 < notch_hz < rate_hz / 2:
            raise ValueError(f"notch {notch_hz} Hz must lie below half the rate ({rate_hz / 2} Hz)")
        b, a = sps.iirnotch(notch_hz, notch_q, fs=rate_hz)
        sos = np.vstack([sos, sps.tf2sos(b, a)])
    return sos


def moving_rms(x: np.ndarray, window: int = RMS_WINDOW, history: np.ndarray | None = None) -> np.ndarray:
    """Trailing RMS over ``window`` samples (fewer at the very start); ``history`` = squares before ``x``."""
    squares = np.asarray(x, dtype=float) ** 2
    past = np.zeros(0) if history is None else np.asarray(history, dtype=float)
    padded = np.concatenate([past, squares])
    cumulative = np.concatenate([[0.0], np.cumsum(padded)])
    end = np.arange(len(past) + 1, len(padded) + 1)
    start = np.maximum(0, end - window)
    return np.sqrt(np.maximum(0.0, cumulative[end] - cumulative[start]) / (end - start))


def emg_envelope(raw: np.ndarray, rate_hz: float, highpass_hz: float = HIGHPASS_HZ, notch_hz: float | None = None,
                 window: int = RMS_WINDOW, reference: float | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """The RMS envelope of raw EMG (in the raw unit, or as a fraction of ``reference`` when given)."""
    x = np.asarray(raw, dtype=float)
    sos = emg_sos(rate_hz, highpass_hz, notch_hz)
    zi = sps.sosfilt_zi(sos) * x[0] if len(x) else None
    clean = sps.sosfilt(sos, x, zi=zi)[0] if len(x) else x
    rms = moving_rms(clean, window)
    if reference:
        rms = rms / reference
    return rms, {"rate_hz": rate_hz, "highpass_hz": highpass_hz, "notch_hz": notch_hz, "window": window,
                 "clean": clean}


def ecg_r_peaks(ecg: np.ndarray, rate_hz: float) -> tuple[np.ndarray, dict[str, Any]]:
    """R-peak sample indices: band-pass 5-15 Hz, squared slope over 150 ms, adaptive threshold, 250 ms refractory."""
    x = np.asarray(ecg, dtype=float)
    band = sps.sosfiltfilt(sps.butter(3, [5.0, 15.0], btype="bandpass", fs=rate_hz, output="sos"), x - np.median(x))
    slope = np.gradient(band) ** 2
    width = max(1, int(0.15 * rate_hz))
    energy = np.convolve(slope, np.ones(width) / width, mode="same")
    # The threshold follows the local level: 30 % of a 2-second rolling high percentile.
    block = int(2 * rate_hz)
    level = np.array([np.percentile(energy[max(0, i - block):i + block], 98) for i in range(0, len(energy), block)])
    threshold = 0.3 * np.repeat(level, block)[:len(energy)]
    candidates, _ = sps.find_peaks(energy, height=threshold, distance=int(0.25 * rate_hz))
    # Each beat's R peak is the largest deflection of the band-passed ECG near its energy peak.
    half = int(0.08 * rate_hz)
    polarity = np.sign(np.median([band[max(0, c - half):c + half][np.argmax(np.abs(band[max(0, c - half):c + half]))]
                                  for c in candidates])) if len(candidates) else 1.0
    peaks = np.array([max(0, c - half) + int(np.argmax(polarity * band[max(0, c - half):c + half]))
                      for c in candidates], dtype=int)
    peaks = np.unique(peaks)
    if len(peaks) > 1:   # two candidates landing on one beat keep the first
        peaks = peaks[np.concatenate([[True], np.diff(peaks) > 0.25 * rate_hz])]
    return peaks, {"rate_hz": rate_hz, "filtered": band}


def heart_rate(peaks: np.ndarray, rate_hz: float, n_samples: int, window_beats: int = 5) -> np.ndarray:
    """Heart rate in bpm for every sample: the mean of the last ``window_beats`` RR intervals (NaN before)."""
    hr = np.full(n_samples, np.nan)
    peaks = np.asarray(peaks)
    if len(peaks) < 2:
        return hr
    rr = np.diff(peaks) / rate_hz
    for i in range(1, len(peaks)):
        recent = rr[max(0, i - window_beats):i]
        end = peaks[i + 1] if i + 1 < len(peaks) else n_samples
        hr[peaks[i]:end] = 60.0 / float(np.mean(recent))
    return hr


def signal_quality(raw: np.ndarray, rate_hz: float, full_scale: tuple[float, float] | None = None,
                   mains_hz: float = 50.0) -> dict[str, Any]:
    """What a therapist needs to hear about an electrode: off, clipping, or swamped by mains hum."""
    x = np.asarray(raw, dtype=float)
    problems = []
    spread = float(np.std(x)) if len(x) else 0.0
    clipped = 0.0
    if full_scale is not None and len(x):
        low, high = full_scale
        clipped = float(np.mean((x <= low) | (x >= high)))
    if spread < 1e-6 or (full_scale is not None and clipped > 0.5):
        problems.append("electrode off")
    elif clipped > 0.01:
        problems.append("saturated")
    mains_share = 0.0
    if len(x) >= 256 and spread > 0:
        freqs, power = sps.welch(x - np.mean(x), fs=rate_hz, nperseg=min(len(x), 1024))
        near = (np.abs(freqs - mains_hz) < 2) | (np.abs(freqs - 2 * mains_hz) < 2)
        mains_share = float(power[near].sum() / max(power.sum(), 1e-12))
        if mains_share > 0.5:
            problems.append("mains noise")
    return {"ok": not problems, "problems": problems, "clipped_fraction": clipped, "mains_share": mains_share}
