"""The simulated rig: blob centres with the asked noise, the body hiding what lies behind it."""
import cv2
import numpy as np
import pytest

from mocap.optical.simulate import Capsules, body_capsules, ring_of_cameras, simulate_blobs, visible_centres


@pytest.fixture(scope="module")
def cameras():
    return ring_of_cameras(4, seed=0)


def test_simulate_blobs_noise_is_the_asked_sd(cameras):
    rng = np.random.default_rng(0)
    points = rng.uniform([-1000, -1000, 200], [1000, 1000, 1800], size=(2000, 3))
    exact = cameras[0].project(points)
    noisy = simulate_blobs(cameras[0], points, noise_px=0.2, rng=1)
    err = (noisy - exact)[np.isfinite(noisy[:, 0])]
    assert len(err) > 1900
    assert np.std(err) == pytest.approx(0.2, rel=0.05)
    assert np.array_equal(noisy, simulate_blobs(cameras[0], points, noise_px=0.2, rng=1), equal_nan=True)


def test_out_of_view_and_nan_points_are_not_seen(cameras):
    points = np.array([[0.0, 0, 1000], [0, 0, 50000], [np.nan, 0, 0]])
    out = simulate_blobs(cameras[0], points)
    assert np.isfinite(out[0]).all() and np.isnan(out[1:]).all()


def test_a_capsule_hides_only_what_it_stands_in_front_of(cameras):
    cam = cameras[0]
    eye = cam.centre_mm
    target = np.array([0.0, 0, 1000])
    mid = (eye + target) / 2
    caps = Capsules(mid[None] - [0, 0, 100], mid[None] + [0, 0, 100], np.array([50.0]))
    beside = target + np.cross(cam.R[2], [0, 0, 1]) * 400    # a marker 400 mm to the side of the line of sight
    _, seen = visible_centres(cam, np.array([target, beside]), caps)
    assert seen.tolist() == [False, True]
    # the other cameras look from elsewhere: the capsule does not hide the target from them
    assert all(visible_centres(c, target[None], caps)[1][0] for c in cameras[1:])


def test_segment_distance_against_brute_force():
    from mocap.optical.simulate import _segment_distances
    rng = np.random.default_rng(3)
    eye = rng.normal(size=3) * 1000
    points = rng.normal(size=(7, 3)) * 1000
    a, b = rng.normal(size=(5, 3)) * 1000, rng.normal(size=(5, 3)) * 1000
    b[0] = a[0]                                                 # a degenerate capsule: a sphere
    got = _segment_distances(eye, points, a, b)
    s = np.linspace(0, 1, 301)
    for i in range(7):
        ray = eye + s[:, None] * (points[i] - eye)
        for j in range(5):
            seg = a[j] + s[:, None] * (b[j] - a[j])
            brute = np.sqrt(((ray[:, None] - seg[None]) ** 2).sum(-1)).min()
            assert got[i, j] == pytest.approx(brute, abs=15.0)
            assert got[i, j] <= brute + 1e-6


def test_markers_on_the_far_side_of_a_limb_are_hidden():
    from mocap.optical.simulate import segment_radii_mm, segment_tips_mm
    from mocap.simulate.motion import pose
    from mocap.simulate.trial import simulate_trial
    trial = simulate_trial(seed=2, seconds=1.0, markers=40)
    centres, rotations = pose(trial.body, trial.motion)
    tips = segment_tips_mm(trial.body, centres, rotations)
    caps = body_capsules(trial.joint_centres_mm[0], trial.body.parent_index(), segment_radii_mm(trial.body),
                         tips_mm=tips[0])
    assert len(caps) >= 15
    cams = ring_of_cameras(4)
    exact = trial.markers_mm[0]
    seen = np.array([visible_centres(c, exact, caps)[1] for c in cams])
    # each camera loses some markers behind the body, but most markers are seen by two or more cameras
    assert (seen.mean(axis=1) < 0.95).all() and (seen.mean(axis=1) > 0.4).all()
    assert (seen.sum(axis=0) >= 2).mean() > 0.8
    # a marker is hidden from a camera exactly when it faces away from it on its own limb, roughly: the markers a
    # camera sees lie on the side of the body towards it
    toward = np.array([(exact - trial.joint_centres_mm[0, trial.layout.segment_index]) @ (c.centre_mm - exact.mean(0))
                       for c in cams])
    assert np.mean(toward[seen] > 0) > np.mean(toward[~seen] > 0)


