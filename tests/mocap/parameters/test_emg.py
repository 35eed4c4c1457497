"""The trapezius EMG measures (reference 7.2.3) on envelopes whose answers are known by hand."""
import numpy as np
import pytest

from mocap.parameters.emg import cocontraction, relative_rest_time, relaxation_time_s


def test_relaxation_time_counts_from_the_end_of_the_movement():
    rms = np.concatenate([np.full(100, 60.0), np.linspace(60.0, 0.0, 61)])     # 1 uV per sample from 60 down
    assert relaxation_time_s(rms, rate_hz=100.0, end_index=100, threshold=10.0) == pytest.approx(0.51)
    assert relaxation_time_s(rms, rate_hz=100.0, end_index=150, threshold=10.0) == pytest.approx(0.01)
    assert relaxation_time_s(rms, rate_hz=50.0, end_index=0, threshold=100.0) == 0.0     # relaxed already
    assert relaxation_time_s(np.full(10, 50.0), 100.0, 0, 10.0) is None                 # never relaxed


def test_rest_time_and_cocontraction():
    rms = np.array([2.0, 4.0, 6.0, 30.0, 40.0, 50.0, 3.0, 70.0])
    assert relative_rest_time(rms, threshold=5.0) == 3 / 8
    assert relative_rest_time(np.array([]), threshold=5.0) == 0.0
    assert cocontraction(np.array([30.0, 50.0]), np.array([8.0, 12.0])) == 0.25
    assert cocontraction(np.zeros(4), np.ones(4)) == 0.0
