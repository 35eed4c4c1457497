"""bench/interaction.py at a tiny size: it runs, its JSON has every figure and baseline, and dwell never selects a
target the hand merely passes over (no timing is asserted)."""
import json

from bench import interaction


def test_a_small_run_has_the_shape_of_the_report():
    result = interaction.run(seeds=(1000,), trials_per_seed=1, passes_per_seed=2, distances_m=(0.3, 2.0),
                             radii_m=(0.08,), frames=60)
    json.dumps(result)
    assert result["report_seeds"] == [1000]
    for name in interaction.TECHNIQUE_NAMES:
        fitts = result["fitts"][name]
        for group in ("all", "near", "far"):
            summary = fitts[group]
            assert set(summary) >= {"trials", "selection_time_s_median", "error_rate", "wrong_target",
                                    "no_selection", "baseline_first_touch"}
            assert 0.0 <= summary["error_rate"] <= 1.0
        assert fitts["all"]["trials"] == 2 and set(fitts["by_distance"]) == {"0.3_m", "2.0_m"}
        assert "throughput_bits_s" in fitts
        passes = result["pass_over"][name]
        assert passes["passes"] == 2 and passes["dwell_selections_of_passed_target"] == 0
        assert passes["baseline_first_touch_selections_of_passed_target"] >= 0
        assert result["frame_cost"][name]["us_per_frame_median"] > 0
    assert result["frame_cost"]["baseline_bare_sphere_test_us_per_frame_median"] > 0


def test_throughput_needs_three_selections_and_follows_iso_9241_9():
    import numpy as np
    base = {"start_m": np.zeros(3), "target_m": np.array([1.0, 0, 0]), "pointing_s": 1.0, "selected": "t"}
    trials = [{**base, "end_m": np.array([1.0 + dx, 0, 0])} for dx in (-0.05, 0.0, 0.05)]
    assert interaction.effective_throughput(trials[:2]) is None
    we = 4.133 * 0.05
    assert abs(interaction.effective_throughput(trials) - np.log2(1.0 / we + 1)) < 1e-9
