"""Markers grouped into segments, and the distance statistics everything here rests on (`marker_merging`).

This follows reference 4.2.1.1. Physical markers (fragments linked by `marker_links`) are clustered into segments
by the standard deviation of their inter-marker distances; then the iterative improvement removes the fragment
responsible for the largest within-segment distance variation to a pool of unused marker sets and tries to fit
pooled fragments back where they keep distances unchanged.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> base = rng.normal(size=(200, 1, 3)) * 100
>>> rigid = base + np.array([[[0, 0, 0], [60, 0, 0], [0, 70, 0]]])      # three markers on one rigid body
>>> stats = pair_stats(rigid)
>>> bool(stats.sd_mm[0, 1] < 1e-9), int(stats.overlap[0, 2])
(True, 200)
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtri

MIN_OVERLAP_FRAMES = 10     # frames two markers must share before their distance statistics mean anything
MIN_FRAGMENT_S = 0.5        # shorter fragments are too short to place: usually ghosts or edges of occlusions
STATIONARY_MM = 5.0         # a fragment that moves less than this over a second or more is a reflection in the room
MERGE_MM = 30.0             # formula 3.1 distance under which two fragments may be one marker
AGREE_MM = 4.0              # one marker is at the same distance (within this) from every rigid mate
# Two markers of one segment may vary in distance by up to this many times the rigid threshold (the skin's slide):
# the clustering's pair limit, which merging and scoring read as the same bound.
PAIR_LIMIT = 2.0


@dataclass
class PairStats:
    """Distance statistics over the frames two tracks share: counts, mean (mm), standard deviation (mm)."""
    overlap: np.ndarray
    mean_mm: np.ndarray
    sd_mm: np.ndarray


def pair_stats(positions_mm: np.ndarray) -> PairStats:
    """Statistics for every pair of tracks in (frames, tracks, 3)."""
    return cross_stats(positions_mm, positions_mm)


def cross_stats(a_mm: np.ndarray, b_mm: np.ndarray) -> PairStats:
    """Statistics for every track of ``a_mm`` against every track of ``b_mm`` (both (frames, tracks, 3)).

    The count of shared frames and the sum of squared distances (|a|² + |b|² - 2 a·b) are matrix products over
    the frames; the distances themselves are taken in blocks of frames small enough to stay in cache, with the
    deviations from the root-mean-square distance summed alongside (a shifted sum: the variance keeps its
    precision even for a perfectly rigid pair). Each block of frames measures only the tracks seen in it, so the
    cost grows with the pairs that coexist, linearly with the frames.
    """
    frames = a_mm.shape[0]
    seen_a = np.isfinite(a_mm).all(axis=2)
    seen_b = np.isfinite(b_mm).all(axis=2)
    a = np.ascontiguousarray(np.where(seen_a[:, :, None], a_mm, 0.0).transpose(2, 0, 1))   # (3, frames, tracks)
    b = np.ascontiguousarray(np.where(seen_b[:, :, None], b_mm, 0.0).transpose(2, 0, 1))
    wa, wb = seen_a.astype(float), seen_b.astype(float)
    count = wa.T @ wb
    squares = (wa * (a ** 2).sum(axis=0)).T @ wb + wa.T @ (wb * (b ** 2).sum(axis=0))
    squares -= 2.0 * sum(a[k].T @ b[k] for k in range(3))
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = np.sqrt(np.maximum(np.where(count > 0, squares / count, 0.0), 0.0))
    total = np.zeros(count.shape)
    deviation = np.zeros(count.shape)
    # Fragments live for seconds: a block of frames holds few of them, so each block measures only those.
    block = 64
    for first in range(0, frames, block):
        rows = slice(first, first + block)
        ia = np.flatnonzero(seen_a[rows].any(axis=0))
        ib = np.flatnonzero(seen_b[rows].any(axis=0))
        if not len(ia) or not len(ib):
            continue
        x, y = a[:, rows][:, :, ia], b[:, rows][:, :, ib]
        step = x[0, :, :, None] - y[0, :, None, :]
        d = step * step
        for k in (1, 2):
            np.subtract(x[k, :, :, None], y[k, :, None, :], out=step)
            step *= step
            d += step
        np.sqrt(d, out=d)
        both = wa[rows][:, ia, None] * wb[rows][:, None, ib]
        d *= both
        cell = np.ix_(ia, ib)
        total[cell] += d.sum(axis=0)
        d -= shift[cell]
        d *= both
        deviation[cell] += (d * d).sum(axis=0)
    overlap = np.rint(count).astype(int)
    ok = overlap >= MIN_OVERLAP_FRAMES
    mean = np.full(overlap.shape, np.nan)
    sd = np.full(overlap.shape, np.nan)
    mean[ok] = total[ok] / count[ok]
    sd[ok] = np.sqrt(np.maximum(deviation[ok] / count[ok] - (mean[ok] - shift[ok]) ** 2, 0.0))
    return PairStats(overlap, mean, sd)


def robust_sd_mm(a_mm: np.ndarray, b_mm: np.ndarray, outlying: float = 0.2,
                 brief_frames: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Frames shared and a spread of distance for every track of ``a_mm`` against every track of ``b_mm`` (both
    (frames, tracks, 3)) that ignores the worst ``outlying`` fraction of the shared frames: the deviation from
    the median distance below which the rest lie, scaled to equal the SD for Gaussian noise. A track that ran
    onto a reflection for its last frames leaves its pair rigid by this measure, where the SD would not.

    ``brief_frames``: ignore no more than this many of a pair's shared frames either. A wrong link spoils a
    brief run of frames, but a joint moved in one part of a routine done part by part moves in a fifth of the
    trial or less, and a spread that ignores a fifth of the frames cannot see it (Plug-in Gait's thigh and shank,
    2 400 frames together, read 1.8 mm by a fifth and 8.7 mm by half a second).

    >>> t = np.linspace(0, 6, 200)[:, None]
    >>> a = np.stack([np.cos(t), np.sin(t), 0 * t], axis=2)[:, 0][:, None] * 100
    >>> b = a * 1.5
    >>> b[-20:] += 300                      # the last tenth of b is a reflection somewhere else
    >>> shared, spread = robust_sd_mm(a, b)
    >>> int(shared[0, 0]), bool(spread[0, 0] < 1.0)
    (200, True)
    """
    d = np.linalg.norm(a_mm[:, :, None] - b_mm[:, None, :], axis=3)
    shared = np.isfinite(d).sum(axis=0)
    spread = np.full(shared.shape, np.nan)
    for i, j in zip(*np.nonzero(shared >= MIN_OVERLAP_FRAMES), strict=True):
        dij = d[:, i, j][np.isfinite(d[:, i, j])]
        share = outlying if brief_frames is None else min(outlying, max(1, brief_frames) / len(dij))
        scale = float(ndtri(1 - share / 2))      # where a Gaussian puts that quantile of |deviation|
        spread[i, j] = np.quantile(np.abs(dij - np.median(dij)), 1 - share) / scale
    return shared, spread


