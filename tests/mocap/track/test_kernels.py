"""The compiled kernels give what the array forms give: kernel by kernel, and the whole tracker frame by frame
(the before/after check of compiling the frame loop: same labels, same postures)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.track import kernels
from mocap.track.fit import fit_about, fit_free, refine_posture, refine_posture_arrays
from mocap.track.model import TrackingModel
from mocap.track.rotations import matrices_from_quaternions, quaternions_from_matrices
from mocap.track.segment_fit import unambiguous


@pytest.fixture(scope="module")
def model() -> TrackingModel:
    trial = simulate_trial(seed=3, motion="free", seconds=0.2)
    return TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))


def test_the_compiled_final_fit_matches_the_array_form_with_and_without_the_joint_pull(model):
    rng = np.random.default_rng(0)
    relative = Rotation.from_rotvec(rng.normal(scale=0.3, size=(model.segments, 3))).as_matrix()
    world, origin = model.forward(relative, relative[model.root], np.array([10.0, 20, 900]))
    seen_mm = model.marker_positions(world, origin) + rng.normal(scale=2.0, size=(model.markers, 3))
    seen = rng.random(model.markers) > 0.25
    seen_mm[~seen] = 0.0
    start = Rotation.from_rotvec(rng.normal(scale=0.05, size=(model.segments, 3))).as_matrix() @ world
    target = Rotation.from_rotvec(rng.normal(scale=0.3, size=(model.segments, 3))).as_matrix()
    for kwargs in ({}, {"target": target, "target_mm_per_rad": 25.0}):
        compiled = refine_posture(model, start, origin[model.root] + 5.0, seen_mm, seen, **kwargs)
        arrays = refine_posture_arrays(model, start, origin[model.root] + 5.0, seen_mm, seen, **kwargs)
        assert np.allclose(compiled[0], arrays[0], atol=1e-12)
        assert np.allclose(compiled[1], arrays[1], atol=1e-9)


def test_points_beyond_doubt_match_the_array_form_with_ties_and_crowds():
    rng = np.random.default_rng(1)
    for _ in range(200):
        distance = np.round(rng.uniform(0, 60, size=(rng.integers(1, 9), rng.integers(1, 9))))   # ties
        assert kernels.unambiguous(distance, 10.0, 20.0).tolist() == unambiguous(distance).tolist()


def test_the_single_segment_fits_match_the_array_forms_lines_and_lone_markers_included():
    rng = np.random.default_rng(2)
    for n in range(100):
        count = 1 + n % 4
        local = rng.normal(scale=80.0, size=(count, 3))
        if n % 7 == 0 and count >= 2:
            local = np.outer(np.arange(1, count + 1), [0, 60.0, 0])             # in line with the pivot
        turn, prior = Rotation.random(2, random_state=n).as_matrix()
        pivot = rng.normal(scale=300.0, size=3)
        seen = pivot + local @ turn.T + rng.normal(scale=0.5, size=local.shape)
        assert np.allclose(kernels.fit_about(pivot, local, seen, prior), fit_about(pivot, local, seen, prior),
                           atol=1e-9)
        rotation, origin = kernels.fit_free(local, seen, prior, pivot)
        expected = fit_free(local, seen, prior, pivot)
        assert np.allclose(rotation, expected[0], atol=1e-9) and np.allclose(origin, expected[1], atol=1e-6)


def test_the_compiled_inverse_kinematics_matches_the_array_form():
    from mocap.track.fit import JointPrior, solve_two_segments, solve_two_segments_arrays
    rng = np.random.default_rng(5)
    parent, inner, outer, rel_inner, rel_outer = Rotation.random(5, random_state=6).as_matrix()
    joints = (JointPrior(rel_inner, np.array([0.0, 0, 1]), 3.0, 40.0), JointPrior(rel_outer, np.array([0, 1.0, 0]),
                                                                                    10.0, 20.0))
    local = rng.normal(scale=50.0, size=(3, 3))
    observed = np.array([0, 0, 300.0]) + local + rng.normal(scale=20.0, size=(3, 3))
    args = (np.zeros(3), parent, inner, np.array([0, 0, 250.0]), outer, local, observed, *joints)
    compiled, arrays = solve_two_segments(*args), solve_two_segments_arrays(*args)
    assert np.allclose(compiled[0], arrays[0], atol=1e-9) and np.allclose(compiled[1], arrays[1], atol=1e-9)
    assert compiled[2] == pytest.approx(arrays[2], abs=1e-6)


def test_quaternion_kernels_match_the_array_forms():
    rotations = Rotation.from_rotvec(np.vstack([np.zeros(3), np.diag([np.pi - 1e-6] * 3),
                                                Rotation.random(100, random_state=3).as_rotvec()])).as_matrix()
    assert np.allclose(kernels.quaternions_from_matrices(rotations), quaternions_from_matrices(rotations))
    q = Rotation.random(50, random_state=4).as_quat() * 3.0
    assert np.allclose(kernels.matrices_from_quaternions(q), matrices_from_quaternions(q))


def _use_array_forms(monkeypatch):
    """Every place the frame loop calls a kernel, back to the array form it replaced."""
    import mocap.track.inverse_kinematics as inverse_kinematics
    import mocap.track.tracker as tracker_module
    from mocap.track.fit import solve_two_segments_arrays
    from mocap.track.joint_motion import JointMotion
    from mocap.track.labelling import LabellingPass
    from mocap.track.predict import PosturePredictor
    from mocap.track.segment_fit import SegmentFitter

    def prepare(self, points, distance):
        self.easy = unambiguous(distance)
        self.easy_points = points
    monkeypatch.setattr(LabellingPass, "_level_step", LabellingPass._level_step_arrays)
    monkeypatch.setattr(LabellingPass, "_easy_segments", LabellingPass._easy_segments_arrays)
    monkeypatch.setattr(SegmentFitter, "prepare", prepare)
    monkeypatch.setattr(tracker_module, "refine_posture", refine_posture_arrays)
    monkeypatch.setattr(SegmentFitter, "compiled", False)
    monkeypatch.setattr(inverse_kinematics, "solve_two_segments", solve_two_segments_arrays)
    monkeypatch.setattr(PosturePredictor, "compiled", False)
    monkeypatch.setattr(JointMotion, "compiled", False)


def _ghosts_and_occlusion():
    return simulate_trial(seed=8, motion="gym", seconds=8.0,
                          artefacts=Artefacts(occlusion_fraction=0.08, ghosts_per_s=2.0))


def _forearm_dropout():
    from mocap.simulate.trial import shuffle_channels
    trial = simulate_trial(seed=24, motion="free", seconds=6.0,
                           artefacts=Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0, ghosts_per_s=0.0))
    markers = trial.markers_mm.copy()
    markers[150:180, trial.layout.segment_index == trial.body.index("forearm_l")] = np.nan
    trial.points_mm, trial.identity = shuffle_channels(markers, [], np.random.default_rng(1))
    return trial


@pytest.mark.parametrize("make_trial", [_ghosts_and_occlusion, _forearm_dropout])
def test_the_compiled_tracker_labels_and_poses_every_frame_as_the_array_forms(monkeypatch, make_trial):
    from mocap.track.tracker import INVERSE_KINEMATICS, Tracker
    trial = make_trial()
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    compiled = Tracker(model)
    fast = [compiled.step(points) for points in trial.points_mm]
    _use_array_forms(monkeypatch)
    reference = Tracker(model)
    slow = [reference.step(points) for points in trial.points_mm]
    for a, b in zip(fast, slow, strict=True):
        assert np.array_equal(a.labels, b.labels)
        assert np.array_equal(a.status, b.status)
        assert np.allclose(a.world, b.world, atol=1e-9) and np.allclose(a.origin_mm, b.origin_mm, atol=1e-6)
    assert compiled.reinitialisations == reference.reinitialisations
    if make_trial is _forearm_dropout:
        assert any((frame.status == INVERSE_KINEMATICS).any() for frame in fast)     # solved by IK
