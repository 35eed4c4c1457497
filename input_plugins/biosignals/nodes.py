"""The EMG chain as a streaming node: keeps its filter state and RMS window across blocks.

Rig snippet::

    - type: emg_filter
      channels: [emg.trapezius_left.rms_uv, emg.trapezius_right.rms_uv]
      rate_hz: 2048
      notch_hz: 50
      inputs:
        - type: replay            # or an amplifier plugin publishing "emg.raw" blocks
          path: emg.mgrec

Input samples on ``raw_stream`` carry one row of channel values, or a block of rows; each block yields
one sample per output channel with the block's last RMS value (the added latency is one block).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal as sps
from scipy.linalg import toeplitz

from input_plugins.biosignals.filters import RMS_WINDOW, ecg_r_peaks, emg_sos, signal_quality
from input_plugins.node import Context, Filter, NodeError, Param
from input_plugins.sample import Sample

MAX_BLOCK = 64     # longer blocks are cut into pieces of this size (the block matrices stay small)


def cascade_state_space(sos: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of biquads in series, built section by section (well conditioned, unlike one big
    transfer function)."""
    A, B, C, D = sps.tf2ss(sos[0][:3], sos[0][3:])
    for section in sos[1:]:
        a, b, c, d = sps.tf2ss(section[:3], section[3:])
        A = np.block([[A, np.zeros((A.shape[0], a.shape[1]))], [b @ C, a]])
        B, C, D = np.vstack([B, b @ D]), np.hstack([d @ C, c]), d @ D
    return A, B, C, D


