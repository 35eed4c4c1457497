"""Stage 1 of calibration: is the trial long enough, and are enough markers seen, to calibrate at all?

    info = screen_trial(data)              # raises `Refused` with what to record instead
    info.visible_per_frame                 # markers seen in each frame, for the final warnings
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.calibrate.refusal import Refused
from mocap.io import PointData

MIN_SECONDS = 2.0
MIN_MARKERS_PER_FRAME = 4


@dataclass
class ScreeningInfo:
    frames: int
    visible_per_frame: np.ndarray
    warnings: list[str] = field(default_factory=list)


def screen_trial(data: PointData) -> ScreeningInfo:
    """The trial's length and markers in view checked; channels that are model outputs said to be left out."""
    points, rate = data.points_mm, data.rate_hz
    info = ScreeningInfo(data.frames, np.isfinite(points[:, :, 0]).sum(axis=1))
    if data.not_markers:
        info.warnings.append(f"{len(data.not_markers)} channels the file declares to be model outputs (angles, "
                             f"forces, moments, powers or modelled points, e.g. {data.not_markers[0]}) were not "
                             "taken for markers")
    visible = info.visible_per_frame
    if data.frames < MIN_SECONDS * rate:
        raise Refused(f"the trial is {data.frames / rate:.1f} s long; record at least {MIN_SECONDS:g} s of gym "
                      "motion (10-20 s is best), starting in the T-pose", warnings=info.warnings)
    if np.median(visible) < MIN_MARKERS_PER_FRAME:
        raise Refused(f"only {np.median(visible):.0f} markers are visible in a typical frame; a skeleton needs "
                      "at least two markers on every segment to calibrate", warnings=info.warnings)
    return info
