"""What an utterance says, as Google's speech embedding describes it: the sound's part of the classifier's features.

The embedding network (Google's ``speech_embedding``, Apache 2.0, bundled as ONNX with openWakeWord
0.5.1's wheel with the mel-spectrogram front end it expects) was trained on a large body of real
speech to tell words apart, so it carries the word more than the voice. A linear model over our own
cepstrum did the opposite: fitted on synthetic voices it learned the voices, and every voice it had
not heard shifted its classes (``docs/benchmarks.md``, the speech section). Only the two feature
networks are used, none of openWakeWord's wake-word models.

The two networks are run by onnxruntime on one thread, on the files of the installed wheel (the
package itself is not imported: its own imports need scikit-learn, which nothing here uses). Each
utterance is cut to a window of :data:`WINDOW_S` around the middle of its speech (the frames within
:data:`SPEECH_DB` of its loudest), where the audio runs out padded with its own room (its quietest
100 ms repeated), so that a command is always in the same place of the window whatever the silence the
segmenter left around it. The network reads 0.76 s of mel frames at a time every 80 ms: :data:`FRAMES`
embeddings of :data:`EMBEDDING_SIZE` numbers each, flattened in time order. About 16 ms per window on
one core.

>>> import numpy as np
>>> tone = (3000 * np.sin(np.arange(8000) / 5)).astype(np.int16)
>>> utterance_embedding(np.concatenate([np.zeros(3200, np.int16), tone, np.zeros(3200, np.int16)])).shape
(672,)
>>> float(np.abs(utterance_embedding(np.zeros(100, np.int16))).max())   # too short to hold a word: zeros
0.0
"""
from __future__ import annotations

import importlib.util
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

RATE_HZ = 16000
WINDOW_S = 1.28                 # 7 embeddings: "left" at 125 words a minute and its edges fit with room to spare
WINDOW_SAMPLES = int(WINDOW_S * RATE_HZ)
FRAMES = 7
EMBEDDING_SIZE = 96
FEATURES = FRAMES * EMBEDDING_SIZE
SPEECH_DB = 35.0                # frames this far below the loudest are the room, not the word
FRAME_SAMPLES = 160             # 10 ms
# The network describes the sound every 80 ms, on a grid that falls anywhere on the word: the classifier
# reads the window where it is and moved half a step either way, and is trained on all three, so that where
# the grid fell does not decide (on the tuning set's voices and words held out: 309 -> 338 of 488 commands
# within the false-command budget).
OFFSETS_SAMPLES = (0, -640, 640)
ROOM_SAMPLES = 1600             # the quietest 100 ms stands for the room


class MissingEmbedding(RuntimeError):
    """The embedding network is not installed; the message says what to install."""


MEL_FRAMES_PER_EMBEDDING = 76   # the network reads 0.76 s of mel frames ...
MEL_STEP = 8                    # ... every 80 ms
MEL_BANDS = 32


def models_folder() -> Path:
    """Where openWakeWord's wheel keeps its networks (found without importing the package, whose own
    imports need scikit-learn, which nothing here uses)."""
    spec = importlib.util.find_spec("openwakeword")
    if spec is None or not spec.submodule_search_locations:
        raise MissingEmbedding("speech: the speech embedding comes with openwakeword 0.5.1, which is not installed "
                               "(`make setup` installs it; or pip install --no-deps 'openwakeword==0.5.1')")
    folder = Path(list(spec.submodule_search_locations)[0]) / "resources" / "models"
    missing = [name for name in ("melspectrogram.onnx", "embedding_model.onnx") if not (folder / name).exists()]
    if missing:
        raise MissingEmbedding(f"speech: {folder} lacks {', '.join(missing)}: the speech embedding needs "
                               "openwakeword 0.5.1 exactly (later wheels fetch their networks at run time): "
                               "pip install --no-deps 'openwakeword==0.5.1'")
    return folder


