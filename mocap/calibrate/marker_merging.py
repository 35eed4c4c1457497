"""Stage 4 of calibration: fragments merged into physical markers, and markers grouped by rigidity.

    markers, info = merge_marker_sets(trial)
    markers.groups               # fragments per physical marker
    markers.segment_of_group     # segment number per marker

Fragments are linked across short gaps (`marker_links.bridge_gaps`), merged where every rigid mate agrees
(`marker_links.merge_fragments`) and split where one does not (`marker_links.split_inconsistent`); then the
markers are clustered into segments by the evidence each track saw (`marker_sets.cluster_with_evidence`) and
improved (`marker_sets.improve`). A labelled trial's channels are its markers already.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.calibrate import marker_links
from mocap.calibrate import marker_sets as ms
from mocap.calibrate.noise import Trial

STRICT_NOISE_FACTOR = 2.5    # a brief track joins a segment only this rigidly (times the noise floor)


@dataclass
class MergingInfo:
    markers: int               # physical markers found, before clustering dropped the ambiguous
    ambiguous: int             # markers rigid with two segments: their joint never moved while they were seen
    improvement_steps: int


def merge_marker_sets(trial: Trial) -> tuple[ms.MarkerGroups, MergingInfo]:
    """Physical markers and the segment of each; ambiguous markers' fragments go to ``trial.pool``."""
    frag, rate, rigid_mm, usable, pool = trial.frag_mm, trial.rate_hz, trial.rigid_mm, trial.usable, trial.pool
    if trial.from_labels:
        groups = [[f] for f in usable]
    else:
        groups = marker_links.bridge_gaps(frag, [[f] for f in usable], rate)
        groups = marker_links.merge_fragments(frag, usable, rigid_mm, groups=groups)
        groups = marker_links.split_inconsistent(frag, groups, rigid_mm)
    tracks = ms.combine(frag, groups)
    seen = np.isfinite(tracks[:, :, 0]).sum(axis=0)
    labels = ms.cluster_with_evidence(ms.pair_stats(tracks), seen, rigid_mm, min_overlap=int(rate),
                                      long_frames=trial.long_frames,
                                      strict_mm=min(rigid_mm, STRICT_NOISE_FACTOR * trial.noise_floor_mm))
    ambiguous = np.flatnonzero(labels < 0)
    for g in ambiguous:
        for f in groups[g]:
            pool[f] = "moved with two segments while the joint between them was still"
    count = len(groups)
    groups = [members for g, members in enumerate(groups) if labels[g] >= 0]
    marker_groups = ms.improve(frag, ms.MarkerGroups(groups, labels[labels >= 0], pool), rigid_mm)
    return marker_groups, MergingInfo(count, len(ambiguous), marker_groups.improvement_steps)
