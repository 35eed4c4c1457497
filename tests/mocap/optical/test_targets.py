"""Rigid targets: the definitions, finding and posing them in a body's cloud, DESP through a missing frame."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.optical.desp import PosePredictor
from mocap.optical.targets import (
    Target,
    TargetFileError,
    TargetTracker,
    builtin_targets,
    check_targets,
    load_targets,
    targets_from,
)
from mocap.simulate.trial import simulate_trial

RATE_HZ = 60.0


@pytest.fixture(scope="module")
def body():
    """A walking subject's 40 markers with the capture's noise, occlusions and ghosts: the cloud targets hide in."""
    return simulate_trial(seed=5, motion="walk", seconds=4.0, markers=40)


def target_paths(frames: int, rate_hz: float = RATE_HZ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """True poses (rotations (f, 3, 3), translations (f, 3) mm) of the three targets: a head turning and nodding
    above the body, a pointer swung in a circle while it turns, the treadmill standing still."""
    t = np.arange(frames) / rate_hz
    head_r = Rotation.from_euler("ZXY", np.c_[40 * np.sin(1.3 * t), 15 * np.sin(2.1 * t), 5 * np.sin(0.7 * t)],
                                 degrees=True).as_matrix()
    head_t = np.c_[30 * np.sin(t), 900 * t / t[-1] * 0 + 20 * np.cos(t), 1650 + 10 * np.sin(3 * t)]
    pointer_r = Rotation.from_euler("ZXY", np.c_[90 * t, 30 * np.sin(2 * t), 20 * np.cos(t)],
                                    degrees=True).as_matrix()
    pointer_t = np.c_[300 + 250 * np.cos(2 * np.pi * 0.8 * t), 400 + 250 * np.sin(2 * np.pi * 0.8 * t),
                      1100 + 100 * np.sin(t)]
    tread_r = np.broadcast_to(Rotation.from_euler("z", 2.0, degrees=True).as_matrix(), (frames, 3, 3))
    tread_t = np.broadcast_to(np.array([15.0, -40.0, 0.0]), (frames, 3))
    return {"head_band": (head_r, head_t), "pointer": (pointer_r, pointer_t), "treadmill_frame": (tread_r, tread_t)}


def scene(body, names, noise_mm: float = 0.0, seed: int = 0, hide=None):
    """Per frame: the body's points with the named targets' markers shuffled in; the truth beside them."""
    rng = np.random.default_rng(seed)
    frames = body.points_mm.shape[0]
    paths = target_paths(frames)
    targets = {t.name: t for t in builtin_targets(names)}
    clouds, truth = [], []
    for f in range(frames):
        parts = [body.points_mm[f][np.isfinite(body.points_mm[f]).all(axis=1)]]
        for name in names:
            rotation, translation = paths[name][0][f], paths[name][1][f]
            markers = targets[name].markers_mm @ rotation.T + translation
            markers = markers + rng.normal(scale=noise_mm, size=markers.shape)
            if hide is not None:
                markers = markers[[k for k in range(len(markers)) if not hide(name, f, k)]]
            parts.append(markers)
        cloud = np.concatenate(parts)
        clouds.append(cloud[rng.permutation(len(cloud))])
        truth.append({name: (paths[name][0][f], paths[name][1][f]) for name in names})
    return list(targets.values()), clouds, truth


def errors(pose, rotation, translation):
    """(position error mm, rotation error deg) of a pose against the truth."""
    angle = np.degrees(Rotation.from_matrix(pose.rotation @ rotation.T).magnitude())
    return float(np.linalg.norm(pose.translation_mm - translation)), float(angle)


def track(targets, clouds, **options):
    tracker = TargetTracker(targets, rate_hz=RATE_HZ, **options)
    return tracker, [tracker.step(cloud, f / RATE_HZ) for f, cloud in enumerate(clouds)]


# --- definitions -----------------------------------------------------------------------------------------------
def test_the_built_in_targets_are_unambiguous_and_in_mm():
    targets = builtin_targets()
    assert [t.name for t in targets] == ["head_band", "pointer", "treadmill_frame"]
    check_targets(targets)                        # no shared triangle, no repeated distance, nothing in line
    for t in targets:
        d = np.sort(t.distances_mm[np.triu_indices(len(t.markers_mm), 1)])
        assert np.diff(d).min() > 10.0, t.name    # far more than the 2 mm tolerance
        assert 80.0 < d.min() and d.max() < 1500.0
        for tri in itertools.combinations(range(len(t.markers_mm)), 3):     # any three span a wide triangle
            spread = t.markers_mm[list(tri)] - t.markers_mm[list(tri)].mean(axis=0)
            assert np.linalg.svd(spread, compute_uv=False)[1] > 50.0, (t.name, tri)


def write(tmp_path, text: str, name: str = "target.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, field, fix", [
    ("name: stick\nmarkers_mm: [[0, 0, 0], [100, 0, 0]]\n", "markers_mm", "at least 3 markers"),
    ("name: square\nmarkers_mm: [[0, 0, 0], [100, 0, 0], [100, 100, 0], [0, 100, 0]]\n", "square.markers_mm",
     "every two distances differ"),
    ("name: line\nmarkers_mm: [[0, 0, 0], [50, 0, 0], [170, 3, 0], [-60, 40, 110]]\n", "line.markers_mm",
     "sideways"),
    ("name: bad-name\nmarkers_mm: [[0, 0, 0], [50, 0, 0], [0, 90, 0]]\n", "name", "letters, digits"),
    ("name: t\nmarkers_mm: [[0, 0], [50, 0], [0, 90]]\n", "markers_mm", "[x, y, z]"),
    ("name: t\nunits: m\nmarkers_mm: [[0, 0, 0], [50, 0, 0], [0, 90, 0]]\n", "units", "in mm"),
    ("name: t\nmarker_mm: [[0, 0, 0], [50, 0, 0], [0, 90, 0]]\n", "marker_mm", "name, markers_mm"),
    ("targets: []\n", "targets", "list targets"),
    ("[1, 2]\n", "file", "name: and markers_mm:"),
])
def test_a_bad_target_file_names_the_file_the_field_and_the_fix(tmp_path, text, field, fix):
    path = write(tmp_path, text)
    with pytest.raises(TargetFileError) as caught:
        load_targets(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: {field}: ") and "fix: " in message and fix in message, message


def test_two_targets_sharing_a_triangle_are_refused(tmp_path):
    path = write(tmp_path, "targets:\n"
                 "  - {name: a, markers_mm: [[0, 0, 0], [60, 0, 0], [0, 130, 0], [-116, 75, 99]]}\n"
                 "  - {name: b, markers_mm: [[0, 0, 0], [60, 0, 0], [0, 130, 0], [3, 108, -85]]}\n")
    with pytest.raises(TargetFileError, match=r"b\.markers_mm: ambiguous distances: markers \(0, 1, 2\)"):
        load_targets(path)
    with pytest.raises(TargetFileError, match="no built-in target 'wand'"):
        targets_from(["wand"])
    with pytest.raises(TargetFileError, match="cannot be read"):
        targets_from([str(tmp_path / "missing.yaml")])


def test_a_file_may_hold_several_targets(tmp_path):
    path = write(tmp_path, "targets:\n"
                 "  - {name: a, markers_mm: [[0, 0, 0], [60, 0, 0], [0, 130, 0], [-116, 75, 99]]}\n"
                 "  - {name: b, markers_mm: [[0, 0, 0], [90, 0, 0], [0, 180, 10], [-70, -60, 30]]}\n")
    assert [t.name for t in targets_from([str(path), "pointer"])] == ["a", "b", "pointer"]


# --- finding and posing ----------------------------------------------------------------------------------------
def test_three_targets_in_a_body_cloud_are_posed_exactly_without_noise(body):
    targets, clouds, truth = scene(body, ["head_band", "pointer", "treadmill_frame"])
    tracker, frames = track(targets, clouds)
    worst_mm = worst_deg = 0.0
    for poses, true in zip(frames, truth, strict=True):
        assert sorted(p.name for p in poses) == sorted(true) and not any(p.coasted for p in poses)
        for pose in poses:
            position, angle = errors(pose, *true[pose.name])
            worst_mm, worst_deg = max(worst_mm, position), max(worst_deg, angle)
    assert worst_mm <= 0.5 and worst_deg <= 0.2, (worst_mm, worst_deg)
    counts = tracker.counts()
    # Found by the search, then near the prediction every frame after (the fast pointer may need the search again
    # in its first frames, while DESP learns its speed from rest).
    assert all(c["searched"] <= 3 and c["near_prediction"] + c["searched"] == len(clouds) for c in counts.values())
    assert counts["head_band"]["searched"] == counts["treadmill_frame"]["searched"] == 1, counts


def test_the_markers_found_are_the_targets_and_the_rest_is_the_body(body):
    targets, clouds, _ = scene(body, ["head_band", "pointer"])
    tracker = TargetTracker(targets, rate_hz=RATE_HZ)
    body_points = body.points_mm[0][np.isfinite(body.points_mm[0]).all(axis=1)]
    poses = tracker.step(clouds[0], 0.0)
    used = np.concatenate([p.marker_index for p in poses])
    assert (used >= 0).all() and len(set(used)) == 8
    rest = clouds[0][tracker.remaining()]
    assert len(rest) == len(body_points)
    assert {tuple(p) for p in rest.round(6)} == {tuple(p) for p in body_points.round(6)}
    for pose, target in zip(poses, targets, strict=True):    # each marker is where the pose puts it
        assert np.allclose(clouds[0][pose.marker_index], target.markers_mm @ pose.rotation.T + pose.translation_mm)


def test_noisy_markers_give_poses_about_as_good_as_the_noise(body):
    noise_mm = 0.5
    targets, clouds, truth = scene(body, ["head_band", "pointer", "treadmill_frame"], noise_mm=noise_mm, seed=1)
    tracker, frames = track(targets, clouds)
    position = {t.name: [] for t in targets}
    found = 0
    for poses, true in zip(frames, truth, strict=True):
        for pose in poses:
            found += not pose.coasted
            position[pose.name].append(errors(pose, *true[pose.name]))
    assert found >= 0.99 * 3 * len(clouds)
    for name, errs in position.items():
        e = np.array(errs)
        rms_mm, rms_deg = np.sqrt((e ** 2).mean(axis=0))
        # The centroid of k markers carries noise/sqrt(k) per axis (about 0.43 mm in 3D for 4 markers, more for
        # the pointer, whose origin is its tip, far from the markers); the rotation about noise/size radians.
        assert rms_mm < 2.5 * noise_mm, (name, rms_mm)
        assert rms_deg < {"head_band": 0.6, "pointer": 0.6, "treadmill_frame": 0.1}[name], (name, rms_deg)


def test_no_target_is_found_in_a_body_alone(body):
    tracker, frames = track(builtin_targets(), list(body.points_mm))      # NaN rows (empty channels) included
    assert sum(len(poses) for poses in frames) == 0
    assert all(len(tracker.remaining()) > 30 for _ in [0])


def test_a_hidden_marker_leaves_a_pose_from_the_other_three(body):
    # The head band's marker 2 (behind the right ear) is hidden from frame 30 on; the pointer loses marker 0 on
    # even frames between 60 and 120.
    def hide(name, frame, marker):
        return (name == "head_band" and marker == 2 and frame >= 30) or \
            (name == "pointer" and marker == 0 and 60 <= frame < 120 and frame % 2 == 0)
    targets, clouds, truth = scene(body, ["head_band", "pointer"], hide=hide)
    tracker, frames = track(targets, clouds)
    for f, (poses, true) in enumerate(zip(frames, truth, strict=True)):
        assert [p.name for p in poses] == ["head_band", "pointer"], f
        for pose in poses:
            assert not pose.coasted
            position, angle = errors(pose, *true[pose.name])
            assert position <= 0.5 and angle <= 0.2, (f, pose.name, position, angle)
        assert poses[0].markers_found == (3 if f >= 30 else 4)
        assert poses[0].marker_index[2] == (-1 if f >= 30 else poses[0].marker_index[2])


def test_a_target_seen_with_three_markers_only_is_not_acquired_unless_asked(body):
    targets, clouds, _ = scene(body, ["head_band"], hide=lambda name, frame, marker: marker == 1)
    _, frames = track(targets, clouds[:30])
    assert sum(len(p) for p in frames) == 0
    _, frames = track(targets, clouds[:30], acquire_markers=3)
    assert all(len(p) == 1 and p[0].markers_found == 3 for p in frames)
    # Four of five are enough for the treadmill's frame.
    targets, clouds, _ = scene(body, ["treadmill_frame"], hide=lambda name, frame, marker: marker == 4)
    _, frames = track(targets, clouds[:30])
    assert all(len(p) == 1 and p[0].markers_found == 4 for p in frames)


def test_desp_coasts_through_a_missing_frame_and_the_target_is_picked_up_near_the_prediction(body):
    gone = {40, 41, 90}                    # the pointer is hidden whole in these frames
    targets, clouds, truth = scene(body, ["pointer"], hide=lambda name, frame, marker: frame in gone)
    tracker = TargetTracker(targets, rate_hz=RATE_HZ)
    frames, how = [], []
    for f, cloud in enumerate(clouds):
        before = tracker.counts()["pointer"]
        frames.append(tracker.step(cloud, f / RATE_HZ))
        how.append(next(k for k, v in tracker.counts()["pointer"].items() if v > before[k]))
    for f in gone:
        [pose] = frames[f]
        assert pose.coasted and (pose.marker_index == -1).all() and np.isnan(pose.rms_mm)
        position, angle = errors(pose, *truth[f]["pointer"])
        assert position < 25.0 and angle < 3.0, (f, position, angle)      # it moves 21 mm a frame on a circle
    # Back near the prediction at once after one frame coasted; after two, 22 mm off on the circle, it is searched
    # for. In its first frames DESP is still learning the speed (from rest), and the search finds it.
    assert how[91] == "near_prediction" and how[42] == "searched"
    assert how[:3] == ["searched"] * 3 and set(how[3:40]) == {"near_prediction"}
    # Three frames in a row are too many: the third is no longer predicted, and the search finds it again.
    targets, clouds, _ = scene(body, ["pointer"], hide=lambda name, frame, marker: 40 <= frame < 43)
    tracker, frames = track(targets, clouds)
    assert [len(frames[f]) for f in range(39, 44)] == [1, 1, 1, 0, 1]
    assert tracker.counts()["pointer"]["searched"] == 3 + 1     # the first three frames, then frame 43


def test_a_gap_in_time_is_coasted_through():
    pointer = builtin_targets(["pointer"])[0]
    tracker = TargetTracker([pointer])
    for f in range(10):
        tracker.step(pointer.markers_mm + [5.0 * f, 0, 0], f / RATE_HZ)
    # Frame 10 never came; frame 11 is where the trend says.
    [pose] = tracker.step(pointer.markers_mm + [55.0, 0, 0], 11 / RATE_HZ)
    assert not pose.coasted and tracker.counts()["pointer"]["near_prediction"] == 10
    assert np.allclose(pose.translation_mm, [55.0, 0, 0])


def test_two_targets_side_by_side_are_told_apart(body):
    targets = builtin_targets(["head_band", "pointer"])
    head, pointer = targets
    rng = np.random.default_rng(3)
    tracker = TargetTracker(targets)
    for f in range(20):
        turn_h = Rotation.random(random_state=rng).as_matrix()
        turn_p = Rotation.random(random_state=rng).as_matrix()
        cloud = np.vstack([head.markers_mm @ turn_h.T + [0, 0, 1500],
                           pointer.markers_mm @ turn_p.T + [60, 40, 1520],     # interleaved with the band
                           body.points_mm[f]])
        tracker.reset()                     # random poses: every frame searched afresh
        poses = {p.name: p for p in tracker.step(cloud, f / RATE_HZ)}
        assert set(poses) == {"head_band", "pointer"}
        assert np.allclose(poses["head_band"].rotation, turn_h) and np.allclose(poses["pointer"].rotation, turn_p)
        assert poses["head_band"].marker_index.tolist() == [0, 1, 2, 3]
        assert poses["pointer"].marker_index.tolist() == [4, 5, 6, 7]


def test_a_wrong_point_near_the_prediction_is_dropped():
    pointer = builtin_targets(["pointer"])[0]
    tracker = TargetTracker([pointer])
    for f in range(5):
        tracker.step(pointer.markers_mm, f / RATE_HZ)
    seen = pointer.markers_mm.copy()
    decoy = seen[1] + [8.0, 0.0, 0.0]      # marker 1 hidden, a ghost 8 mm beside where it was
    [pose] = tracker.step(np.vstack([seen[[0, 2, 3]], decoy]), 5 / RATE_HZ)
    assert pose.marker_index.tolist() == [0, -1, 1, 2] and pose.rms_mm < 1e-9
    assert np.allclose(pose.translation_mm, 0.0, atol=1e-9)


def test_three_markers_far_from_the_prediction_are_not_the_tracked_target():
    pointer = builtin_targets(["pointer"])[0]
    tracker = TargetTracker([pointer])
    for f in range(5):
        tracker.step(pointer.markers_mm + [2.0 * f, 0, 0], f / RATE_HZ)
    # Two markers where the pointer is; three of its markers' distances 400 mm away (another cloud's chance match).
    decoy = pointer.markers_mm[[0, 1, 2]] + [400.0, 0, 0]
    [pose] = tracker.step(np.vstack([pointer.markers_mm[[0, 3]] + [10.0, 0, 0], decoy]), 5 / RATE_HZ)
    assert pose.coasted and abs(pose.translation_mm[0] - 10.0) < 1.0
    # All four of its markers there, though, and it is the pointer, wherever it is.
    [pose] = tracker.step(pointer.markers_mm + [400.0, 0, 0], 6 / RATE_HZ)
    assert not pose.coasted and np.allclose(pose.translation_mm, [400.0, 0, 0])


def test_the_predictor_alone():
    p = PosePredictor(max_coast_frames=1)
    assert not p.ready and not p.can_coast
    with pytest.raises(RuntimeError, match="cannot coast"):
        p.coast()
    for k in range(20):
        p.update(np.eye(3), np.array([10.0 * k, 0, 0]))
    assert p.can_coast
    rotation, translation = p.coast()
    assert np.allclose(rotation, np.eye(3)) and np.allclose(translation, [200.0, 0, 0], atol=0.01)
    assert not p.can_coast


def test_a_target_built_in_code():
    t = Target("tri", [[0, 0, 0], [50, 0, 0], [0, 90, 0]])
    assert t.markers_mm.shape == (3, 3) and t.distances_mm[0, 2] == 90.0
    tracker = TargetTracker([t], acquire_markers=3)
    [pose] = tracker.step(np.array([[0, 0, 0], [50, 0, 0], [0, 90, 0]], float), 0.0)
    assert np.allclose(pose.rotation, np.eye(3))