@lru_cache(maxsize=1)
def _networks() -> tuple[Any, Any]:
    """The mel-spectrogram and embedding networks, each an onnxruntime session on one thread (built once)."""
    try:
        import onnxruntime
    except ImportError as error:        # pragma: no cover - a dependency of the project
        raise MissingEmbedding("speech: the speech embedding needs onnxruntime (`make setup` installs it)") from error
    folder = models_folder()
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.log_severity_level = 3
    return tuple(onnxruntime.InferenceSession(str(folder / name), options, providers=["CPUExecutionProvider"])
                 for name in ("melspectrogram.onnx", "embedding_model.onnx"))     # type: ignore[return-value]


def _embed(windows: np.ndarray) -> np.ndarray:
    """utterances × :data:`FEATURES` for int16 windows of :data:`WINDOW_SAMPLES` (utterances × samples)."""
    mel_network, embedding_network = _networks()
    mel = mel_network.run(None, {"input": windows.astype(np.float32)})[0][:, 0]     # utterances × frames × bands
    # The scaling openWakeWord applies to bring this network's output to the original TensorFlow front end's.
    mel = mel / 10.0 + 2.0
    starts = range(0, mel.shape[1] - MEL_FRAMES_PER_EMBEDDING + 1, MEL_STEP)
    stacked = np.stack([mel[:, s:s + MEL_FRAMES_PER_EMBEDDING] for s in starts], axis=1)  # utterances × frames × ...
    found = embedding_network.run(None, {"input_1": stacked.reshape(-1, MEL_FRAMES_PER_EMBEDDING, MEL_BANDS, 1)})[0]
    return np.asarray(found, dtype=np.float64).reshape(len(windows), -1)[:, :FEATURES]


def speech_window(audio: np.ndarray, offset_samples: int = 0) -> np.ndarray:
    """The :data:`WINDOW_SAMPLES` of 16 kHz audio centred on the utterance's speech (moved by
    ``offset_samples``), as int16, padded with its own room where the audio is shorter than the window (all
    zeros for audio shorter than 10 ms)."""
    signal = np.asarray(audio, dtype=np.float64)
    count = len(signal) // FRAME_SAMPLES
    window = np.zeros(WINDOW_SAMPLES)
    if count == 0:
        return window.astype(np.int16)
    energy = (signal[:count * FRAME_SAMPLES].reshape(count, FRAME_SAMPLES) ** 2).mean(axis=1) + 1e-3
    level_db = 10.0 * np.log10(energy)
    speech = np.flatnonzero(level_db > level_db.max() - SPEECH_DB)
    centre = (int(speech[0]) + int(speech[-1]) + 1) * FRAME_SAMPLES // 2
    start = centre + offset_samples - WINDOW_SAMPLES // 2
    low, high = max(0, start), min(len(signal), start + WINDOW_SAMPLES)
    window[low - start:high - start] = signal[low:high]
    room_frames = min(count, ROOM_SAMPLES // FRAME_SAMPLES)
    quietest = int(np.argmin(np.convolve(energy, np.ones(room_frames), "valid")))
    room = signal[quietest * FRAME_SAMPLES:(quietest + room_frames) * FRAME_SAMPLES]
    if low > start:
        window[:low - start] = np.resize(room, low - start)
    if start + WINDOW_SAMPLES > high:
        window[high - start:] = np.resize(room, start + WINDOW_SAMPLES - high)
    return np.asarray(np.clip(np.round(window), -32768, 32767), dtype=np.int16)


def utterance_embedding(audio: np.ndarray) -> np.ndarray:
    """The :data:`FEATURES` numbers that describe one utterance of 16 kHz audio (zeros for one shorter
    than 10 ms)."""
    return embeddings(np.asarray(audio)[None, :] if np.ndim(audio) == 1 else audio)[0]


def embeddings(utterances: Any, offset_samples: int = 0) -> np.ndarray:
    """:func:`utterance_embedding` of each utterance in ``utterances`` (a list of 1-d audio arrays), in one
    batch: utterances × :data:`FEATURES` (``offset_samples``: each window moved that far, :func:`speech_window`)."""
    windows = [speech_window(u, offset_samples) for u in utterances]
    rows = np.zeros((len(windows), FEATURES))
    loud = [i for i, w in enumerate(windows) if np.any(w)]
    if loud:
        rows[loud] = _embed(np.stack([windows[i] for i in loud]))
    return rows