@dataclass
class MarkerGroups:
    """Fragments merged into physical markers (``groups``), their segments, and the pool of unused fragments."""
    groups: list[list[int]]
    segment_of_group: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    pool: dict[int, str] = field(default_factory=dict)     # fragment -> why it was not used
    improvement_steps: int = 0

    def segments(self) -> list[list[int]]:
        """Group indices per segment, segments numbered 0..n-1."""
        return [list(np.flatnonzero(self.segment_of_group == s)) for s in range(int(self.segment_of_group.max()) + 1)]


def combine(fragments_mm: np.ndarray, groups: list[list[int]]) -> np.ndarray:
    """One track per group: fragments of one marker never overlap, so their positions simply add up."""
    out = np.full((fragments_mm.shape[0], len(groups), 3), np.nan)
    for g, members in enumerate(groups):
        for f in members:
            present = np.isfinite(fragments_mm[:, f, 0])
            out[present, g] = fragments_mm[present, f]
    return out


def screen_fragments(fragments_mm: np.ndarray, rate_hz: float) -> tuple[list[int], dict[int, str]]:
    """Fragments worth using, and the pool of the others with the reason for each."""
    present = np.isfinite(fragments_mm[:, :, 0])
    lengths = present.sum(axis=0)
    keep, pool = [], {}
    for f in range(fragments_mm.shape[1]):
        if lengths[f] < MIN_FRAGMENT_S * rate_hz:
            pool[f] = "too short"
            continue
        spread = np.nanstd(fragments_mm[present[:, f], f], axis=0).max()
        if lengths[f] >= rate_hz and spread < STATIONARY_MM:
            pool[f] = "stationary (a reflection in the room?)"
            continue
        keep.append(f)
    return keep, pool



