"""Fragments linked to the wrong marker of their segment are put right by their distances to the joints."""
import numpy as np
from scipy.spatial.transform import Rotation

from mocap.calibrate.reassign import _height, _sides, reassign

FRAMES = 300


def _limb(local_mm: list, seed: int = 0, noise_mm: float = 1.0):
    """Markers on a limb turning about a fixed proximal joint, and its two joints, per frame."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, FRAMES)[:, None]
    turns = Rotation.from_rotvec(np.hstack([0.8 * np.sin(t), 0.6 * np.sin(0.7 * t + 1), 0.3 * np.cos(1.3 * t)]))
    markers = np.stack([turns.apply(p) for p in local_mm], axis=1) + rng.normal(0, noise_mm, (FRAMES, len(local_mm), 3))
    joints = [np.zeros((FRAMES, 3)), turns.apply([0.0, 0.0, -300.0])]
    return markers, joints


def _fragments(markers: np.ndarray, pieces: list) -> np.ndarray:
    """Cut marker tracks into fragments: pieces are (marker, first frame, end frame)."""
    out = np.full((FRAMES, len(pieces), 3), np.nan)
    for k, (m, first, end) in enumerate(pieces):
        out[first:end, k] = markers[first:end, m]
    return out


def test_a_fragment_seen_alone_and_linked_to_the_other_marker_goes_back():
    markers, joints = _limb([[40, 0, -80], [-30, 20, -220]])
    # Marker 0 alone in the first 60 frames, then both; the gap linker put the first piece on marker 1's track.
    frag = _fragments(markers, [(0, 0, 60), (1, 80, FRAMES), (0, 90, FRAMES)])
    tracks, moves = reassign(frag, [[0, 1], [2]], joints)
    assert moves == 1 and sorted(tracks) == [[0, 2], [1]]


def test_two_markers_swapped_across_one_gap_are_swapped_back():
    markers, joints = _limb([[40, 0, -80], [-30, 20, -220]], seed=1)
    frag = _fragments(markers, [(0, 0, 120), (1, 0, 120), (1, 140, FRAMES), (0, 140, FRAMES)])
    tracks, moves = reassign(frag, [[0, 2], [1, 3]], joints)   # both continuations on the wrong track
    assert moves == 1 and sorted(tracks) == [[0, 3], [1, 2]]


def test_right_tracks_stay_and_a_third_marker_tells_apart_what_the_joints_cannot():
    markers, joints = _limb([[40, 0, -80], [-30, 20, -220], [-40, 0, -80]], seed=2, noise_mm=2.0)
    frag = _fragments(markers, [(0, 0, 100), (0, 130, FRAMES), (1, 0, FRAMES), (2, 20, 110), (2, 150, FRAMES)])
    right = [[0, 1], [2], [3, 4]]
    assert reassign(frag, right, joints) == (right, 0)
    # Markers 0 and 2 lie at the same distances from both joints, but not from marker 1.
    tracks, moves = reassign(frag, [[0, 4], [2], [1, 3]], joints)
    assert moves == 1 and sorted(tracks) == [[0, 1], [2], [3, 4]]


def test_markers_nothing_tells_apart_are_left_as_linked():
    markers, joints = _limb([[40, 0, -80], [-40, 0, -80]], seed=3, noise_mm=2.0)
    frag = _fragments(markers, [(0, 0, 100), (0, 130, FRAMES), (1, 20, 110), (1, 150, FRAMES)])
    mixed = [[0, 3], [1, 2]]
    assert reassign(frag, mixed, joints) == (mixed, 0)


def test_two_mirror_image_markers_swapped_across_a_gap_are_swapped_back_by_their_side():
    # Markers 0 and 1 mirror each other about the plane of the joints and marker 2: every distance is the same
    # after the swap, only the side each lies on changes.
    markers, joints = _limb([[40, 0, -80], [-40, 0, -80], [0, 30, -150]], seed=4)
    frag = _fragments(markers, [(0, 0, 120), (1, 0, 120), (1, 140, FRAMES), (0, 140, FRAMES), (2, 0, FRAMES)])
    tracks, moves = reassign(frag, [[0, 2], [1, 3], [4]], joints)
    assert moves == 1 and sorted(tracks) == [[0, 3], [1, 2], [4]]
    right = [[0, 3], [1, 2], [4]]
    assert reassign(frag, right, joints) == (right, 0)


def test_a_turn_over_with_two_links_that_could_undo_it_is_left_alone():
    markers, joints = _limb([[40, 0, -80], [-40, 0, -80], [0, 30, -150]], seed=5)
    # Between the two stretches each marker is seen once more on its own: the exchange could be at either link.
    frag = _fragments(markers, [(0, 0, 100), (1, 0, 100), (0, 110, 130), (1, 150, 170), (1, 190, FRAMES),
                                (0, 190, FRAMES), (2, 0, FRAMES)])
    mixed = [[0, 2, 4], [1, 3, 5], [6]]
    assert reassign(frag, mixed, joints) == (mixed, 0)



def test_a_side_is_only_read_off_a_plane_well_clear_of_a_line_and_a_steady_height():
    frames = 50
    a, b = np.zeros((frames, 3)), np.tile([0.0, 0.0, -300.0], (frames, 1))
    near, far = np.tile([20.0, 0, -100], (frames, 1)), np.tile([50.0, 0, -100], (frames, 1))
    g = np.tile([10.0, 25.0, -150], (frames, 1))
    assert np.isnan(_height(g, near, a, b)).all()              # 20 mm off the line: a noisy joint turns it over
    assert np.allclose(_height(g, far, a, b), 25.0) or np.allclose(_height(g, far, a, b), -25.0)
    wobbling = g.copy()
    wobbling[::2, 1] = -25.0                                    # half the frames on each side: no side at all
    assert _sides(g, far, [a, b], [(0, frames - 1)]) != [0]
    assert _sides(wobbling, far, [a, b], [(0, frames - 1)]) == [0]
