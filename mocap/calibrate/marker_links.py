"""Fragments linked into physical markers: across short gaps, and where every rigid mate agrees (reference
4.2.1.1); links undone where a mate disagrees.

    groups = bridge_gaps(frag_mm, [[f] for f in usable], rate_hz)
    groups = merge_fragments(frag_mm, usable, rigid_mm, groups=groups)
    groups = split_inconsistent(frag_mm, groups, rigid_mm)      # fragments per physical marker

Two fragments that never coexist may be one physical marker; their distance (formula 3.1) is measured after a
*local* Horn alignment on the fragments most rigidly attached to the first one, so the subject only has to repeat a
local pose (an arm), not the whole body's.
"""
from __future__ import annotations

import numpy as np

from mocap.calibrate.marker_sets import (
    AGREE_MM,
    MERGE_MM,
    MIN_OVERLAP_FRAMES,
    PairStats,
    combine,
    cross_stats,
    pair_stats,
)
from mocap.horn import align

REFERENCE_MAX_SD_MM = 40.0  # references for the local alignment must move nearly rigidly with the marker
ANCHOR_SD_MM = 5.0          # a reference this rigid with a marker is on its own segment
SURE_MATE_SD_MM = 2.5       # ... and this rigid for this long, surely: no joint stays that still
SURE_MATE_S = 3.0
SAMPLE_FRAMES = 10          # frames of each fragment tried in formula 3.1 (Kirk et al.'s sample frames)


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
        for j in np.flatnonzero((first > t1) & (first - t1 <= max_gap)).tolist():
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
        merged = False
        for _, i, j in sorted(pairs):
            ri, rj = _root(parent, i), _root(parent, j)
            if ri == rj or (coverage[:, ri] & coverage[:, rj]).any():
                continue
            parent[rj] = ri
            coverage[:, ri] |= coverage[:, rj]
            merged = True
        if not merged:
            break
        collected: dict[int, list[int]] = {}
        for g in range(len(groups)):
            collected.setdefault(_root(parent, g), []).extend(groups[g])
        groups = [sorted(members) for members in collected.values()]
    return groups


def _root(parent: list[int], x: int) -> int:
    """The root of ``x`` in the union-find forest ``parent``, halving the path on the way."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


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
            for w in np.flatnonzero(together[u]).tolist():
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
        return max((int(first[b] - last[a]) for a, b in zip(members[:-1], members[1:], strict=True)), default=-1)
    mates = combine(fragments_mm, groups)
    for g in sorted(range(len(groups)), key=lambda g: -longest_gap(groups[g])):
        members = groups[g]
        if len(members) < 2:
            continue
        cross = cross_stats(fragments_mm[:, members], mates)
        cross.sd_mm[:, g] = np.nan                 # the group itself is no mate
        parts = _consistent_parts(members, rigid, stats, cross, rigid_mm, disagree_mm)
        if len(parts) > 1:
            groups[g] = [members[a] for a in parts[0]]
            groups.extend([members[a] for a in part] for part in parts[1:])
            mates = np.concatenate([mates, combine(fragments_mm, groups[-(len(parts) - 1):])], axis=1)
            mates[:, g] = combine(fragments_mm, [groups[g]])[:, 0]
    return [sorted(members) for members in groups]


def _consistent_parts(members: list[int], rigid: np.ndarray, stats: PairStats, cross: PairStats, rigid_mm: float,
                      disagree_mm: float) -> list[list[int]]:
    """A group's fragments (``members``, in time order) as parts that can be one marker, by position in
    ``members``: a fragment joins the first part none of whose fragments it conflicts with. Two conflict when a
    fragment (``rigid``, ``stats``: between fragments) or a linked marker (``cross``: from each member) rigid with
    both keeps distances from them more than ``disagree_mm`` apart."""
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
    return parts
