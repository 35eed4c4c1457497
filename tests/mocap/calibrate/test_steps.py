"""Calibration steps, each against the simulator's ground truth."""
from collections import Counter

import numpy as np
import pytest
from scipy.optimize import approx_fprime
from scipy.spatial.transform import Rotation

from mocap.calibrate import marker_links
from mocap.calibrate import marker_sets as ms
from mocap.calibrate.correspondence import Fragments, split_handovers, track_fragments
from mocap.calibrate.fit_error import fit_error
from mocap.calibrate.joints import Pieces, estimate_joint, joint_cost
from mocap.calibrate.naming import name_segments
from mocap.simulate.trial import simulate_trial


@pytest.fixture(scope="module")
def trial():
    return simulate_trial(seed=1, seconds=20.0)


@pytest.fixture(scope="module")
def fragments(trial):
    return track_fragments(trial.points_mm, trial.rate_hz)


def _truth_of(trial, fragments):
    """The true marker of each fragment (-1 ghost) and its purity."""
    ids, pure = [], []
    for k in range(fragments.count):
        channel = fragments.source_channel[:, k]
        frames = np.flatnonzero(channel >= 0)
        seen = trial.identity[frames, channel[frames]]
        ids.append(Counter(seen).most_common(1)[0][0])
        pure.append(len(set(seen)) == 1)
    return np.array(ids), np.array(pure)


def test_fragments_never_mix_two_markers(trial, fragments):
    _, pure = _truth_of(trial, fragments)
    assert pure.all()


def test_fragments_drop_the_jumping_ends_of_interrupted_trajectories(trial, fragments):
    ids, _ = _truth_of(trial, fragments)
    for k in np.flatnonzero(ids >= 0):
        channel = fragments.source_channel[:, k]
        frames = np.flatnonzero(channel >= 0)
        error = np.linalg.norm(fragments.positions_mm[frames, k] - trial.markers_mm[frames, ids[k]], axis=1)
        assert error.max() < 1e-9       # a fragment's positions are the tracker's own, never invented


def test_a_fragment_that_took_over_a_neighbouring_marker_is_cut_at_the_handover(trial):
    # One marker vanishes as another a few centimetres away is seen, and the linker carries one into the other:
    # made here by hand, on two markers of one foot while the foot moves.
    foot = np.flatnonzero(trial.layout.segment_index == trial.body.index("foot_l"))[:2]
    a, b = trial.markers_mm[:, foot[0]], trial.markers_mm[:, foot[1]]
    seen = np.isfinite(a[:, 0]) & np.isfinite(b[:, 0])
    handover = next(f for f in range(600, len(a)) if seen[f - 6:f + 6].all())
    carried = np.where(np.arange(len(a))[:, None] < handover, a, b)
    points = np.stack([carried, trial.markers_mm[:, 0], trial.markers_mm[:, 1]], axis=1)
    cut = split_handovers(Fragments(points, np.zeros(points.shape[:2], int)), trial.rate_hz)
    assert cut.count == 4
    spans = [np.flatnonzero(np.isfinite(cut.positions_mm[:, k, 0]))[[0, -1]] for k in range(cut.count)]
    assert any(end < handover for _, end in spans) and any(start >= handover for start, _ in spans)


def test_cutting_handovers_leaves_a_clean_trial_almost_whole(trial, fragments):
    ids, _ = _truth_of(trial, fragments)
    cut = split_handovers(fragments, trial.rate_hz)
    assert cut.count <= fragments.count * 1.02      # a fast turn of a foot may cost a cut, rarely
    _, pure = _truth_of(trial, cut)
    assert pure.all()


def test_a_brief_track_rigid_with_two_segments_is_left_out():
    # Two long tracks of two segments (their distance varies by 9 mm), a brief third rigid with both: the joint
    # between them was still while it lived, so it says nothing of where it belongs.
    overlap = np.full((4, 4), 100)
    sd = np.array([[0, 9, 1, 1], [9, 0, 1, 9], [1, 1, 0, 9], [1, 9, 9, 0.0]])
    stats = ms.PairStats(overlap, np.zeros((4, 4)), sd)
    labels = ms.cluster_with_evidence(stats, np.array([900, 900, 80, 80]), 4.0, 60, 300)
    assert labels[2] == -1                      # rigid with both: ambiguous
    assert labels[3] == labels[0] != labels[1]  # rigid with the first only: it joins it