def test_merge_px_merges_close_blobs(cameras):
    cam = cameras[0]
    a = np.array([0.0, 0, 1000])
    b = a + cam.R[0] * 3.0                                      # 3 mm apart across the image: well under a pixel
    out = simulate_blobs(cam, np.array([a, b]), noise_px=0.0, merge_px=4.0)
    assert np.isfinite(out[0]).all() and np.isnan(out[1]).all()
    assert np.allclose(out[0], cam.project(np.array([a, b])).mean(axis=0))


# --- rendering -----------------------------------------------------------------------------------------------------

def _centroid(image, u, v, half=6, floor=30.0):
    """A plain background-subtracted luminance-weighted centroid in a window around (u, v)."""
    cu, cv = int(round(u)), int(round(v))
    patch = image[cv - half:cv + half + 1, cu - half:cu + half + 1].astype(float) - floor
    patch[patch < 0] = 0
    ys, xs = np.mgrid[cv - half:cv + half + 1, cu - half:cu + half + 1]
    return np.array([(patch * xs).sum(), (patch * ys).sum()]) / patch.sum()


def test_rendered_blobs_centroid_on_the_true_projection(cameras):
    from mocap.optical.simulate import render_view
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(15):
        points = rng.uniform([-1400, -1400, 0], [1400, 1400, 2000], size=(40, 3))
        for cam in cameras:
            view = render_view(cam, points, rng=rng, noise_sd=2.0)
            centres = view.centres_px
            for i in np.flatnonzero(view.visible):
                gap = np.hypot(*(centres - centres[i]).T)
                gap[i] = np.inf
                u, v = centres[i]
                if np.nanmin(gap) < 14 or not (8 < u < cam.width - 9 and 8 < v < cam.height - 9):
                    continue              # overlapping blobs and the image's edge are the detector's business
                errors.append(_centroid(view.image, u, v) - centres[i])
    errors = np.array(errors)
    assert len(errors) > 1500
    assert np.abs(errors).max() < 0.2
    assert np.sqrt((errors ** 2).mean()) < 0.05
    assert np.abs(errors.mean(axis=0)).max() < 0.01


def test_render_draws_visible_markers_only_and_knows_their_size(cameras):
    from mocap.optical.simulate import render_view
    cam = cameras[0]
    near = cam.centre_mm + 2500 * cam.R[2]           # on the optical axis, 2.5 m and 6 m away
    far = cam.centre_mm + 6000 * cam.R[2] + cam.R[0] * 1000
    view = render_view(cam, np.array([near, far]), rng=0)
    assert view.visible.all()
    assert view.radius_px[0] > view.radius_px[1] > 1.5
    peaks = [int(view.image[int(round(v)), int(round(u))]) for u, v in view.centres_px]
    assert peaks[0] == 255 and 60 < peaks[1] < peaks[0]         # close markers saturate, far ones are dimmer
    bright = view.image > 60
    count, _ = cv2.connectedComponents(bright.astype(np.uint8))
    assert count - 1 == 2                                     # and there is nothing else in the image


def test_body_occlusion_removes_the_blob(cameras):
    from mocap.optical.simulate import render_view
    cam = cameras[0]
    target = np.array([0.0, 0, 1000])
    mid = (cam.centre_mm + target) / 2
    wall = Capsules(mid[None] - [0, 0, 100], mid[None] + [0, 0, 100], np.array([50.0]))
    view = render_view(cam, target[None], occluders=wall, rng=0)
    assert not view.visible[0] and np.isnan(view.centres_px[0]).all()
    assert view.image.max() < 60


def test_static_reflections_stay_put_and_blobs_overlap_into_one(cameras):
    from mocap.optical.simulate import render, static_reflections
    cam = cameras[1]
    spots = static_reflections(cam, 4, rng=3)
    first = render(cam, np.zeros((0, 3)), reflections=spots, rng=1)
    second = render(cam, np.zeros((0, 3)), reflections=spots, rng=2)
    for u, v, _, _ in spots:
        assert first[int(round(v)), int(round(u))] > 100 and second[int(round(v)), int(round(u))] > 100
    assert not np.array_equal(first, second)                  # the sensor noise differs frame to frame
    a = np.array([0.0, 0, 1000])
    b = a + cam.R[0] * 12.0                                   # 12 mm apart: about two pixels in the image
    image = render(cam, np.array([a, b]), rng=0)
    count, _ = cv2.connectedComponents((image > 60).astype(np.uint8))
    assert count - 1 == 1


def test_render_is_reproducible_from_the_seed(cameras):
    from mocap.optical.simulate import render
    points = np.array([[0.0, 0, 1000], [300, 200, 1200]])
    assert np.array_equal(render(cameras[2], points, rng=5), render(cameras[2], points, rng=5))


