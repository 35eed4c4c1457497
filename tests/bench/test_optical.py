"""bench/optical.py's pieces at tiny sizes: each runs, returns its figures and its baseline, and they make sense."""
import json

import pytest

from bench import optical


@pytest.fixture(scope="module")
def sets():
    calibrated, wand = optical.calibrations((100,), wand_s=6.0, width=640, height=512)
    return calibrated, wand


def test_wand_calibration_beats_its_essential_matrix_baseline(sets):
    _, wand = sets
    assert wand["reprojection_px_max"] < 0.3
    assert wand["centre_error_mm_max"] < wand["baseline_essential_matrix_only"]["centre_error_mm_max"]
    json.dumps(wand)


def test_3d_points_have_fewer_ghosts_than_the_pairwise_baseline(sets):
    calibrated, _ = sets
    figures = optical.reconstruction_accuracy(calibrated, (100,), seconds=0.5, every=3)
    ours, plain = figures["calibrated_aligned"], figures["baseline_pairwise_nearest_epipolar"]
    assert ours["points"] > 0 and ours["rmse_mm"] < 10 and ours["recall_seen_by_2"] > 0.8
    assert ours["ghost_percent"] < plain["ghost_percent"]
    json.dumps(figures)


def test_time_per_frame_reports_the_tracker_and_the_components_baseline(sets):
    calibrated, _ = sets
    figures = optical.time_per_frame(frames=3, width=640, height=512, cameras=calibrated[0][1])
    for key in ("ms_2d_plus_3d_median", "tracker_ms_median", "optical_over_tracker_median",
                "baseline_connected_components_ms_four_images_median"):
        assert figures[key] is not None and figures[key] > 0, key
    assert figures["rendered_images_3d"]["points"] > 0


def test_end_to_end_labelling_and_walking_come_out_beside_their_baselines(sets):
    calibrated, _ = sets
    labelling = optical.end_to_end_labelling(calibrated, (100,), seconds=0.5)
    assert labelling["through_cameras"]["f1"] > 0.8 and labelling["baseline_tracking_benchmark_input"]["f1"] > 0.8
    walking = optical.end_to_end_walking(calibrated, speeds=(3.0,), seconds=4.0)
    assert walking["3_kmh"]["strides"] >= 1 and walking["worst_abs_bias_kmh"] is not None
    json.dumps({"labelling": labelling, "walking": walking})


def test_the_noise_floor_grows_with_the_centroid_noise():
    floor = optical.noise_floor(noises_px=(0.05, 0.2), seconds=0.3)
    assert floor["0.05_px"]["median_mm"] < floor["0.2_px"]["median_mm"]


def test_six_cameras_walk(monkeypatch):
    monkeypatch.setattr(optical, "WIDTH", 640)
    monkeypatch.setattr(optical, "HEIGHT", 512)
    monkeypatch.setattr(optical, "WAND_S", 6.0)
    figures = optical.walking_six_cameras(speed=3.0, seconds=3.0)
    assert figures["cameras"] == 6 and figures["strides"] >= 1


def test_the_error_bound_is_worse_on_a_body_than_in_the_empty_volume():
    """The body hides markers from some cameras, so the bound on its markers is above the empty ring's."""
    bound = optical.precision_bound((100,), seconds=1.0, every=15)
    assert 0.9 < bound["empty_volume_rmse_mm"] < 1.3          # the ring of four at 0.2 px
    assert bound["markers_rmse_mm"] > bound["empty_volume_rmse_mm"]
