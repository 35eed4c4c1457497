"""bench.worlds' own arithmetic: the time fit, the goals, and that scoring a world leaves bench.calibration as it
was (the benchmark itself runs under `python -m bench.worlds`)."""
import numpy as np

from bench import calibration as calibration_bench
from bench import worlds


def test_time_fit_reads_a_linear_cost_as_exponent_one():
    rows = [{"frames": f, "markers": 36, "seconds": 0.0005 * f * 36} for f in (600, 1200, 2400, 4800)]
    fit = worlds._time_fit(rows)
    assert fit["exponent"] == 1.0 and fit["seconds_per_million_marker_frames_median"] == 500.0


def test_goals_are_met_only_when_every_figure_is():
    good = {"ok_fraction": 1.0, "accepted_but_wrong": [], "joint_error_median_mm": 2.0, "joint_error_p95_mm": 6.0,
            "within_time_budget_fraction": 1.0, "tracking": {"ms_median": 1.5, "ms_p99": 5.0, "f1_min": 0.995}}
    bad = {**good, "accepted_but_wrong": [3901], "tracking": {"trials": 0}}
    goals = worlds._goals({"good": good, "bad": bad})
    assert all(goals["good"].values())
    assert not goals["bad"]["none_accepted_wrong"] and not goals["bad"]["tracking_ms_median_2"]


def test_scoring_a_world_patches_bench_calibration_only_for_the_while():
    before = (calibration_bench.simulate_trial, calibration_bench.calibrate)
    taken = {}
    with worlds._world_subjects("sparse_120hz", taken):
        trial = calibration_bench.simulate_trial(seed=3101, seconds=20.0)
    assert (calibration_bench.simulate_trial, calibration_bench.calibrate) == before
    assert trial is taken["trial"] and trial.rate_hz == 120.0
    assert np.isfinite(trial.points_mm).any()