def cluster_segments(stats: PairStats, rigid_mm: float, min_overlap: int = 60) -> np.ndarray:
    """Agglomerative clustering of tracks by the SD of their distance, averaged over the pairs seen together.

    Two clusters join while the overlap-weighted mean SD between them is under ``rigid_mm`` and no pair exceeds
    twice that; only pairs seen together for ``min_overlap`` frames (a second) count. Pairs never seen together
    (two fragments of one marker, typically) carry no evidence either way, which is why this is not scipy's
    `linkage`: it has no notion of a missing distance.
    Returns a segment number per track.
    """
    n = stats.sd_mm.shape[0]
    known = np.isfinite(stats.sd_mm) & (stats.overlap >= min_overlap)
    np.fill_diagonal(known, False)
    weight = np.where(known, stats.overlap, 0).astype(float)
    weighted = np.where(known, stats.sd_mm * weight, 0.0)
    worst = np.where(known, stats.sd_mm, 0.0)
    clusters = {c: [c] for c in range(n)}
    w_sum, sd_sum, sd_max = weight.copy(), weighted.copy(), worst.copy()
    while len(clusters) > 1:
        ids = list(clusters)
        sub_w = w_sum[np.ix_(ids, ids)]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(sub_w > 0, sd_sum[np.ix_(ids, ids)] / sub_w, np.inf)
        mean[sd_max[np.ix_(ids, ids)] > PAIR_LIMIT * rigid_mm] = np.inf
        np.fill_diagonal(mean, np.inf)
        a, b = np.unravel_index(np.argmin(mean), mean.shape)
        if mean[a, b] >= rigid_mm:
            break
        keep, gone = ids[a], ids[b]
        clusters[keep] += clusters.pop(gone)
        for table, combine_rows in ((w_sum, np.add), (sd_sum, np.add), (sd_max, np.maximum)):
            table[keep] = combine_rows(table[keep], table[gone])
            table[:, keep] = table[keep]
            table[keep, keep] = 0
    labels = np.zeros(n, dtype=int)
    for number, members in enumerate(clusters.values()):
        labels[members] = number
    return labels


def cluster_with_evidence(stats: PairStats, frames_seen: np.ndarray, rigid_mm: float, min_overlap: int,
                          long_frames: int, strict_mm: float | None = None) -> np.ndarray:
    """Segments from the long tracks first; a short track joins one only when the motion it saw says which.

    A track seen for a second or two may have lived while the joint next to it was still: it then looks rigid
    with its own segment and with the neighbour alike, and the clustering would put it on whichever it shares the
    lower SD with. So segments are built from tracks seen for ``long_frames`` (over which every joint of a gym
    motion moves), and each shorter track, longest first, joins the segment that holds all of its rigid partners
    among those seen with it for ``min_overlap`` frames (fewer prove nothing: joining on ten frames put a hand's
    marker on the forearm). A short track rigid with two segments is ambiguous: -1 (its data go to the pool).
    Joining takes more than the clustering's ``rigid_mm``: an SD under ``strict_mm`` (the noise, not a joint that
    moved a little while the track lived). Short tracks that join no segment are clustered among themselves (a
    part seen only briefly, merged with the rest of it once the joints are known); one left alone is -1 too (a
    single brief track cannot be placed on any body part).

    >>> stats = PairStats(np.full((3, 3), 100), np.zeros((3, 3)), np.array([[0, 9, 1], [9, 0, 1], [1, 1, 0.]]))
    >>> cluster_with_evidence(stats, np.array([900, 900, 80]), 4.0, 60, 300).tolist()   # 2 rigid with 0 and 1
    [0, 1, -1]
    """
    n = len(frames_seen)
    strict_mm = rigid_mm if strict_mm is None else strict_mm
    long = np.flatnonzero(frames_seen >= long_frames)
    if len(long) < 2:
        return cluster_segments(stats, rigid_mm, min_overlap)

    def subset(ids: np.ndarray) -> PairStats:
        return PairStats(stats.overlap[np.ix_(ids, ids)], stats.mean_mm[np.ix_(ids, ids)],
                         stats.sd_mm[np.ix_(ids, ids)])
    labels = np.full(n, -1)
    labels[long] = cluster_segments(subset(long), rigid_mm, min_overlap)

    unplaced = []
    for g in sorted(set(range(n)) - set(long.tolist()), key=lambda g: -frames_seen[g]):
        known = (stats.overlap[g] >= min_overlap) & np.isfinite(stats.sd_mm[g]) & (labels >= 0)
        known[g] = False
        homes = set(labels[known & (stats.sd_mm[g] < rigid_mm)].tolist())
        if len(homes) > 1:
            continue                        # rigid with two segments: the joint between never moved; stays -1
        mates = known & (labels == next(iter(homes))) if homes else known
        sd = stats.sd_mm[g, mates]
        if homes and np.average(sd, weights=stats.overlap[g, mates]) < strict_mm and sd.max() <= 2 * strict_mm:
            labels[g] = next(iter(homes))
        else:
            unplaced.append(g)              # nearly rigid with a segment is not rigid: a joint moved a little
    if unplaced:
        ids = np.array(unplaced)
        among = cluster_segments(subset(ids), strict_mm, min_overlap)
        sizes = np.bincount(among)
        keep = sizes[among] > 1
        labels[ids[keep]] = among[keep] + labels.max() + 1
    _, renumbered = np.unique(labels[labels >= 0], return_inverse=True)
    labels[labels >= 0] = renumbered
    return labels


