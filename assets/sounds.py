"""Sounds synthesized at run time: tones, chimes, a wind-pipe voice, surf ambience. Pure numpy.

>>> wave = chime([523.25, 659.25], duration_s=0.5)
>>> wave.dtype, round(float(abs(wave).max()), 2) <= 1.0
(dtype('float32'), True)
"""
from __future__ import annotations

import wave as wave_io
from pathlib import Path

import numpy as np

RATE_HZ = 22050


def _envelope(n: int, attack_s: float, release_s: float, rate: int) -> np.ndarray:
    env = np.ones(n, dtype=np.float32)
    a, r = min(n, int(attack_s * rate)), min(n, int(release_s * rate))
    if a:
        env[:a] = np.linspace(0, 1, a)
    if r:
        env[-r:] *= np.linspace(1, 0, r)
    return env


def tone(freq_hz: float, duration_s: float, rate: int = RATE_HZ, volume: float = 0.5) -> np.ndarray:
    t = np.arange(int(duration_s * rate)) / rate
    return (volume * np.sin(2 * np.pi * freq_hz * t) * _envelope(len(t), 0.01, 0.05, rate)).astype(np.float32)


def chime(freqs_hz: list[float], duration_s: float = 0.8, rate: int = RATE_HZ, volume: float = 0.5) -> np.ndarray:
    """A bell-like chord: inharmonic partials with exponential decay."""
    t = np.arange(int(duration_s * rate)) / rate
    out = np.zeros_like(t)
    for f in freqs_hz:
        for partial, weight in ((1.0, 1.0), (2.76, 0.35), (5.40, 0.12)):
            out += weight * np.sin(2 * np.pi * f * partial * t) * np.exp(-t * (3.0 + partial))
    out *= _envelope(len(t), 0.005, 0.05, rate)
    return (volume * out / max(1e-9, np.abs(out).max())).astype(np.float32)


def pipe(freq_hz: float, duration_s: float = 1.0, rate: int = RATE_HZ, seed: int = 3) -> np.ndarray:
    """A breathy pipe: a fundamental with a little breath noise and vibrato."""
    t = np.arange(int(duration_s * rate)) / rate
    # Vibrato on the phase (not the frequency times t, which would drift further off pitch as t grows).
    phase = 2 * np.pi * freq_hz * t + 0.5 * np.sin(2 * np.pi * 5.0 * t)
    body = np.sin(phase) + 0.3 * np.sin(2 * phase)
    breath = np.random.default_rng(seed).normal(0, 0.08, len(t))
    out = (body + breath) * _envelope(len(t), 0.08, 0.25, rate)
    return (0.45 * out / np.abs(out).max()).astype(np.float32)


def surf(duration_s: float = 8.0, rate: int = RATE_HZ, seed: int = 11) -> np.ndarray:
    """Sea ambience: low-passed noise swelling like waves; loops without a click (ends where it starts)."""
    n = int(duration_s * rate)
    noise = np.random.default_rng(seed).normal(0, 1, n)
    kernel = np.ones(40) / 40   # a crude low-pass: surf is mostly low rumble
    rumble = np.convolve(noise, kernel, mode="same")
    swell = 0.55 + 0.45 * np.sin(2 * np.pi * np.arange(n) / n * 2) ** 2
    out = rumble * swell * _envelope(n, 0.3, 0.3, rate)
    return (0.35 * out / np.abs(out).max()).astype(np.float32)


def sequence(parts: list[np.ndarray], gap_s: float = 0.05, rate: int = RATE_HZ) -> np.ndarray:
    gap = np.zeros(int(gap_s * rate), dtype=np.float32)
    return np.concatenate([x for p in parts for x in (p, gap)])


def write_wav(path: Path, samples: np.ndarray, rate: int = RATE_HZ) -> Path:
    """16-bit mono WAV, which every Panda3D audio back end reads."""
    pcm = (np.clip(samples, -1, 1) * 32767).astype("<i2")
    with wave_io.open(str(path), "wb") as handle:
        handle.setnchannels(1)
        handle.setsampwidth(2)
        handle.setframerate(rate)
        handle.writeframes(pcm.tobytes())
    return Path(path)


#: The game's sound bank: name -> generator. C major pentatonic so any two sounds together are pleasant.
BANK = {
    "select": lambda: tone(660, 0.08),
    "move": lambda: tone(440, 0.05, volume=0.3),
    "refuse": lambda: tone(196, 0.18),
    "collect": lambda: chime([784.0, 1046.5], 0.6),
    "bonus": lambda: sequence([chime([523.25], 0.3), chime([659.25], 0.3), chime([783.99, 1046.5], 0.9)]),
    "tablet": lambda: sequence([chime([392.0, 523.25], 0.6), chime([523.25, 659.25, 783.99], 1.4)]),
    "lantern": lambda: chime([659.25, 987.77], 0.9),
    "start": lambda: sequence([tone(523.25, 0.15), tone(659.25, 0.15), tone(783.99, 0.3)]),
    "end": lambda: sequence([tone(783.99, 0.2), tone(659.25, 0.2), tone(523.25, 0.5)]),
    "warning": lambda: sequence([tone(330, 0.2), tone(262, 0.3)]),
    "pipe_low": lambda: pipe(261.63),
    "pipe_mid": lambda: pipe(329.63),
    "pipe_high": lambda: pipe(392.0),
    "surf": lambda: surf(),
}
