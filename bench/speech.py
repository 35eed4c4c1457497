"""Speech-command benchmark: accuracy, latency and speed on words synthesized with espeak-ng.

Accuracy over four espeak-ng voices at three speaking rates: each command must be found exactly once,
and other words, sentences and near words ("light", "top", "leg", "no") must not produce a command.
Latency is measured from the end of the spoken word to the moment the command is known, fed in 20 ms
blocks as a sound card delivers them and processed at that pace, each block taking the time it took
here (so the decoding, started 60 ms into the silence, delays the command when it outlasts the rest of
the hangover); the audio-only figure leaves the processing time out. Speed is
audio time over processing time (x real time, one thread), compared with the energy segmentation
alone timed over the same audio in the same run. The classifier and its per-word thresholds were fitted
on the separate tuning set of ``bench/speech_tuning.py`` (other voices, rates, words and noise); its
figures (on voices held out of the classifier's training) are reported apart, as that fit measured them.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from input_plugins.plugins.speech import CHUNK_SAMPLES, CommandSpotter, load_wav_16k
from input_plugins.plugins.speech_recogniser import CommandRecogniser
from input_plugins.plugins.speech_segmenter import RATE_HZ, UtteranceSegmenter
from input_plugins.plugins.speech_thresholds import THRESHOLDS, TUNING

COMMANDS = ["left", "right", "stop", "go"]
OTHER = ["hello", "banana", "lift", "yes", "one two three", "please turn the lights on tomorrow morning",
         "the weather is nice today", "let it go now"]
NEAR = ["light", "top", "leg", "no"]
VOICES = ["en", "en-us", "en+m3", "en+f3"]
SPEEDS = [140, 175, 210]
PAD_S = 0.5
NOISE_RMS = 30.0
SEED = 1


@lru_cache(maxsize=4096)
def _say_cached(text: str, voice: str, rate: int, pitch: int | None) -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "w.wav"
        pitch_args = [] if pitch is None else ["-p", str(pitch)]
        subprocess.run(["espeak-ng", "-v", voice, "-s", str(rate), *pitch_args, "-w", str(path), text], check=True,
                       capture_output=True)
        return load_wav_16k(path).tobytes()


def say(text: str, voice: str, rate: int, pitch: int | None = None) -> np.ndarray:
    """``text`` spoken by espeak-ng, as 16 kHz float samples (``pitch``: espeak-ng's -p, 0-99; None: the voice's)."""
    return np.frombuffer(_say_cached(text, voice, rate, pitch), dtype=np.int16).astype(np.float64)


def in_room(word: np.ndarray, noise_rms: float = NOISE_RMS, seed: int = SEED) -> tuple[np.ndarray, int]:
    """The word with half a second of quiet room before it and a second after; and the sample where the
    voice really stops (espeak-ng's file ends with silence of its own)."""
    pad = np.zeros(int(PAD_S * RATE_HZ))
    audio = np.concatenate([pad, word, pad, pad])
    audio += np.random.default_rng(seed).normal(0, noise_rms, len(audio))
    chunks = word[: len(word) - len(word) % CHUNK_SAMPLES].reshape(-1, CHUNK_SAMPLES)
    loud = np.flatnonzero(np.sqrt((chunks ** 2).mean(axis=1)) > 300)
    voice_end = (loud[-1] + 1) * CHUNK_SAMPLES if len(loud) else len(word)
    return np.clip(audio, -32768, 32767).astype(np.int16), len(pad) + voice_end


def detect(audio: np.ndarray, recogniser: CommandRecogniser) -> tuple[list[str], list[tuple[float, float]], float]:
    """The commands; for each, the audio time its block arrived and the time it was known; the CPU time.

    The blocks are processed one after the other as the worker thread would: block ``i`` arrives at the
    end of its 20 ms and is processed once it has arrived and the block before is done, taking the time
    it took here. A command is known when its block is done, so a slow decode delays it, and the
    blocks queued behind it.
    """
    spotter = CommandSpotter(recogniser=recogniser)
    found, known, cpu_s, done_s = [], [], 0.0, 0.0
    for start in range(0, len(audio), CHUNK_SAMPLES):
        arrived_s = (start + CHUNK_SAMPLES) / RATE_HZ
        started_wall, started_cpu = time.perf_counter(), time.process_time()
        commands = spotter.process(audio[start:start + CHUNK_SAMPLES])
        wall, cpu_s = time.perf_counter() - started_wall, cpu_s + time.process_time() - started_cpu
        done_s = max(done_s, arrived_s) + wall
        found += [c.word for c in commands]
        known += [(arrived_s, done_s)] * len(commands)
    return found, known, cpu_s


def _segmentation_cpu_s(audio: np.ndarray) -> float:
    segmenter = UtteranceSegmenter()
    started = time.process_time()
    for start in range(0, len(audio), CHUNK_SAMPLES):
        segmenter.feed(audio[start:start + CHUNK_SAMPLES])
    return time.process_time() - started


def run() -> dict:
    if shutil.which("espeak-ng") is None:
        return {"skipped": "espeak-ng is not installed (make test installs it)"}
    from tqdm import tqdm
    recogniser = CommandRecogniser()
    hits = {c: 0 for c in COMMANDS}
    audio_latency_ms, latency_ms, false_other, false_near = [], [], 0, 0
    cpu_s = baseline_cpu_s = audio_s = 0.0
    cases = [(v, s, t) for v in VOICES for s in SPEEDS for t in COMMANDS + OTHER + NEAR]
    for voice, speed, text in tqdm(cases, desc="speech benchmark", file=sys.stderr):
        audio, word_end = in_room(say(text, voice, speed))
        found, known, spent_s = detect(audio, recogniser)
        cpu_s += spent_s
        baseline_cpu_s += _segmentation_cpu_s(audio)
        audio_s += len(audio) / RATE_HZ
        if text in COMMANDS:
            if found == [text]:
                hits[text] += 1
                audio_latency_ms.append((known[0][0] - word_end / RATE_HZ) * 1000)
                latency_ms.append((known[0][1] - word_end / RATE_HZ) * 1000)
        elif text in NEAR:
            false_near += len(found)
        else:
            false_other += len(found)
    recogniser.close()
    trials = len(VOICES) * len(SPEEDS)
    ms = np.asarray(latency_ms) if latency_ms else np.asarray([np.nan])
    audio_ms = np.asarray(audio_latency_ms) if audio_latency_ms else np.asarray([np.nan])
    return {
        "recognised": {c: f"{n}/{trials}" for c, n in hits.items()},
        "false_commands_near_words": f"{false_near}/{len(NEAR) * trials} utterances",
        "false_commands_other_words": f"{false_other}/{len(OTHER) * trials} utterances",
        "latency_ms_median": round(float(np.median(ms)), 1), "latency_ms_max": round(float(ms.max()), 1),
        "latency_audio_only_ms_median": round(float(np.median(audio_ms)), 1),
        "latency_audio_only_ms_max": round(float(audio_ms.max()), 1),
        "latency_note": "end of the voice to the command known, blocks processed at the pace they arrive",
        "speed_x_real_time": round(audio_s / max(cpu_s, 1e-9), 1),
        "baseline_segmentation_only_x_real_time": round(audio_s / max(baseline_cpu_s, 1e-9), 1),
        "thresholds": {w: t._asdict() for w, t in THRESHOLDS.items()},
        "tuning_set (fitted there, not scored here)": TUNING,
    }


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
