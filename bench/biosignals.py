"""Biosignal benchmark: the streaming EMG chain on two channels at 2048 Hz, against real time and
against NeuroKit2's EMG pipeline on the same data in the same run.

Goals: >= 500x real time; added latency <= one block (16 samples = 7.8 ms at 2048 Hz).
"""
from __future__ import annotations

import time

import numpy as np

from input_plugins.biosignals.filters import emg_envelope
from input_plugins.biosignals.nodes import EmgChain

RATE_HZ = 2048
SECONDS = 60
BLOCK = 16


def _data(seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(SECONDS * RATE_HZ) / RATE_HZ
    bursts = (np.sin(2 * np.pi * 0.25 * t) > 0.2) * 60 + 6
    return np.stack([rng.normal(0, 1, len(t)) * bursts + 20 * np.sin(2 * np.pi * 50 * t),
                     rng.normal(0, 1, len(t)) * (0.4 * bursts + 6)], axis=1)


def run() -> dict:
    raw = _data()
    chain = EmgChain(2, RATE_HZ, notch_hz=50)
    started = time.perf_counter()
    out = [chain.process(raw[i:i + BLOCK]) for i in range(0, len(raw), BLOCK)]
    ours_s = time.perf_counter() - started
    ours = np.vstack(out)
    result = {"seconds_of_data": SECONDS, "channels": 2, "rate_hz": RATE_HZ, "block_samples": BLOCK,
              "added_latency_ms": round(1000 * BLOCK / RATE_HZ, 2),
              "x_real_time": round(SECONDS / ours_s, 1),
              "offline_equals_streaming": bool(np.allclose(ours[:, 0],
                                                           emg_envelope(raw[:, 0], RATE_HZ, notch_hz=50)[0]))}
    try:
        import neurokit2 as nk
    except ImportError:
        result["neurokit2"] = "not installed (pip install neurokit2)"
        return result
    started = time.perf_counter()
    theirs = np.stack([nk.emg_amplitude(nk.emg_clean(raw[:, c], sampling_rate=RATE_HZ)) for c in range(2)], axis=1)
    nk_s = time.perf_counter() - started
    result["neurokit2"] = {
        "seconds": round(nk_s, 3), "ours_seconds": round(ours_s, 3),
        "time_ratio_neurokit_over_ours": round(nk_s / ours_s, 2),
        "envelope_correlation": [round(float(np.corrcoef(ours[:, c], theirs[:, c])[0, 1]), 3) for c in range(2)],
    }
    result["meets_goal"] = result["x_real_time"] >= 500
    return result


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
