"""Spoken commands "left", "right", "stop", "go", offline with pocketsphinx's bundled en-us model.

Audio comes from the microphone (``sounddevice``) when one exists, or from a WAV file. The chain:

1. ``speech_segmenter``: energy finds each utterance (what was said between silences);
2. ``speech_recogniser``: the utterance is decoded against the command grammar, the dictionary's near
   words and a free phone loop, and a classifier (``speech_classifier``) weighs those decodes' ratios
   with the utterance's sound; a command is accepted only when it is the classifier's most probable
   class and its probability passes that word's threshold. Anything longer than :data:`MAX_COMMAND_S`
   is a sentence, not a command, and is not decoded at all ("please turn left" is no command; "left" alone is).

A command is known :data:`~input_plugins.plugins.speech_segmenter.HANGOVER_S` after the word ends, plus
the decoding time. Recognition runs in a worker thread of its own, fed through a bounded queue, so
neither the input graph's thread (which polls the motion capture) waits for it nor it for the graph;
what does not fit in the queue is dropped and counted.

Rig snippet::

    - type: speech
      wav: tests/fixtures/left.wav   # omit to listen to the default microphone

>>> spotter = CommandSpotter()
>>> spotter.words
['left', 'right', 'stop', 'go']
>>> spotter.process(np.zeros(16000, dtype=np.int16))
[]
>>> spotter.close()
"""
from __future__ import annotations

import queue
import threading
import wave
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import resample_poly

from input_plugins.node import NodeError, Param, Source
from input_plugins.plugins.speech_recogniser import COMMANDS, CommandRecogniser, Verdict
from input_plugins.plugins.speech_segmenter import (
    RATE_HZ,
    Continued,
    Ended,
    Paused,
    Resumed,
    Started,
    UtteranceSegmenter,
)
from input_plugins.plugins.speech_thresholds import Threshold
from input_plugins.sample import Sample

CHUNK_SAMPLES = 320             # 20 ms: what a sound card delivers at a time
MIN_COMMAND_S = 0.1             # shorter is a click or a breath
MAX_COMMAND_S = 1.0             # longer is a sentence
QUEUE_BLOCKS = 250              # 5 s of 20 ms blocks waiting for the recogniser, at most


class WavError(ValueError):
    """A file that cannot be read as 16-bit PCM audio; the message names the file and the fix."""


