"""Marker fragments joined to the wrong marker of their segment across a gap, put right by the joints.

Across an occlusion, a fragment is linked to the track it continues by distances to the markers seen with it
(`marker_sets.bridge_gaps`). On a segment with two markers, one of them seen alone in the T-pose has nothing of
its own segment to be measured against, and it may be linked to its neighbour's track: the segment then turns
about the wrong point for those frames and pulls the joints beside it off by a centimetre (a forearm 3 % too
long). Once the joints are known they are points of the segment too: every marker keeps its own distance to each
joint of its segment and to each of its segment's other markers, whoever else is hidden. A fragment whose distances
disagree with its track's and agree with another track's that it never coexists with is moved there; the fragments
of that track it does coexist with (two markers swapped across one gap) move the other way. Two markers
mirror-symmetric about the others keep every distance when swapped, and are told apart by their side (`_untwist`).

>>> frames = 40
>>> joint = np.zeros((frames, 3))
>>> def marker(radius, first, last):          # a marker at a fixed distance from the joint, seen in frames
...     x = np.full((frames, 3), np.nan)
...     t = np.arange(first, last)
...     x[t] = np.stack([radius * np.cos(t / 9), radius * np.sin(t / 9), 0 * t], axis=1)
...     return x
>>> frag = np.stack([marker(100, 0, 12), marker(150, 14, 40), marker(100, 16, 40)], axis=1)
>>> reassign(frag, [[0, 1], [2]], [joint])     # fragment 0 (100 mm out) was linked to the 150 mm marker
([[1], [0, 2]], 1)
"""
from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np

from mocap.calibrate.marker_sets import combine

WRONG_MM = 15.0      # a fragment this far from its track's distances to the references is not that marker ...
MATCH_MM = 6.0       # ... and it is another marker when it agrees with that one's this well
HANDED_MM = 8.0      # a marker this far to one side of its mates' plane is on that side
PLANE_MM = 30.0      # three points make a plane when one lies this far from the line through the others (nearer,
                     # a joint's noise turns the plane over)
SAME_SIDE_FRACTION = 0.9   # a stretch is on one side when this share of its frames lie there
MIN_FRAMES = 10      # frames a distance to a reference needs before it counts


def reassign(frag_mm: np.ndarray, tracks: list[list[int]], joints_mm: list[np.ndarray],
             wrong_mm: float = WRONG_MM, match_mm: float = MATCH_MM) -> tuple[list[list[int]], int]:
    """One segment's tracks (lists of fragment numbers into ``frag_mm``, (frames, fragments, 3)) with misplaced
    fragments moved, given the segment's joint centres (each (frames, 3), NaN where unknown). Returns the
    tracks and the number of moves. Nothing moves when neither the joints nor the other markers tell two markers
    apart."""
    tracks = [sorted(t) for t in tracks]
    if len(tracks) < 2 or not joints_mm:
        return tracks, 0
    fragments = sorted(f for t in tracks for f in t)
    column = {f: k for k, f in enumerate(fragments)}
    present = np.isfinite(frag_mm[:, fragments, 0])
    to_joints = np.linalg.norm(frag_mm[:, fragments, None, :] - np.stack(joints_mm, axis=1)[:, None], axis=3)

    def coexist(f: int, members: list[int]) -> list[int]:
        return [c for c in members if (present[:, column[f]] & present[:, column[c]]).any()]

    moves = 0
    for _ in range(len(fragments)):
        # References: the joints, and every track of the segment (the markers seen with a fragment).
        positions = combine(frag_mm, tracks)
        to_tracks = np.linalg.norm(frag_mm[:, fragments, None, :] - positions[:, None], axis=3)
        distance = np.concatenate([to_joints, to_tracks], axis=2)        # (frames, fragments, references)
        best = None
        for g, track in enumerate(tracks):
            if len(track) < 2:
                continue
            for f in track:
                rest_g = [x for x in track if x != f]
                for h, other in enumerate(tracks):
                    if h == g:
                        continue
                    # Measured against references other than the two tracks in question.
                    references = [r for r in range(distance.shape[2]) if r - len(joints_mm) not in (g, h)]
                    d = distance[:, :, references]
                    mine, theirs = _profile(d, column, [f]), _profile(d, column, rest_g)
                    wrong = _disagreement(mine, theirs)
                    if not wrong > wrong_mm:
                        continue
                    swapped = coexist(f, other)
                    rest_h = [x for x in other if x not in swapped]
                    fit = _disagreement(mine, _profile(d, column, rest_h)) if rest_h else np.nan
                    if not fit < min(match_mm, wrong / 3):
                        continue
                    # What f displaces must belong where f came from, and fit there without a clash.
                    if any(coexist(c, rest_g) or not _disagreement(_profile(d, column, [c]), theirs) < match_mm
                           for c in swapped):
                        continue
                    if best is None or wrong - fit > best[0]:
                        best = (wrong - fit, g, h, f, swapped)
        if best is None:
            break
        _, g, h, f, swapped = best
        tracks[g] = sorted([x for x in tracks[g] if x != f] + swapped)
        tracks[h] = sorted([x for x in tracks[h] if x not in swapped] + [f])
        moves += 1
    for _ in range(len(fragments)):
        untwisted = _untwist(frag_mm, tracks, joints_mm)
        if untwisted is None:
            break
        tracks = untwisted
        moves += 1
    return tracks, moves


