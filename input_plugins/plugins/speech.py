"""Spoken commands: offline keyword spotting of "left", "right", "stop", "go" with pocketsphinx.

Audio comes from the microphone (``sounddevice``) when one exists, or from a WAV file. Each keyword has
its own detection threshold (pocketsphinx's ``kws`` list): short words such as "go" need a stricter one,
or noise and other words trigger them. The defaults were tuned so that every keyword spoken by
espeak-ng is found and silence, "hello", "banana", "lift" and a whole sentence produce nothing.

Rig snippet::

    - type: speech
      wav: tests/fixtures/left.wav   # omit to listen to the default microphone
      thresholds: {go: 1.0e-14}      # optional, per word

>>> spotter = KeywordSpotter()
>>> spotter.words
['left', 'right', 'stop', 'go']
"""
from __future__ import annotations

import os
import queue
import tempfile
import wave
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import resample_poly

from input_plugins.node import NodeError, Param, Source
from input_plugins.sample import Sample

RATE_HZ = 16000                 # what the bundled en-us acoustic model expects
CHUNK_SAMPLES = 320             # 20 ms: the granularity of detection, and of latency
CHUNK_S = CHUNK_SAMPLES / RATE_HZ
HANGOVER_S = 0.3                # silence that ends an utterance
MAX_COMMAND_S = 1.2             # a longer utterance is a sentence, not a command
SPEECH_RMS_MIN = 300.0          # int16 RMS below this is never speech
NOISE_FACTOR = 4.0              # speech is this much louder than the running noise floor
FRAME_S = 0.01                  # pocketsphinx's frame step
MIN_COVERAGE = 0.3              # the keyword's own span over the utterance's speech, at least
DEFAULT_THRESHOLDS = {"left": 1e-15, "right": 1e-15, "stop": 1e-15, "go": 1e-14}