def load_wav_16k(path: Path) -> np.ndarray:
    """A 16-bit PCM WAV file of any rate, mono or multi-channel, as 16 kHz mono int16."""
    path = Path(path)
    try:
        with wave.open(str(path)) as handle:
            rate, channels, width = handle.getframerate(), handle.getnchannels(), handle.getsampwidth()
            frames = handle.readframes(handle.getnframes())
    except (OSError, wave.Error, EOFError) as exc:
        raise WavError(f"speech: {path} is not a readable 16-bit PCM WAV file ({exc}); "
                       f"convert it, e.g. `sox {path} -b 16 out.wav`") from exc
    if width != 2:
        raise WavError(f"speech: {path} has {8 * width}-bit samples; convert it to 16-bit PCM, "
                       f"e.g. `sox {path} -b 16 out.wav`")
    audio = np.frombuffer(frames, dtype="<i2").astype(np.float64)
    if channels > 1:
        audio = audio[: len(audio) - len(audio) % channels].reshape(-1, channels).mean(axis=1)
    if rate != RATE_HZ:
        divisor = np.gcd(rate, RATE_HZ)
        audio = resample_poly(audio, RATE_HZ // divisor, rate // divisor)
    return np.clip(np.round(audio), -32768, 32767).astype(np.int16)


@dataclass(frozen=True)
class Command:
    word: str
    end_s: float                # stream time the word ended
    known_s: float              # stream time the end of the utterance was known (end_s + hangover)
    verdict: Verdict


class CommandSpotter:
    """Feed 16 kHz int16 audio in blocks of any size; get the :class:`Command` s heard, in order.

    Times are seconds of audio since the first sample fed.
    """

    def __init__(self, thresholds: dict[str, Threshold] | None = None,
                 recogniser: CommandRecogniser | None = None) -> None:
        """``recogniser``: share one (and its decoder) between spotters; it is then not closed with them."""
        self._owns_recogniser = recogniser is None
        self.recogniser = recogniser if recogniser is not None else CommandRecogniser(thresholds)
        self.words = list(COMMANDS)
        self.segmenter = UtteranceSegmenter()
        self._utterance: list[np.ndarray] = []
        self._kept_samples = 0
        self._early: Verdict | None = None          # decoded at the pause, valid unless speech resumes
        self._speech_start_s = 0.0
        self._decoded = False
        self.verdicts: list[Verdict] = []          # every decoded utterance's, for the benchmark

    @property
    def samples_seen(self) -> int:
        return self.segmenter.frames_seen * 160

    def process(self, audio: np.ndarray) -> list[Command]:
        found: list[Command] = []
        for event in self.segmenter.feed(audio):
            if isinstance(event, Started):
                self._utterance, self._kept_samples = [event.audio], len(event.audio)
            elif isinstance(event, Continued):
                # Past the longest command nothing more is kept: the utterance will be refused anyway.
                if self._kept_samples <= (MAX_COMMAND_S + 1.0) * RATE_HZ:
                    self._utterance.append(event.audio)
                    self._kept_samples += len(event.audio)
            elif isinstance(event, Paused):
                # Decode now, during the rest of the hangover: the command is ready when the utterance ends.
                speech_s = event.speech_end_s - self._speech_start_s
                self._decoded = True
                self._early = self.recogniser.recognise(np.concatenate(self._utterance)) \
                    if MIN_COMMAND_S <= speech_s <= MAX_COMMAND_S else None
            elif isinstance(event, Resumed):
                self._early, self._decoded = None, False
            elif isinstance(event, Ended):
                command = self._end(event)
                if command is not None:
                    found.append(command)
            if isinstance(event, Started):
                self._speech_start_s = event.speech_start_s
                self._early, self._decoded = None, False
        return found

    def _end(self, event: Ended) -> Command | None:
        self._utterance = []
        verdict, self._early = self._early, None
        if not self._decoded or not MIN_COMMAND_S <= event.speech_s <= MAX_COMMAND_S or verdict is None:
            return None
        self.verdicts.append(verdict)
        if verdict.word is None:
            return None
        return Command(verdict.word, event.speech_end_s, event.ended_s, verdict)

    def flush(self) -> list[Command]:
        """End the stream: silence long enough to close an utterance still open."""
        return self.process(np.zeros(int(RATE_HZ * 0.5), dtype=np.int16))

    def close(self) -> None:
        if self._owns_recogniser:
            self.recogniser.close()


class RecognitionWorker:
    """A thread that runs a :class:`CommandSpotter` on audio blocks from a bounded queue.

    ``put`` never blocks: a block that does not fit is dropped and counted in ``dropped``.
    """

    def __init__(self, spotter: CommandSpotter, max_blocks: int = QUEUE_BLOCKS) -> None:
        self.spotter = spotter
        self.audio: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=max_blocks)
        self.commands: queue.Queue[Command] = queue.Queue()
        self.dropped = 0
        self.failure: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="speech-recogniser", daemon=True)
        self._thread.start()

    def put(self, block: np.ndarray) -> bool:
        try:
            self.audio.put_nowait(block)
            return True
        except queue.Full:
            self.dropped += 1
            return False

    def _run(self) -> None:
        while True:
            block = self.audio.get()
            try:
                if block is None:
                    return
                for command in self.spotter.process(block):
                    self.commands.put(command)
            except BaseException as exc:   # reported to the graph by the next poll
                self.failure = exc
                return
            finally:
                self.audio.task_done()

    def idle(self) -> bool:
        return self.audio.unfinished_tasks == 0

    def take(self) -> list[Command]:
        if self.failure is not None:
            raise ConnectionError(f"speech: the recogniser failed: {self.failure}")
        taken = []
        while True:
            try:
                taken.append(self.commands.get_nowait())
            except queue.Empty:
                return taken

    def stop(self) -> None:
        while True:
            try:
                self.audio.put(None, timeout=0.5)
                break
            except queue.Full:
                try:
                    self.audio.get_nowait()
                    self.audio.task_done()
                except queue.Empty:
                    pass
        self._thread.join(timeout=5.0)


def microphone_status() -> str:
    try:
        import sounddevice
    except OSError as exc:            # the module imports, but PortAudio itself is missing
        return f"library missing: {exc}"
    except ImportError:
        return "library missing: sounddevice"
    try:
        device = sounddevice.query_devices(kind="input")
    except Exception:
        return "device not found: no microphone"
    return f"usable (microphone {device['name']})"


