"""bench/aruco.py at a tiny size: it runs, reports ours beside the baseline, and the figures make sense."""
import json

from bench import aruco


def test_a_tiny_run_reports_accuracy_and_time_beside_the_baseline():
    result = aruco.run(seeds=(100,), per_seed=4)
    json.dumps(result)
    ours = result["accuracy"]["ours"]
    plain = result["accuracy"]["baseline_subpix_corners_solvepnp_iterative"]
    assert ours["images"] == 4 and ours["detection_rate"] >= 0.75
    assert ours["translation_percent"]["median"] < 1.0 and ours["rotation_deg"]["median"] < 1.0
    assert plain["translation_percent"] is not None and set(ours["by"]) == set(plain["by"])
    timing = result["time_per_frame"]
    assert timing["ours_ms_median"] > 0 and timing["baseline_ms_median"] > 0 and timing["ours_over_baseline"] > 0


def test_cases_are_the_same_for_the_same_seed():
    camera = aruco.webcam()
    a, b = aruco.cases((7,), 2, camera), aruco.cases((7,), 2, camera)
    for x, y in zip(a, b, strict=True):
        assert (x["image"] == y["image"]).all() and x["distance_mm"] == y["distance_mm"]
    for case in a:
        assert aruco.DISTANCE_MM[0] <= case["distance_mm"] <= aruco.DISTANCE_MM[1]
        assert aruco.TILT_DEG[0] <= case["tilt_deg"] <= aruco.TILT_DEG[1]
