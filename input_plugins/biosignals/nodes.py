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

import numpy as np
from scipy import signal as sps

from input_plugins.biosignals.filters import RMS_WINDOW, emg_sos
from input_plugins.node import Filter, NodeError, Param
from input_plugins.sample import Sample


class EmgChain:
    """State of the causal chain for ``channels`` channels; ``process`` returns the RMS of every sample."""

    def __init__(self, channels: int, rate_hz: float, highpass_hz: float = 20.0, notch_hz: float | None = None,
                 window: int = RMS_WINDOW) -> None:
        self.sos = emg_sos(rate_hz, highpass_hz, notch_hz)
        self.channels, self.window = channels, window
        self.zi = None
        self.history = np.zeros((0, channels))

    def process(self, block: np.ndarray) -> np.ndarray:
        block = np.atleast_2d(np.asarray(block, dtype=float))
        if block.shape[1] != self.channels:
            raise ValueError(f"a block has {block.shape[1]} channels; this chain expects {self.channels}")
        if self.zi is None:   # start as if the signal had always been at its first value (no step transient)
            self.zi = np.stack([sps.sosfilt_zi(self.sos) * block[0, c] for c in range(self.channels)], axis=-1)
        clean, self.zi = sps.sosfilt(self.sos, block, axis=0, zi=self.zi)
        squares = np.vstack([self.history, clean ** 2])
        cumulative = np.vstack([np.zeros((1, self.channels)), np.cumsum(squares, axis=0)])
        n_hist = len(self.history)
        end = np.arange(n_hist + 1, len(squares) + 1)
        start = np.maximum(0, end - self.window)
        # Counting from the very first sample, as the offline function does, until the window is full.
        seen_before = getattr(self, "_seen", 0)
        count = np.minimum(end - start, seen_before + np.arange(1, len(block) + 1))
        start = end - count
        rms = np.sqrt(np.maximum(0.0, cumulative[end] - cumulative[start]) / count[:, None])
        self.history = squares[-(self.window - 1):] if self.window > 1 else squares[:0]
        self._seen = seen_before + len(block)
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
              "scale_uv": Param(float, 1.0, "microvolts per raw unit")}

    def __init__(self, config=None, context=None) -> None:
        super().__init__(config, context)
        c = self.config
        try:
            self.chain = EmgChain(len(c["channels"]), c["rate_hz"], c["highpass_hz"], c["notch_hz"] or None, c["window"])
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
        for name, value in zip(self.config["channels"], rms[-1]):
            self.emit(Sample(sample.time_s, name, float(value), "uV"))
