"""EMG and ECG processing: streaming equals offline, real recordings, robustness, quality, the CLI."""
import csv
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.biosignals.__main__ import main as cli
from input_plugins.biosignals.filters import (
    cocontraction,
    ecg_r_peaks,
    emg_envelope,
    heart_rate,
    relative_rest_time,
    relaxation_time_s,
    signal_quality,
)
from input_plugins.biosignals.nodes import EmgChain, EmgFilterNode
from input_plugins.node import Context
from input_plugins.sample import Sample

RATE = 2048.0


def synthetic_emg(seconds=4.0, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE)) / RATE
    burst = (np.sin(2 * np.pi * 0.5 * t) > 0.3) * 40 + 5
    drift = 200 * np.sin(2 * np.pi * 0.3 * t) + 1000       # electrode offset and movement drift
    hum = 8 * np.sin(2 * np.pi * 50 * t)
    return np.stack([rng.normal(0, 1, len(t)) * burst + drift + hum,
                     rng.normal(0, 1, len(t)) * (burst * 0.3 + 5) + drift], axis=1)


def test_streaming_equals_offline_for_any_block_sizes():
    raw = synthetic_emg()
    offline = np.stack([emg_envelope(raw[:, c], RATE, notch_hz=50)[0] for c in range(2)], axis=1)
    chain = EmgChain(2, RATE, notch_hz=50)
    rng = np.random.default_rng(3)
    pieces, start = [], 0
    while start < len(raw):
        size = int(rng.integers(1, 300))
        pieces.append(chain.process(raw[start:start + size]))
        start += size
    assert np.allclose(np.vstack(pieces), offline, rtol=1e-9, atol=1e-9)


def test_the_envelope_follows_bursts_and_ignores_drift_and_hum():
    raw = synthetic_emg()
    rms, info = emg_envelope(raw[:, 0], RATE, notch_hz=50)
    t = np.arange(len(rms)) / RATE
    in_burst = (np.sin(2 * np.pi * 0.5 * t) > 0.5)
    at_rest = (np.sin(2 * np.pi * 0.5 * t) < 0.0)
    assert np.median(rms[in_burst]) > 5 * np.median(rms[at_rest][200:])
    assert np.median(rms[at_rest][200:]) < 8                  # 1000-count offset and 50 Hz hum are gone


def synthetic_ecg(bpm=72.0, seconds=30.0, rate=500.0, seed=2):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    beats = np.arange(0.5, seconds, 60.0 / bpm) + rng.normal(0, 0.01, int(seconds * bpm / 60))
    ecg = sum(np.exp(-((t - b) / 0.012) ** 2) * 1.0 - np.exp(-((t - b - 0.03) / 0.02) ** 2) * 0.2 for b in beats)
    drift = 0.8 * np.sin(2 * np.pi * 0.2 * t)
    return ecg + drift + 0.15 * np.sin(2 * np.pi * 50 * t) + rng.normal(0, 0.03, len(t)), rate, len(beats)


def test_heart_rate_is_robust_to_drift_and_mains_noise():
    ecg, rate, n_beats = synthetic_ecg()
    peaks, _ = ecg_r_peaks(ecg, rate)
    assert abs(len(peaks) - n_beats) <= 1
    hr = heart_rate(peaks, rate, len(ecg))
    assert np.nanmean(hr) == pytest.approx(72.0, abs=1.0)
    assert np.isnan(hr[0])                                      # never invented before the second beat


def test_real_ecg_against_the_vendors_r_peaks(shared_data):
    raw = np.loadtxt(shared_data / "ecg" / "bsn_ecg_5_min_raw.csv", delimiter=",", comments="#", skiprows=2)[:, 1]
    reference = np.loadtxt(shared_data / "ecg" / "bsn_ecg_5_min_rr_peaks_opensignals.csv", comments="#", skiprows=2)
    peaks, _ = ecg_r_peaks(raw, 1000.0)
    assert abs(len(peaks) - len(reference)) <= 0.01 * len(reference)
    matched = sum(np.min(np.abs(peaks - r)) <= 50 for r in reference)
    assert matched >= 0.99 * len(reference)
    ours, theirs = 60000.0 / np.mean(np.diff(peaks)), 60000.0 / np.mean(np.diff(reference))
    assert ours == pytest.approx(theirs, abs=1.0)


