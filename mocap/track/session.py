"""One patient's live tracking: the tracker, the movement parameters and the bookkeeping, frame by frame.

The same object serves `python -m mocap track` (a file played through it) and the game's tracker node (a live
stream), so both take exactly the same code path. Frames that are not an (n, 3) array of numbers are dropped and
counted, never raised.

>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> trial = simulate_trial(seed=2, motion="reach", seconds=4.0)
>>> session = TrackingSession(truth_skeleton(trial.body, trial.layout), rate_hz=60.0)
>>> for k, points in enumerate(trial.points_mm):
...     frame, values = session.feed(k / 60.0, points)
>>> session.feed(5.0, "garbage")[0] is None, session.dropped
(True, 1)
>>> session.summary()["frames"], session.summary()["labelled_fraction"] > 0.9
(240, True)
"""
from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mocap.parameters.movement import MovementParameters
from mocap.poi import ensure_standard_pois
from mocap.skeleton import Skeleton
from mocap.track.model import TrackingModel
from mocap.track.rotations import quaternions_from_matrices
from mocap.track.tracker import TrackedFrame, Tracker

MISMATCH_FRACTION = 0.3     # below this share of markers labelled over a whole file, the skeleton is suspect


class TrackingSession:
    def __init__(self, skeleton: Skeleton, rate_hz: float = 60.0, source: str = "skeleton",
                 walking_direction: ArrayLike | None = None, floor_mm: float = 0.0,
                 history_frames: int | None = None) -> None:
        """``history_frames`` bounds the per-frame timings and residuals kept for :meth:`summary` (and the
        movement logs to as many movements): a live tracker runs for hours, a file is tracked whole (None)."""
        ensure_standard_pois(skeleton)
        self.skeleton = skeleton
        self.model = TrackingModel.from_skeleton(skeleton, source)
        self.tracker = Tracker(self.model)
        self.parameters = MovementParameters(self.model, skeleton, walking_direction, floor_mm, rate_hz,
                                             log_length=history_frames)
        self.rate_hz = rate_hz
        self.frames = 0
        self.dropped = 0            # frames that were not points at all
        self.empty = 0              # frames with no finite point (NaN-filled, the body out of view)
        self.milliseconds: deque[float] = deque(maxlen=history_frames)
        self._labelled = 0.0
        self._residuals: deque[float] = deque(maxlen=history_frames)

    def feed(self, time_s: float, points: Any) -> tuple[TrackedFrame | None, dict[str, Any]]:
        """Track one frame of unlabelled points (mm); returns the posture and this frame's signal values."""
        try:
            cloud = np.asarray(points, dtype=float).reshape(-1, 3)
        except (TypeError, ValueError):
            self.dropped += 1
            return None, {}
        if not np.isfinite(cloud).all(axis=1).any():
            self.empty += 1
        started = time.perf_counter()
        frame = self.tracker.step(cloud)
        values = self.parameters.update(time_s, frame)
        self.milliseconds.append((time.perf_counter() - started) * 1000)
        self.frames += 1
        self._labelled += frame.labelled_fraction
        if np.isfinite(frame.residual_mm):
            self._residuals.append(frame.residual_mm)
        return frame, values

    def pose_message(self, frame: TrackedFrame) -> dict[str, Any]:
        """The posture for the avatar: root position (m, lab axes) and every segment's joint rotation as a
        quaternion (x, y, z, w) in lab axes; plain lists, so it crosses a pipe or the TCP wire."""
        quats = quaternions_from_matrices(frame.relative)
        return {"root_m": [round(float(v) / 1000, 5) for v in frame.origin_mm[self.model.root]],
                "joints": {name: [round(float(v), 6) for v in q]
                           for name, q in zip(self.model.segment_names, quats, strict=False)}}

    def summary(self) -> dict[str, Any]:
        ms = np.array(self.milliseconds) if self.milliseconds else np.zeros(1)
        labelled = self._labelled / max(1, self.frames)
        out: dict[str, Any] = {
            "frames": self.frames, "ms_per_frame": {"median": round(float(np.median(ms)), 3),
                                                    "p99": round(float(np.percentile(ms, 99)), 3)},
            "labelled_fraction": round(labelled, 4), "reinitialisations": self.tracker.reinitialisations,
            "residual_mm": {"median": round(float(np.median(self._residuals)), 2) if self._residuals else None},
            "dropped_frames": self.dropped, "empty_frames": self.empty}
        if self.frames and labelled < MISMATCH_FRACTION:
            out["warning"] = (f"only {labelled:.0%} of the skeleton's markers were found: is this the patient's "
                              "skeleton and the suit it was calibrated with? Recalibrate if the suit changed")
        return out
