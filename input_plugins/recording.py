"""Record every source sample to an append-only file, and replay it as a source.

The file is the wire format (:mod:`input_plugins.wire`): a hello frame, then one frame per sample. Frames
are handed to the OS every 0.2 s (:class:`durable.Appender`) and synced to disk every second, so a killed process
loses at most 0.2 s, a power cut at most the last second, and nothing before is corrupted; a torn last frame is
ignored.

Rig snippet (replay instead of live devices)::

    graph:
      type: bus
      inputs:
        - type: replay
          path: sessions/2026-12-14/input.mgrec
          speed: 1.0        # 0 = as fast as possible
"""
from __future__ import annotations

from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path

from durable import Appender
from input_plugins.node import NodeError, Param, Sink, Source
from input_plugins.sample import Sample
from input_plugins.wire import FrameDecoder, WireError, check_hello, encode, hello, message_sample, sample_message


class Recorder:
    """Appends samples to ``path``; call ``close()`` at the end (a crash without it loses <= 1 s)."""

    def __init__(self, path: Path, rig: str = "") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        self._file = Appender(self.path, binary=True)
        if fresh:
            self._file.write(encode(hello("recording", rig=rig,
                                          started=datetime.now(timezone.utc).isoformat(timespec="seconds"))))
        self.count = 0

    def write(self, sample: Sample) -> None:
        self._file.write(encode(sample_message(sample)))
        self.count += 1

    def close(self) -> None:
        self._file.close()


def read_recording(path: Path) -> tuple[list[Sample], int]:
    """Every sample in a recording and how many frames were dropped (corrupt or torn)."""
    path = Path(path)
    decoder = FrameDecoder()
    try:
        messages = decoder.feed(path.read_bytes())
    except OSError as exc:
        raise NodeError(f"recording {path} cannot be read: {exc.strerror}") from exc
    except WireError as exc:
        raise NodeError(f"recording {path} is damaged: {exc}") from exc
    if not messages:
        raise NodeError(f"recording {path} is empty or not a Magupta recording")
    try:
        check_hello(messages[0], "recording")
    except WireError as exc:
        raise NodeError(f"{path}: {exc}") from exc
    samples, dropped = [], decoder.dropped + (1 if decoder.pending_bytes else 0)
    for message in messages[1:]:
        try:
            samples.append(message_sample(message))
        except WireError:
            dropped += 1
    return samples, dropped


class RecorderSink(Sink):
    type_name = "recorder"
    description = "appends every sample it receives to a recording file"
    params = {"path": Param(str, "", "the recording file", required=True)}

    def open(self) -> None:
        self.recorder = Recorder(Path(self.config["path"]))

    def on_sample(self, sample: Sample) -> None:
        if getattr(self, "recorder", None) is not None:
            self.recorder.write(sample)

    def close(self) -> None:
        if getattr(self, "recorder", None) is not None:
            self.recorder.close()


class ReplaySource(Source):
    type_name = "replay"
    description = "replays a recording at recorded speed (or as fast as possible)"
    params = {"path": Param(str, "", "the recording file", required=True),
              "speed": Param(float, 1.0, "1 = recorded speed, 2 = twice as fast, 0 = as fast as possible"),
              "loop": Param(bool, False, "start again at the end")}

    def open(self) -> None:
        self.samples, self.dropped = read_recording(Path(self.config["path"]))
        self._iterator: Iterator[Sample] | None = None
        self._start_wall: float | None = None
        self.finished = False

    def poll(self, now_s: float) -> None:
        if not self.samples:
            self.finished = True
        if self.finished:
            return
        if self._start_wall is None:
            self._start_wall, self._index = now_s, 0
        first = self.samples[0].time_s
        speed = self.config["speed"]
        while self._index < len(self.samples):
            sample = self.samples[self._index]
            due_s = self._start_wall + (sample.time_s - first) / speed if speed > 0 else now_s
            if due_s > now_s:
                break
            # Re-stamp with the replay clock, so the game sees fresh signals with their recorded spacing.
            self.emit(Sample(due_s, sample.stream, sample.value, sample.unit, sample.channels))
            self._index += 1
        if self._index >= len(self.samples):
            if self.config["loop"]:
                self._start_wall = None
            else:
                self.finished = True
