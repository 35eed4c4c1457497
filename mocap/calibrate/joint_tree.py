"""The calibrated tree: segments as lists of marker tracks, joints as edges between them, and lookups on both.

    >>> neighbours([(0, 1), (1, 2)], 1)
    [0, 2]
    >>> rooted([(0, 1), (1, 2)], 3, 1)
    ([1, 0, 2], [1, -1, 1])
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.joints import JointEstimate

Track = list[int]                   # the fragments one physical marker was seen as
Segment = list[Track]               # the marker tracks of one rigid body part
Edge = tuple[int, int]              # a joint between two segments, by their indices
Estimates = dict[Edge, JointEstimate]


@dataclass
class Mended:
    """Segments whose tracks were moved where their joints say (the mending stage), with the joints placed again
    without the moved fragments: what naming and assembly read."""
    segments: list[Segment]
    estimates: Estimates


def joint_at_frames(estimates: Estimates, a: int, b: int, frames: int) -> np.ndarray:
    """The joint between segments ``a`` and ``b`` per frame (frames, 3); NaN throughout when it was never placed.

    >>> joint_at_frames({}, 0, 1, 2).shape
    (2, 3)
    """
    est = estimates.get((a, b)) or estimates.get((b, a))
    return est.centres_mm if est is not None else np.full((frames, 3), np.nan)


def estimate_of(estimates: Estimates, a: int, b: int) -> JointEstimate:
    """The estimate of the joint ``a``-``b``, whichever way round it was stored."""
    return estimates.get((a, b)) or estimates[(b, a)]


def neighbours(edges: list[Edge], u: int) -> list[int]:
    """The segments joined to ``u``."""
    return [b if a == u else a for a, b in edges if u in (a, b)]


def rooted(edges: list[Edge], count: int, root: int) -> tuple[list[int], list[int]]:
    """The segments reachable from ``root`` in breadth-first order, and each one's parent (-1: root or unreached)."""
    parent = [-1] * count
    order = [root]
    seen = {root}
    for u in order:
        for w in neighbours(edges, u):
            if w not in seen:
                seen.add(w)
                parent[w] = u
                order.append(w)
    return order, parent


def segment_track(frag_mm: np.ndarray, members: Segment) -> np.ndarray:
    """One column per marker track of a segment (frames, tracks, 3)."""
    return ms.combine(frag_mm, members)
