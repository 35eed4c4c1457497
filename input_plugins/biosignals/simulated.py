"""A simulated EMG amplifier: raw trapezius EMG at 2048 Hz whose envelope follows the simulated body.

It reads the simulated patient's activation (``emg.trapezius_*.rms_uv``, which already carries the
co-contraction and the slow relaxation of chronic-pain patients) and turns it into raw samples: band-
limited noise at that RMS, mains hum, a slow electrode drift, and now and then a movement artefact.
Its output goes through the real EMG chain (``emg_filter``), so the default-rig numbers come from the
same code a real amplifier's would.

Rig snippet (see ``rigs/simulated-emg.yaml``)::

    - type: emg_filter
      notch_hz: 50
      inputs:
        - type: emg_simulator
          inputs:
            - type: simulated_patient
              publish_emg: false
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal as sps

from input_plugins.node import Context, Filter, Param
from input_plugins.sample import ChannelInfo, Sample

CHANNELS = ("emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv")
#: the simulated patient's activation, when it leaves the envelopes to this amplifier
DRIVES = {f"sim.{name}": name for name in CHANNELS}


class _BlockSimulator(Filter):
    """Emits blocks of ``block`` samples at ``rate_hz`` on the process clock, however often it is polled."""

    _last_s: float | None = None

    def poll(self, now_s: float) -> None:
        rate, block = self.config["rate_hz"], self.config["block"]
        if self._last_s is None:
            self._last_s = now_s
        due = int((now_s - self._last_s) * rate) // block
        for _ in range(min(due, 64)):          # never more than half a second of catching up at once
            self._emit_block(now_s, block, rate)
            self._last_s += block / rate

    def _emit_block(self, now_s: float, block: int, rate: float) -> None:
        raise NotImplementedError


class EmgSimulator(_BlockSimulator):
    type_name = "emg_simulator"
    description = "raw two-channel trapezius EMG that follows the simulated patient (emg.raw blocks)"
    params = {"rate_hz": Param(float, 2048.0, "sampling rate"),
              "block": Param(int, 16, "samples per block (16 at 2048 Hz = 7.8 ms)"),
              "mains_hz": Param(float, 50.0, "mains frequency of the hum"),
              "hum_uv": Param(float, 8.0, "amplitude of the mains hum"),
              "artefact_per_min": Param(float, 2.0, "movement artefacts per minute"),
              "seed": Param(int, 5, "noise seed")}

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        self.rng = np.random.default_rng(self.config["seed"])
        self.target = {name: 6.0 for name in CHANNELS}
        # EMG lives between about 20 and 450 Hz: shape white noise into that band.
        self.band = sps.butter(2, [20.0, min(450.0, self.config["rate_hz"] / 2.2)], btype="bandpass",
                               fs=self.config["rate_hz"], output="sos")
        self.band_zi = np.zeros((self.band.shape[0], 2, 2))
        self.gain = 1.0 / np.sqrt(np.mean(sps.sosfilt(self.band, self.rng.normal(0, 1, 20000)) ** 2))
        self.sample_index = 0
        self._last_s = None
        self.channel_info = tuple(ChannelInfo(n.split(".")[1], "uV", "EMG") for n in CHANNELS)

    @classmethod
    def probe(cls) -> str:
        return "simulated"

    def on_sample(self, sample: Sample) -> None:
        name = DRIVES.get(sample.stream, sample.stream)
        if name in self.target and isinstance(sample.value, (int, float)):
            self.target[name] = float(sample.value)


    def _emit_block(self, now_s: float, block: int, rate: float) -> None:
        t = (self.sample_index + np.arange(block)) / rate
        noise, self.band_zi = sps.sosfilt(self.band, self.rng.normal(0, 1, (block, 2)), axis=0, zi=self.band_zi)
        levels = np.array([self.target[n] for n in CHANNELS])
        raw = noise * self.gain * levels
        raw += self.config["hum_uv"] * np.sin(2 * np.pi * self.config["mains_hz"] * t)[:, None]
        raw += 30.0 * np.sin(2 * np.pi * 0.1 * t)[:, None]                     # slow electrode drift
        if self.rng.random() < self.config["artefact_per_min"] / 60.0 * block / rate:
            raw += self.rng.normal(0, 150.0, (1, 2)) * np.hanning(block)[:, None]
        self.sample_index += block
        self.emit(Sample(now_s, "emg.raw", raw.tolist(), "uV", self.channel_info))


REST_BPM = 72.0
BPM_PER_KMH = 6.0            # the simulated heart speeds up with the treadmill
#: PQRST as Gaussians: (offset from the R peak in s, width in s, amplitude in µV) of a lead-I-like ECG
PQRST = ((-0.20, 0.025, 120.0), (-0.035, 0.010, -150.0), (0.0, 0.011, 1100.0), (0.035, 0.012, -250.0),
         (0.25, 0.050, 300.0))


class EcgSimulator(_BlockSimulator):
    """A simulated ECG (``ecg.raw`` blocks in µV) whose rate follows the simulated patient's walking speed.

    Each beat is a PQRST complex of Gaussians with a little beat-to-beat variability; breathing drift,
    mains hum and noise are added, as real ECG recordings show. The rate it beats
    at goes out too (``sim.heart.rate_bpm``), for whoever reads the simulator directly.

    Rig snippet (see ``rigs/simulated-emg.yaml``)::

        - type: heart_rate
          rate_hz: 512
          inputs:
            - type: ecg_simulator
              inputs: [{ref: body}]
    """

    type_name = "ecg_simulator"
    description = "raw ECG whose heart rate follows the simulated patient's walking speed (ecg.raw blocks)"
    params = {"rate_hz": Param(float, 512.0, "sampling rate"),
              "block": Param(int, 16, "samples per block"),
              "rest_bpm": Param(float, REST_BPM, "heart rate at rest"),
              "mains_hz": Param(float, 50.0, "mains frequency of the hum"),
              "hum_uv": Param(float, 20.0, "amplitude of the mains hum"),
              "noise_uv": Param(float, 15.0, "white noise"),
              "seed": Param(int, 7, "noise seed")}

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        self.rng = np.random.default_rng(self.config["seed"])
        self.speed_kmh = 0.0
        self.sample_index = 0
        self.next_beat_s = 0.3
        self.beats: list[float] = []
        self._last_s = None
        self.channel_info = (ChannelInfo("lead_I", "uV", "ECG"),)

    @classmethod
    def probe(cls) -> str:
        return "simulated"

    @property
    def bpm(self) -> float:
        return self.config["rest_bpm"] + BPM_PER_KMH * max(0.0, self.speed_kmh)

    def on_sample(self, sample: Sample) -> None:
        if sample.stream == "gait.speed_kmh" and isinstance(sample.value, (int, float)):
            self.speed_kmh = float(sample.value)


    def _emit_block(self, now_s: float, block: int, rate: float) -> None:
        t = (self.sample_index + np.arange(block)) / rate
        while self.next_beat_s < t[-1] + 0.5:        # schedule beats a little ahead of the samples
            self.beats.append(self.next_beat_s)
            self.next_beat_s += 60.0 / self.bpm * (1.0 + self.rng.normal(0, 0.02))
        self.beats = [b for b in self.beats if b > t[0] - 0.5]
        ecg = np.zeros(block)
        for beat in self.beats:
            for offset, width, amplitude in PQRST:
                ecg += amplitude * np.exp(-0.5 * ((t - beat - offset) / width) ** 2)
        ecg += 200.0 * np.sin(2 * np.pi * 0.25 * t)                       # breathing drift
        ecg += self.config["hum_uv"] * np.sin(2 * np.pi * self.config["mains_hz"] * t)
        ecg += self.rng.normal(0, self.config["noise_uv"], block)
        self.sample_index += block
        self.emit(Sample(now_s, "ecg.raw", ecg.tolist(), "uV", self.channel_info))
        self.emit(Sample(now_s, "sim.heart.rate_bpm", round(self.bpm, 2), "bpm"))