# --- a whole session on disk ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from mocap.optical.simulate import write_simulation
    out = tmp_path_factory.mktemp("sim")
    return write_simulation(out, cameras=3, seconds=0.2, rate_hz=30.0, seed=4, width=640, height=512,
                            progress=False, l_frame_shots=4)


def test_write_simulation_writes_the_true_cameras_and_the_intrinsics(session):
    from mocap.optical.cameras import load_camera_file
    cams, extra = load_camera_file(session["cameras"])
    assert [c.name for c in cams] == ["cam1", "cam2", "cam3"] and (cams[0].width, cams[0].height) == (640, 512)
    truth = ring_of_cameras(3, 640, 512, seed=4)
    assert all(np.array_equal(a.R, b.R) for a, b in zip(cams, truth, strict=True))
    assert extra["simulation"]["seed"] == 4
    intrinsics, extra = load_camera_file(session["intrinsics"])
    assert extra["extrinsics"] == "unknown"
    assert np.array_equal(intrinsics[1].K, truth[1].K) and np.array_equal(intrinsics[1].R, np.eye(3))


def test_write_simulation_frames_match_the_truth(session):
    from mocap.optical.cameras import load_cameras
    from mocap.optical.frames import FrameFolder
    cams = load_cameras(session["cameras"])
    truth = np.load(session["truth"])
    assert session["frames"] == 6 and truth["points_mm"].shape == (6, 40, 3) and float(truth["rate_hz"]) == 30.0
    folder = FrameFolder(session["frames_dir"], cams)
    assert folder.indices == list(range(6)) and folder.skipped == 0
    centres, visible = truth["centres_px"], truth["visible"]
    assert centres.shape == (6, 3, 40, 2) and visible.shape == (6, 3, 40)
    for f in (0, 5):
        images = folder.read(f)
        for c, cam in enumerate(cams):
            seen = visible[f, c]
            assert np.allclose(centres[f, c][seen], cam.project(truth["points_mm"][f][seen]))
            assert 0.4 < seen.mean() < 1.0          # the body hides some markers from every camera
            for u, v in centres[f, c][seen]:
                assert images[c][int(round(v)), int(round(u))] > 60
    assert session["seen_by_2_or_more"] > 0.6        # three cameras only


def test_write_simulation_wand_and_l_frame(session):
    from mocap.optical.frames import FrameFolder
    from mocap.optical.simulate import l_frame_points_mm
    wand = np.load(session["wand_truth"])
    assert wand["points_mm"].shape == (6, 2, 3) and float(wand["wand_mm"]) == 500.0
    assert np.allclose(np.linalg.norm(wand["points_mm"][:, 0] - wand["points_mm"][:, 1], axis=1), 500.0)
    assert np.array_equal(wand["l_frame_points_mm"], l_frame_points_mm())
    names = ["cam1", "cam2", "cam3"]
    assert FrameFolder(session["wand_dir"], names).frames == 6
    l_frame = FrameFolder(session["lframe_dir"], names)
    assert l_frame.indices == [0, 1, 2, 3] and session["l_frame_frames"] == 4
    first, second = l_frame.read(0), l_frame.read(1)
    # the same still L-frame, fresh noise in each frame (what averaging them needs)
    assert not np.array_equal(first[0], second[0])
    assert np.abs(first[0].astype(int) - second[0].astype(int)).mean() < 5.0
    assert np.isfinite(wand["centres_px"]).all()         # the wand is never hidden: no subject in the room


def test_write_simulation_background_holds_the_reflections_alone(session):
    from mocap.optical.frames import FrameFolder
    truth = np.load(session["truth"])
    images = FrameFolder(session["background_dir"], ["cam1", "cam2", "cam3"]).read(0)
    for c, image in enumerate(images):
        count, _ = cv2.connectedComponents((image > 60).astype(np.uint8))
        spots = truth["reflections_px"][c]
        assert count - 1 <= len(spots) == 3
        for u, v, _, _ in spots:
            assert image[int(round(v)), int(round(u))] > 60


def test_centroid_noise_knob_moves_the_blobs_not_the_truth(cameras):
    from mocap.optical.simulate import render_view
    rng = np.random.default_rng(2)
    cam = cameras[0]
    points = np.array([[x, y, 1000.0] for x in (-900, -300, 300, 900) for y in (-900, -300, 300, 900)])
    errors = []
    for _ in range(20):
        view = render_view(cam, points, rng=rng, centroid_noise_px=0.2)
        assert np.allclose(view.centres_px, cam.project(points))
        errors += [_centroid(view.image, u, v) - (u, v) for u, v in view.centres_px]
    assert np.std(errors) == pytest.approx(0.2, rel=0.15)