def test_segments_cluster_markers_of_one_body_part_only(trial, fragments):
    _assert_pure_segments(trial, fragments)


def _assert_pure_segments(trial, fragments):
    ids, _ = _truth_of(trial, fragments)
    frag = fragments.positions_mm
    usable, pool = ms.screen_fragments(frag, trial.rate_hz)
    assert all(ids[f] >= 0 for f in usable)                      # ghosts end in the pool
    rigid = max(4.0, 3 * ms.noise_floor_mm(ms.pair_stats(frag[:, usable])))
    bridged = marker_links.bridge_gaps(frag, [[f] for f in usable], 60.0)
    groups = marker_links.merge_fragments(frag, usable, rigid, groups=bridged)
    # Merged marker sets are one physical marker each, to within an occasional wrong link across a gap (measured
    # in the calibration benchmark); 98 % of marker-frames must sit with their own marker.
    present = np.isfinite(frag[:, :, 0]).sum(axis=0)
    right = sum(max(sum(present[f] for f in g if ids[f] == i) for i in {ids[f] for f in g}) for g in groups)
    assert right / sum(present[f] for g in groups for f in g) >= 0.98
    assert len(groups) < len(usable)
    labels = ms.cluster_segments(ms.pair_stats(ms.combine(frag, groups)), rigid, 60)
    improved = ms.improve(frag, ms.MarkerGroups(groups, labels, pool), rigid)
    segment_of = trial.layout.segment_index
    mixed = [{segment_of[ids[f]] for g in members for f in improved.groups[g]} for members in improved.segments()]
    assert sum(len(parts) > 1 for parts in mixed) <= 1, mixed


def test_formula_3_4_gradient_is_exact():
    rng = np.random.default_rng(1)
    markers = rng.normal(size=(6, 4, 3)) * 100
    mask = rng.random((6, 4)) > 0.2
    centres = rng.normal(size=(6, 3)) * 50
    _, gradient, _ = joint_cost(centres, markers, mask)
    numeric = approx_fprime(centres.ravel(), lambda x: joint_cost(x.reshape(6, 3), markers, mask)[0], 1e-5)
    assert np.allclose(gradient.ravel(), numeric, rtol=1e-3, atol=1e-5)


