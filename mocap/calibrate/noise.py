"""Stage 3 of calibration: trajectories smoothed, the fragments worth using kept, and the noise floor measured
that says how rigid "rigid" is for this trial.

    trial, info = measure_noise(fragments, data, options)
    trial.rigid_mm           # SD of distance that still counts as one rigid segment
    trial.pool               # fragment -> why it is not used; later stages add to it

Geometry is measured on low-passed trajectories (the noise would bias every joint); the labelled output keeps
the tracker's own positions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.correspondence import Fragments
from mocap.calibrate.outcome import CalibrationOptions
from mocap.calibrate.refusal import Refused, no_motion
from mocap.calibrate.screening import MIN_MARKERS_PER_FRAME
from mocap.calibrate.smoothing import smooth_tracks
from mocap.io import PointData

RIGID_MIN_MM = 2.5           # the least SD of distance that still counts as one rigid segment
LONG_TRACK_S = 5.0           # a marker seen this long (or this fraction of the trial) has seen its joints move
LONG_TRACK_FRACTION = 0.4


@dataclass
class Trial:
    """The trial as the later stages measure it."""
    frag_mm: np.ndarray        # smoothed fragments (frames, fragments, 3)
    rate_hz: float
    usable: list[int]          # fragments long enough and moving
    pool: dict[int, str]       # fragment -> why it was not used
    noise_floor_mm: float
    rigid_mm: float
    long_frames: int           # a track seen this long has seen every joint next to it move
    reference_frame: int       # the T-pose
    from_labels: bool          # the file's labels are the markers' identities

    @property
    def frames(self) -> int:
        return self.frag_mm.shape[0]


@dataclass
class NoiseInfo:
    usable: int
    pooled: int
    noise_floor_mm: float
    rigid_mm: float


def measure_noise(fragments: Fragments, data: PointData, options: CalibrationOptions,
                  from_labels: bool = False) -> tuple[Trial, NoiseInfo]:
    """Smoothed fragments, those worth using, and the rigidity threshold from their noise floor; refused when
    too few markers can be followed (or all of them stood still)."""
    rate = data.rate_hz
    frag = smooth_tracks(fragments.positions_mm, rate)
    usable, pool = ms.screen_fragments(frag, rate)
    if len(usable) < MIN_MARKERS_PER_FRAME:
        if sum(1 for why in pool.values() if why.startswith("stationary")) >= MIN_MARKERS_PER_FRAME:
            raise no_motion(data.labels)
        raise Refused(f"only {len(usable)} markers could be followed for more than {ms.MIN_FRAGMENT_S:g} s; check "
                      "that the cameras see the suit and record again")
    stats = ms.pair_stats(frag[:, usable])
    floor = ms.noise_floor_mm(stats)
    rigid_mm = options.rigid_mm or max(RIGID_MIN_MM, 3.0 * floor)
    long_frames = int(min(LONG_TRACK_S * rate, LONG_TRACK_FRACTION * data.frames))
    trial = Trial(frag, rate, usable, pool, floor, rigid_mm, long_frames, reference_frame(frag, rate), from_labels)
    return trial, NoiseInfo(len(usable), len(pool), floor, rigid_mm)


def reference_frame(frag_mm: np.ndarray, rate_hz: float) -> int:
    """The T-pose frame: the one with the most markers in the trial's first second.

    >>> frag = np.full((3, 2, 3), np.nan); frag[1] = 0.0
    >>> reference_frame(frag, 60.0)
    1
    """
    first = max(1, int(rate_hz))
    return int(np.argmax(np.isfinite(frag_mm[:first, :, 0]).sum(axis=1)))
