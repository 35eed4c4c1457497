"""A fixed-length description of one utterance's sound: its cepstrum resampled to a fixed number of steps.

The second stage of the speech recogniser (``speech_classifier``) compares utterances of different
lengths, so each is reduced to the same shape. White noise is first added :data:`NOISE_FLOOR_DB` below
the word's loudest part, so a quiet room and a noisy one look alike (the tuning set's rooms differ: a
word heard only in the noisy one must not be told by the room). Then mel-frequency cepstral coefficients
(25 ms Hamming windows every 10 ms, 26 mel bands between 133 and 6855 Hz as pocketsphinx's front end,
13 coefficients), trimmed to the frames within :data:`SPEECH_DB` of the loudest one and
:data:`ABOVE_ROOM_DB` above the room (the quietest tenth of the frames: the utterance has silence
around it), so that the word and not the room around it is described; the cepstral mean taken out
(the microphone's and the room's colour), the first coefficient replaced by the frame's energy against
the loudest frame (the gain does not matter), linearly resampled to :data:`STEPS` steps, with the
step-to-step differences, the first and last :data:`EDGE_FRAMES` frames as they are (where a word's
consonants are) and the word's log duration beside them.

>>> import numpy as np
>>> tone = 3000 * np.sin(np.arange(8000) / 5)
>>> utterance_features(np.concatenate([np.zeros(3200), tone, np.zeros(3200)])).shape == (FEATURES,)
True
>>> utterance_features(np.zeros(100)).shape      # shorter than one window: all zeros, not an error
(612,)
"""
from __future__ import annotations

import numpy as np
from scipy.fft import dct, rfft

RATE_HZ = 16000
WINDOW_SAMPLES = 400            # 25 ms
HOP_SAMPLES = 160               # 10 ms
FFT_SIZE = 512
MEL_BANDS = 26
LOW_HZ, HIGH_HZ = 133.0, 6855.0
CEPSTRA = 13
STEPS = 16
SPEECH_DB = 35.0                # frames this far below the loudest are the room, not the word
NOISE_FLOOR_DB = 30.0           # the room is made at least this loud against the word's loudest part
ABOVE_ROOM_DB = 6.0             # ... and so are frames less than this above the room's level
EDGE_FRAMES = 8                 # the word's first and last 80 ms, frame by frame
FEATURES = STEPS * CEPSTRA + (STEPS - 1) * CEPSTRA + 2 * EDGE_FRAMES * CEPSTRA + 1


def _mel(hz: np.ndarray) -> np.ndarray:
    return 2595.0 * np.log10(1.0 + hz / 700.0)


def _hz(mel: np.ndarray) -> np.ndarray:
    return 700.0 * (10.0 ** (mel / 2595.0) - 1.0)


def _filterbank() -> np.ndarray:
    edges = _hz(np.linspace(_mel(np.array(LOW_HZ)), _mel(np.array(HIGH_HZ)), MEL_BANDS + 2))
    bins = np.fft.rfftfreq(FFT_SIZE, 1.0 / RATE_HZ)
    bank = np.zeros((MEL_BANDS, len(bins)))
    for band in range(MEL_BANDS):
        low, centre, high = edges[band:band + 3]
        bank[band] = np.clip(np.minimum((bins - low) / (centre - low), (high - bins) / (high - centre)), 0.0, None)
    return bank


_FILTERBANK = _filterbank()
_WINDOW = np.hamming(WINDOW_SAMPLES)


