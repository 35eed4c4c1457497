"""Segments split by an occlusion merged again, in the topology search (reference 4.2.3).

    cache: JointCache = {}
    segments, costs = topology_with_sibling_merge(frag_mm, segments, cache)   # joint costs between segments
    segments, costs = merge_to_template(frag_mm, segments, costs, rigid_mm, cache)

A segment whose markers were all hidden at once comes back as a second segment that never coexists with the
first; both meet their common neighbour at the same joint. Two pieces are joined marker by marker where they
agree (`join_pieces`).
"""
from __future__ import annotations

import warnings
from itertools import combinations, permutations
from typing import Any

import numpy as np
from scipy.sparse.csgraph import minimum_spanning_tree

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.joint_tree import Segment
from mocap.calibrate.joints import estimate_joint, topology_cost
from mocap.calibrate.naming import TEMPLATES

SIBLING_MM = 20.0            # two never-coexisting children placing their joint this close in the parent are one
JOIN_MM = 5.0                # two pieces' tracks are one marker when their distances to the others agree so well
JOIN_MAX_TRACKS = 7          # pieces with more tracks than this are not paired marker by marker (too many pairings)
NEIGHBOUR_MM = 650.0         # marker centroids of two segments that share a joint are closer than this
MERGE_FRAMES = 300           # frames a joint is estimated on to compare two pieces of a segment by it

# Joint costs and distances by the two segments' contents (their fragments, in order), shared by every merge.
JointCache = dict[tuple[Any, ...], Any]


def topology_with_sibling_merge(frag: np.ndarray, segments: list[Segment], cache: JointCache | None = None
                                ) -> tuple[list[Segment], np.ndarray]:
    """Joint costs for pairs of segments (formula 3.4 on ~100 frames); segments that never coexist but meet their
    common neighbour at the same joint are one segment split by an occlusion of all its markers: merge them.

    ``cache`` keeps every pair's cost and joint distances by the pair's markers (their fragments, in order), so
    a caller that merges segments one pair at a time measures only the pairs a merge made new."""
    cache = {} if cache is None else cache
    for _ in range(8):
        n = len(segments)
        tracks = [ms.combine(frag, seg) for seg in segments]
        keys = [tuple(tuple(g) for g in seg) for seg in segments]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # frames where a segment is unseen give NaN
            centroids = [np.nanmean(t, axis=1) for t in tracks]
        costs = np.full((n, n), np.inf)
        for a in range(n):
            for b in range(a + 1, n):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    gap = np.nanmedian(np.linalg.norm(centroids[a] - centroids[b], axis=1))
                if not np.isfinite(gap) or gap > NEIGHBOUR_MM:
                    continue          # farther apart than any two neighbouring body parts: no joint between them
                key = ("cost", keys[a], keys[b])
                if key not in cache:
                    cache[key] = topology_cost(tracks[a], tracks[b])
                costs[a, b] = costs[b, a] = cache[key][0]
        merged = _merge_siblings(segments, tracks, costs, cache)
        if merged is None:
            return segments, costs
        segments = merged
    return segments, costs


def _merge_siblings(segments: list[Segment], tracks: list[np.ndarray], costs: np.ndarray,
                    cache: JointCache) -> list[Segment] | None:
    """All pairs of split segments found in one pass, merged; None when there are none."""
    n = len(segments)
    present = [np.isfinite(t[:, :, 0]).any(axis=1) for t in tracks]
    finite = np.where(np.isfinite(costs), costs, np.inf)
    best_neighbour = [int(np.argmin(finite[u])) if np.isfinite(finite[u]).any() else -1 for u in range(n)]

    used: set[int] = set()
    new_segments: list[Segment] = []
    for x in range(n):
        for y in range(x + 1, n):
            if x in used or y in used or (present[x] & present[y]).sum() >= 10:
                continue
            for p in {best_neighbour[x], best_neighbour[y]} - {-1, x, y}:
                if not (np.isfinite(costs[p, x]) and np.isfinite(costs[p, y])):
                    continue
                (dx, cx), (dy, cy) = (_joint_sides(cache, segments, tracks, p, u) for u in (x, y))
                seen = (dx > 0) & (dy > 0)
                if len(dx) == 0 or len(cx) == 0 or len(cy) == 0 or not seen.any() \
                        or np.median(np.abs(dx - dy)[seen]) > SIBLING_MM:
                    continue
                new_segments.append(join_pieces(segments[x], segments[y], cx, cy,       # the same segment
                                                ms.pair_stats(tracks[x]).mean_mm, ms.pair_stats(tracks[y]).mean_mm))
                used.update((x, y))
                break
    if not used:
        return None
    return [seg for k, seg in enumerate(segments) if k not in used] + new_segments


