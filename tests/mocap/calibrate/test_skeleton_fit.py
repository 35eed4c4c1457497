"""The rigid skeleton fit: joints of two-marker segments placed as points of both segments."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.calibrate import joint_placement
from mocap.calibrate.joint_placement import SKELETON_FIT, joints_of_tree, trusted
from mocap.calibrate.skeleton_fit import fit_skeleton

FRAMES = 300


def _chain(markers_per_segment: int, noise_mm: float = 0.5, seed: int = 3):
    """A root and two segments hanging from it in a row (a thigh and a shank below a pelvis), each with
    ``markers_per_segment`` markers, turning at random about their joints; markers (frames, fragments, 3) with one
    fragment per marker, the segments as lists of tracks, the tree and the true joints per frame."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, FRAMES)
    def turning(scale: float, phase: float) -> np.ndarray:
        angles = scale * np.stack([np.sin(t + phase), np.sin(1.3 * t + 2 * phase), np.sin(0.7 * t + 3 * phase)], 1)
        return Rotation.from_rotvec(angles).as_matrix()
    rotations = [turning(0.4, 0.0), turning(0.8, 1.0), turning(0.8, 2.0)]
    offsets = [np.zeros(3), np.array([80.0, 0, -60]), np.array([0.0, 20, -400])]   # joints in the parent's frame
    local = [rng.normal(scale=60.0, size=(markers_per_segment, 3)) + [0, 0, -100 * (s > 0)] for s in range(3)]
    origin = [np.tile([0.0, 0, 1000], (FRAMES, 1))]
    for s in (1, 2):
        origin.append(origin[s - 1] + np.einsum("fij,j->fi", rotations[s - 1], offsets[s]))
    points = [origin[s][:, None] + np.einsum("fij,mj->fmi", rotations[s], local[s]) for s in range(3)]
    frag = np.concatenate(points, axis=1) + rng.normal(scale=noise_mm, size=(FRAMES, 3 * markers_per_segment, 3))
    segments = [[[s * markers_per_segment + k] for k in range(markers_per_segment)] for s in range(3)]
    edges = [(0, 1), (1, 2)]
    return frag, segments, edges, {(0, 1): origin[1], (1, 2): origin[2]}


def test_two_markers_and_their_joints_fix_every_segment_of_a_chain():
    frag, segments, edges, truth = _chain(2)
    tracks = [frag[:, [f for track in seg for f in track]] for seg in segments]
    start = {e: truth[e] + np.array([40.0, -30, 25]) for e in edges}      # centimetres off, every frame alike
    fitted = fit_skeleton(tracks, edges, start, root=0)
    for e in edges:
        error = np.linalg.norm(fitted.centres_mm[e] - truth[e], axis=1)
        assert np.median(error) < 2.0 and np.percentile(error, 95) < 4.0, (e, np.median(error))
    assert fitted.rms_mm < 1.5


def test_a_marker_on_the_wrong_track_for_a_while_does_not_pull_the_joints():
    frag, segments, edges, truth = _chain(2)
    frag[100:130, 3] = frag[100:130, 5] + [5.0, 0, 0]      # the thigh's second track follows a shank marker
    tracks = [frag[:, [f for track in seg for f in track]] for seg in segments]
    fitted = fit_skeleton(tracks, edges, {e: truth[e] + 20.0 for e in edges}, root=0)
    for e in edges:
        error = np.linalg.norm(fitted.centres_mm[e] - truth[e], axis=1)
        assert np.median(error) < 3.0, (e, np.median(error))
    assert fitted.marker_mm[1][1] > 2 * fitted.marker_mm[1][0]      # and the wrong stretch shows in its marker


def test_pair_by_pair_joints_of_two_marker_segments_are_replaced_by_the_fitted_ones():
    frag, segments, edges, truth = _chain(2)
    estimates = joints_of_tree(frag, segments, edges, reference=0)
    for e in edges:
        assert estimates[e].initialiser == SKELETON_FIT and trusted(estimates[e])
        assert np.median(np.linalg.norm(estimates[e].centres_mm - truth[e], axis=1)) < 2.0


def test_segments_with_a_pose_of_their_own_keep_their_closed_forms(monkeypatch):
    frag, segments, edges, _ = _chain(3)
    called = []
    monkeypatch.setattr(joint_placement, "fit_skeleton", lambda *a, **k: called.append(a))
    estimates = joints_of_tree(frag, segments, edges, reference=0)
    assert not called and all(trusted(e) and e.initialiser != SKELETON_FIT for e in estimates.values())


@pytest.mark.parametrize("joint", [(0, 1), (1, 2)])
def test_a_joint_never_placed_is_left_for_the_refusal(monkeypatch, joint):
    frag, segments, edges, _ = _chain(2)
    frag[:, [2 * joint[1], 2 * joint[1] + 1]] = np.nan          # the child segment is never seen
    estimates = joints_of_tree(frag, segments, edges, reference=0)
    assert not np.isfinite(estimates[joint].centres_mm).any()