def cepstrum(audio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frames × 13 MFCCs, frames' log energy) of 16 kHz audio."""
    signal = np.asarray(audio, dtype=np.float64)
    if len(signal) < WINDOW_SAMPLES:
        return np.zeros((0, CEPSTRA)), np.zeros(0)
    emphasised = np.append(signal[0], signal[1:] - 0.97 * signal[:-1])
    count = 1 + (len(emphasised) - WINDOW_SAMPLES) // HOP_SAMPLES
    index = np.arange(WINDOW_SAMPLES)[None, :] + HOP_SAMPLES * np.arange(count)[:, None]
    frames = emphasised[index] * _WINDOW
    power = np.abs(rfft(frames, FFT_SIZE)) ** 2
    log_energy = np.log(np.maximum((frames ** 2).sum(axis=1), 1e-3))
    log_mel = np.log(np.maximum(power @ _FILTERBANK.T, 1e-3))
    return dct(log_mel, type=2, axis=1, norm="ortho")[:, :CEPSTRA], log_energy


def with_noise_floor(audio: np.ndarray, below_peak_db: float = NOISE_FLOOR_DB) -> np.ndarray:
    """The audio with white noise added :data:`NOISE_FLOOR_DB` below its loudest 25 ms (a fixed seed: the
    same audio always gets the same noise), so a quiet room and a noisy one look alike: what is quieter
    than that (the tail of an "s" in a quiet room) is hidden in both."""
    signal = np.asarray(audio, dtype=np.float64)
    if len(signal) < WINDOW_SAMPLES:
        return signal
    energy = np.concatenate([[0.0], np.cumsum(signal ** 2)])
    peak_rms = float(np.sqrt(np.max(energy[WINDOW_SAMPLES:] - energy[:-WINDOW_SAMPLES]) / WINDOW_SAMPLES))
    noise = np.random.default_rng(0).normal(0.0, 1.0, len(signal))
    return signal + noise * peak_rms * 10.0 ** (-below_peak_db / 20.0)


def utterance_features(audio: np.ndarray, steps: int = STEPS, kept: int = CEPSTRA,
                       floor_db: float | None = NOISE_FLOOR_DB, edge_frames: int = EDGE_FRAMES) -> np.ndarray:
    """The :data:`FEATURES` numbers that describe one utterance (zeros for one too short to have any);
    ``steps``, ``kept`` (cepstra), ``floor_db`` and ``edge_frames`` other than the defaults are for trying
    other shapes."""
    size = steps * kept + (steps - 1) * kept + 2 * edge_frames * kept + 1
    cepstra, log_energy = cepstrum(audio if floor_db is None else with_noise_floor(audio, floor_db))
    if not len(cepstra):
        return np.zeros(size)
    to_log = np.log(10.0) / 10.0
    room = float(np.percentile(log_energy, 10))
    word = np.flatnonzero(log_energy > max(log_energy.max() - SPEECH_DB * to_log, room + ABOVE_ROOM_DB * to_log))
    if not len(word):
        word = np.array([int(np.argmax(log_energy))])
    first, last = int(word[0]), int(word[-1]) + 1
    cepstra, log_energy = cepstra[first:last, :kept], log_energy[first:last]
    cepstra = cepstra - cepstra.mean(axis=0)
    cepstra[:, 0] = log_energy - log_energy.max()
    at = np.linspace(0.0, len(cepstra) - 1, steps)
    fixed = np.stack([np.interp(at, np.arange(len(cepstra)), cepstra[:, k]) for k in range(kept)], axis=1)
    duration_s = (last - first) * HOP_SAMPLES / RATE_HZ
    return np.concatenate([fixed.ravel(), np.diff(fixed, axis=0).ravel(), _edge(cepstra, edge_frames, start=True),
                           _edge(cepstra, edge_frames, start=False), [np.log(duration_s)]])


def _edge(cepstra: np.ndarray, frames: int, start: bool) -> np.ndarray:
    """The first (or last) ``frames`` frames as they are, not resampled (a word shorter than that is
    padded with its own edge frame): a consonant's burst or nasal lasts a few frames, and a resampled
    word smears it ("go" and "dough", "go" and "goal" differ only there)."""
    edge = cepstra[:frames] if start else cepstra[-frames:]
    pad = np.repeat(edge[-1:] if start else edge[:1], frames - len(edge), axis=0)
    return (np.concatenate([edge, pad]) if start else np.concatenate([pad, edge])).ravel()