def _thresholds(config: dict) -> dict[str, Threshold]:
    try:
        return {word: Threshold(**values) for word, values in config.items()}
    except TypeError as exc:
        raise NodeError(f"speech: thresholds must map a word to {{probability: …}}, not {config!r}") from exc


class SpeechSource(Source):
    type_name = "speech"
    description = "spoken commands left/right/stop/go (pocketsphinx), from the microphone or a WAV"
    spotter: CommandSpotter | None = None
    params = {"wav": Param(str, "", "read this WAV instead of the microphone"),
              "realtime": Param(bool, True, "play a WAV at its own pace, recognised in a worker thread "
                                            "(False: the whole file at once, in the poll)"),
              "thresholds": Param(dict, {}, "per-word thresholds, e.g. {go: {probability: 0.8}}"),
              "stream": Param(str, "speech.command", "the stream name of the commands")}

    @classmethod
    def probe(cls) -> str:
        try:
            import pocketsphinx  # noqa: F401
        except ImportError:
            return "library missing: pocketsphinx"
        status = microphone_status()
        return status if status.startswith("usable") else f"usable from WAV files only ({status})"

    def open(self) -> None:
        try:
            self.spotter = CommandSpotter(_thresholds(self.config["thresholds"]))
        except ImportError as exc:
            raise NodeError("speech: pocketsphinx is not installed") from exc
        except ValueError as exc:
            raise NodeError(str(exc)) from exc
        self._stream: Any = None
        self._audio: np.ndarray | None = None
        self._started_s: float | None = None
        self.worker: RecognitionWorker | None = None
        if self.config["wav"]:
            try:
                self._audio = load_wav_16k(Path(self.config["wav"]))
            except WavError as exc:
                raise NodeError(str(exc)) from exc
            self._position, self._flushed = 0, False
            if self.config["realtime"]:
                self.worker = RecognitionWorker(self.spotter)
            return
        status = microphone_status()
        if not status.startswith("usable"):
            raise NodeError(f"speech: {status}")
        import sounddevice
        self.worker = RecognitionWorker(self.spotter)
        self._stream = sounddevice.InputStream(samplerate=RATE_HZ, channels=1, dtype="int16",
                                               blocksize=CHUNK_SAMPLES, callback=self._on_audio)
        self._stream.start()

    def _on_audio(self, indata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
        worker = self.worker
        if worker is not None and not worker.put(indata[:, 0].copy()):
            self.dropped += 1

    def poll(self, now_s: float) -> None:
        spotter = self.spotter
        if spotter is None:
            raise ConnectionError("speech: the spotter is closed")
        if self._audio is not None:
            started_s = self._started_s = now_s if self._started_s is None else self._started_s
            end = len(self._audio) if not self.config["realtime"] else \
                min(len(self._audio), int((now_s - started_s) * RATE_HZ))
            chunk, self._position = self._audio[self._position:end], max(self._position, end)
            if self.worker is None:
                words = spotter.process(chunk)
                if self._position >= len(self._audio):
                    words += spotter.flush()
                self._emit(words, now_s)
                return
            if len(chunk) and not self.worker.put(chunk):
                self.dropped += 1
            if self._position >= len(self._audio) and not self._flushed:
                self._flushed = self.worker.put(np.zeros(RATE_HZ // 2, dtype=np.int16))   # closes the last word
        if self.worker is not None:
            self._emit(self.worker.take(), now_s)

    def _emit(self, commands: list[Command], now_s: float) -> None:
        for command in commands:
            self.emit(Sample(now_s, self.config["stream"], command.word))

    @property
    def finished(self) -> bool:
        if self._audio is None or self._position < len(self._audio):
            return False
        return self.worker is None or self.worker.idle()

    def stats(self) -> dict[str, Any]:
        stats = super().stats()
        worker = getattr(self, "worker", None)
        if worker is not None:
            stats["queued_blocks"] = worker.audio.qsize()
        return stats

    def close(self) -> None:
        stream, self._stream = getattr(self, "_stream", None), None
        if stream is not None:
            stream.stop()
            stream.close()
        worker, self.worker = getattr(self, "worker", None), None
        if worker is not None:
            worker.stop()
        spotter, self.spotter = self.spotter, None
        if spotter is not None:
            spotter.close()