def noise_floor_mm(stats: PairStats) -> float:
    """The typical SD of distance between the most rigidly connected tracks: the tracker's noise plus skin."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # a track rigid with nothing has no minimum
        best = np.nanmin(np.where(np.eye(len(stats.sd_mm), dtype=bool), np.nan, stats.sd_mm), axis=1)
    best = best[np.isfinite(best)]
    return float(np.median(best)) if len(best) else 1.0


def improve(fragments_mm: np.ndarray, groups: MarkerGroups, rigid_mm: float, merge_mm: float = MERGE_MM,
            max_steps: int = 30) -> MarkerGroups:
    """The iterative swap/delete improvement of reference 4.2.1.1 (steps 3-5)."""
    fragment_stats = pair_stats(fragments_mm)
    for step in range(max_steps):
        tracks = combine(fragments_mm, groups.groups)
        stats = pair_stats(tracks)
        worst, worst_pair = 0.0, None
        for members in groups.segments():
            for a in members:
                for b in members:
                    if a < b and np.isfinite(stats.sd_mm[a, b]) and stats.sd_mm[a, b] > worst:
                        worst, worst_pair = stats.sd_mm[a, b], (a, b)
        if worst_pair is None or worst <= rigid_mm:
            groups.improvement_steps = step
            break
        # Step 3: the fragment that varies most against its segment mates goes to the pool.
        segment = groups.segment_of_group[worst_pair[0]]
        mates = [g for g in np.flatnonzero(groups.segment_of_group == segment)]
        culprit, culprit_sd = None, -1.0
        for g in worst_pair:
            for f in groups.groups[g]:
                others = [x for m in mates if m != g for x in groups.groups[m]]
                sds = fragment_stats.sd_mm[f, others]
                weights = fragment_stats.overlap[f, others]
                ok = np.isfinite(sds)
                if ok.any():
                    score = float(np.average(sds[ok], weights=weights[ok]))
                    if score > culprit_sd:
                        culprit, culprit_sd = (g, f), score
        if culprit is None:
            groups.improvement_steps = step
            break
        g, f = culprit
        groups.groups[g].remove(f)
        groups.pool[f] = "broke its segment's rigidity"
        # Step 4: fit pooled fragments back where they keep every distance to the segment mates.
        _refit_pool(fragments_mm, fragment_stats, groups, rigid_mm, merge_mm)
        _drop_empty(groups)
    return groups


def _refit_pool(fragments_mm: np.ndarray, fragment_stats: PairStats, groups: MarkerGroups, rigid_mm: float,
                merge_mm: float) -> None:
    present = np.isfinite(fragments_mm[:, :, 0])
    for f in [f for f, why in groups.pool.items() if why != "too short"]:
        best, best_score = None, np.inf
        for g, members in enumerate(groups.groups):
            if not members or (present[:, members].any(axis=1) & present[:, f]).any():
                continue
            mates = [x for m in np.flatnonzero(groups.segment_of_group == groups.segment_of_group[g]) if m != g
                     for x in groups.groups[m]]
            if not mates:
                continue
            sds = fragment_stats.sd_mm[f, mates]
            if not np.isfinite(sds).any() or np.nanmax(sds) > rigid_mm:
                continue
            # Same marker means the same distance to every mate, not only a rigid one.
            diffs = [abs(fragment_stats.mean_mm[f, k] - fragment_stats.mean_mm[m, k])
                     for k in mates for m in members
                     if np.isfinite(fragment_stats.mean_mm[f, k]) and np.isfinite(fragment_stats.mean_mm[m, k])]
            if diffs and max(diffs) < merge_mm / 2 and max(diffs) < best_score:
                best, best_score = g, max(diffs)
        if best is not None:
            groups.groups[best].append(f)
            del groups.pool[f]


def _drop_empty(groups: MarkerGroups) -> None:
    keep = [g for g, members in enumerate(groups.groups) if members]
    groups.groups = [groups.groups[g] for g in keep]
    labels = groups.segment_of_group[keep]
    _, groups.segment_of_group = np.unique(labels, return_inverse=True)