def merge_to_template(frag: np.ndarray, segments: list[Segment], costs: np.ndarray, rigid_mm: float,
                      cache: JointCache | None = None, brief_frames: int | None = None,
                      second_frames: int = 60) -> tuple[list[Segment], np.ndarray]:
    """More segments than the largest template: merge, one pair at a time, the never-coexisting siblings that
    agree best on their shared joint (no threshold: two parts of one segment split by an occlusion of all its
    markers are exactly that, and two real segments always coexist), or two coexisting segments that move
    rigidly together (`rigid_together`; ``brief_frames``: the most frames a wrong link may spoil), or one piece
    seen again under new tracks (`seen_again`, on pairs seen together for ``second_frames``: a second of the
    trial, as the clustering counts evidence)."""
    largest = max(len(t) for t in TEMPLATES.values())
    cache = {} if cache is None else cache      # merging two segments leaves every other pair's joint as it was
    while len(segments) > largest:
        tracks = [ms.combine(frag, seg) for seg in segments]
        present = [np.isfinite(t[:, :, 0]).any(axis=1) for t in tracks]
        tree = minimum_spanning_tree(np.where(np.isfinite(costs), costs + 1e-6, 0.0))
        adjacency = (tree + tree.T).toarray() > 0
        best = None
        for x in range(len(segments)):
            for y in range(x + 1, len(segments)):
                if (present[x] & present[y]).sum() >= 10:
                    # Seen together: one segment only if they move rigidly with each other (a marker set the
                    # clustering left apart because of one bad fragment; the rigid model settles duplicates).
                    score = rigid_together(tracks[x], tracks[y], rigid_mm, brief_frames)
                    if score is not None and (best is None or score < best[0]):
                        best = (score, x, y, -1)
                    again = seen_again(segments[x], segments[y], tracks[x], tracks[y], rigid_mm,
                                       second_frames)
                    if again is not None and (best is None or again[0] < best[0]):
                        best = (again[0], x, y, -2)
                    continue
                near = np.flatnonzero(adjacency[x] | adjacency[y])
                shared = np.flatnonzero(np.isfinite(costs[x]) & np.isfinite(costs[y]))
                for p in (near if len(near) else shared).tolist():
                    if p in (x, y) or not (np.isfinite(costs[p, x]) and np.isfinite(costs[p, y])):
                        continue
                    ex = _joint_sides(cache, segments, tracks, p, x)[0]
                    ey = _joint_sides(cache, segments, tracks, p, y)[0]
                    seen = (ex > 0) & (ey > 0)
                    if len(ex) and len(ey) and seen.any():
                        score = float(np.median(np.abs(ex - ey)[seen]))
                        if best is None or score < best[0]:
                            best = (score, x, y, p)
        if best is None:
            break
        _, x, y, p = best
        if p == -2:     # one piece's markers are the other's, seen again under new tracks
            again = seen_again(segments[x], segments[y], tracks[x], tracks[y], rigid_mm, second_frames)
            assert again is not None
            joined = again[1]
        elif p < 0:
            joined = segments[x] + segments[y]
        else:       # pieces seen at different times: the same markers under two tracks, joined where they agree
            joined = join_pieces(segments[x], segments[y], _joint_sides(cache, segments, tracks, p, x)[1],
                                 _joint_sides(cache, segments, tracks, p, y)[1],
                                 ms.pair_stats(tracks[x]).mean_mm, ms.pair_stats(tracks[y]).mean_mm)
        merged = [seg for k, seg in enumerate(segments) if k not in (x, y)] + [joined]
        segments, costs = topology_with_sibling_merge(frag, merged, cache)
    return segments, costs


