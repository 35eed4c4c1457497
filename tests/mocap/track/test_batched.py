"""The batched forms the frame loop uses give what the one-at-a-time forms give."""
import numpy as np
from scipy.spatial.transform import Rotation

from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.track.fit import fit_about, fit_about_all, minimal_rotation, minimal_rotations
from mocap.track.model import TrackingModel
from mocap.track.rotations import matrices_from_quaternions, quaternions_from_matrices


def test_fit_about_all_matches_fit_about_segment_by_segment_with_lines_and_lone_markers():
    rng = np.random.default_rng(0)
    counts = [1, 2, 3, 4, 2, 1, 3]
    group = np.repeat(np.arange(len(counts)), counts)
    local = rng.normal(scale=80.0, size=(len(group), 3))
    local[group == 4] = np.array([[0, 50.0, 0], [0, 120.0, 0]])          # two markers in line with the pivot
    truth = Rotation.random(len(counts), random_state=1).as_matrix()
    prior = Rotation.random(len(counts), random_state=2).as_matrix()
    pivot = rng.normal(scale=500.0, size=(len(counts), 3))
    seen = pivot[group] + np.einsum("mij,mj->mi", truth[group], local) + rng.normal(scale=0.5, size=local.shape)
    batched = fit_about_all(pivot, local, seen, group, prior)
    for k in range(len(counts)):
        mine = group == k
        assert np.allclose(batched[k], fit_about(pivot[k], local[mine], seen[mine], prior[k]), atol=1e-9)


def test_minimal_rotations_match_the_single_form_including_opposite_directions():
    a = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.3, -0.2, 0.9], [0, 0, 2.0]])
    b = np.array([[0, 1.0, 0], [0, -1.0, 0], [0.1, 0.8, -0.2], [0, 0, 5.0]])
    batched = minimal_rotations(a, b)
    for k in range(len(a)):
        assert np.allclose(batched[k], minimal_rotation(a[k], b[k]))
        assert np.allclose(batched[k] @ (a[k] / np.linalg.norm(a[k])), b[k] / np.linalg.norm(b[k]))


def test_quaternions_match_scipy_up_to_sign_near_every_branch():
    rotations = Rotation.from_rotvec(np.vstack([np.zeros(3), np.diag([np.pi - 1e-6] * 3),
                                                Rotation.random(200, random_state=3).as_rotvec()]))
    q = quaternions_from_matrices(rotations.as_matrix())
    assert np.allclose(np.abs(np.einsum("si,si->s", q, rotations.as_quat())), 1.0)
    assert np.allclose(matrices_from_quaternions(q), rotations.as_matrix())


def test_forward_kinematics_by_levels_matches_the_chain_walked_one_segment_at_a_time():
    trial = simulate_trial(seed=3, motion="free", seconds=0.2)
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    relative = Rotation.random(model.segments, random_state=4).as_matrix()
    world, origin = model.forward(relative, relative[model.root], np.array([10.0, 20, 30]))
    for k in range(model.segments):
        p = model.parent[k]
        if p >= 0:
            assert np.allclose(world[k], world[p] @ relative[k])
            assert np.allclose(origin[k], origin[p] + world[p] @ model.offset_mm[k])
    assert sum(len(level) for level in model.levels) == model.segments


def test_the_quick_path_labels_and_poses_as_the_per_segment_search_does(monkeypatch):
    """Segments whose markers are all beyond doubt (or hidden) skip the hypothesis search; with the search forced
    on every segment the labels are the same, ghosts and occlusion included (but for the rare frame where a
    segment searched first would have taken a point beyond doubt for another marker: the quick path takes those
    first)."""
    from mocap.simulate.markers import Artefacts
    from mocap.track.labelling import LabellingPass
    from mocap.track.tracker import Tracker
    trial = simulate_trial(seed=7, motion="free", seconds=6.0,
                           artefacts=Artefacts(occlusion_fraction=0.08, ghosts_per_s=2.0))
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    quick = Tracker(model)
    fast = [quick.step(points) for points in trial.points_mm]
    original = LabellingPass._easy_segments
    used = []

    def none_quick(self, distance):
        found, partial, far = original(self, distance)
        used.append(int(found.sum()))
        return np.zeros_like(found), partial, far
    monkeypatch.setattr(LabellingPass, "_easy_segments", none_quick)
    slow = Tracker(model)
    same = [np.array_equal(slow.step(points).labels, frame.labels) for points, frame in zip(trial.points_mm, fast,
                                                                                           strict=True)]
    print(f"{np.mean(same):.4f} of frames labelled alike")
    assert np.mean(same) > 0.99
    assert np.mean(used) > model.segments / 2           # the quick path is the usual one
