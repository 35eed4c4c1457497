"""Step 2 of calibration: marker sets (fragments) merged into physical markers, and markers grouped into segments.

This follows reference 4.2.1.1. Two fragments that never coexist may be one physical marker; their distance
(formula 3.1) is measured after a *local* Horn alignment on the fragments most rigidly attached to the first one,
so the subject only has to repeat a local pose (an arm), not the whole body's. Merged marker sets are clustered
into segments by the standard deviation of their inter-marker distances; then the iterative improvement removes the
fragment responsible for the largest within-segment distance variation to a pool of unused marker sets and tries to
fit pooled fragments back where they keep distances unchanged.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> base = rng.normal(size=(200, 1, 3)) * 100
>>> rigid = base + np.array([[[0, 0, 0], [60, 0, 0], [0, 70, 0]]])      # three markers on one rigid body
>>> stats = pair_stats(rigid)
>>> bool(stats.sd_mm[0, 1] < 1e-9), int(stats.overlap[0, 2])
(True, 200)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import warnings

import numpy as np
from scipy.special import ndtri

from mocap.horn import align

MIN_OVERLAP_FRAMES = 10     # frames two markers must share before their distance statistics mean anything
MIN_FRAGMENT_S = 0.5        # shorter fragments are too short to place: usually ghosts or edges of occlusions
STATIONARY_MM = 5.0         # a fragment that moves less than this over a second or more is a reflection in the room
MERGE_MM = 30.0             # formula 3.1 distance under which two fragments may be one marker
AGREE_MM = 4.0              # one marker is at the same distance (within this) from every rigid mate
REFERENCE_MAX_SD_MM = 40.0  # references for the local alignment must move nearly rigidly with the marker
ANCHOR_SD_MM = 5.0          # a reference this rigid with a marker is on its own segment
SURE_MATE_SD_MM = 2.5       # ... and this rigid for this long, surely: no joint stays that still
SURE_MATE_S = 3.0
SAMPLE_FRAMES = 10          # frames of each fragment tried in formula 3.1 (Kirk et al.'s sample frames)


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
    """Statistics for every track of ``a_mm`` against every track of ``b_mm`` (both (frames, tracks, 3))."""
    overlap = np.zeros((a_mm.shape[1], b_mm.shape[1]), dtype=int)
    mean = np.full(overlap.shape, np.nan)
    sd = np.full(overlap.shape, np.nan)
    for i in range(a_mm.shape[1]):
        d = np.linalg.norm(a_mm[:, i:i + 1] - b_mm, axis=2)
        valid = np.isfinite(d)
        n = valid.sum(axis=0)
        overlap[i] = n
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(valid, d, 0.0).sum(axis=0)
            m = s / n
            v = np.where(valid, (d - m) ** 2, 0.0).sum(axis=0) / n
        ok = n >= MIN_OVERLAP_FRAMES
        mean[i, ok] = m[ok]
        sd[i, ok] = np.sqrt(v[ok])
    return PairStats(overlap, mean, sd)


def robust_sd_mm(a_mm: np.ndarray, b_mm: np.ndarray, outlying: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Frames shared and a spread of distance for every track of ``a_mm`` against every track of ``b_mm`` (both
    (frames, tracks, 3)) that ignores the worst ``outlying`` fraction of the shared frames: the deviation from
    the median distance below which the rest lie, scaled to equal the SD for Gaussian noise. A track that ran
    onto a reflection for its last frames leaves its pair rigid by this measure, where the SD would not.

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
    scale = float(ndtri(1 - outlying / 2))       # where a Gaussian puts that quantile of |deviation|
    for i, j in zip(*np.nonzero(shared >= MIN_OVERLAP_FRAMES)):
        dij = d[:, i, j][np.isfinite(d[:, i, j])]
        spread[i, j] = np.quantile(np.abs(dij - np.median(dij)), 1 - outlying) / scale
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


def local_alignment_distance(positions_mm: np.ndarray, stats: PairStats, i: int, j: int,
                             references: int = 4) -> float:
    """Formula 3.1 with a local Horn alignment: inf when fewer than three references span both tracks."""
    present = np.isfinite(positions_mm[:, :, 0])
    candidates = [k for k in np.argsort(np.nan_to_num(stats.sd_mm[i], nan=np.inf))
                  if k not in (i, j) and stats.sd_mm[i, k] < REFERENCE_MAX_SD_MM
                  and stats.overlap[j, k] >= MIN_OVERLAP_FRAMES]
    refs = candidates[:references]
    if len(refs) < 3:
        return np.inf
    frames_a = np.flatnonzero(present[:, i] & present[:, refs].all(axis=1))
    frames_b = np.flatnonzero(present[:, j] & present[:, refs].all(axis=1))
    if len(frames_a) == 0 or len(frames_b) == 0:
        return np.inf
    frames_a = _sample(frames_a, SAMPLE_FRAMES, near_end=True)
    frames_b = _sample(frames_b, SAMPLE_FRAMES, near_end=False)
    a = np.repeat(frames_a, len(frames_b))
    b = np.tile(frames_b, len(frames_a))
    model = positions_mm[b][:, refs]
    seen = positions_mm[a][:, refs]
    # References rigid with the marker count most: with two markers on a segment, the neighbouring segments only
    # fix the rotation about the line through them.
    weight = 1.0 / (stats.sd_mm[i, refs] ** 2 + 1.0)
    weights = np.broadcast_to(weight, model.shape[:2])
    rotation, translation = align(model, seen, weights)
    fitted = np.einsum("nij,npj->npi", rotation, model) + translation[:, None]
    residual = np.sqrt((((fitted - seen) ** 2).sum(axis=2) * weights).sum(axis=1) / weights.sum(axis=1))
    moved_j = np.einsum("nij,nj->ni", rotation, positions_mm[b, j]) + translation
    distance = np.linalg.norm(positions_mm[a, i] - moved_j, axis=1)
    best = np.argsort(residual)[:3]            # the pairs of frames where the local pose repeats best
    return float(np.median(distance[best]))


def _sample(frames: np.ndarray, count: int, near_end: bool) -> np.ndarray:
    """Half the samples next to the gap between the two fragments, half spread over the fragment."""
    if len(frames) <= count:
        return frames
    half = count // 2
    edge = frames[-half:] if near_end else frames[:half]
    spread = frames[np.linspace(0, len(frames) - 1, count - half).astype(int)]
    return np.unique(np.concatenate([edge, spread]))


def bridge_gaps(fragments_mm: np.ndarray, groups: list[list[int]], rate_hz: float, max_gap_s: float = 1.2,
                sure_mm: float = 25.0, plausible_mm: float = 60.0) -> list[list[int]]:
    """Join a track that ends to the one that starts where it should be after a short occlusion.

    Formula 3.1 on the two frames either side of the gap: reference tracks visible at both moments are aligned
    (Horn) from after the gap to before it, which carries the new track back to where the old one ended. The
    references are the ending track's rigid mates first (weighted by rigidity), then its nearest neighbours; the
    pose hardly changes in a second, so this links even a segment whose markers all vanished at once. A link is
    made when it is closer than ``sure_mm``, or closer than ``plausible_mm`` and twice as close as the next.
    """
    tracks = combine(fragments_mm, groups)
    present = np.isfinite(tracks[:, :, 0])
    stats = pair_stats(tracks)
    frames = np.arange(len(tracks))
    first = np.array([frames[p].min() for p in present.T])
    last = np.array([frames[p].max() for p in present.T])
    max_gap = int(max_gap_s * rate_hz)
    candidates = []
    for i in range(len(groups)):
        t1 = last[i]
        # Rigidity means something only over a second or more together: over a few frames anything looks rigid.
        rigidity = np.where(stats.overlap[i] >= rate_hz, np.nan_to_num(stats.sd_mm[i], nan=np.inf), np.inf)
        # Surely on the same segment: rigid at the noise level for longer than a T-pose holds two parts still.
        mates = (stats.overlap[i] >= SURE_MATE_S * rate_hz) & (np.nan_to_num(stats.sd_mm[i], nan=np.inf)
                                                                 < SURE_MATE_SD_MM)
        options = []
        for j in np.flatnonzero((first > t1) & (first - t1 <= max_gap)):
            t2 = first[j]
            both = np.flatnonzero(present[t1] & present[t2])
            both = both[(both != i) & (both != j)]
            if len(both) < 3:
                continue
            distance = np.linalg.norm(tracks[t1, both] - tracks[t1, i], axis=1)
            order = np.lexsort((distance, rigidity[both] > REFERENCE_MAX_SD_MM / 4))
            near = both[order[:4]]
            weight = 1.0 / (np.minimum(rigidity[near], 100.0) ** 2 + 1.0)
            rotation, translation = align(tracks[t2, near][None], tracks[t1, near][None], weight[None])
            moved = rotation[0] @ tracks[t2, j] + translation[0]
            anchored = bool((rigidity[near] < ANCHOR_SD_MM).any())
            swapped = _turned_over(tracks, present, first, mates, i, j, t1, t2, rotation[0])
            options.append((float(np.linalg.norm(moved - tracks[t1, i])), int(j), anchored, swapped))
        options.sort()
        # A track that would turn the segment over is never the link, but it still stands as a rival: the carry
        # put it near, so the link must beat it as it would any other.
        chosen = next((k for k, option in enumerate(options) if not option[3]), None)
        if chosen is None:
            continue
        best, j, anchored, _ = options[chosen]
        runner_up = min((option[0] for k, option in enumerate(options) if k != chosen), default=np.inf)
        # Without a rigid mate across the gap (all of a segment's markers vanished), the neighbours' pose only
        # roughly carries the marker over, and the right track may not be back yet: demand a beaten rival.
        if not anchored:
            accept = best < sure_mm and 2.0 * best < runner_up < np.inf
        else:
            accept = best < sure_mm and runner_up > 1.5 * best or best < plausible_mm and 2.0 * best < runner_up
        if accept:
            candidates.append((best, i, j))
    parent = list(range(len(groups)))
    taken_end, taken_start = set(), set()
    for _, i, j in sorted(candidates):
        if i in taken_end or j in taken_start:
            continue
        taken_end.add(i)
        taken_start.add(j)
        parent[j] = i

    def root(x: int) -> int:
        while parent[x] != x:
            x = parent[x]
        return x
    collected: dict[int, list[int]] = {}
    for g in range(len(groups)):
        collected.setdefault(root(g), []).extend(groups[g])
    return [sorted(m) for m in collected.values()]


def _turned_over(tracks: np.ndarray, present: np.ndarray, first: np.ndarray, mates: np.ndarray, i: int, j: int,
                 t1: int, t2: int, rotation: np.ndarray) -> bool:
    """Would linking track ``i`` (ending at ``t1``) to ``j`` (starting at ``t2``) turn its segment over?

    When two markers of a segment vanish together, the references carry a marker across the gap only roughly
    (with one rigid mate left, or none, nothing fixes the turn about it), and the wrong one of the two can land
    nearer. Their distance is the same either way, and so may be their distances to a third marker; their
    direction is not. A mate of ``i`` (``mates``: surely on its segment) that vanished with it is at ``t2`` one
    of the tracks that started in the gap, at its distance from ``j``; from ``j`` it must point the way it
    pointed from ``i`` (within 90 degrees, after the references' own turn), or the link swaps the two."""
    for k in np.flatnonzero(present[t1] & ~present[t2] & mates):
        if k == i:
            continue
        before = tracks[t1, k] - tracks[t1, i]
        after = np.linalg.norm(tracks[t2] - tracks[t2, j], axis=1)
        partners = np.flatnonzero(present[t2] & (first > t1) & (first <= t2)
                                  & (np.abs(after - np.linalg.norm(before)) < 2 * AGREE_MM))
        partners = partners[partners != j]
        if len(partners) == 0:
            continue
        turned = (tracks[t2, partners] - tracks[t2, j]) @ rotation.T
        cosine = turned @ before / (np.linalg.norm(turned, axis=1) * np.linalg.norm(before) + 1e-9)
        if cosine.max() < 0:
            return True
    return False


def merge_fragments(fragments_mm: np.ndarray, usable: list[int], rigid_mm: float, merge_mm: float = MERGE_MM,
                    passes: int = 4, groups: list[list[int]] | None = None) -> list[list[int]]:
    """Union fragments into physical markers, best pairs first, never two that coexist in a frame.

    Two fragments are one marker when every marker rigid with both (SD under ``rigid_mm``) is at the same mean
    distance from each (within `AGREE_MM`). With a single such mate the distance says nothing about where around
    it the marker sits, so formula 3.1 with local alignment must agree too. Pairs with no common mate stay apart
    here; the rigid segment model settles them after the joints are known (`calibrate.rigid.merge_duplicates`).
    """
    groups = [[f] for f in usable] if groups is None else groups
    for _ in range(passes):
        tracks = combine(fragments_mm, groups)
        present = np.isfinite(tracks[:, :, 0])
        stats = pair_stats(tracks)
        rigid = np.isfinite(stats.sd_mm) & (stats.sd_mm < rigid_mm)
        pairs = []
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                if stats.overlap[i, j] > 0 or (present[:, i] & present[:, j]).any():
                    continue
                common = np.flatnonzero(rigid[i] & rigid[j])
                if len(common) == 0:
                    continue
                disagreement = float(np.max(np.abs(stats.mean_mm[i, common] - stats.mean_mm[j, common])))
                if disagreement > AGREE_MM:
                    continue
                if len(common) == 1 and local_alignment_distance(tracks, stats, i, j) > merge_mm:
                    continue
                pairs.append((disagreement / len(common), i, j))
        if not pairs:
            break
        parent = list(range(len(groups)))
        coverage = present.copy()

        def root(x: int) -> int:
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x
        merged = False
        for _, i, j in sorted(pairs):
            ri, rj = root(i), root(j)
            if ri == rj or (coverage[:, ri] & coverage[:, rj]).any():
                continue
            parent[rj] = ri
            coverage[:, ri] |= coverage[:, rj]
            merged = True
        if not merged:
            break
        collected: dict[int, list[int]] = {}
        for g in range(len(groups)):
            collected.setdefault(root(g), []).extend(groups[g])
        groups = [sorted(members) for members in collected.values()]
    return groups


def join_two_marker_tracks(fragments_mm: np.ndarray, members: list[list[int]],
                           agree_mm: float = AGREE_MM) -> list[list[int]]:
    """The tracks of a segment that never shows more than two at once, joined into its two markers.

    With a single mate, a marker's distance says nothing of where around it the marker sits, so `merge_fragments`
    leaves such tracks apart, and a shank with two markers can reach the joints as four tracks: no pose can be
    taken from it, and every rigid closed form is lost. But a segment never seen with three tracks at once carries
    two markers, so tracks seen together are the two, and each track is the one its companions are not: a
    two-colouring of the graph of tracks seen together. Only tracks linked through that graph are joined (two
    pieces never seen with a common track say nothing of each other), and only when every pair seen together
    keeps the same mean distance (within ``agree_mm``), as the two markers of one rigid segment do.

    >>> frag = np.full((30, 4, 3), np.nan)
    >>> frag[:20, 0], frag[:10, 1], frag[10:, 2], frag[20:, 3] = [0, 0, 0], [50, 0, 0], [0, 50, 0], [0, 0, 0]
    >>> join_two_marker_tracks(frag, [[0], [1], [2], [3]])      # 0 and 3 are one marker, 1 and 2 the other
    [[0, 3], [1, 2]]
    >>> frag[20:, 3] = [0, 80, 0]                               # 80 mm from its companion, not 50: no join
    >>> join_two_marker_tracks(frag, [[0], [1], [2], [3]])
    [[0], [1], [2], [3]]
    """
    tracks = combine(fragments_mm, members)
    present = np.isfinite(tracks[:, :, 0])
    if len(members) < 3 or (present.sum(axis=1) > 2).any():
        return members
    stats = pair_stats(tracks)
    together = (present[:, :, None] & present[:, None, :]).sum(axis=0) > 0
    np.fill_diagonal(together, False)
    distances = stats.mean_mm[np.triu(stats.overlap >= MIN_OVERLAP_FRAMES, 1)]
    if len(distances) == 0 or np.ptp(distances) > agree_mm:
        return members
    colour = np.full(len(members), -1)
    for start in range(len(members)):
        if colour[start] >= 0:
            continue
        colour[start] = 2 * start            # each component's colours: 2 * its first track, and that + 1
        queue = [start]
        while queue:
            u = queue.pop()
            for w in np.flatnonzero(together[u]):
                if colour[w] < 0:
                    colour[w] = colour[u] ^ 1
                    queue.append(w)
                elif colour[w] == colour[u]:
                    return members          # three tracks in a ring, pairwise seen together: not two markers
    joined: dict[int, list[int]] = {}
    for k, c in enumerate(colour):
        joined.setdefault(int(c), []).extend(members[k])
    return [sorted(m) for m in joined.values()]


def split_inconsistent(fragments_mm: np.ndarray, groups: list[list[int]], rigid_mm: float,
                       disagree_mm: float = 2 * AGREE_MM) -> list[list[int]]:
    """Undo links between fragments that cannot be one marker: a third fragment, or another linked marker, rigid
    with both keeps a different distance from each (by more than ``disagree_mm``).

    Linking across a gap trusts where the neighbours carry a marker; two markers a few centimetres apart on a foot
    can be confused there. The mates are broken by occlusions too, so two fragments far apart in time rarely share
    one fragment rigid with both; they do share the linked marker it belongs to. But a wrong link shows in its
    mate's link too (each part of the mate sees another part of it), so the links spanning the longest gaps, the
    least sure, are judged first, and a link undone no longer judges the others. Each group is rebuilt in time
    order: a fragment joins the first part of its group that it agrees with, or starts a new one.
    """
    stats = pair_stats(fragments_mm)
    rigid = np.isfinite(stats.sd_mm) & (stats.sd_mm < rigid_mm)
    present = np.isfinite(fragments_mm[:, :, 0])
    first = np.argmax(present, axis=0)
    last = len(present) - 1 - np.argmax(present[::-1], axis=0)
    groups = [sorted(members, key=lambda f: first[f]) for members in groups]

    def longest_gap(members: list[int]) -> int:
        return max((int(first[b] - last[a]) for a, b in zip(members[:-1], members[1:])), default=-1)
    mates = combine(fragments_mm, groups)
    for g in sorted(range(len(groups)), key=lambda g: -longest_gap(groups[g])):
        members = groups[g]
        if len(members) < 2:
            continue
        cross = cross_stats(fragments_mm[:, members], mates)
        cross.sd_mm[:, g] = np.nan                 # the group itself is no mate
        n = len(members)
        to_mate_mean = cross.mean_mm
        to_mate_rigid = np.isfinite(cross.sd_mm) & (cross.sd_mm < rigid_mm)

        def conflict(a: int, b: int) -> bool:
            common = np.flatnonzero(rigid[members[a]] & rigid[members[b]])
            gaps = list(np.abs(stats.mean_mm[members[a], common] - stats.mean_mm[members[b], common]))
            shared = np.flatnonzero(to_mate_rigid[a] & to_mate_rigid[b])
            gaps += list(np.abs(to_mate_mean[a, shared] - to_mate_mean[b, shared]))
            return bool(gaps) and float(np.max(gaps)) > disagree_mm
        parts: list[list[int]] = []
        for a in range(n):
            home = next((part for part in parts if not any(conflict(a, b) for b in part)), None)
            if home is None:
                parts.append([a])
            else:
                home.append(a)
        if len(parts) > 1:
            groups[g] = [members[a] for a in parts[0]]
            groups.extend([members[a] for a in part] for part in parts[1:])
            mates = np.concatenate([mates, combine(fragments_mm, groups[-(len(parts) - 1):])], axis=1)
            mates[:, g] = combine(fragments_mm, [groups[g]])[:, 0]
    return [sorted(members) for members in groups]


def cluster_segments(stats: PairStats, rigid_mm: float, min_overlap: int = 60) -> np.ndarray:
    """Agglomerative clustering of tracks by the SD of their distance, averaged over the pairs seen together.

    Two clusters join while the overlap-weighted mean SD between them is under ``rigid_mm`` and no pair exceeds
    twice that; only pairs seen together for ``min_overlap`` frames (a second) count. Pairs never seen together (two fragments of one marker, typically) carry no evidence either
    way, which is why this is not scipy's `linkage`: it has no notion of a missing distance.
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
        mean[sd_max[np.ix_(ids, ids)] > 2 * rigid_mm] = np.inf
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