def rigid_together(a_mm: np.ndarray, b_mm: np.ndarray, rigid_mm: float, brief_frames: int | None = None
                   ) -> float | None:
    """How rigidly two coexisting segments' tracks (``a_mm``, ``b_mm``: (frames, tracks, 3)) move together, when
    they do as one segment: the overlap-weighted mean spread of their cross pairs; None when they do not.

    Rigid as the clustering means it (`marker_sets.cluster_segments`): the mean spread under ``rigid_mm`` and
    every pair within twice that, for a segment is rigid in every pair of its markers. A marker on a joint's axis
    (Plug-in Gait's knee, ankle and elbow markers sit on the epicondyles and malleoli) keeps its distance to
    every marker of the next segment too, so a median over the pairs reads a thigh and its shank, an upper arm and
    its forearm, as one. The spread ignores the frames a wrong link spoils (a track that ran onto a reflection at
    its end must not keep two halves of a segment apart: benchmark seed 5's foot), but at most ``brief_frames``
    of them (`marker_sets.robust_sd_mm`): the joint between two segments may have moved in a fifth of the
    trial only.

    >>> angle = np.where(np.arange(400) < 340, 0.0, np.linspace(0, 1.2, 400))   # the joint turns late
    >>> thigh = np.tile([[[100.0, 0, 0], [0, 100, 50]]], (400, 1, 1))
    >>> shank = np.zeros((400, 2, 3))                        # [0]: a marker on the axis the shank turns about
    >>> shank[:, 1] = np.stack([-80 * np.sin(angle), 80 * np.cos(angle), 0 * angle], axis=1)
    >>> rigid_together(thigh, shank, 2.5, brief_frames=20) is None       # the last 60 frames show the joint
    True
    >>> rigid_together(thigh, shank, 2.5) is None                        # a fifth of the frames ignored: hidden
    False
    """
    weight, sd = ms.robust_sd_mm(a_mm, b_mm, brief_frames=brief_frames)
    ok = np.isfinite(sd) & (weight >= 10)     # a head seen by halves meets itself briefly
    if not ok.any():
        return None
    mean = float(np.average(sd[ok], weights=weight[ok]))
    return mean if mean < rigid_mm and float(sd[ok].max()) <= ms.PAIR_LIMIT * rigid_mm else None


def seen_again(x: Segment, y: Segment, x_mm: np.ndarray, y_mm: np.ndarray, rigid_mm: float,
               min_overlap: int = 60) -> tuple[float, Segment] | None:
    """Two coexisting segments that are one, the markers of the smaller seen again under tracks of their own: the
    worst disagreement (mm) and the joined segment, or None.

    A marker hidden and seen again comes back as a new track, which the marker merging joins to the old one only
    when it is rigid with its mates within the noise; with the skin sliding under it (Plug-in Gait's heel, toe and
    shank markers, 8 mm of soft tissue) it is not, and a piece of one segment is left beside the rest of it
    (`plugin_gait_100hz_steps` tuning seeds 3101 and 3102: a shank in two pieces of the same two markers, a toe
    marker on its own). Each of the smaller piece's tracks (``x_mm``/``y_mm``: each piece's tracks, (frames,
    tracks, 3)) is then one of the other piece's markers: never seen together with it, at the same distance (within
    `marker_sets.AGREE_MM`) from every track seen with both for ``min_overlap`` frames, and with a spread of
    distance to each of them that differs from that marker's own by less than ``rigid_mm`` (the same marker
    slides on the same skin; a marker of a neighbouring segment varies with the joint). No rigidity threshold
    decides, so the skin's slide does not keep the pieces apart.

    >>> t = np.linspace(0, 6, 300)[:, None]
    >>> heel = np.stack([300 * np.sin(t), 200 * np.cos(t), 0 * t], axis=2)[:, 0]
    >>> toe = heel + [180.0, 0, 20]
    >>> piece = np.full((300, 2, 3), np.nan); piece[:, 0] = heel; piece[:150, 1] = toe[:150]
    >>> toe_again = np.full((300, 1, 3), np.nan); toe_again[170:, 0] = toe[170:]
    >>> worst, joined = seen_again([[0], [1]], [[2]], piece, toe_again, 2.5)
    >>> round(worst, 6), joined
    (0.0, [[0], [1, 2]])
    """
    small, large, small_mm, large_mm = (x, y, x_mm, y_mm) if len(x) <= len(y) else (y, x, y_mm, x_mm)
    both = np.concatenate([small_mm, large_mm], axis=1)
    stats = ms.pair_stats(both)
    seen = stats.overlap >= min_overlap
    offset = len(small)
    twins: dict[int, int] = {}
    worst = 0.0
    for i in range(len(small)):
        best: tuple[float, int] | None = None
        for j in range(offset, offset + len(large)):
            if j - offset in twins.values() or stats.overlap[i, j] >= ms.MIN_OVERLAP_FRAMES:
                continue
            mates = np.flatnonzero(seen[i] & seen[j])
            mates = mates[(mates != i) & (mates != j)]
            if not len(mates):
                continue
            apart = float(np.max(np.abs(stats.mean_mm[i, mates] - stats.mean_mm[j, mates])))
            slide = float(np.max(np.abs(stats.sd_mm[i, mates] - stats.sd_mm[j, mates])))
            if apart < ms.AGREE_MM and slide < rigid_mm and (best is None or apart < best[0]):
                best = (apart, j - offset)
        if best is None:
            return None
        twins[i] = best[1]
        worst = max(worst, best[0])
    joined = [list(g) for g in large]
    for i, j in twins.items():
        joined[j] = sorted(joined[j] + list(small[i]))
    return worst, joined