def test_noisy_short_ecg_with_drift(shared_data):
    ecg = np.loadtxt(shared_data / "ecg" / "biosppy_ecg.txt", comments="#")
    peaks, _ = ecg_r_peaks(ecg, 1000.0)
    assert abs(len(peaks) - 15) <= 1


def test_real_emg_bursts_stand_out(shared_data):
    raw = np.loadtxt(shared_data / "emg" / "biosppy_emg_1.txt", comments="#")
    rms, _ = emg_envelope(raw, 1000.0)
    assert rms.max() > 5 * np.median(rms)
    quality = signal_quality(raw, 1000.0, full_scale=(0, 4095))
    assert quality["ok"], quality


def test_a_few_clipped_samples_are_not_saturation_but_many_are(shared_data):
    raw = np.loadtxt(shared_data / "emg" / "bsn_emg_fatigue_raw.csv", delimiter=",", comments="#", skiprows=2)[:, 1]
    assert "saturated" not in signal_quality(raw, 1000.0, full_scale=(0, 4095))["problems"]
    clipped = raw.copy()
    clipped[::20] = 4095                                        # 5 % of the samples on the rail
    assert "saturated" in signal_quality(clipped, 1000.0, full_scale=(0, 4095))["problems"]


def test_quality_names_the_problem():
    t = np.arange(4096) / RATE
    assert signal_quality(np.full(4096, 2048.0), RATE)["problems"] == ["electrode off"]
    hum = 100 * np.sin(2 * np.pi * 50 * t) + np.random.default_rng(0).normal(0, 1, 4096)
    assert "mains noise" in signal_quality(hum, RATE)["problems"]
    assert signal_quality(np.random.default_rng(1).normal(0, 10, 4096), RATE)["ok"]


def test_relaxation_rest_time_and_cocontraction():
    rms = np.concatenate([np.full(100, 50.0), np.linspace(50, 5, 200), np.full(100, 5.0)])
    assert relaxation_time_s(rms, 100.0, end_index=100, threshold=10.0) == pytest.approx(1.78, abs=0.02)
    assert relaxation_time_s(np.full(10, 50.0), 100.0, 0, 10.0) is None
    assert relative_rest_time(rms, 10.0) == pytest.approx((100 + 200 * 5 / 45) / 400, abs=0.01)
    assert cocontraction(np.full(10, 40.0), np.full(10, 10.0)) == 0.25


def test_the_node_emits_one_value_per_channel_per_block_and_counts_bad_blocks():
    node = EmgFilterNode({"rate_hz": RATE, "notch_hz": 50.0, "scale_uv": 0.5}, Context())
    got = []
    node.connect(got.append)
    raw = synthetic_emg(1.0)
    for start in range(0, len(raw), 16):        # 16 samples = 7.8 ms at 2048 Hz: the added latency
        node.on_sample(Sample(start / RATE, "emg.raw", raw[start:start + 16].tolist()))
    node.on_sample(Sample(1.0, "emg.raw", [[1.0, 2.0, 3.0]]))          # three channels: refused
    node.on_sample(Sample(1.0, "emg.raw", "garbage"))
    assert node.dropped == 2
    envelopes = [s for s in got if s.stream.endswith(".rms_uv")]
    assert len(envelopes) == 2 * (len(raw) // 16)
    assert {s.stream for s in envelopes} == {"emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv"}


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=2), min_size=1, max_size=50))
def test_random_blocks_never_crash_the_node(rows):
    node = EmgFilterNode({}, Context())
    node.on_sample(Sample(0.0, "emg.raw", rows))
    assert node.dropped == 0