class BlockFilter:
    """The IIR filter applied a block at a time by matrix products: a handful of BLAS calls per block
    instead of a per-call Python overhead that would dominate blocks of 16 samples.

    For a block u of n samples and state z: y = O z + T u and z' = A^n z + Bn u.
    """

    def __init__(self, sos: np.ndarray) -> None:
        self.A, self.B, self.C, self.D = cascade_state_space(sos)
        self._cache: dict[int, tuple[np.ndarray, ...]] = {}

    def steady_state(self, level: np.ndarray) -> np.ndarray:
        """The state after an input that was always ``level`` (one value per channel)."""
        m = self.A.shape[0]
        return np.linalg.solve(np.eye(m) - self.A, self.B) @ np.atleast_2d(level)

    def _matrices(self, n: int) -> tuple[np.ndarray, ...]:
        if n not in self._cache:
            A, B, C, D = self.A, self.B, self.C, self.D
            rows, power = [], np.eye(A.shape[0])
            impulse = [D[0, 0]]
            for _ in range(n):
                rows.append(C @ power)
                impulse.append((C @ power @ B)[0, 0])
                power = power @ A
            observe = np.vstack(rows)
            T = toeplitz(impulse[:n], np.zeros(n))
            inputs = np.hstack([np.linalg.matrix_power(A, n - 1 - j) @ B for j in range(n)])
            self._cache[n] = (observe, T, power, inputs)
        return self._cache[n]

    def process(self, block: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = []
        for start in range(0, len(block), MAX_BLOCK):
            u = block[start:start + MAX_BLOCK]
            observe, T, An, Bn = self._matrices(len(u))
            out.append(observe @ state + T @ u)
            state = An @ state + Bn @ u
        return (out[0] if len(out) == 1 else np.vstack(out)), state


class EmgChain:
    """State of the causal chain for ``channels`` channels; ``process`` returns the RMS of every sample."""

    def __init__(self, channels: int, rate_hz: float, highpass_hz: float = 20.0, notch_hz: float | None = None,
                 window: int = RMS_WINDOW) -> None:
        self.sos = emg_sos(rate_hz, highpass_hz, notch_hz)
        self.filter = BlockFilter(self.sos)
        self.channels, self.window = channels, window
        self.zi: np.ndarray | None = None
        self.history = np.zeros((0, channels))
        self._zero_row = np.zeros((1, channels))
        self._seen = 0

    def process(self, block: np.ndarray) -> np.ndarray:
        block = np.asarray(block, dtype=float)
        if block.ndim == 1:
            block = block[None, :]
        if block.ndim != 2 or block.shape[1] != self.channels:
            raise ValueError(f"a block of shape {block.shape}; this chain expects (samples, {self.channels})")
        # Start as if the signal had always been at its first value (no step transient).
        zi = self.zi if self.zi is not None else self.filter.steady_state(block[0])
        clean, self.zi = self.filter.process(block, zi)
        squares = np.concatenate((self.history, clean * clean))
        w, n = self.window, len(block)
        cumulative = np.concatenate((self._zero_row, np.cumsum(squares, axis=0)))
        if self._seen >= w - 1:
            # Steady state (the usual case): every window is full, one subtraction per sample.
            rms = np.sqrt(np.maximum(0.0, cumulative[w:] - cumulative[:n]) / w)
        else:
            # Warm-up: count from the very first sample, as the offline function does.
            h = len(self.history)
            end = np.arange(h + 1, h + n + 1)
            count = np.minimum(np.minimum(end, w), self._seen + np.arange(1, n + 1))
            rms = np.sqrt(np.maximum(0.0, cumulative[end] - cumulative[end - count]) / count[:, None])
        self.history = squares[-(w - 1):] if w > 1 else squares[:0]
        self._seen += n
        return rms


class EmgFilterNode(Filter):
    type_name = "emg_filter"
    description = "EMG high-pass, mains notch and RMS envelope (streaming, same numbers as offline)"
    params = {"raw_stream": Param(str, "emg.raw", "the stream of raw EMG rows or blocks"),
              "channels": Param(list, ["emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv"],
                                "output stream per input column"),
              "rate_hz": Param(float, 2048.0, "sampling rate of the raw EMG"),
              "highpass_hz": Param(float, 20.0, "high-pass cut-off"),
              "notch_hz": Param(float, 0.0, "mains notch (50 or 60; 0 = none)"),
              "window": Param(int, RMS_WINDOW, "RMS window in samples"),
              "scale_uv": Param(float, 1.0, "microvolts per raw unit"),
              "quality_every_s": Param(float, 1.0, "how often each channel's signal quality is published")}

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        c = self.config
        self._recent: list[np.ndarray] = []      # the last second of raw rows, for the quality check
        self._since_quality_s = 0.0
        try:
            self.chain = EmgChain(len(c["channels"]), c["rate_hz"], c["highpass_hz"], c["notch_hz"] or None,
                                  c["window"])
        except ValueError as exc:
            raise NodeError(f"emg_filter: {exc}") from exc

    def on_sample(self, sample: Sample) -> None:
        if sample.stream != self.config["raw_stream"]:
            return
        try:
            rms = self.chain.process(sample.value) * self.config["scale_uv"]
        except (ValueError, TypeError):
            self.dropped += 1          # a malformed block is counted, never invented
            return
        for name, value in zip(self.config["channels"], rms[-1], strict=False):
            self.emit(Sample(sample.time_s, name, float(value), "uV"))
        self._check_quality(sample)

    def _check_quality(self, sample: Sample) -> None:
        """Publish "<channel>.quality" ("ok", "electrode off", "saturated", "mains noise") once a second."""
        block = np.atleast_2d(np.asarray(sample.value, dtype=float))
        rate = self.config["rate_hz"]
        self._recent.append(block)
        self._since_quality_s += len(block) / rate
        if self._since_quality_s < self.config["quality_every_s"]:
            return
        recent = np.vstack(self._recent)[-int(rate):]
        self._recent, self._since_quality_s = [recent], 0.0
        for column, name in enumerate(self.config["channels"]):
            quality = signal_quality(recent[:, column], rate, mains_hz=self.config["notch_hz"] or 50.0)
            label = "ok" if quality["ok"] else ", ".join(quality["problems"])
            self.emit(Sample(sample.time_s, name.rsplit(".", 1)[0] + ".quality", label))


class HeartRateNode(Filter):
    """Heart rate from a raw ECG stream: R peaks over a sliding window, published every ``every_s``.

    Rig snippet::

        - type: heart_rate
          ecg_stream: ecg.raw
          rate_hz: 512
          inputs: [...]
    """

    type_name = "heart_rate"
    description = "heart rate (heart.rate_bpm) from a raw ECG stream, robust to drift and noise"
    params = {"ecg_stream": Param(str, "ecg.raw", "stream of raw ECG values or blocks"),
              "rate_hz": Param(float, 512.0, "ECG sampling rate"),
              "window_s": Param(float, 10.0, "the beats of this many seconds make the rate"),
              "every_s": Param(float, 1.0, "how often the rate is published"),
              "stream": Param(str, "heart.rate_bpm", "output stream")}

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        self._buffer = np.zeros(0)
        self._since_s = 0.0

    def on_sample(self, sample: Sample) -> None:
        if sample.stream != self.config["ecg_stream"]:
            return
        try:
            values = np.asarray(sample.value, dtype=float).ravel()
        except (TypeError, ValueError):
            self.dropped += 1
            return
        rate = self.config["rate_hz"]
        self._buffer = np.concatenate([self._buffer, values])[-int(self.config["window_s"] * rate):]
        self._since_s += len(values) / rate
        if self._since_s < self.config["every_s"] or len(self._buffer) < 3 * rate:
            return
        self._since_s = 0.0
        peaks, _ = ecg_r_peaks(self._buffer, rate)
        if len(peaks) >= 3:    # fewer beats than that is no rate: nothing is published rather than a guess
            bpm = 60.0 * rate / float(np.mean(np.diff(peaks)))
            self.emit(Sample(sample.time_s, self.config["stream"], round(bpm, 1), "bpm"))