def _joint_sides(cache: JointCache, segments: list[Segment], tracks: list[np.ndarray], p: int,
                 u: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean distances from the joint p-u to p's markers and to u's markers, from the full estimate (the
    topology's 20 frames place a joint only to a few centimetres); 0 for a marker not seen with the other side.
    Kept in ``cache`` by the two segments' contents, so merging elsewhere never measures it again."""
    key = ("joint", tuple(tuple(g) for g in segments[p]), tuple(tuple(g) for g in segments[u]))
    if key not in cache:
        # The topology measured this pair already, in this order when p came first: its start is reused.
        known = cache.get(("cost",) + key[1:])
        cache[key] = estimate_joint(tracks[p], tracks[u], MERGE_FRAMES, topology=known).mean_distance_mm
    size_p = tracks[p].shape[1]
    return cache[key][:size_p], cache[key][size_p:]


def join_pieces(x: Segment, y: Segment, x_to_joint_mm: np.ndarray, y_to_joint_mm: np.ndarray,
                x_apart_mm: np.ndarray, y_apart_mm: np.ndarray) -> Segment:
    """One segment from two pieces seen at different times: the same markers under two sets of tracks.

    A track of ``x`` joins the track of ``y`` it is the same marker as: the pairing that keeps every distance
    between two markers (``*_apart_mm``, each piece's mean distances between its own tracks) within `JOIN_MM`
    and the distances to the shared joint (``*_to_joint_mm``, 0 where unseen) within `SIBLING_MM` of one common
    shift. The shift is allowed because a joint fitted on two markers a side slides along the limb by centimetres
    from one piece's frames to the other's; the distances between markers do not. Tracks left unpaired stay
    tracks of their own (a rigid model merges them later, `assembly.merge_duplicates`)."""
    small, large, flipped = (x, y, False) if len(x) <= len(y) else (y, x, True)
    if len(large) > JOIN_MAX_TRACKS:
        return [list(g) for g in x] + [list(g) for g in y]
    to_joint = (y_to_joint_mm, x_to_joint_mm) if flipped else (x_to_joint_mm, y_to_joint_mm)
    apart = (y_apart_mm, x_apart_mm) if flipped else (x_apart_mm, y_apart_mm)
    best, best_key = None, (0, 0.0)
    for chosen in permutations(range(len(large)), len(small)):
        # Only tracks both seen with the joint can be paired: a distance of 0 says nothing.
        pairs = [(r, c) for r, c in enumerate(chosen) if to_joint[0][r] > 0 and to_joint[1][c] > 0]
        if not pairs:
            continue
        shifts = [to_joint[0][r] - to_joint[1][c] for r, c in pairs]
        gaps = {(a, b): abs(apart[0][a[0], b[0]] - apart[1][a[1], b[1]]) for a, b in combinations(pairs, 2)
                if np.isfinite(apart[0][a[0], b[0]]) and np.isfinite(apart[1][a[1], b[1]])}
        if len(pairs) == 1:         # a single marker: nothing to check a shift by, so it must be small
            ok = abs(shifts[0]) < SIBLING_MM
        else:                       # every pair checked against another by the distance between them
            checked = {pair for both in gaps for pair in both}
            ok = max(shifts) - min(shifts) < SIBLING_MM and len(checked) == len(pairs) \
                and max(gaps.values()) < JOIN_MM
        key = (len(pairs), -(max(shifts) - min(shifts) + max(gaps.values(), default=0.0)))
        if ok and (best is None or key > best_key):
            best, best_key = pairs, key
    joined = [list(g) for g in small]
    taken = set()
    for r, c in best or []:
        joined[r] = sorted(joined[r] + large[c])
        taken.add(c)
    return joined + [list(large[c]) for c in range(len(large)) if c not in taken]
