"""Takes recorded from a live node of the input graph: a rig's ``marker_source`` (a tracker's stream or a file).

>>> from input_plugins.sample import Sample
>>> class Stream:                       # anything with connect/disconnect and a stated (or no) rate
...     stated_rate_hz = 50.0
...     def connect(self, listener): self.listener = listener
...     def disconnect(self, listener): self.listener = None
>>> stream = Stream()
>>> capture = StreamCapture(stream, seconds=0.1)
>>> capture.begin(0)
>>> for k in range(8):
...     stream.listener(Sample(k / 50, "mocap.points", np.zeros((4, 3)), "mm"))
>>> capture.frames, capture.recorded(0.0), capture.take().shape
(5, 5, (5, 4, 3))
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from input_plugins.sample import Sample


class PointSource(Protocol):
    """What a take is recorded from: a node's listeners, and the frame rate it states (None for a stream)."""

    @property
    def stated_rate_hz(self) -> float | None: ...

    def connect(self, listener: Callable[[Sample], None]) -> Any: ...

    def disconnect(self, listener: Callable[[Sample], None]) -> Any: ...


class StreamCapture:
    """Every ``mocap.points`` frame the node emits while a take runs, until ``seconds`` of frames are in. The
    graph may run in its own thread; the frames are handed over under a lock. A file source states its rate; a
    stream's is measured from the samples' times."""

    def __init__(self, node: PointSource, seconds: float, nominal_rate_hz: float = 60.0) -> None:
        self.node, self.seconds = node, seconds
        stated_hz = node.stated_rate_hz                          # a file source knows its rate
        self._rate_known = stated_hz is not None
        self.rate_hz = float(stated_hz) if stated_hz is not None else nominal_rate_hz
        self._lock = threading.Lock()
        self._frames: list[np.ndarray] = []
        self._times: list[float] = []
        self._recording = False
        node.connect(self._on_sample)

    @property
    def frames(self) -> int:
        return int(round(self.seconds * self.rate_hz))

    def begin(self, trial: int) -> None:
        with self._lock:
            self._frames, self._times, self._recording = [], [], True

    def _on_sample(self, sample: Sample) -> None:
        if sample.stream != "mocap.points":
            return
        with self._lock:
            if self._recording:
                self._frames.append(np.asarray(sample.value, dtype=float).reshape(-1, 3))
                self._times.append(sample.time_s)
                span = self._times[-1] - self._times[0]
                if not self._rate_known and len(self._times) > 10 and span > 0:
                    self.rate_hz = round((len(self._times) - 1) / span, 1)   # so the take lasts its seconds
                self._recording = len(self._frames) < self.frames

    def recorded(self, elapsed_s: float) -> int:
        with self._lock:
            return len(self._frames)

    def take(self) -> np.ndarray:
        """The take as (frames, channels, 3), NaN where a frame had fewer points; the rate from the stream."""
        with self._lock:
            frames = list(self._frames)
        channels = max((len(f) for f in frames), default=0)
        out = np.full((len(frames), channels, 3), np.nan)
        for k, f in enumerate(frames):
            out[k, :len(f)] = f
        return out

    def latest(self, frame: int) -> np.ndarray:
        with self._lock:
            return self._frames[-1] if self._frames else np.zeros((0, 3))

    def close(self) -> None:
        """Leave the node: a closed assistant must not keep receiving (and a new one would listen twice)."""
        self.node.disconnect(self._on_sample)
