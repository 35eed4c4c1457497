"""Utterances out of a stream of audio, by energy: where something was said, with a little silence around it.

A frame (10 ms) is speech when its RMS is above an absolute floor and well above the running noise floor.
An utterance starts at the first speech frame (with :data:`PREROLL_S` of the audio before it, so the
recogniser hears the quiet onset of "s" or "f" and some silence) and ends after :data:`HANGOVER_S` without
speech; after :data:`PAUSE_S` of it a ``Paused`` event lets the recogniser start on what was said (the
audio up to there) while the rest of the hangover decides whether it was all. The hangover is the one
delay a command cannot avoid: it must outlast the silent closure inside a word ("s-t-o-p", at most 70 ms
in espeak-ng's slowest speech) and stay short enough for a command to be honoured within 300 ms of the
word's end.

>>> import numpy as np
>>> seg = UtteranceSegmenter()
>>> tone = (3000 * np.sin(np.arange(8000) / 5)).astype(np.int16)          # half a second of "speech"
>>> events = seg.feed(np.concatenate([np.zeros(8000, np.int16), tone, np.zeros(8000, np.int16)]))
>>> [type(e).__name__ for e in events]
['Started', 'Continued', 'Paused', 'Continued', 'Ended']
>>> round(events[-1].speech_end_s, 2), round(events[-1].speech_s, 2)
(1.0, 0.5)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RATE_HZ = 16000
FRAME_SAMPLES = 160             # 10 ms
FRAME_S = FRAME_SAMPLES / RATE_HZ
PREROLL_S = 0.2                 # audio kept from before the first speech frame
HANGOVER_S = 0.15               # silence that ends an utterance
PAUSE_S = 0.06                  # silence after which the utterance may be decoded, ahead of its end
SPEECH_RMS_MIN = 300.0          # int16 RMS below this is never speech (about -41 dBFS)
NOISE_FACTOR = 4.0              # speech is this much (12 dB) above the running noise floor
NOISE_FOLLOW = 0.05             # how fast the noise floor follows the quiet frames (per frame)


@dataclass(frozen=True)
class Started:
    """Speech began; ``audio`` holds the pre-roll and the first speech frame."""
    audio: np.ndarray
    start_s: float              # stream time of the first sample in ``audio``
    speech_start_s: float       # stream time of the first speech frame


@dataclass(frozen=True)
class Continued:
    """More audio of the current utterance (speech or the silence inside the hangover)."""
    audio: np.ndarray


@dataclass(frozen=True)
class Paused:
    """:data:`PAUSE_S` of silence after speech: what was said so far (``Started`` and ``Continued`` up to
    here) can be decoded while the hangover decides whether the utterance is over."""
    speech_end_s: float


@dataclass(frozen=True)
class Resumed:
    """Speech again after a ``Paused``: a decode started there is void."""


@dataclass(frozen=True)
class Ended:
    """The utterance is over: ``HANGOVER_S`` of silence followed its last speech frame."""
    speech_start_s: float
    speech_end_s: float         # stream time just after the last speech frame
    ended_s: float              # stream time the end was known (speech end + hangover)

    @property
    def speech_s(self) -> float:
        return self.speech_end_s - self.speech_start_s


Event = Started | Continued | Paused | Resumed | Ended


class UtteranceSegmenter:
    """Feed int16 audio of any block size; get :class:`Started`, :class:`Continued` and :class:`Ended` events.

    Every sample of an utterance, from its pre-roll to the end of its hangover, is in exactly one
    ``Started`` or ``Continued`` event, in order.
    """

    def __init__(self, hangover_s: float = HANGOVER_S, preroll_s: float = PREROLL_S,
                 pause_s: float = PAUSE_S) -> None:
        self.hangover_frames = max(1, round(hangover_s / FRAME_S))
        self.pause_frames = min(self.hangover_frames, max(1, round(pause_s / FRAME_S)))
        self._paused = False
        self.preroll_frames = max(0, round(preroll_s / FRAME_S))
        self.frames_seen = 0
        self.noise_rms: float | None = None
        self._pending = np.zeros(0, dtype=np.int16)
        self._history: list[np.ndarray] = []          # the last pre-roll's frames while nothing is said
        self._in_utterance = False
        self._speech_start = self._last_speech = 0     # frame indices

    @property
    def in_utterance(self) -> bool:
        return self._in_utterance

    def _is_speech(self, frame: np.ndarray) -> bool:
        rms = float(np.sqrt(np.mean(frame.astype(np.float64) ** 2)))
        noise = self.noise_rms if self.noise_rms is not None else max(rms, 1.0)
        speech = rms > max(SPEECH_RMS_MIN, NOISE_FACTOR * noise)
        if not speech:
            noise += NOISE_FOLLOW * (max(rms, 1.0) - noise)
        self.noise_rms = noise
        return speech

    def feed(self, audio: np.ndarray) -> list[Event]:
        data = np.concatenate([self._pending, np.asarray(audio, dtype=np.int16)])
        whole = len(data) - len(data) % FRAME_SAMPLES
        self._pending = data[whole:]
        events: list[Event] = []
        run: list[np.ndarray] = []                      # frames of the current utterance in this call
        for start in range(0, whole, FRAME_SAMPLES):
            frame = data[start:start + FRAME_SAMPLES]
            index = self.frames_seen
            self.frames_seen += 1
            speech = self._is_speech(frame)
            if not self._in_utterance:
                if not speech:
                    self._history.append(frame)
                    del self._history[:-self.preroll_frames or len(self._history)]
                    continue
                preroll, self._history = self._history, []
                self._in_utterance = True
                self._speech_start = self._last_speech = index
                begin_s = (index - len(preroll)) * FRAME_S
                events.append(Started(np.concatenate(preroll + [frame]), begin_s, index * FRAME_S))
                continue
            run.append(frame)
            if speech:
                self._last_speech = index
                if self._paused:
                    events.append(Continued(np.concatenate(run)))
                    run = []
                    events.append(Resumed())
                    self._paused = False
            elif index - self._last_speech == self.pause_frames and not self._paused:
                events.append(Continued(np.concatenate(run)))
                run = []
                events.append(Paused((self._last_speech + 1) * FRAME_S))
                self._paused = True
            if not speech and index - self._last_speech >= self.hangover_frames:
                events.append(Continued(np.concatenate(run)))
                run = []
                events.append(Ended((self._speech_start) * FRAME_S, (self._last_speech + 1) * FRAME_S,
                                    (index + 1) * FRAME_S))
                self._in_utterance = self._paused = False
        if run:
            events.append(Continued(np.concatenate(run)))
        return events