def test_cli_writes_rms_and_heart_rate_and_prints_beats(tmp_path, capsys):
    ecg, rate, n_beats = synthetic_ecg(rate=1000.0, seconds=20)
    emg = synthetic_emg(20000 / RATE)[:, 0][:len(ecg)]
    path = tmp_path / "rec.csv"
    with open(path, "w") as handle:
        handle.write("# a recording\nemg_l,ecg\n")
        for a, b in zip(emg, ecg, strict=True):
            handle.write(f"{a:.4f},{b:.5f}\n")
    out = tmp_path / "out.csv"
    assert cli(["process", str(path), "--rate", "1000", "--emg", "emg_l", "--ecg", "ecg", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert abs(summary["beats"] - n_beats) <= 1 and summary["mean_heart_rate_bpm"] == pytest.approx(72, abs=1)
    rows = list(csv.reader(open(out)))
    assert rows[0] == ["time_s", "emg_l_rms", "heart_rate_bpm"] and len(rows) == len(ecg) + 1


@pytest.mark.parametrize("args,problem", [(["--emg", "nope", "--rate", "100"], "no column 'nope'"),
                                          ([], "at least one"), (["--emg", "0", "--rate", "0"], "--rate")])
def test_cli_errors_are_clear(tmp_path, capsys, args, problem):
    path = tmp_path / "r.txt"
    path.write_text("1 2\n3 4\n5 6\n")
    code = cli(["process", str(path), "--out", str(tmp_path / "o.csv"), *args])
    assert code == 2 and problem in capsys.readouterr().err


def test_cli_missing_file(tmp_path, capsys):
    args = ["process", str(tmp_path / "none.csv"), "--rate", "1000", "--emg", "0", "--out", str(tmp_path / "o")]
    assert cli(args) == 2
    assert "cannot be read" in capsys.readouterr().err


def test_the_simulated_amplifier_through_the_real_chain_tracks_the_body():
    from pathlib import Path

    from input_plugins.bus import SignalBus
    from input_plugins.clock import SteppedClock
    from input_plugins.plugins.keyboard import KeyState
    from input_plugins.registry import Registry
    from input_plugins.rig import load_rig
    clock, keys = SteppedClock(), KeyState()
    context = Context(clock=clock, bus=SignalBus(clock), keyboard=keys)
    graph = load_rig(Path(__file__).resolve().parents[2] / "rigs" / "simulated-emg.yaml", Registry.discover(), context)
    graph.open()
    bus, pairs = context.bus, []
    for frame in range(600):
        clock.advance(1 / 60)
        keys.update({"reach_left"} if 120 < frame < 300 else set(), set())
        graph.poll()
        if frame > 30:
            pairs.append((bus.value("emg.trapezius_left.rms_uv"), bus.value("sim.emg.trapezius_left.rms_uv")))
    filtered, activation = np.array(pairs).T
    assert np.corrcoef(filtered, activation)[0, 1] > 0.98
    assert np.median(filtered / activation) == pytest.approx(1.0, abs=0.15)
    assert sum(1 for n in graph.nodes if n.type_name == "simulated_patient") == 1     # one body, two readers


def test_the_node_publishes_each_electrodes_quality():
    from input_plugins.biosignals.nodes import EmgFilterNode as Node
    node = Node({"rate_hz": RATE, "notch_hz": 50.0}, Context())
    got = []
    node.connect(got.append)
    raw = synthetic_emg(2.0)
    raw[:, 0] = 2048.0                                    # the left electrode came off: a flat line
    for start in range(0, len(raw), 64):
        node.on_sample(Sample(start / RATE, "emg.raw", raw[start:start + 64].tolist()))
    quality = {s.stream: s.value for s in got if s.stream.endswith(".quality")}
    assert quality == {"emg.trapezius_left.quality": "electrode off", "emg.trapezius_right.quality": "ok"}


def test_heart_rate_node_streams_the_rate_and_never_invents_one():
    from input_plugins.biosignals.nodes import HeartRateNode
    ecg, rate, _ = synthetic_ecg(bpm=66.0, seconds=20, rate=500.0)
    node = HeartRateNode({"rate_hz": rate}, Context())
    got = []
    node.connect(got.append)
    for start in range(0, len(ecg), 50):
        node.on_sample(Sample(start / rate, "ecg.raw", ecg[start:start + 50].tolist()))
    rates = [s.value for s in got]
    assert len(rates) >= 15 and all(abs(r - 66.0) < 1.5 for r in rates)
    quiet = HeartRateNode({"rate_hz": rate}, Context())
    quiet.connect(got.append)
    before = len(got)
    for _ in range(0, 5000, 50):
        quiet.on_sample(Sample(0.0, "ecg.raw", [0.0] * 50))
    quiet.on_sample(Sample(0.0, "ecg.raw", "garbage"))
    assert len(got) == before and quiet.dropped == 1


def test_a_real_recording_replays_through_the_chain_as_offline(shared_data):
    from input_plugins.biosignals.file_source import BiosignalFileSource
    from input_plugins.clock import SteppedClock
    from input_plugins.graph import Graph
    clock = SteppedClock()
    context = Context(clock=clock)
    path = shared_data / "emg" / "biosppy_emg_1.txt"
    source = BiosignalFileSource({"path": str(path), "rate_hz": 1000.0, "columns": ["0"]}, context)
    node = EmgFilterNode({"rate_hz": 1000.0, "channels": ["emg.trapezius_left.rms_uv"]}, context)
    node.add_input(source)
    got = []
    node.connect(lambda s: got.append(s.value) if s.stream.endswith("rms_uv") else None)
    graph = Graph([node])
    graph.open()
    while not source.finished:
        clock.advance(0.5)
        graph.poll()
    offline, _ = emg_envelope(np.loadtxt(path, comments="#"), 1000.0)
    assert source.position == len(offline)
    assert got[-1] == pytest.approx(offline[-1], rel=1e-9)
    assert max(got) == pytest.approx(offline[15::16].max(), rel=0.05)


def test_a_missing_recording_is_a_clear_lost_state(tmp_path):
    from input_plugins.biosignals.file_source import BiosignalFileSource
    from input_plugins.graph import Graph
    source = BiosignalFileSource({"path": str(tmp_path / "none.csv"), "rate_hz": 100.0}, Context())
    graph = Graph([source])
    graph.open()
    assert source.lost and "none.csv" in source.last_error


def test_the_simulated_ecg_through_the_real_detector_gives_its_heart_rate():
    from pathlib import Path

    from input_plugins.biosignals.simulated import REST_BPM
    from input_plugins.bus import SignalBus
    from input_plugins.clock import SteppedClock
    from input_plugins.plugins.keyboard import KeyState
    from input_plugins.registry import Registry
    from input_plugins.rig import load_rig
    clock, keys = SteppedClock(), KeyState()
    context = Context(clock=clock, bus=SignalBus(clock), keyboard=keys)
    graph = load_rig(Path(__file__).resolve().parents[2] / "rigs" / "simulated-emg.yaml", Registry.discover(), context)
    graph.open()
    rates = []
    for frame in range(60 * 25):
        clock.advance(1 / 60)
        graph.poll()
        if frame > 60 * 12 and context.bus.value("heart.rate_bpm") is not None:
            from input_plugins.biosignals.simulated import BPM_PER_KMH, REST_BPM
            rates.append((context.bus.value("heart.rate_bpm"),
                          REST_BPM + BPM_PER_KMH * context.bus.value("gait.speed_kmh")))
    measured, true = np.array(rates, dtype=float).T
    assert len(rates) > 100
    assert np.median(np.abs(measured - true)) < 2.0          # within 2 bpm of the simulated heart
    assert true.min() > REST_BPM                              # walking: the heart beats faster than at rest
