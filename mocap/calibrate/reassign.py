"""Marker fragments joined to the wrong marker of their segment across a gap, put right by the joints.

Across an occlusion, a fragment is linked to the track it continues by distances to the markers seen with it
(`marker_sets.bridge_gaps`). On a segment with two markers, one of them seen alone in the T-pose has nothing of
its own segment to be measured against, and it may be linked to its neighbour's track: the segment then turns
about the wrong point for those frames and pulls the joints beside it off by a centimetre (a forearm 3 % too
long). Once the joints are known they are points of the segment too: every marker keeps its own distance to each
joint of its segment and to each of its segment's other markers, whoever else is hidden. A fragment whose distances
disagree with its track's and agree with another track's that it never coexists with is moved there; the fragments
of that track it does coexist with (two markers swapped across one gap) move the other way.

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

import numpy as np

from mocap.calibrate.marker_sets import combine

WRONG_MM = 15.0      # a fragment this far from its track's distances to the references is not that marker ...
MATCH_MM = 6.0       # ... and it is another marker when it agrees with that one's this well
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
    return tracks, moves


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
