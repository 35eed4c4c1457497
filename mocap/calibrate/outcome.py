"""What a calibration is asked to do (`CalibrationOptions`) and what it gives back (`Calibration`).

    result = calibrate(read_points("gym.c3d"), CalibrationOptions(up=(0.0, 1.0, 0.0)))
    print(result.summary())          # the report: ok, error, segments, why it refused, what looks doubtful
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocap.calibrate.correspondence import Fragments
from mocap.skeleton import Skeleton

MAX_ERROR_MM2 = 250.0        # formula 4.2 above this: refuse (the thesis saw < 100 on real data)
MAX_MARKER_MM = 20.0         # a marker whose median distance from its fitted segment exceeds this is not on it
MAX_SEGMENT_ERROR_MM2 = 100.0  # one segment's own formula 4.2 error above this: a joint beside it is misplaced


@dataclass
class CalibrationOptions:
    rigid_mm: float | None = None          # SD of distance that still counts as one rigid segment; None: from noise
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    facing: tuple[float, float, float] = (1.0, 0.0, 0.0)
    max_error_mm2: float = MAX_ERROR_MM2
    progress: Callable[[str, float], None] | None = None
    use_labels: bool = False               # trust the file's labels as marker identities (a labelled trial)
    allow_unnamed: bool = False            # keep a skeleton that matches no template (bones numbered), for research
    max_marker_mm: float = MAX_MARKER_MM
    max_segment_error_mm2: float = MAX_SEGMENT_ERROR_MM2


@dataclass
class Calibration:
    """The outcome: a skeleton (when ``ok``), the numbers behind it, and what went wrong or looks doubtful."""
    source: str
    skeleton: Skeleton | None
    error_mm2: float
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    pool: Counter[str] = field(default_factory=Counter)
    joints: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    rigid_mm: float = 0.0
    # For labelled output and evaluation: the fragments and which skeleton marker each one became (-1: unused).
    fragments: Fragments | None = None
    fragment_marker: np.ndarray | None = None
    marker_names: list[str] = field(default_factory=list)
    joint_centres_mm: dict[str, np.ndarray] = field(default_factory=dict)
    rate_hz: float = 0.0
    lacked_motion: list[str] = field(default_factory=list)   # joints (`mocap.poi.JOINT_POIS`) found never to move
    stages: dict[str, Any] = field(default_factory=dict)     # each stage's info record (`pipeline.StageReport`)

    @property
    def ok(self) -> bool:
        return self.skeleton is not None and not self.problems

    def summary(self) -> dict[str, Any]:
        return {"trial": self.source, "ok": self.ok, "error_mm2": round_or_none(self.error_mm2),
                "segments": len(self.skeleton.segments) if self.skeleton else 0,
                "markers": len(self.marker_names), "unused_marker_sets": int(sum(self.pool.values())),
                "unused_reasons": dict(self.pool), "template": self.skeleton.template if self.skeleton else None,
                "lacked_motion": self.lacked_motion,
                "problems": self.problems, "warnings": self.warnings, "seconds": round(self.seconds, 2)}

    def labelled_points(self) -> tuple[list[str], np.ndarray]:
        """Every skeleton marker under its name and ``JOINT:<segment>`` per frame (frames, points, 3)."""
        assert self.fragments is not None and self.fragment_marker is not None
        frames = self.fragments.positions_mm.shape[0]
        markers = np.full((frames, len(self.marker_names), 3), np.nan)
        for f, m in enumerate(self.fragment_marker):
            if m >= 0:
                here = np.isfinite(self.fragments.positions_mm[:, f, 0])
                markers[here, m] = self.fragments.positions_mm[here, f]
        names = list(self.marker_names) + [f"JOINT:{s}" for s in self.joint_centres_mm]
        joints = [self.joint_centres_mm[s][:, None] for s in self.joint_centres_mm]
        return names, np.concatenate([markers] + joints, axis=1) if joints else markers


def round_or_none(x: float) -> float | None:
    """A number for the report, to the µm or mm²/1000; None for inf or NaN.

    >>> round_or_none(1.23456), round_or_none(float("inf"))
    (1.235, None)
    """
    return None if not np.isfinite(x) else round(float(x), 3)
