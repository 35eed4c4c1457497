"""What the tracker works on and hands out: the working `Estimate` of one frame's posture (fitted rotations,
origins, which point is which marker) and the finished `TrackedFrame`.

>>> import numpy as np
>>> from mocap.skeleton import Marker, Segment, Skeleton
>>> from mocap.track.model import TrackingModel
>>> model = TrackingModel.from_skeleton(Skeleton([Segment("torso", None, None, [
...     Marker("t1", np.zeros(3)), Marker("t2", np.array([100.0, 0, 0])), Marker("t3", np.array([0, 100.0, 0]))])]))
>>> estimate = Estimate(model, np.tile(np.eye(3), (1, 1, 1)), np.zeros((1, 3)), points=4)
>>> estimate.assign(np.array([0, 2]), [3, 1])
>>> estimate.labels.tolist(), estimate.claimed.tolist(), round(estimate.labelled_fraction(), 2)
([3, -1, 1], [False, True, False, True], 0.67)
>>> angle_deg(np.eye(3), np.diag([1.0, -1.0, -1.0]))
180.0
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.track.model import TrackingModel

PREDICTED, MEASURED, INVERSE_KINEMATICS = 0, 1, 2


@dataclass
class TrackedFrame:
    """One frame's posture: rotations and joint centres, which point is which marker, and the virtual markers."""
    world: np.ndarray            # (S, 3, 3) segment rotations relative to the reference pose
    origin_mm: np.ndarray        # (S, 3) each segment's proximal joint (the root: its marker-centroid origin)
    relative: np.ndarray         # (S, 3, 3) joint rotations (the root's entry: its world rotation)
    status: np.ndarray           # (S,) PREDICTED, MEASURED or INVERSE_KINEMATICS
    labels: np.ndarray           # (M,) index of the point (in the frame's input order) of each marker, or -1
    markers_mm: np.ndarray       # (M, 3) seen position of each labelled marker, the model position otherwise
    observed: np.ndarray         # (M,) bool: the marker was labelled in this frame
    residual_mm: float           # RMS distance of labelled markers from their model positions
    reinitialised: bool          # the whole cloud was searched this frame
    tracking: bool               # False while the body is lost (the posture is a guess)

    @property
    def labelled_fraction(self) -> float:
        return float(self.observed.mean()) if len(self.observed) else 0.0


class Estimate:
    """The working state of one posture estimate: fitted rotations, origins, assignments."""

    def __init__(self, model: TrackingModel, world: np.ndarray, origin: np.ndarray, points: int) -> None:
        self.world = world.copy()
        self.origin = origin.copy()
        self.status = np.zeros(model.segments, dtype=np.int8)
        self.labels = np.full(model.markers, -1)
        self.claimed = np.zeros(points, dtype=bool)

    def assign(self, markers: np.ndarray, points: list[int]) -> None:
        self.labels[markers] = points
        self.claimed[points] = True

    def release(self, markers: np.ndarray) -> None:
        mine = self.labels[markers]
        self.claimed[mine[mine >= 0]] = False
        self.labels[markers] = -1

    def labelled_fraction(self) -> float:
        return float((self.labels >= 0).mean())


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle between two rotation matrices, in degrees."""
    cosine = (float((a * b).sum()) - 1) / 2          # trace(a.T @ b)
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