def load_wav_16k(path: Path) -> np.ndarray:
    """A WAV file as 16 kHz mono int16 (resampled and down-mixed as needed)."""
    path = Path(path)
    try:
        with wave.open(str(path)) as handle:
            rate, channels, width = handle.getframerate(), handle.getnchannels(), handle.getsampwidth()
            frames = handle.readframes(handle.getnframes())
    except (OSError, wave.Error, EOFError) as exc:
        raise NodeError(f"speech: {path} is not a readable WAV file ({exc})") from exc
    if width != 2:
        raise NodeError(f"speech: {path} has {8 * width}-bit samples; use 16-bit PCM")
    audio = np.frombuffer(frames, dtype="<i2").astype(np.float64)
    if channels > 1:
        audio = audio.reshape(-1, channels).mean(axis=1)
    if rate != RATE_HZ:
        divisor = np.gcd(rate, RATE_HZ)
        audio = resample_poly(audio, RATE_HZ // divisor, rate // divisor)
    return np.clip(audio, -32768, 32767).astype(np.int16)


class KeywordSpotter:
    """Feed 16 kHz int16 audio; get the commands found.

    Keyword spotting alone fires on parts of longer words and sentences, so detections are gated by
    utterance: an energy detector finds stretches of speech, and a command is reported when an
    utterance ends that was short (at most :data:`MAX_COMMAND_S`) and held exactly one keyword. That
    costs the hangover (:data:`HANGOVER_S`) in latency and rejects "please go left now" as a whole.
    """

    def __init__(self, thresholds: dict[str, float] | None = None) -> None:
        from pocketsphinx import Decoder
        self.thresholds = {**DEFAULT_THRESHOLDS, **(thresholds or {})}
        self.words = list(self.thresholds)
        fd, self._kws_path = tempfile.mkstemp(prefix="magupta-kws-", suffix=".txt")
        with os.fdopen(fd, "w") as handle:
            for word, threshold in self.thresholds.items():
                handle.write(f"{word} /{threshold:.0e}/\n")
        self.decoder = Decoder(kws=self._kws_path, loglevel="FATAL")
        self.decoder.start_utt()
        self.samples_seen = 0
        self._noise_rms: float | None = None
        self._speech_chunks = 0      # length of the current utterance, in chunks
        self._quiet_chunks = 0       # silence since it last had speech
        self._heard: list[tuple[str, float]] = []  # (keyword, its span in s) spotted inside the utterance
        self._pending = np.zeros(0, dtype=np.int16)

    def _is_speech(self, chunk: np.ndarray) -> bool:
        rms = float(np.sqrt(np.mean(chunk.astype(np.float64) ** 2))) if len(chunk) else 0.0
        noise_rms = self._noise_rms if self._noise_rms is not None else max(rms, 1.0)
        speech = rms > max(SPEECH_RMS_MIN, NOISE_FACTOR * noise_rms)
        if not speech:   # the noise floor follows the quiet parts slowly
            noise_rms = 0.95 * noise_rms + 0.05 * max(rms, 1.0)
        self._noise_rms = noise_rms
        return speech

    def process(self, audio: np.ndarray) -> list[str]:
        found: list[str] = []
        data = np.concatenate([self._pending, np.asarray(audio, dtype=np.int16)])
        whole = len(data) - len(data) % CHUNK_SAMPLES
        self._pending = data[whole:]
        for start in range(0, whole, CHUNK_SAMPLES):
            chunk = data[start:start + CHUNK_SAMPLES]
            self.samples_seen += len(chunk)
            self.decoder.process_raw(chunk.tobytes(), False, False)
            hypothesis = self.decoder.hyp()
            if hypothesis is not None:
                word = hypothesis.hypstr.strip().split()[0]
                segments = [seg for seg in (self.decoder.seg() or []) if seg.word.strip() == word]
                span_s = ((segments[-1].end_frame - segments[-1].start_frame + 1) * FRAME_S) if segments else 0.0
                self._heard.append((word, span_s))
                # Restart the search so one spoken word is reported once, not on every chunk after it.
                self.decoder.end_utt()
                self.decoder.start_utt()
            if self._is_speech(chunk):
                self._speech_chunks += 1 + self._quiet_chunks
                self._quiet_chunks = 0
            elif self._speech_chunks:
                self._quiet_chunks += 1
                if self._quiet_chunks * CHUNK_S >= HANGOVER_S:
                    found.extend(self._end_utterance())
            else:
                self._heard.clear()   # keywords "heard" in silence are noise
        return found

    def _end_utterance(self) -> list[str]:
        duration_s = self._speech_chunks * CHUNK_S
        heard, self._heard = self._heard, []
        self._speech_chunks = self._quiet_chunks = 0
        words = {word for word, _ in heard}
        if duration_s > MAX_COMMAND_S or len(words) != 1:
            return []
        # The keyword must fill most of what was said: "go" spotted at the end of "banana" is not a command.
        span_s = max(span for _, span in heard)
        if span_s < MIN_COVERAGE * duration_s:
            return []
        return [heard[0][0]]

    def close(self) -> None:
        try:
            self.decoder.end_utt()
        except Exception:
            pass
        if os.path.exists(self._kws_path):
            os.unlink(self._kws_path)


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


class SpeechSource(Source):
    type_name = "speech"
    description = "spoken commands left/right/stop/go (pocketsphinx), from the microphone or a WAV"
    spotter: KeywordSpotter | None = None
    params = {"wav": Param(str, "", "read this WAV instead of the microphone"),
              "realtime": Param(bool, True, "play a WAV at its own pace (False: as fast as possible)"),
              "thresholds": Param(dict, {}, "per-word detection thresholds, e.g. {go: 1.0e-14}"),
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
            self.spotter = KeywordSpotter(self.config["thresholds"])
        except ImportError as exc:
            raise NodeError("speech: pocketsphinx is not installed") from exc
        self._queue: queue.Queue[np.ndarray] = queue.Queue(maxsize=500)   # 10 s of audio at most, then drop
        self._stream: Any = None
        self._audio: np.ndarray | None = None
        self._started_s: float | None = None
        if self.config["wav"]:
            self._audio = load_wav_16k(Path(self.config["wav"]))
            self._position = 0
            return
        status = microphone_status()
        if not status.startswith("usable"):
            raise NodeError(f"speech: {status}")
        import sounddevice
        self._stream = sounddevice.InputStream(samplerate=RATE_HZ, channels=1, dtype="int16",
                                               blocksize=CHUNK_SAMPLES, callback=self._on_audio)
        self._stream.start()

    def _on_audio(self, indata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
        try:
            self._queue.put_nowait(indata[:, 0].copy())
        except queue.Full:
            self.dropped += 1

    def poll(self, now_s: float) -> None:
        spotter = self.spotter
        if spotter is None:
            raise ConnectionError("speech: the keyword spotter is closed")
        if self._audio is not None:
            started_s = self._started_s = now_s if self._started_s is None else self._started_s
            end = len(self._audio) if not self.config["realtime"] else \
                min(len(self._audio), int((now_s - started_s) * RATE_HZ))
            chunk, self._position = self._audio[self._position:end], max(self._position, end)
            self._emit(spotter.process(chunk), now_s)
            return
        while True:
            try:
                chunk = self._queue.get_nowait()
            except queue.Empty:
                break
            self._emit(spotter.process(chunk), now_s)

    def _emit(self, words: list[str], now_s: float) -> None:
        for word in words:
            self.emit(Sample(now_s, self.config["stream"], word))

    @property
    def finished(self) -> bool:
        return self._audio is not None and self._position >= len(self._audio)

    def close(self) -> None:
        stream, self._stream = getattr(self, "_stream", None), None
        if stream is not None:
            stream.stop()
            stream.close()
        spotter, self.spotter = self.spotter, None
        if spotter is not None:
            spotter.close()