def _ball_joint(markers_a: int, markers_b: int, noise_mm: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    frames = 400
    turns_a = Rotation.from_rotvec(rng.normal(scale=0.3, size=(frames, 3)))
    turns_b = turns_a * Rotation.from_rotvec(rng.normal(scale=0.6, size=(frames, 3)))
    centre = rng.normal(size=(frames, 3)) * 30 + [0, 0, 1000]
    local_a = rng.normal(size=(markers_a, 3)) * 40 + [0, 0, 120]
    local_b = rng.normal(size=(markers_b, 3)) * 40 + [0, 0, -150]
    a = np.stack([turns_a.apply(p) for p in local_a], axis=1) + centre[:, None]
    b = np.stack([turns_b.apply(p) for p in local_b], axis=1) + centre[:, None]
    a += rng.normal(scale=noise_mm, size=a.shape)
    b += rng.normal(scale=noise_mm, size=b.shape)
    return a, b, centre


@pytest.mark.parametrize("markers_a, markers_b, closed_form", [(3, 3, "SCoRE"), (3, 2, "sphere fit"),
                                                               (2, 2, "none (no segment has three markers)")])
def test_joint_centre_within_a_few_millimetres_at_1_mm_noise(markers_a, markers_b, closed_form):
    a, b, centre = _ball_joint(markers_a, markers_b, noise_mm=1.0)
    estimate = estimate_joint(a, b)
    error = np.linalg.norm(estimate.centres_mm - centre, axis=1)
    assert np.median(error) < 5.0
    assert estimate.closed_form == closed_form
    if closed_form.startswith("none"):
        assert estimate.cost <= estimate.local_cost + 1e-9       # formula 3.4 refined its start
    else:
        assert estimate.initialiser == closed_form               # the rigid closed form is kept


def test_two_markers_swapped_across_a_gap_do_not_pull_the_joint_off():
    # Both markers of a two-marker segment hidden for 20 frames, then linked back the wrong way round: each track
    # holds one marker, then the other. Fitted as linked, the sphere fit is pulled off; given the fragments the
    # tracks were linked from, the pieces at another track's distance are fitted on their own.
    a, b, centre = _ball_joint(3, 2, noise_mm=1.0, seed=3)
    radius = np.linalg.norm(b - centre[:, None], axis=2).mean(axis=0)
    assert abs(radius[0] - radius[1]) > 10.0                 # the two markers keep different distances
    gap, resume = 190, 210
    pieces = np.full((len(b), 4, 3), np.nan)
    pieces[:gap, 0], pieces[resume:, 1] = b[:gap, 0], b[resume:, 1]     # track 0: marker 0, then marker 1
    pieces[:gap, 2], pieces[resume:, 3] = b[:gap, 1], b[resume:, 0]     # track 1: marker 1, then marker 0
    owner = np.array([0, 0, 1, 1])
    linked = np.stack([np.fmax(pieces[:, 0], pieces[:, 1]), np.fmax(pieces[:, 2], pieces[:, 3])], axis=1)
    as_linked = estimate_joint(a, linked)
    with_pieces = estimate_joint(a, linked, pieces=(Pieces(a, np.arange(3)), Pieces(pieces, owner)))
    error = {name: np.nanmedian(np.linalg.norm(e.centres_mm - centre, axis=1))
             for name, e in (("linked", as_linked), ("pieces", with_pieces))}
    assert error["linked"] > 10.0, error
    assert error["pieces"] < 3.0, error
    assert with_pieces.closed_form == "sphere fit on pieces"
    # Right links are left as they are: the same fit as without pieces.
    right = np.stack([np.fmax(pieces[:, 0], pieces[:, 3]), np.fmax(pieces[:, 2], pieces[:, 1])], axis=1)
    plain = estimate_joint(a, right)
    same = estimate_joint(a, right, pieces=(Pieces(a, np.arange(3)), Pieces(pieces, np.array([0, 1, 1, 0]))))
    assert same.closed_form == plain.closed_form and np.allclose(same.centres_mm, plain.centres_mm, equal_nan=True)


def test_naming_finds_the_true_bones_from_the_true_skeleton(trial):
    body = trial.body
    parent = body.parent_index()
    edges = [(p, c) for c, p in enumerate(parent) if p >= 0]
    centres = trial.joint_centres_mm[0]
    markers = trial.markers_mm[0]

    def joint_at(a, b):
        child = b if parent[b] == a else a
        return centres[child]

    def distal(u):
        return np.nanmean(markers[trial.layout.segment_index == u], axis=0)
    order = np.random.default_rng(0).permutation(len(body.segments))      # numbering must not matter
    inverse = np.argsort(order)
    shuffled = [(inverse[a], inverse[b]) for a, b in edges]
    naming = name_segments(shuffled, len(order), lambda a, b: joint_at(order[a], order[b]),
                           lambda u: distal(order[u]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))
    assert naming.template == "full_body"
    assert [naming.names[inverse[k]] for k in range(len(order))] == body.names
    assert naming.names[naming.root] == "upper_torso"


def _chain(middle_local: np.ndarray, frames: int = 200, seed: int = 6):
    """Root (3 markers) - middle (joint at the origin) - leaf (joint 250 mm down the middle), all turning."""
    rng = np.random.default_rng(seed)
    root = Rotation.from_rotvec(rng.normal(scale=0.2, size=(frames, 3)))
    middle = root * Rotation.from_rotvec(rng.normal(scale=0.5, size=(frames, 3)))
    leaf = middle * Rotation.from_rotvec(rng.normal(scale=0.5, size=(frames, 3)))
    root_local = np.array([[50.0, 0, 100], [-40, 30, 120], [0, -60, 90]])
    elbow = np.array([0.0, 0, -250])
    leaf_local = np.array([[30.0, 0, -60], [-20, 25, -110]])

    def to(r, pts):
        return np.stack([r.apply(p) for p in pts], axis=1)
    observed = [to(root, root_local), to(middle, middle_local),
                to(middle, elbow[None])[:, 0][:, None] + to(leaf, leaf_local)]
    shapes = [root_local, middle_local, elbow + leaf_local]
    return observed, shapes, [None, np.zeros(3), elbow], [None, np.zeros(3), elbow]


def test_fit_error_scores_no_segment_whose_chain_was_not_seen():
    observed, shapes, own, parent_pivot = _chain(np.array([[30.0, 0, -100], [-25, 20, -180]]))
    observed[1][50:80] = np.nan                        # the middle segment hidden: the leaf cannot be posed there
    error, per_segment, frames, _ = fit_error([-1, 0, 1], shapes, own, parent_pivot, observed)
    assert error < 1e-6 and frames == 200              # not the leaf's misfit where its parent was guessed
    # In line with its joint, the middle's two markers leave its twist (and so the leaf's joint) to chance.
    observed, shapes, own, parent_pivot = _chain(np.array([[0.0, 0, -100], [0, 0, -180]]))
    error, per_segment, _, _ = fit_error([-1, 0, 1], shapes, own, parent_pivot, observed)
    assert error < 1e-6 and np.isnan(per_segment[2])


def test_fit_error_of_a_perfect_rigid_chain_is_the_noise():
    a, b, centre = _ball_joint(3, 3, noise_mm=0.0, seed=4)
    shape_a, shape_b = a[0] - centre[0], b[0] - centre[0]
    error, per_segment, frames, _ = fit_error([-1, 0], [shape_a, shape_b], [None, np.zeros(3)], [None, np.zeros(3)],
                                           [a - centre[0] + centre[0], b])
    assert error < 1e-6 and frames == len(a)
    noisy = b + np.random.default_rng(5).normal(scale=1.0, size=b.shape)
    error, _, _, _ = fit_error([-1, 0], [shape_a, shape_b], [None, np.zeros(3)], [None, np.zeros(3)], [a, noisy])
    assert 0.5 < error < 3.0            # about 3 σ² over half the markers, less what the fit absorbs


def test_a_tree_not_shaped_like_a_body_is_exchanged_for_the_cheapest_that_is():
    from scipy.sparse.csgraph import minimum_spanning_tree

    from mocap.calibrate.naming import MATCHABLE
    from mocap.calibrate.template_tree import canonical, cheapest_tree_shaped_like, template_shapes
    bones = list(MATCHABLE["full_body"])
    index = {n: k for k, n in enumerate(bones)}
    costs = np.full((15, 15), np.inf)
    for name, (parent, _) in MATCHABLE["full_body"].items():
        if parent:
            costs[index[name], index[parent]] = costs[index[parent], index[name]] = 1.0
    # The left shoulder barely moved against the torso (a high cost), and the arm seems to hang on the head.
    shoulder, false = (index["upper_arm_l"], index["upper_torso"]), (index["upper_arm_l"], index["head"])
    costs[shoulder] = costs[shoulder[::-1]] = 3.0
    costs[false] = costs[false[::-1]] = 2.0
    mst = minimum_spanning_tree(np.where(np.isfinite(costs), costs, 0.0))
    edges = [tuple(int(v) for v in e) for e in np.transpose(mst.nonzero())]
    shapes = template_shapes(MATCHABLE)
    assert canonical(edges, 15) not in shapes
    fixed = cheapest_tree_shaped_like(costs, edges, shapes)
    assert {frozenset(e) for e in fixed} == {frozenset((index[n], index[p])) for n, (p, _) in
                                            MATCHABLE["full_body"].items() if p}
    assert cheapest_tree_shaped_like(costs, edges, {canonical([(0, 1)], 2)}) is None   # no such tree: None


def test_a_joint_must_lie_within_a_bone_of_both_segments():
    from mocap.calibrate.joints import MAX_REACH_MM, within_reach
    near = np.array([120.0, 300.0, 80.0, 500.0])          # two markers on each segment: the nearest counts
    assert within_reach(near, own_markers=2)
    far = np.array([1200.0, 1300.0, 80.0, 90.0])          # a sphere fitted to a small arc: a metre from one side
    assert not within_reach(far, own_markers=2)
    assert not within_reach(np.array([0.0, 0.0, 80.0]), own_markers=2)     # one side never seen with the other
    assert within_reach(np.array([MAX_REACH_MM, 10.0]), own_markers=1)


def test_a_marker_seen_again_under_a_new_track_is_placed_where_it_was():
    # A forearm's two markers and the elbow, nearly in line; after 200 frames both markers come back from an
    # occlusion as new tracks (columns 3 and 4), and for 40 frames the old track of one shares frames with them.
    from mocap.calibrate.rigid import rigid_shape
    rng = np.random.default_rng(3)
    body = np.array([[0, 0, 0], [0, 184, 0], [40, 80, 0.0]])           # elbow, marker A, marker B
    turns = Rotation.from_rotvec(rng.normal(scale=0.5, size=(400, 3)))
    seen = np.stack([turns.apply(p) for p in body], axis=1) + rng.normal(scale=0.3, size=(400, 3, 3))
    columns = np.full((400, 5, 3), np.nan)
    columns[:, 0] = seen[:, 0]                       # the elbow (a joint estimate) throughout
    columns[:200, 1], columns[:240, 2] = seen[:200, 1], seen[:240, 2]
    columns[200:, 3], columns[240:, 4] = seen[200:, 1], seen[240:, 2]
    shape = rigid_shape(columns)
    assert np.linalg.norm(shape[1] - shape[3]) < 2.0 and np.linalg.norm(shape[2] - shape[4]) < 2.0


def test_two_pieces_of_a_segment_are_joined_marker_by_marker():
    from mocap.calibrate.segment_merging import join_pieces
    apart = np.array([[0.0, 110.0], [110.0, 0.0]])
    # The joint fitted with each piece slid 50 mm along the limb; the distance between the markers did not change.
    joined = join_pieces([[10], [11]], [[20], [21]], np.array([100.0, 200.0]), np.array([250.0, 150.0]),
                          apart, apart + [[0, 1.0], [1.0, 0]])
    assert sorted(joined) == [[10, 21], [11, 20]]
    # Markers 80 mm apart in one piece and 110 mm in the other are not the same two markers.
    kept_apart = join_pieces([[10], [11]], [[20], [21]], np.array([100.0, 200.0]), np.array([150.0, 250.0]),
                              apart, np.array([[0.0, 80.0], [80.0, 0.0]]))
    assert sorted(kept_apart) == [[10], [11], [20], [21]]


def test_a_track_never_seen_with_the_joint_is_not_paired_by_guess():
    from mocap.calibrate.segment_merging import join_pieces
    nan = np.nan
    # Each piece holds one marker twice (before and after an occlusion: the two tracks never coexist). Track 2
    # was never seen with the joint (distance 0), so nothing says which marker it is.
    joined = join_pieces([[1], [2], [3]], [[4], [5], [6]], np.array([163.0, 0.0, 325.0]),
                          np.array([338.0, 179.0, 177.0]),
                          np.array([[0, 178.0, 178.0], [178.0, 0, nan], [178.0, nan, 0]]),
                          np.array([[0, 178.2, 177.8], [178.2, 0, nan], [177.8, nan, 0]]))
    assert [2] in joined and [3, 4] in joined
    assert [1, 5] in joined or [1, 6] in joined


def test_a_brief_track_never_seen_with_the_neighbouring_segment_is_taken_off():
    from mocap.calibrate.topology import drop_unconfirmed
    frames = 300
    frag = np.full((frames, 6, 3), np.nan)
    frag[:, 0:2] = [[0, 0, 0], [50, 0, 0]]           # forearm: two tracks seen throughout
    frag[100:, 2:4] = [[300, 0, 0], [340, 0, 0]]      # hand: hidden for the first 100 frames
    frag[:60, 4] = [310, 0, 0]                        # brief, while the hand was hidden: hand or forearm?
    frag[150:230, 5] = [100, 0, 0]                    # brief, seen with the hand
    segments = [[[0], [1], [4], [5]], [[2], [3]]]
    kept, dropped = drop_unconfirmed(frag, segments, [(0, 1)], min_overlap=60)
    assert dropped == [4]
    assert kept == [[[0], [1], [5]], [[2], [3]]]


def test_a_brief_track_seen_only_while_the_joint_was_still_is_taken_off():
    from mocap.calibrate.topology import drop_unconfirmed
    frames = 300
    angle = np.radians(np.where(np.arange(frames) < 100, 0.0, 40.0 * np.sin(np.arange(frames) / 15.0)))
    wrist = np.array([300.0, 0, 0])
    hand = np.stack([wrist + 80 * np.stack([np.cos(angle + a), np.sin(angle + a), np.full(frames, 0.3 * k)], axis=1)
                     for k, a in enumerate((0.0, 0.4, -0.4))], axis=1)
    frag = np.full((frames, 8, 3), np.nan)
    frag[:, 0:3] = [[0, 0, 0], [150, 20, 0], [250, -20, 10]]      # forearm, seen throughout
    frag[:, 3:6] = hand                                            # the hand turns at the wrist from frame 100
    frag[:90, 6] = [200, 30, 0]                # brief, while the wrist was still: rigid with the hand as well
    frag[150:260, 7] = [120, -30, 0]           # brief, while the wrist turned: rigid with the forearm alone
    segments = [[[0], [1], [2], [6], [7]], [[3], [4], [5]]]
    kept, dropped = drop_unconfirmed(frag, segments, [(0, 1)], min_overlap=60, long_frames=300, rigid_mm=3.0)
    assert dropped == [6]
    assert kept == [[[0], [1], [2], [7]], [[3], [4], [5]]]


def test_a_long_track_that_moves_with_the_neighbouring_segment_is_taken_off_however_long_it_lived():
    # A routine done part by part: a thigh fragment seen for most of the trial (longer than ``long_frames``) was
    # clustered with the pelvis, because the hip moved only in the leg's block. Over the frames it shares with
    # each, its distances vary less to the thigh's markers than to the pelvis's: it is taken off the pelvis,
    # while the pelvis's own markers (and a thigh marker on the thigh) stay.
    from mocap.calibrate.topology import drop_unconfirmed
    frames = 600
    rng = np.random.default_rng(7)
    t = np.arange(frames)
    angle = np.radians(np.where((t > 400) & (t < 520), 35.0 * np.sin((t - 400) / 12.0), 0.0))   # the hip's block
    hip = np.array([0.0, 0, 0])
    thigh = np.stack([hip + np.stack([d * np.sin(angle), np.full(frames, y), -d * np.cos(angle)], axis=1)
                      for d, y in ((150.0, 30.0), (250.0, -20.0), (350.0, 10.0))], axis=1)
    frag = np.full((frames, 7, 3), np.nan)
    frag[:, 0:3] = [[0, 0, 100], [120, 40, 110], [-60, 90, 90]]    # pelvis, still
    frag[:, 3:6] = thigh
    frag[:, 6] = thigh[:, 1] + [0, 15, 0]                          # a thigh fragment, put on the pelvis
    frag += rng.normal(0, 0.5, frag.shape)
    segments = [[[0], [1], [2], [6]], [[3], [4], [5]]]
    kept, dropped = drop_unconfirmed(frag, segments, [(0, 1)], min_overlap=60, long_frames=300, rigid_mm=3.0)
    assert dropped == [6]
    assert kept == [[[0], [1], [2]], [[3], [4], [5]]]


def test_a_long_track_seen_only_while_its_joint_was_still_is_given_to_neither_segment():
    # A thigh fragment seen for 380 frames (longer than ``long_frames``) while the hip stayed still, put on the
    # pelvis: its distances vary by the noise alone to both segments' markers (here a little less to the
    # pelvis's, as chance had it on a report seed), so its segment cannot be decided and it goes to the pool. The
    # pelvis's and the thigh's own tracks, which saw the hip move, stay.
    from mocap.calibrate.topology import drop_unconfirmed
    frames = 600
    rng = np.random.default_rng(11)
    t = np.arange(frames)
    angle = np.radians(np.where((t > 400) & (t < 520), 35.0 * np.sin((t - 400) / 12.0), 0.0))   # the hip's block
    thigh = np.stack([np.stack([d * np.sin(angle), np.full(frames, y), -d * np.cos(angle)], axis=1)
                      for d, y in ((150.0, 30.0), (250.0, -20.0), (350.0, 10.0))], axis=1)
    frag = np.full((frames, 7, 3), np.nan)
    frag[:, 0:3] = [[0, 0, 100], [120, 40, 110], [-60, 90, 90]]    # pelvis, still
    frag[:, 3:6] = thigh
    frag[:380, 6] = thigh[:380, 1] + [0, 15, 0]                    # seen only while the hip was still
    frag += rng.normal(0, 0.5, frag.shape)
    frag[:, 6] += 0.8 * rng.normal(0, 0.5, (frames, 3))             # a little more skin on the thigh's own track
    segments = [[[0], [1], [2], [6]], [[3], [4], [5]]]
    kept, dropped = drop_unconfirmed(frag, segments, [(0, 1)], min_overlap=60, long_frames=300, rigid_mm=3.0)
    assert dropped == [6]
    assert kept == [[[0], [1], [2]], [[3], [4], [5]]]


def test_a_track_rigid_with_the_neighbouring_segment_goes_though_its_own_is_more_rigid_still():
    # thesis36_lab_60hz tuning seed 3116: an upper-arm marker seen (for longer than a brief track) only after the
    # elbow had stopped turning was put on the forearm. Its distances varied by the noise alone to both segments'
    # markers, a little less to the forearm's (the upper arm's skin slid more), so "more rigid with its own
    # segment" kept it. Rigid with the neighbour as the clustering means rigid, it is undecided: it goes, and the
    # forearm keeps its two tracks.
    from mocap.calibrate.topology import drop_unconfirmed
    frames = 600
    rng = np.random.default_rng(5)
    angle = np.radians(np.where(np.arange(frames) < 200, 40.0 * np.sin(np.arange(frames) / 15.0), 0.0))
    forearm = np.stack([np.stack([d * np.cos(angle), d * np.sin(angle), np.full(frames, z)], axis=1)
                        for d, z in ((150.0, 10.0), (250.0, -10.0))], axis=1)
    frag = np.full((frames, 5, 3), np.nan)
    frag[:, 0:2] = forearm + rng.normal(0, 0.3, (frames, 2, 3))
    frag[220:, 2] = np.array([-200.0, 40, 0]) + rng.normal(0, 0.3, (frames - 220, 3))     # the upper arm's
    frag[:, 3:5] = np.array([[-150.0, 20, 0], [-250, -20, 10]]) + rng.normal(0, 0.8, (frames, 2, 3))
    segments = [[[0], [1], [2]], [[3], [4]]]
    kept, dropped = drop_unconfirmed(frag, segments, [(0, 1)], min_overlap=60, long_frames=300, rigid_mm=3.0)
    assert dropped == [2]
    assert kept == [[[0], [1]], [[3], [4]]]


def test_a_link_is_undone_when_a_linked_mate_keeps_a_different_distance_from_each_part():
    # Marker X (0-99) wrongly linked to marker Y (150-249); their mate M was itself broken in two, so no single
    # fragment of it saw both parts, but its linked track did: 100 mm from X, 120 mm from Y.
    rng = np.random.default_rng(3)
    frames = 250
    frag = np.full((frames, 4, 3), np.nan)
    frag[:100, 0] = [100, 0, 0]
    frag[150:, 1] = [0, 120, 0]
    frag[:120, 2] = [0, 0, 0]
    frag[130:, 3] = [0, 0, 0]
    frag += rng.normal(scale=0.3, size=frag.shape)
    groups = marker_links.split_inconsistent(frag, [[0, 1], [2, 3]], rigid_mm=3.0)
    assert sorted(groups) == [[0], [1], [2, 3]]


def test_a_link_that_would_swap_two_markers_of_a_segment_is_seen():
    # Markers i and k of one segment vanish together at t1; j and another track start at t2, 50 mm apart.
    tracks = np.full((20, 4, 3), np.nan)
    tracks[:10, 0] = [0, 0, 0]          # i
    tracks[:10, 1] = [50, 0, 0]         # k: i's mate, on +x from it
    tracks[12:, 2] = [2, 0, 0]          # j
    tracks[12:, 3] = [-48, 0, 0]        # the track at k's distance from j is on -x from it: j is k, not i
    present = np.isfinite(tracks[:, :, 0])
    first = np.argmax(present, axis=0)
    mates = np.array([False, True, False, False])
    assert marker_links._turned_over(tracks, present, first, mates, 0, 2, 9, 12, np.eye(3))
    tracks[12:, 3] = [52, 0, 0]         # the same way round: a plain link
    assert not marker_links._turned_over(tracks, np.isfinite(tracks[:, :, 0]), first, mates, 0, 2, 9, 12, np.eye(3))


def _knee_block(frames: int, block: slice, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A still thigh (THI, and KNE on the knee's axis) and a shank (TIB, ANK) that flexes in one block only, as
    a leg does in a routine done part by part; 0.5 mm of noise."""
    angle = np.zeros(frames)
    steps = block.stop - block.start
    angle[block] = np.radians(60.0) * np.sin(np.linspace(0, np.pi, steps))
    knee = np.array([0.0, 0.0, 0.0])                 # the knee's axis is y, through the origin
    thigh = np.tile([[[20.0, 60.0, 250.0], [0.0, 50.0, 0.0]]], (frames, 1, 1))   # THI; KNE on the axis
    shank = np.stack([knee + np.stack([d * np.sin(angle) + x * np.cos(angle), np.full(frames, y),
                                       -d * np.cos(angle) + x * np.sin(angle)], axis=1)
                      for d, x, y in ((220.0, 30.0, 55.0), (400.0, 0.0, 45.0))], axis=1)      # TIB, ANK
    return thigh + rng.normal(0, 0.5, thigh.shape), shank + rng.normal(0, 0.5, shank.shape)


def test_a_thigh_and_its_shank_are_not_one_segment_when_the_knee_moved_in_one_block_only():
    # Plug-in Gait's knee marker sits on the knee's axis, so its distances to the shank's markers hardly vary:
    # with the knee flexed in a sixth of the trial, the median of the cross pairs, each ignoring a fifth of the
    # frames, read the thigh and shank as rigid (a wrong merge on plugin_gait tuning seeds 3102 of both worlds).
    from mocap.calibrate.segment_merging import rigid_together
    thigh, shank = _knee_block(1200, slice(900, 1100), np.random.default_rng(3))
    assert rigid_together(thigh, shank, 2.5, brief_frames=60) is None
    assert rigid_together(thigh[:, :1], thigh[:, 1:], 2.5, brief_frames=60) is not None     # THI with KNE: rigid


def test_two_halves_of_a_segment_are_one_though_a_track_ran_onto_a_reflection_at_its_end():
    # Benchmark seed 5: a foot in pieces, one track of which ran onto a reflection for its last 16 frames of the
    # ~110 the pieces shared; the spread ignores that brief run, so the halves are still one segment.
    from mocap.calibrate.segment_merging import rigid_together
    rng = np.random.default_rng(5)
    frames = 110
    t = np.linspace(0, 3, frames)[:, None]
    centre = np.stack([300 * np.sin(t), 200 * np.cos(t), 50 * t], axis=2)[:, 0][:, None]
    half_a = centre + np.array([[[0.0, 0, 0], [120, 0, 0]]]) + rng.normal(0, 0.5, (frames, 2, 3))
    half_b = centre + np.array([[[60.0, 40, 0]]]) + rng.normal(0, 0.5, (frames, 1, 3))
    half_b[-16:] += [300.0, 0, 0]
    assert rigid_together(half_a, half_b, 2.5, brief_frames=30) is not None
    assert rigid_together(half_a, half_b, 2.5, brief_frames=5) is None


def test_a_marker_seen_again_beside_its_segment_is_joined_to_it_though_the_skin_slides_more_than_the_noise():
    # Plug-in Gait's toe marker, hidden and seen again under a new track: with the skin sliding under the foot
    # (its distance to the heel varies by ~3 mm, over the 2.5 mm the clustering calls rigid) the new track stays a
    # piece of its own. It is the toe marker again: never seen with the old toe track, and at the same distance
    # from the heel with the same spread. A shank marker seen at the same time is not, at another distance and
    # moving with the ankle.
    from mocap.calibrate.segment_merging import seen_again
    rng = np.random.default_rng(4)
    frames = 900
    t = np.linspace(0, 12, frames)
    heel = np.stack([400 * np.sin(t / 3), 300 * np.cos(t / 3), 20 * np.sin(t)], axis=1)
    slide = 4.0 * np.sin(t * 1.7)[:, None] * [1.0, 0, 0]                   # the skin under the toe marker
    toe = heel + [190.0, 0, 30] + slide
    ankle = heel + np.stack([40 * np.cos(t), 20 * np.sin(t), 90 + 30 * np.sin(t * 0.8)], axis=1)   # the ankle moves
    foot = np.full((frames, 2, 3), np.nan)
    foot[:, 0] = heel + rng.normal(0, 0.5, (frames, 3))
    foot[:400, 1] = toe[:400] + rng.normal(0, 0.5, (400, 3))
    toe_again = np.full((frames, 1, 3), np.nan)
    toe_again[430:, 0] = toe[430:] + rng.normal(0, 0.5, (470, 3))
    shank = np.full((frames, 1, 3), np.nan)
    shank[430:, 0] = ankle[430:] + rng.normal(0, 0.5, (470, 3))
    assert np.std(np.linalg.norm(toe - heel, axis=1)) > 2.5
    again = seen_again([[0], [1]], [[2]], foot, toe_again, 2.5)
    assert again is not None and again[1] == [[0], [1, 2]]
    assert seen_again([[0], [1]], [[3]], foot, shank, 2.5) is None
