"""Stage 2 of calibration: frames linked into fragments, each one marker's trajectory between two gaps.

    fragments, info = link_frames(data, options)
    fragments.positions_mm.shape         # (frames, fragments, 3), NaN outside each fragment

A fragment is cut where it took over a neighbouring marker (`correspondence.split_handovers`). A labelled trial
used with ``options.use_labels`` keeps its channels as they are: each is one marker already.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.calibrate.correspondence import Fragments, split_handovers, track_fragments
from mocap.calibrate.outcome import CalibrationOptions
from mocap.io import PointData


@dataclass
class LinkingInfo:
    fragments: int
    from_labels: bool          # the file's channels taken as markers, not linked again


def link_frames(data: PointData, options: CalibrationOptions) -> tuple[Fragments, LinkingInfo]:
    """The trial's points linked into fragments (or its labelled channels taken as they are)."""
    points, rate = data.points_mm, data.rate_hz
    from_labels = bool(options.use_labels and data.labels)
    if from_labels:
        # A labelled trial: each channel is one marker already; linking frames would only lose that.
        present = np.isfinite(points[:, :, 0])
        fragments = Fragments(points.copy(), np.where(present, np.arange(points.shape[1])[None, :], -1))
    else:
        fragments = split_handovers(track_fragments(points, rate), rate)
    return fragments, LinkingInfo(fragments.count, from_labels)
