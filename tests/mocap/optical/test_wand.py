"""Wand calibration on the simulated ring: camera centres, reprojection, the wand's length, the floor, a knocked
camera named, and bad input refused with the camera or field and the fix."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.horn import align
from mocap.optical.bundle import BundleProblem, bundle_adjust, project
from mocap.optical.cameras import Camera, load_camera_file, load_cameras
from mocap.optical.simulate import (
    l_frame_points_mm,
    ring_of_cameras,
    simulate_blobs,
    wand_markers_mm,
    wand_motion,
    write_simulation,
)
from mocap.optical.wand import (
    LFrame,
    StandingSubject,
    WandCalibrationError,
    WandObservation,
    bumped_cameras,
    calibrate_folder,
    calibrate_wand,
    centre_error_mm,
    marker_observations,
    nominal_intrinsics,
    order_three,
    set_world,
    triangulate_unlabelled,
    wand_spacing,
)

WAND_MM = 500.0


def observe(cameras, ends, noise_px=0.2, seed=0):
    """WandObservation of wand ends (frames, 2, 3) through ``cameras``: both ends or NaN per view."""
    rng = np.random.default_rng(seed)
    px = np.full((len(ends), len(cameras), 2, 2), np.nan)
    for c, cam in enumerate(cameras):
        for e in range(2):
            px[:, c, e] = simulate_blobs(cam, ends[:, e], noise_px=noise_px, rng=rng)
    px[~np.isfinite(px).all(axis=(2, 3))] = np.nan
    return WandObservation([c.name for c in cameras], px)


def blobs(cameras, points_mm, seed=0):
    """Per camera the unlabelled blobs (n_i, 2) of still points, shuffled, unseen ones left out."""
    rng = np.random.default_rng(seed)
    out = []
    for cam in cameras:
        px = simulate_blobs(cam, points_mm, noise_px=0.2, rng=rng)
        px = px[np.isfinite(px).all(axis=1)]
        out.append(px[rng.permutation(len(px))])
    return out


def placeholders(cameras):
    return [Camera(c.name, c.width, c.height, c.K, c.dist, np.eye(3), np.zeros(3)) for c in cameras]


@pytest.fixture(scope="module")
def rig():
    truth = ring_of_cameras(4, seed=3)
    ends = wand_motion(8.0, 60.0, WAND_MM, seed=3)
    observations = observe(truth, ends, seed=3)
    calibration = calibrate_wand(observations, placeholders(truth), WAND_MM, max_frames=200)
    return truth, ends, observations, calibration


def test_wand_calibration_meets_the_goals(rig):
    truth, _, observations, calibration = rig
    assert centre_error_mm(calibration.cameras, truth).max() < 2.0
    assert set(calibration.reprojection_px) == {c.name for c in truth}
    assert max(calibration.reprojection_px.values()) <= 0.3
    assert abs(calibration.wand_length_mean_mm - WAND_MM) < 0.5
    assert 0 < calibration.wand_length_sd_mm < 2.0
    assert calibration.frames_used == 200
    report = calibration.report()
    assert report["world"] == "cameras_up" and report["seconds"] > 0
    # Intrinsics given: kept as they were.
    for solved, true in zip(calibration.cameras, truth, strict=True):
        assert np.array_equal(solved.K, true.K) and np.array_equal(solved.dist, true.dist)
        assert abs(np.linalg.det(solved.R) - 1) < 1e-9


def test_default_world_is_upright(rig):
    truth, _, _, calibration = rig
    a = np.stack([c.centre_mm for c in calibration.cameras])
    b = np.stack([c.centre_mm for c in truth])
    rotation, _ = align(a[None], b[None])
    # The solved z axis, seen in the true world: the cameras' mean up of a symmetric ring is the vertical.
    tilt = np.degrees(np.arccos(np.clip((rotation[0] @ [0, 0, 1])[2], -1, 1)))
    assert tilt < 1.0


def test_l_frame_puts_the_floor_and_axes(rig):
    truth, _, _, calibration = rig
    model = l_frame_points_mm()
    frames = [blobs(truth, model, seed=5 + k) for k in range(30)]       # half a second of the still L-frame
    cameras, fit_mm = set_world(calibration.cameras, LFrame(model, frames))
    assert fit_mm is not None and fit_mm < 0.5
    # In the L-frame's world the solved cameras are where the true ones are, and points in the volume come out
    # where they are.
    assert max(np.linalg.norm(s.centre_mm - t.centre_mm) for s, t in zip(cameras, truth, strict=True)) < 5
    probe = np.array([[0.0, 0, 0], [1000, -500, 1500], [-1200, 800, 300]])
    found = triangulate_unlabelled(cameras, blobs(truth, probe, seed=6))
    nearest = np.linalg.norm(found[:, None] - probe[None], axis=2).min(axis=0)
    assert len(found) == 3 and nearest.max() < 3


def test_one_l_frame_frame_will_do_roughly(rig):
    truth, _, _, calibration = rig
    model = l_frame_points_mm()
    cameras, fit_mm = set_world(calibration.cameras, LFrame(model, blobs(truth, model, seed=5)))
    # One frame's noise on a 750 mm frame tilts a 5 m rig: centres some 5-20 mm off.
    assert fit_mm is not None and fit_mm < 2
    assert max(np.linalg.norm(s.centre_mm - t.centre_mm) for s, t in zip(cameras, truth, strict=True)) < 40


def test_an_l_frame_not_seen_is_refused(rig):
    truth, _, _, calibration = rig
    model = l_frame_points_mm()
    seen = blobs(truth, model[:3], seed=5)             # a marker missing in every camera
    with pytest.raises(WandCalibrationError, match=r"floor: the L-frame's 4 markers were not found.*fix: "):
        set_world(calibration.cameras, LFrame(model, seen))


def test_standing_subject_gives_the_vertical_and_the_floor(rig):
    from mocap.simulate.trial import simulate_trial

    truth, _, _, calibration = rig
    trial = simulate_trial(seed=2, motion="gym", seconds=1.0, markers=36)
    frames = [blobs(truth, trial.markers_mm[f], seed=f) for f in range(0, 30, 10)]
    cameras, _ = set_world(calibration.cameras, StandingSubject(frames))
    a = np.stack([c.centre_mm for c in cameras])
    b = np.stack([c.centre_mm for c in truth])
    rotation, translation = align(a[None], b[None])          # solved world -> true world
    tilt = np.degrees(np.arccos(np.clip((rotation[0] @ [0, 0, 1])[2], -1, 1)))
    assert tilt < 3.0
    floor_in_truth = (rotation[0] @ np.zeros(3) + translation[0])[2]
    lowest = np.nanpercentile(trial.markers_mm[:30, :, 2], 2)
    assert abs(floor_in_truth - lowest) < 30


def knocked(camera, degrees=0.0, sideways_mm=0.0):
    """The camera turned about its own centre (about its image's vertical) and moved sideways (along its image's
    x: a move along the optical axis shows only as a 0.1 % change of scale at 5 m, and is not what a bump does)."""
    R = Rotation.from_euler("y", degrees, degrees=True).as_matrix() @ camera.R
    centre = camera.centre_mm + sideways_mm * camera.R[0]
    return replace(camera, R=R, t=-R @ centre)


@pytest.mark.parametrize(("index", "degrees", "shift_mm"), [(1, 0.5, 0.0), (3, 0.0, 5.0), (0, 0.1, 3.0)])
def test_a_knocked_camera_is_named_and_no_other(rig, index, degrees, shift_mm):
    truth, ends, _, calibration = rig
    moved = list(truth)
    moved[index] = knocked(truth[index], degrees, shift_mm)
    later = observe(moved, ends[::3], seed=11)
    assert bumped_cameras(calibration.cameras, later, baseline_px=calibration.reprojection_px) == [truth[index].name]


@pytest.mark.parametrize("index", [None, 2])
def test_a_knocked_camera_is_named_from_tracking(rig, index):
    """During a session: the markers as reconstructed (C's Reconstructor), matched across cameras."""
    from mocap.optical.reconstruct import Reconstructor
    from mocap.simulate.trial import simulate_trial

    truth, _, _, calibration = rig
    moved = list(truth)
    if index is not None:
        moved[index] = knocked(truth[index], 0.5)
    trial = simulate_trial(seed=1, motion="gym", seconds=1.0, markers=36)
    reconstructor = Reconstructor(calibration.cameras)
    frames, reconstructions = [], []
    for f in range(0, 60, 6):
        seen = blobs(moved, trial.markers_mm[f], seed=f)
        frames.append(seen)
        reconstructions.append(reconstructor.reconstruct(seen))
    observations = marker_observations(calibration.cameras, frames, reconstructions)
    named = bumped_cameras(calibration.cameras, observations, baseline_px=calibration.reprojection_px)
    assert named == ([] if index is None else [truth[index].name])


def test_an_untouched_rig_names_no_camera(rig):
    truth, ends, _, calibration = rig
    later = observe(truth, ends[::3], seed=12)
    assert bumped_cameras(calibration.cameras, later, baseline_px=calibration.reprojection_px) == []


def test_intrinsics_are_solved_when_asked():
    truth = ring_of_cameras(4, seed=1)
    observations = observe(truth, wand_motion(6.0, 30.0, WAND_MM, seed=1), seed=1)
    rough = []
    for k, cam in enumerate(truth):                    # nominal focal (±2 %), centred principal point
        K = cam.K.copy()
        K[0, 0] *= 1 + 0.02 * (-1) ** k
        K[1, 1] = K[0, 0]
        K[0, 2], K[1, 2] = (cam.width - 1) / 2, (cam.height - 1) / 2
        rough.append(Camera(cam.name, cam.width, cam.height, K, cam.dist, np.eye(3), np.zeros(3)))
    calibration = calibrate_wand(observations, rough, WAND_MM, solve_intrinsics=True, max_frames=120)
    assert max(calibration.reprojection_px.values()) <= 0.3
    start = np.abs([r.K[0, 0] - t.K[0, 0] for r, t in zip(rough, truth, strict=True)])
    solved = np.abs([s.K[0, 0] - t.K[0, 0] for s, t in zip(calibration.cameras, truth, strict=True)])
    # A wand pins the focal lengths loosely (a longer focus and a camera further back look alike): from 2 % off
    # (20 px) to a few px here (centres some 15-40 mm off), ~1 px and 2-7 mm from 20 s of wand.
    assert solved.mean() < start.mean() / 2
    assert centre_error_mm(calibration.cameras, truth).max() < 50


def test_intrinsics_from_a_nominal_lens():
    """No camera file: f from a 65 deg lens, the principal point at the centre, no distortion; the wand finds
    K and k1 (k2 held near 0 by its prior, as `calibrate_folder` does without --intrinsics)."""
    truth = ring_of_cameras(4, seed=2)
    observations = observe(truth, wand_motion(10.0, 30.0, WAND_MM, seed=2), seed=2)
    nominal = [nominal_intrinsics(c.name, c.width, c.height) for c in truth]
    calibration = calibrate_wand(observations, nominal, WAND_MM, solve_intrinsics=True,
                                 intrinsics_prior_sd={"k2": 0.05})
    assert max(calibration.reprojection_px.values()) <= 0.3
    start = np.abs([s.K[0, 0] - t.K[0, 0] for s, t in zip(nominal, truth, strict=True)])
    solved = np.abs([s.K[0, 0] - t.K[0, 0] for s, t in zip(calibration.cameras, truth, strict=True)])
    assert solved.max() < 10 and solved.mean() < start.mean() / 3       # here 2-6 px, from 4-26 px
    for cam, true in zip(calibration.cameras, truth, strict=True):
        assert abs(cam.K[0, 2] - true.K[0, 2]) < 6 and abs(cam.K[1, 2] - true.K[1, 2]) < 6
        assert abs(cam.dist[0] - true.dist[0]) < 0.03 and abs(cam.dist[1]) < 0.05
    # Loosely pinned: the centres some 7-25 mm off (1-2 mm with the intrinsics given)
    assert centre_error_mm(calibration.cameras, truth).max() < 40


def test_fy_is_solved_apart_from_fx():
    """The simulated cameras' fy differs from fx by up to 0.2 %: started square, "aspect" finds it (noise-free
    wand: exactly), in whatever order the names come; f alone leaves the misfit."""
    truth = ring_of_cameras(4, seed=4)
    ends = wand_motion(4.0, 30.0, WAND_MM, seed=4)
    K = np.stack([c.K for c in truth])
    dist = np.stack([c.dist[:5] for c in truth])
    rotvec = Rotation.from_matrix(np.stack([c.R for c in truth])).as_rotvec()
    t_mm = np.stack([c.t for c in truth])
    points = ends.reshape(-1, 3)
    cam, pt = np.repeat(np.arange(4), len(points)), np.tile(np.arange(len(points)), 4)
    px = project(K[cam], dist[cam], rotvec[cam], t_mm[cam], points[pt])
    pairs = np.stack([np.arange(len(ends)) * 2, np.arange(len(ends)) * 2 + 1], axis=1)
    square = K.copy()
    square[:, 1, 1] = square[:, 0, 0]
    start = BundleProblem(square, dist, rotvec, t_mm, points, cam, pt, px, pairs, np.full(len(ends), WAND_MM))
    true_aspect = K[:, 1, 1] / K[:, 0, 0]
    assert np.abs(true_aspect - 1).max() > 1e-3
    for names in (("f", "cx", "cy", "aspect"), ("aspect", "f", "cx", "cy")):
        solved = bundle_adjust(start, solve_intrinsics=True, intrinsics=names)
        assert np.abs(solved.K[:, 1, 1] / solved.K[:, 0, 0] - true_aspect).max() < 1e-6
        assert np.abs(solved.K[:, 0, 0] - K[:, 0, 0]).max() < 1e-3 and solved.rms_px < 1e-4
    held = bundle_adjust(start, solve_intrinsics=True, intrinsics=("f", "cx", "cy"))
    assert held.rms_px > 100 * solved.rms_px
    assert np.allclose(held.K[:, 1, 1], held.K[:, 0, 0])


def test_a_camera_that_rarely_sees_the_wand_keeps_its_frames(rig):
    truth, _, observations, _ = rig
    px = observations.centres_px.copy()
    px[60:, 3] = np.nan                     # cam4 sees the wand in the first 60 of 480 frames only
    calibration = calibrate_wand(WandObservation(observations.camera_names, px), placeholders(truth), WAND_MM,
                                 max_frames=100)
    assert calibration.observations_used["cam4"] >= 2 * 55      # not thinned to an eighth with the rest
    assert centre_error_mm(calibration.cameras, truth).max() < 3


# --- bad input ------------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small():
    truth = ring_of_cameras(4, seed=0)
    return truth, observe(truth, wand_motion(3.0, 30.0, WAND_MM, seed=0), seed=0)


@pytest.mark.parametrize("wand_mm", [0.0, -500.0, float("nan")])
def test_a_wand_length_that_is_not_a_length_is_refused(small, wand_mm):
    truth, observations = small
    with pytest.raises(WandCalibrationError, match=r"wand_mm: .* fix: give the distance"):
        calibrate_wand(observations, placeholders(truth), wand_mm)


def test_a_camera_that_rarely_sees_both_ends_is_named(small):
    truth, observations = small
    px = observations.centres_px.copy()
    px[5:, 2] = np.nan
    with pytest.raises(WandCalibrationError, match=r"cam3 \(5\): sees both wand ends in too few frames.*fix: "):
        calibrate_wand(WandObservation(observations.camera_names, px), placeholders(truth), WAND_MM)


def test_a_camera_that_never_shares_a_view_is_named(small):
    truth, observations = small
    px = observations.centres_px.copy()
    px[:40, :3] = np.nan            # cam4 alone in the first 40 frames
    px[40:, 3] = np.nan             # and blind in the rest
    with pytest.raises(WandCalibrationError, match=r"cam4: shares too few wand frames.*fix: wave the wand"):
        calibrate_wand(WandObservation(observations.camera_names, px), placeholders(truth), WAND_MM)


def test_intrinsics_missing_a_camera_are_refused(small):
    truth, observations = small
    with pytest.raises(WandCalibrationError, match=r"cam2: not in the intrinsics; fix: "):
        calibrate_wand(observations, [c for c in placeholders(truth) if c.name != "cam2"], WAND_MM)


def test_observations_of_the_wrong_shape_are_refused():
    with pytest.raises(WandCalibrationError, match=r"centres_px: shape \(10, 2, 2\).*fix: "):
        WandObservation(["cam1", "cam2"], np.zeros((10, 2, 2)))


# --- the command line's work on a folder of frames -------------------------------------------------------------------

def test_calibrate_folder_writes_the_camera_file(tmp_path):
    summary = write_simulation(tmp_path / "sim", cameras=4, seconds=0.05, rate_hz=30.0, width=640, height=512,
                               wand_seconds=1.0, seed=4, progress=False)
    out = tmp_path / "calibrated.yaml"
    result = calibrate_folder(summary["wand_dir"], WAND_MM, summary["intrinsics"], out,
                              floor_dir=summary["lframe_dir"], background_dir=summary["background_dir"],
                              progress=False)
    assert result["out"] == str(out) and result["cameras"] == 4 and result["world"] == "l_frame"
    cameras, extra = load_camera_file(out)
    assert "extrinsics" not in extra                      # no longer unknown
    assert extra["calibration"]["reprojection_px"] == result["reprojection_px"]
    assert max(result["reprojection_px"].values()) < 0.5    # half the ring's resolution: blobs a few pixels wide
    truth = load_cameras(summary["cameras"])
    assert centre_error_mm(cameras, truth).max() < 6
    assert max(np.linalg.norm(s.centre_mm - t.centre_mm) for s, t in zip(cameras, truth, strict=True)) < 60
    with pytest.raises(WandCalibrationError, match=r"wand: wand_mm: 0.0 is not a positive length"):
        calibrate_folder(summary["wand_dir"], 0.0, summary["intrinsics"], tmp_path / "never.yaml", progress=False)
    assert not (tmp_path / "never.yaml").exists()


def test_calibrate_folder_without_intrinsics_solves_them(tmp_path):
    summary = write_simulation(tmp_path / "sim", cameras=4, seconds=0.05, rate_hz=30.0, width=640, height=512,
                               wand_seconds=4.0, seed=5, progress=False, l_frame_shots=1)
    out = tmp_path / "calibrated.yaml"
    result = calibrate_folder(summary["wand_dir"], WAND_MM, None, out, background_dir=summary["background_dir"],
                              progress=False)
    assert result["solve_intrinsics"] and result["intrinsics_from"].startswith("the wand")
    truth = load_cameras(summary["cameras"])
    cameras, extra = load_camera_file(out)
    assert [c.name for c in cameras] == [c.name for c in truth] and extra["units"] == "mm"
    assert set(result["intrinsics"]) == {c.name for c in truth}
    for solved, true in zip(cameras, truth, strict=True):
        assert (solved.width, solved.height) == (640, 512)
        assert abs(solved.K[0, 0] - true.K[0, 0]) < 10           # from a 65 deg start, 2-3 % (10-15 px) off
        assert result["intrinsics"][solved.name]["f_px"] == round(float(solved.K[0, 0]), 2)
    assert max(result["reprojection_px"].values()) < 0.5


# --- a three-marker wand -----------------------------------------------------------------------------------------

SPACING = (150.0, 350.0)


def observe_three(cameras, ends, seed=0):
    """A three-marker wand through ``cameras`` as `wand_observations` hands it on: each view's three blobs
    shuffled, then put in order by `order_three` (NaN where a view is not three ordered blobs); and how many
    views came out in the wrong order."""
    rng = np.random.default_rng(seed)
    markers = wand_markers_mm(ends, SPACING)
    px = np.full((len(ends), len(cameras), 3, 2), np.nan)
    wrong = 0
    for c, cam in enumerate(cameras):
        seen = np.stack([simulate_blobs(cam, markers[:, k], 0.2, rng=rng) for k in range(3)], axis=1)
        for f in np.flatnonzero(np.isfinite(seen).all(axis=(1, 2))):
            ordered = order_three(seen[f][rng.permutation(3)], SPACING)
            if ordered is not None:
                px[f, c] = ordered
                wrong += int(not np.array_equal(ordered, seen[f]))
    return WandObservation([c.name for c in cameras], px[:, :, [0, 2]], ordered=True, middle_px=px[:, :, 1],
                           spacing_mm=SPACING), wrong


def test_a_three_marker_wand_tells_its_ends_apart_and_calibrates():
    truth = ring_of_cameras(4, seed=3)
    observations, wrong = observe_three(truth, wand_motion(8.0, 30.0, sum(SPACING), seed=3), seed=3)
    assert wrong == 0 and observations.seen.sum() > 0.9 * observations.seen.size
    calibration = calibrate_wand(observations, placeholders(truth), sum(SPACING))
    assert centre_error_mm(calibration.cameras, truth).max() < 2.0
    assert max(calibration.reprojection_px.values()) <= 0.3
    assert abs(calibration.wand_length_mean_mm - sum(SPACING)) < 0.5
    # the middle marker is in the adjustment: three markers a view, not two
    views = observations.seen.sum()
    assert sum(calibration.observations_used.values()) > 2.9 * views


def test_three_blobs_not_on_a_line_or_split_evenly_are_not_a_wand():
    assert order_three(np.array([[0.0, 0.0], [50.0, 0.4], [100.0, 0.0]]), SPACING) is None      # halfway
    assert order_three(np.array([[0.0, 0.0], [30.0, 9.0], [100.0, 0.0]]), SPACING) is None      # off the line
    first, middle, last = order_three(np.array([[100.0, 0.0], [71.0, 0.2], [0.0, 0.0]]), SPACING)
    assert first.tolist() == [100.0, 0.0] and last.tolist() == [0.0, 0.0]
    # spacings the other way round: the far end first
    first, _, _ = order_three(np.array([[100.0, 0.0], [71.0, 0.2], [0.0, 0.0]]), (350.0, 150.0))
    assert first.tolist() == [0.0, 0.0]


@pytest.mark.parametrize(("wand_mm", "words"), [("250,250", "too alike"), ("150,0", "positive"),
                                                ("1,2,3", "positive"), ("ten", "positive")])
def test_wand_spacings_that_cannot_work_are_refused(wand_mm, words):
    with pytest.raises(WandCalibrationError, match=rf"wand_mm: .*{words}.*fix: "):
        wand_spacing(wand_mm)


def test_calibrate_folder_with_a_three_marker_wand(tmp_path):
    summary = write_simulation(tmp_path / "sim", cameras=4, seconds=0.05, rate_hz=30.0, width=640, height=512,
                               wand_seconds=2.0, wand_mm=SPACING, seed=4, progress=False, l_frame_shots=1)
    wand = np.load(summary["wand_truth"])
    assert wand["points_mm"].shape == (60, 3, 3) and wand["wand_mm"].tolist() == list(SPACING)
    out = tmp_path / "calibrated.yaml"
    result = calibrate_folder(summary["wand_dir"], "150,350", summary["intrinsics"], out,
                              background_dir=summary["background_dir"], progress=False)
    assert result["wand_mm"] == list(SPACING) and max(result["reprojection_px"].values()) < 0.5
    cameras = load_cameras(out)
    assert centre_error_mm(cameras, load_cameras(summary["cameras"])).max() < 10


def test_free_wand_length_on_a_wand_along_epipolar_lines_by_chance():
    """Seed 9 of the tuning set: two frames of 300 were paired wrongly by epipolar distance from one camera and
    came out 22 and 28 mm short with the TRUE cameras (the length SD 2.2 mm instead of 0.9)."""
    from mocap.optical.wand import wand_lengths_mm
    truth = ring_of_cameras(4, 1280, 1024, seed=9)
    ends = wand_motion(10.0, 30.0, wand_mm=WAND_MM, seed=9)
    rng = np.random.default_rng(16)
    px = np.full((len(ends), 4, 2, 2), np.nan)
    for c, cam in enumerate(truth):
        px[:, c] = simulate_blobs(cam, ends.reshape(-1, 3), 0.2, rng=rng).reshape(len(ends), 2, 2)
    lengths = wand_lengths_mm(truth, WandObservation([c.name for c in truth], px))
    assert np.abs(lengths - WAND_MM).max() < 5.0 and np.std(lengths) < 1.2
