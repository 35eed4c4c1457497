"""Speech-command benchmark: recognition latency and accuracy on words synthesized with espeak-ng.

Latency is audio time from the end of the spoken word to the moment the command is reported, fed in
20 ms blocks as a sound card delivers them (it includes the utterance hangover by design). Processing
speed is compared with real time measured in the same run (x real time). Accuracy is measured over
four espeak-ng voices at three speaking rates: each command must be found, and other words, sentences
and near words ("light", "top", "leg", "no") must not produce a command.
"""
from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from input_plugins.plugins.speech import CHUNK_SAMPLES, RATE_HZ, KeywordSpotter, load_wav_16k

COMMANDS = ["left", "right", "stop", "go"]
OTHER = ["hello", "banana", "lift", "yes", "one two three", "please turn the lights on tomorrow morning",
         "the weather is nice today", "let it go now"]
NEAR = ["light", "top", "leg", "no"]
VOICES = ["en", "en-us", "en+m3", "en+f3"]
SPEEDS = [140, 175, 210]
PAD_S = 0.5


def _say(folder: Path, text: str, voice: str, speed: int) -> tuple[np.ndarray, int]:
    path = folder / "w.wav"
    subprocess.run(["espeak-ng", "-v", voice, "-s", str(speed), "-w", str(path), text], check=True,
                   capture_output=True)
    word = load_wav_16k(path)
    pad = np.zeros(int(PAD_S * RATE_HZ))
    audio = np.concatenate([pad, word.astype(float), pad, pad])
    audio += np.random.default_rng(1).normal(0, 30, len(audio))
    # Where the voice really stops: espeak-ng's file ends with silence of its own.
    chunks = word[: len(word) - len(word) % CHUNK_SAMPLES].astype(float).reshape(-1, CHUNK_SAMPLES)
    loud = np.flatnonzero(np.sqrt((chunks ** 2).mean(axis=1)) > 300)
    voice_end = (loud[-1] + 1) * CHUNK_SAMPLES if len(loud) else len(word)
    return np.clip(audio, -32768, 32767).astype(np.int16), len(pad) + voice_end


def _detect(audio: np.ndarray) -> tuple[list[str], list[int]]:
    spotter = KeywordSpotter()
    found, at = [], []
    for start in range(0, len(audio), CHUNK_SAMPLES):
        words = spotter.process(audio[start:start + CHUNK_SAMPLES])
        found += words
        at += [start + CHUNK_SAMPLES] * len(words)
    spotter.close()
    return found, at


def run() -> dict:
    if shutil.which("espeak-ng") is None:
        return {"skipped": "espeak-ng is not installed (make test installs it)"}
    folder = Path(tempfile.mkdtemp())
    latencies, hits, false_other, false_near, busy_s, audio_s = [], {c: 0 for c in COMMANDS}, 0, 0, 0.0, 0.0
    for voice in VOICES:
        for speed in SPEEDS:
            for text in COMMANDS + OTHER + NEAR:
                audio, word_end = _say(folder, text, voice, speed)
                started = time.perf_counter()
                found, at = _detect(audio)
                busy_s += time.perf_counter() - started
                audio_s += len(audio) / RATE_HZ
                if text in COMMANDS:
                    if found == [text]:
                        hits[text] += 1
                        latencies.append((at[0] - word_end) / RATE_HZ)
                elif text in NEAR:
                    false_near += len(found)
                else:
                    false_other += len(found)
    trials = len(VOICES) * len(SPEEDS)
    ms = np.asarray(latencies) * 1000
    return {
        "latency_ms_median": round(float(np.median(ms)), 1), "latency_ms_max": round(float(ms.max()), 1),
        "recognised": {c: f"{n}/{trials}" for c, n in hits.items()},
        "false_commands_other_words": f"{false_other}/{len(OTHER) * trials} utterances",
        "false_commands_near_words": f"{false_near}/{len(NEAR) * trials} utterances",
        "speed_x_real_time": round(audio_s / busy_s, 1),
    }


if __name__ == "__main__":
    import json
    print(json.dumps(run(), indent=2))
