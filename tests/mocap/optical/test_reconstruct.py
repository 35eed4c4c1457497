"""3D reconstruction from blobs: accuracy, ghosts from markers on epipolar lines, each blob once, the gates."""
from __future__ import annotations

import numpy as np
import pytest

from mocap.io import read_points
from mocap.optical.reconstruct import (
    ReconstructOptions,
    Reconstructor,
    SequentialReconstructor,
    triangulate,
    write_points_c3d,
)
from mocap.optical.simulate import ring_of_cameras, simulate_blobs

CAMERAS = ring_of_cameras(4, 1280, 1024, seed=0)
RECONSTRUCTOR = Reconstructor(CAMERAS)


def volume_points(rng: np.random.Generator, count: int) -> np.ndarray:
    return rng.uniform([-1500, -1500, 0], [1500, 1500, 2000], (count, 3))


def shuffled_blobs(points_mm: np.ndarray, rng: np.random.Generator, noise_px: float = 0.0,
                   cameras: list[int] | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per camera the blobs a detector hands on (shuffled, unseen ones left out) and the marker of each blob."""
    blobs, ids = [], []
    for c, camera in enumerate(CAMERAS):
        px = simulate_blobs(camera, points_mm, noise_px=noise_px, rng=rng)
        seen = np.flatnonzero(np.isfinite(px[:, 0]))
        if cameras is not None and c not in cameras:
            seen = seen[:0]
        seen = rng.permutation(seen)
        blobs.append(px[seen])
        ids.append(seen)
    return blobs, ids


def markers_of(frame, ids: list[np.ndarray]) -> list[set[int]]:
    """For each reconstructed point, the set of markers its blobs belong to (one marker unless a ghost)."""
    return [{int(ids[c][b]) for c, b in enumerate(row) if b >= 0} for row in frame.blob_index.tolist()]


def epipolar_plane_point(c0: int, c1: int, point: np.ndarray, a: float, b: float) -> np.ndarray:
    """A point on the plane through the centres of cameras c0, c1 and ``point``: its image lies on the same
    epipolar line as ``point``'s in both cameras, so the pair (c0, c1) cannot tell them apart."""
    e0, e1 = CAMERAS[c0].centre_mm, CAMERAS[c1].centre_mm
    return point + a * (e0 - point) + b * (e1 - point)


def test_noiseless_markers_come_back_exactly_with_every_view() -> None:
    rng = np.random.default_rng(1)
    truth = volume_points(rng, 40)
    blobs, ids = shuffled_blobs(truth, rng)
    frame = RECONSTRUCTOR.reconstruct(blobs)
    assert len(frame) == 40
    owners = markers_of(frame, ids)
    assert all(len(o) == 1 for o in owners)
    marker = np.array([next(iter(o)) for o in owners])
    assert sorted(marker.tolist()) == list(range(40))
    assert np.abs(frame.points_mm - truth[marker]).max() < 1e-6
    assert (frame.views == 4).all() and frame.reprojection_px.max() < 1e-6


def test_noisy_markers_are_within_the_rigs_bound_and_none_is_a_ghost() -> None:
    rng = np.random.default_rng(2)
    errors, ghosts, found = [], 0, 0
    for _ in range(20):
        truth = volume_points(rng, 40)
        blobs, ids = shuffled_blobs(truth, rng, noise_px=0.2)
        frame = RECONSTRUCTOR.reconstruct(blobs)
        for point, owner in zip(frame.points_mm, markers_of(frame, ids), strict=True):
            if len(owner) != 1:
                ghosts += 1
                continue
            errors.append(np.linalg.norm(point - truth[next(iter(owner))]))
        found += len(frame)
    # 0.2 px at 5-6 m with f = 1000 px is ~1 mm across each ray; four views bring it to ~1.1 mm RMS in 3D (the
    # Cramér-Rao bound of this rig); a worse estimator or a wrong view would show well above it.
    assert ghosts == 0 and found == 800
    assert float(np.sqrt(np.mean(np.square(errors)))) < 1.3
    assert float(np.mean(frame.reprojection_px)) < 0.4


def test_markers_on_one_epipolar_line_of_a_pair_are_told_apart_by_a_third_camera() -> None:
    rng = np.random.default_rng(3)
    first = np.array([100.0, -200.0, 900.0])
    # four markers on the epipolar plane of cameras 0 and 1: each blob of camera 0 lies on the epipolar line of
    # every blob of camera 1, so that pair alone gives 16 equally good pairings, 12 of them ghosts
    truth = np.array([first] + [epipolar_plane_point(0, 1, first, a, b)
                                for a, b in ((0.05, 0.02), (-0.04, 0.08), (0.1, -0.07))])
    u = [CAMERAS[c].undistort_px(CAMERAS[c].project(truth)) for c in (0, 1)]
    assert RECONSTRUCTOR.epipolar_px(0, 1, u[0], u[1]).max() < 1e-6       # the ambiguity is real
    assert np.linalg.norm(truth[1:] - first, axis=1).min() > 100.0
    for cameras in ([0, 1, 2, 3], [0, 1, 2], [0, 1, 3]):
        blobs, ids = shuffled_blobs(truth, rng, cameras=cameras)
        frame = RECONSTRUCTOR.reconstruct(blobs)
        owners = markers_of(frame, ids)
        assert len(frame) == 4 and all(len(o) == 1 for o in owners), cameras
        assert (frame.views == len(cameras)).all()


def test_two_markers_only_two_cameras_see_on_one_epipolar_line_give_no_ghost() -> None:
    rng = np.random.default_rng(4)
    first = np.array([300.0, 200.0, 1200.0])
    truth = np.array([first, epipolar_plane_point(0, 1, first, 0.06, -0.04)])
    blobs, ids = shuffled_blobs(truth, rng, cameras=[0, 1])
    frame = RECONSTRUCTOR.reconstruct(blobs)
    # both pairings explain the blobs exactly: no geometry decides, so neither is reported
    assert all(len(o) == 1 for o in markers_of(frame, ids))


def test_two_markers_near_one_epipolar_line_seen_by_two_cameras_are_paired_when_the_geometry_decides() -> None:
    rng = np.random.default_rng(5)
    first = np.array([300.0, 200.0, 1200.0])
    second = epipolar_plane_point(0, 1, first, 0.06, -0.04)
    normal = np.cross(CAMERAS[0].centre_mm - first, CAMERAS[1].centre_mm - first)
    normal /= np.linalg.norm(normal)
    # off the shared epipolar plane until the crossed pairings are 1.2 px off their lines (within the 2 px gate,
    # so they are candidates, but the true pairing fits exactly)
    u0 = CAMERAS[0].undistort_px(CAMERAS[0].project(first[None]))
    for step in np.arange(0.0, 50.0, 0.1):
        moved = second + step * normal
        u1 = CAMERAS[1].undistort_px(CAMERAS[1].project(moved[None]))
        if RECONSTRUCTOR.epipolar_px(0, 1, u0, u1)[0, 0] >= 1.2:
            break
    truth = np.array([first, moved])
    blobs, ids = shuffled_blobs(truth, rng, cameras=[0, 1])
    frame = RECONSTRUCTOR.reconstruct(blobs)
    assert sorted(map(sorted, markers_of(frame, ids))) == [[0], [1]]
    assert np.abs(np.sort(frame.points_mm, axis=0) - np.sort(truth, axis=0)).max() < 1e-6


def test_a_reflection_on_an_epipolar_line_does_not_take_a_view() -> None:
    rng = np.random.default_rng(6)
    truth = volume_points(rng, 10)
    blobs, ids = shuffled_blobs(truth, rng, noise_px=0.1)
    # a bright spot in camera 1 exactly on the epipolar line of marker 0's blob in camera 0
    on_line = epipolar_plane_point(0, 1, truth[0], 0.15, 0.0)
    spot = CAMERAS[1].project(on_line[None])
    assert CAMERAS[1].in_view(spot)[0]
    blobs[1] = np.vstack([blobs[1], spot])
    ids[1] = np.append(ids[1], -1)
    frame = RECONSTRUCTOR.reconstruct(blobs)
    owners = markers_of(frame, ids)
    assert len(frame) == 10 and all(len(o) == 1 and -1 not in o for o in owners)
    assert (frame.views == 4).all()


def test_a_marker_hidden_behind_a_limb_marker_is_not_merged_with_it() -> None:
    """Marker A is seen by cameras 0 and 1 only; marker B, seen by 1 and 2, sits on camera 2's line of sight to A
    (on the limb that hides A there). A's pair then finds B's blob in camera 2 near its projection: a three-view
    candidate that would leave B's blob in camera 1 alone. The two two-view points explain one blob more."""
    a = np.array([200.0, 100.0, 1000.0])
    centre2 = CAMERAS[2].centre_mm
    b = a + 0.06 * (centre2 - a)                        # on the ray from camera 2 to A, ~0.35 m in front of it
    # offset B sideways so that its blob in camera 2 is 1.2 px from A's projection (inside the 1.5 px gate)
    px_a = CAMERAS[2].project(a[None])[0]
    for step in np.linspace(0, 40, 401):
        moved = b + np.array([0.0, 0.0, step])
        if np.linalg.norm(CAMERAS[2].project(moved[None])[0] - px_a) >= 1.2:
            b = moved
            break
    blobs = [CAMERAS[0].project(a[None]), np.vstack([CAMERAS[1].project(a[None]), CAMERAS[1].project(b[None])]),
             CAMERAS[2].project(b[None]), np.zeros((0, 2))]
    ids = [np.array([0]), np.array([0, 1]), np.array([1]), np.zeros(0, dtype=int)]
    frame = RECONSTRUCTOR.reconstruct(blobs)
    owners = markers_of(frame, ids)
    assert sorted(map(sorted, owners)) == [[0], [1]]
    assert (frame.views == 2).all()


def test_two_markers_merged_into_one_blob_in_one_camera_are_both_found() -> None:
    rng = np.random.default_rng(7)
    truth = volume_points(rng, 12)
    blobs, ids = shuffled_blobs(truth, rng, noise_px=0.1)
    # markers 0 and 1 fall on one blob in camera 2 (the detector did not split it): keep marker 0's blob only
    k = int(np.flatnonzero(ids[2] == 1)[0])
    blobs[2] = np.delete(blobs[2], k, axis=0)
    ids[2] = np.delete(ids[2], k)
    frame = RECONSTRUCTOR.reconstruct(blobs)
    owners = markers_of(frame, ids)
    assert len(frame) == 12 and all(len(o) == 1 for o in owners)
    assert frame.views[owners.index({1})] == 3


@pytest.mark.parametrize("hidden", [0, 2])
def test_every_blob_is_used_at_most_once_in_a_crowded_frame(hidden: int) -> None:
    """120 markers seen by every camera, or 80 each hidden from two cameras at random (all two-view: a large
    group of competing pairs, as around a body)."""
    rng = np.random.default_rng(8)
    truth = volume_points(rng, 120 if not hidden else 80)
    blobs, ids = shuffled_blobs(truth, rng, noise_px=0.3)
    if hidden:
        unseen = {int(m): set(rng.choice(4, size=hidden, replace=False).tolist()) for m in range(len(truth))}
        for c in range(4):
            keep = np.array([c not in unseen[int(m)] for m in ids[c]], dtype=bool)
            blobs[c], ids[c] = blobs[c][keep], ids[c][keep]
    frame = RECONSTRUCTOR.reconstruct(blobs)
    for c in range(len(CAMERAS)):
        column = frame.blob_index[:, c]
        column = column[column >= 0]
        assert len(np.unique(column)) == len(column)
        assert column.max() < len(blobs[c])
    assert (frame.views == (frame.blob_index >= 0).sum(axis=1)).all()
    # a ghost is a point far from every marker (two markers whose blobs coincide in one camera may swap that
    # blob: both points are still on their markers)
    ghosts = int((np.linalg.norm(frame.points_mm[:, None] - truth[None], axis=2).min(axis=1) > 5.0).sum())
    if hidden:
        assert ghosts <= 4 and len(frame) - ghosts >= 60, (ghosts, len(frame))
    else:
        assert ghosts == 0 and len(frame) >= 115


def test_min_views_three_leaves_two_view_markers_out() -> None:
    rng = np.random.default_rng(9)
    truth = volume_points(rng, 6)
    blobs, ids = shuffled_blobs(truth, rng)
    for c in (2, 3):                       # marker 0 seen by cameras 0 and 1 only
        keep = ids[c] != 0
        blobs[c], ids[c] = blobs[c][keep], ids[c][keep]
    assert {0} in markers_of(RECONSTRUCTOR.reconstruct(blobs), ids)
    strict = Reconstructor(CAMERAS, ReconstructOptions(min_views=3)).reconstruct(blobs)
    assert len(strict) == 5 and {0} not in markers_of(strict, ids)


def test_points_outside_the_bounds_are_left_out() -> None:
    truth = np.array([[0.0, 0.0, 1000.0], [0.0, 0.0, 2500.0]])
    blobs = [c.project(truth) for c in CAMERAS]
    bounded = Reconstructor(CAMERAS, ReconstructOptions(bounds_mm=((-1500, -1500, 0), (1500, 1500, 2000))))
    frame = bounded.reconstruct(blobs)
    assert len(frame) == 1 and np.allclose(frame.points_mm[0], truth[0], atol=1e-6)


def test_no_blobs_or_one_camera_gives_an_empty_frame() -> None:
    empty = [np.zeros((0, 2))] * 4
    for blobs in (empty, [CAMERAS[0].project(np.array([[0.0, 0, 1000]]))] + empty[1:]):
        frame = RECONSTRUCTOR.reconstruct(blobs)
        assert frame.points_mm.shape == (0, 3) and frame.blob_index.shape == (0, 4) and len(frame.views) == 0
    with pytest.raises(ValueError, match="2 cameras"):
        RECONSTRUCTOR.reconstruct(empty[:2])
    with pytest.raises(ValueError, match="at least two cameras"):
        Reconstructor(CAMERAS[:1])


def test_triangulate_known_correspondences_with_missing_views() -> None:
    rng = np.random.default_rng(10)
    truth = volume_points(rng, 5)
    px = np.stack([c.project(truth) for c in CAMERAS], axis=1)
    px[1, [0, 2]] = np.nan                 # seen by two cameras
    px[2, 1:] = np.nan                     # seen by one camera: no point
    points, rms = triangulate(CAMERAS, px)
    assert np.isnan(points[2]).all() and np.isnan(rms[2])
    keep = [0, 1, 3, 4]
    assert np.abs(points[keep] - truth[keep]).max() < 1e-6 and rms[keep].max() < 1e-6
    with pytest.raises(ValueError, match="points, 4, 2"):
        triangulate(CAMERAS, px[:, :3])


def test_points_c3d_is_nan_padded_and_written_atomically(tmp_path) -> None:
    frames = [np.array([[1.0, 2, 3], [4, 5, 6]]), np.zeros((0, 3)), np.array([[7.0, 8, 9]])]
    out = tmp_path / "points.c3d"
    assert write_points_c3d(out, frames, rate_hz=60.0) == 2
    data = read_points(out)
    assert data.labels == ["P001", "P002"] and data.rate_hz == 60.0
    assert np.allclose(data.points_mm[0], frames[0])
    assert np.isnan(data.points_mm[1]).all() and np.isnan(data.points_mm[2, 1]).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["points.c3d"]        # no temporary file left


# --- predictions and tracks ------------------------------------------------------------------------------------

def two_markers_on_one_epipolar_plane() -> np.ndarray:
    first = np.array([300.0, 200.0, 1200.0])
    return np.array([first, epipolar_plane_point(0, 1, first, 0.06, -0.04)])


def test_a_prediction_decides_a_pairing_no_geometry_decides() -> None:
    rng = np.random.default_rng(10)
    truth = two_markers_on_one_epipolar_plane()
    blobs, ids = shuffled_blobs(truth, rng, noise_px=0.1, cameras=[0, 1])
    assert len(RECONSTRUCTOR.reconstruct(blobs)) == 0              # alone, the frame is ambiguous
    predicted = truth + rng.normal(scale=3.0, size=truth.shape)      # a prediction a few mm off
    frame = RECONSTRUCTOR.reconstruct(blobs, predicted_mm=predicted)
    assert sorted(map(sorted, markers_of(frame, ids))) == [[0], [1]]
    assert np.linalg.norm(frame.points_mm - truth[frame.prediction], axis=1).max() < 3.0
    # a prediction supports only pairings within its gate: far off, the frame stays as ambiguous as it was
    assert len(RECONSTRUCTOR.reconstruct(blobs, predicted_mm=truth + [60.0, 0.0, 0.0])) == 0


def test_a_prediction_makes_no_point_the_blobs_do_not_show() -> None:
    rng = np.random.default_rng(11)
    truth = volume_points(rng, 5)
    blobs, ids = shuffled_blobs(truth, rng, noise_px=0.1)
    predicted = np.vstack([truth, [[0.0, 0.0, 1000.0], [500.0, 500.0, 500.0]]])     # two markers that are gone
    frame = RECONSTRUCTOR.reconstruct(blobs, predicted_mm=predicted)
    assert len(frame) == 5 and sorted(frame.prediction.tolist()) == [0, 1, 2, 3, 4]
    assert all(len(o) == 1 for o in markers_of(frame, ids))
    assert (frame.views == 4).all()
    # the first pass (blobs near the predictions' projections) and the full search agree
    alone = RECONSTRUCTOR.reconstruct(blobs)
    assert np.abs(np.sort(frame.points_mm, axis=0) - np.sort(alone.points_mm, axis=0)).max() < 1e-3
    assert (alone.prediction == -1).all() and len(alone.prediction) == 5


def test_tracks_carry_two_view_markers_through_an_ambiguous_frame() -> None:
    """Two markers moving on a line: seen by every camera for three frames, then only by cameras 0 and 1, on
    one epipolar plane of theirs. Each frame alone loses both; the tracks keep them, and when the markers are
    gone no point is made for them."""
    rng = np.random.default_rng(12)
    end = two_markers_on_one_epipolar_plane()
    velocity = np.array([[4.0, -2.0, 1.0], [-3.0, 0.0, 2.0]])          # mm a frame
    sequence = SequentialReconstructor(CAMERAS)
    for f in range(-3, 1):
        truth = end + f * velocity
        blobs, ids = shuffled_blobs(truth, rng, noise_px=0.1, cameras=None if f < 0 else [0, 1])
        frame = sequence.reconstruct(blobs)
        assert sorted(map(sorted, markers_of(frame, ids))) == [[0], [1]], f
    assert (frame.views == 2).all() and (frame.prediction >= 0).all()
    assert len(RECONSTRUCTOR.reconstruct(blobs)) == 0
    assert sequence.tracks == 2
    empty = [np.zeros((0, 2)) for _ in CAMERAS]
    assert len(sequence.reconstruct(empty)) == 0 and sequence.tracks == 2     # remembered, not shown
    for _ in range(sequence.options.track_memory_frames):
        sequence.reconstruct(empty)
    assert sequence.tracks == 0


def test_a_sequence_finds_what_single_frames_find_on_a_moving_subject() -> None:
    """A simulated subject (gym motion, body occlusion): frames in order with tracks find the markers seen by
    two cameras or more at least as often as frames alone, with no more ghosts."""
    from mocap.optical.simulate import body_capsules, segment_radii_mm, segment_tips_mm
    from mocap.simulate.markers import Artefacts
    from mocap.simulate.motion import pose
    from mocap.simulate.trial import simulate_trial
    trial = simulate_trial(3, "gym", seconds=1.0, markers=40,
                           artefacts=Artefacts(noise_sd_mm=0, occlusion_fraction=0, ghosts_per_s=0))
    centres_m, rotations = pose(trial.body, trial.motion)
    tips = segment_tips_mm(trial.body, centres_m, rotations)
    radii, parents = segment_radii_mm(trial.body), trial.body.parent_index()
    rng = np.random.default_rng(13)
    sequence = SequentialReconstructor(RECONSTRUCTOR)
    found = {"alone": 0, "tracked": 0}
    ghosts = {"alone": 0, "tracked": 0}
    wanted = 0
    for f in range(len(trial.markers_mm)):
        truth = trial.markers_mm[f]
        capsules = body_capsules(trial.joint_centres_mm[f], parents, radii, tips_mm=tips[f])
        px = [simulate_blobs(c, truth, 0.2, occluders=capsules, rng=rng) for c in CAMERAS]
        seen = np.array([np.isfinite(p[:, 0]) for p in px])
        wanted += int((seen.sum(axis=0) >= 2).sum())
        blobs = [p[rng.permutation(np.flatnonzero(s))] for p, s in zip(px, seen, strict=True)]
        for name, frame in (("alone", RECONSTRUCTOR.reconstruct(blobs)), ("tracked", sequence.reconstruct(blobs))):
            distance = np.linalg.norm(frame.points_mm[:, None] - truth[None], axis=2)
            near = distance.min(axis=1) <= 5.0 if len(frame) else np.zeros(0, dtype=bool)
            ghosts[name] += int((~near).sum())
            found[name] += len(set(distance.argmin(axis=1)[near].tolist())) if len(frame) else 0
    assert found["tracked"] >= found["alone"] and found["tracked"] / wanted > 0.95, (found, wanted)
    assert ghosts["tracked"] <= max(ghosts["alone"], 0.02 * found["tracked"]), ghosts


def test_a_sequence_refuses_a_step_back() -> None:
    with pytest.raises(ValueError, match="step"):
        SequentialReconstructor(CAMERAS).reconstruct([np.zeros((0, 2))] * 4, step=0)