def _untwist(frag_mm: np.ndarray, tracks: list[list[int]], joints_mm: list[np.ndarray]) -> list[list[int]] | None:
    """The tracks with the first turn-over undone, or None when no pair of tracks turned over.

    Two markers mirror-symmetric about the rest of their segment are at the same distance from everything, so
    a swap of the two across a gap leaves every distance as it was. Their side does not: the height of one above
    the plane through the other and two more points of the segment (joints, other markers) keeps its sign while
    both tracks follow the same markers. Where it changes sign between two stretches seen together, the tracks'
    continuations were exchanged at a link between them; exchanging them back is done when exactly one link
    there allows it without putting two fragments seen together on one track."""
    present = np.isfinite(frag_mm[:, :, 0])
    positions = combine(frag_mm, tracks)
    for g, h in combinations(range(len(tracks)), 2):
        if len(tracks[g]) + len(tracks[h]) < 3:
            continue                        # two fragments cannot have been exchanged at a link
        references = list(joints_mm) + [positions[:, k] for k in range(len(tracks)) if k not in (g, h)]
        stretches = _stretches(present, tracks[g], tracks[h])
        signs = _sides(positions[:, g], positions[:, h], references, stretches)
        known = [(stretch, sign) for stretch, sign in zip(stretches, signs, strict=True) if sign != 0]
        # Each stretch with the next (one fewer pair than stretches).
        for (before, sign_before), (after, sign_after) in zip(known, known[1:], strict=False):
            if sign_before == sign_after:
                continue
            options: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
            for start in sorted({_first(present, f) for f in tracks[g] + tracks[h]}):
                if not before[1] < start <= after[0]:
                    continue
                g_tail = [f for f in tracks[g] if _first(present, f) >= start]
                h_tail = [f for f in tracks[h] if _first(present, f) >= start]
                new_g = sorted([f for f in tracks[g] if f not in g_tail] + h_tail)
                new_h = sorted([f for f in tracks[h] if f not in h_tail] + g_tail)
                if not (_overlapping(present, new_g) or _overlapping(present, new_h)):
                    options.add((tuple(new_g), tuple(new_h)))
            if len(options) != 1:
                break                       # no link, or several, could be the exchange: leave the pair
            exchanged_g, exchanged_h = options.pop()
            out = [list(t) for t in tracks]
            out[g], out[h] = list(exchanged_g), list(exchanged_h)
            return out
    return None


def _first(present: np.ndarray, f: int) -> int:
    return int(np.argmax(present[:, f]))


def _overlapping(present: np.ndarray, members: list[int]) -> bool:
    return bool((present[:, members].sum(axis=1) > 1).any())


def _stretches(present: np.ndarray, g: list[int], h: list[int]) -> list[tuple[int, int]]:
    """(first, last) frames of each run where one fragment of g and one of h are seen together, in time order."""
    seen_g, seen_h = present[:, g].any(axis=1), present[:, h].any(axis=1)
    which_g, which_h = np.argmax(present[:, g], axis=1), np.argmax(present[:, h], axis=1)   # whose fragment
    both = np.asarray(seen_g & seen_h)        # an array (the stubs type any(axis=1) as maybe a scalar)
    runs, start = [], None
    for t in range(len(both) + 1):
        if start is not None and (t == len(both) or not both[t] or which_g[t] != which_g[start]
                                  or which_h[t] != which_h[start]):
            runs.append((start, t - 1))
            start = None
        if start is None and t < len(both) and both[t]:
            start = t
    return [run for run in runs if run[1] - run[0] + 1 >= MIN_FRAMES]


def _sides(g_mm: np.ndarray, h_mm: np.ndarray, references: list[np.ndarray], stretches: list) -> list[int]:
    """+1 or -1 per stretch: on which side of the plane through h and two references g lies (0: unknown). The
    plane that decides the most stretches is used for all of them, so that their signs compare."""
    best, best_known = [0] * len(stretches), 0
    for a, b in combinations(references, 2):
        height = _height(g_mm, h_mm, a, b)
        signs = []
        for first, last in stretches:
            x = height[first:last + 1]
            x = x[np.isfinite(x)]
            median = float(np.median(x)) if len(x) >= MIN_FRAMES else 0.0
            steady = len(x) > 0 and np.mean(np.sign(x) == np.sign(median)) >= SAME_SIDE_FRACTION
            signs.append(int(np.sign(median)) if abs(median) > HANDED_MM and steady else 0)
        if sum(1 for s in signs if s) > best_known:
            best, best_known = signs, sum(1 for s in signs if s)
    return best


def _height(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed distance (mm) of p from the plane through q, a and b per frame; NaN where the plane is ill-defined
    (q within `PLANE_MM` of the line through a and b)."""
    normal = np.cross(q - a, b - a)
    length = np.linalg.norm(b - a, axis=1)
    area = np.linalg.norm(normal, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        height = np.einsum("ij,ij->i", p - a, normal) / area
        return np.where(area > PLANE_MM * length, height, np.nan)


def _profile(distance: np.ndarray, column: dict, members: list[int]) -> np.ndarray:
    """Median distance of some fragments to each reference, NaN where they saw it too seldom."""
    d = distance[:, [column[f] for f in members]].reshape(-1, distance.shape[2])
    enough = np.isfinite(d).sum(axis=0) >= MIN_FRAMES
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # a reference never seen with these fragments
        return np.where(enough, np.nanmedian(d, axis=0), np.nan)


def _disagreement(a: np.ndarray, b: np.ndarray) -> float:
    both = np.isfinite(a) & np.isfinite(b)
    return float(np.max(np.abs(a[both] - b[both]))) if both.any() else np.nan
