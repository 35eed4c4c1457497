"""Stage 5 of calibration: the segments, each a list of marker tracks, from the markers' clustering.

    segments, info = segments_of(trial, markers, data.labels)   # the file's labels, for a refusal
    segments[0]                  # [[fragment, ...], ...]: the tracks of the first segment

A segment seen in too few frames cannot be placed: its fragments go to the pool. Fewer than two segments left
means no joint moved.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.joint_tree import Segment
from mocap.calibrate.noise import Trial
from mocap.calibrate.refusal import no_motion

MIN_COVERAGE = 0.1           # the fraction of the frames a segment must be seen in to be placed


@dataclass
class ClusteringInfo:
    segments: int
    sparse: int                # segments dropped, seen too seldom


def segments_of(trial: Trial, markers: ms.MarkerGroups, labels: list[str]) -> tuple[list[Segment], ClusteringInfo]:
    """The segments of ``markers``; refused as a still trial (``labels``: the file's) when fewer than two."""
    segments = [[markers.groups[g] for g in seg] for seg in markers.segments()]
    segments, dropped = drop_sparse(segments, trial.frag_mm)
    for members in dropped:
        for f in members:
            markers.pool[f] = "segment seen too seldom"
    if len(segments) < 2:
        raise no_motion(labels)
    return segments, ClusteringInfo(len(segments), len(dropped))


def drop_sparse(segments: list[Segment], frag: np.ndarray) -> tuple[list[Segment], list[list[int]]]:
    """Segments seen in fewer than a tenth of the frames cannot be placed; their fragments go to the pool."""
    keep: list[Segment] = []
    dropped: list[Segment] = []
    for seg in segments:
        track = ms.combine(frag, seg)
        coverage = np.isfinite(track[:, :, 0]).any(axis=1).mean()
        (keep if coverage >= MIN_COVERAGE else dropped).append(seg)
    return keep, [f for seg in dropped for f in seg]
