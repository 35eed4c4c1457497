"""How fast each joint twists and swings, learned while it is seen: the prior for a joint no marker sees.

While a forearm is hidden, the hand's markers fix where the wrist is but not how the turn about the forearm's long
axis is shared between elbow and wrist (no marker sees the forearm's twist). A Kalman filter would say: each joint
stays near where it was last seen, give or take what it usually moves in that time. `JointMotion` measures that
"usually" per joint and per kind of motion, twist about the joint's axis and swing across it, from the frames
where both sides of the joint are tracked, and turns it into prior weights (mm of marker misfit per radian) for a
joint unseen for ``n`` frames. A person's wrist barely twists while the forearm pronates a lot, so the twist goes
to the forearm; the learned rates say so for this person, whatever their joints do.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> motion = JointMotion(axes=np.array([[0.0, 1, 0]]))
>>> for k in range(600):                       # 1 degree of twist per frame about y, 0.1 degree of swing about x
...     rel = Rotation.from_euler("yx", [k, 0.1 * k], degrees=True).as_matrix()[None]
...     motion.update(rel, np.array([True]))
>>> twist, swing = np.degrees(motion.rate_rad[0])
>>> round(float(twist), 1), round(float(swing), 2)
(1.0, 0.1)
>>> w_twist, w_swing = motion.weights_mm_per_rad(0, frames_unseen=10)
>>> bool(w_swing > 5 * w_twist)
True
"""
from __future__ import annotations

from collections import deque

import numpy as np

from mocap.track import kernels
from mocap.track.fit import log_all

LEARNING = 0.02             # exponential forgetting per frame: the rates follow the last few seconds of motion
LAG_FRAMES = 15             # the change is measured over this many frames: a frame-to-frame change is mostly noise
START_RATE_DEG = 2.0        # per frame, before anything was seen: no joint is held rigidly on no evidence
FLOOR_DEG = 0.5             # the prior never claims to know a joint better than this
MARKER_SD_MM = 1.5         # the marker misfit a radian of prior deviation is weighed against


class JointMotion:
    """Per joint (one row per segment, the root's ignored), the RMS change per frame of twist and of swing,
    measured over ``lag_frames``."""

    compiled = True         # `mocap.track.kernels.joint_motion_step`; False: the array form (the reference)

    def __init__(self, axes: np.ndarray, learning: float = LEARNING, lag_frames: int = LAG_FRAMES) -> None:
        norms = np.linalg.norm(axes, axis=1, keepdims=True)
        self.axes = np.where(norms > 1e-9, axes / np.where(norms > 1e-9, norms, 1.0), [[0.0, 0.0, 1.0]])
        self.learning = learning
        self._mean_square = np.full((len(axes), 2), np.radians(START_RATE_DEG) ** 2)
        self.lag = lag_frames
        self._history: deque[tuple[np.ndarray, np.ndarray]] = deque()   # (relative, tracked) of the last lag frames

    @property
    def rate_rad(self) -> np.ndarray:
        """(S, 2) RMS change per frame, radians: twist about the joint's axis, swing across it."""
        return np.sqrt(self._mean_square)

    def update(self, relative: np.ndarray, tracked: np.ndarray) -> None:
        """Feed this frame's (S, 3, 3) joint rotations; ``tracked`` marks joints measured on both sides now."""
        self._history.append((relative.copy(), tracked.copy()))
        if len(self._history) <= self.lag:
            return
        before, was_tracked = self._history.popleft()
        if self.compiled:
            kernels.joint_motion_step(before, was_tracked, relative, tracked, self.axes, self._mean_square,
                                      self.learning, self.lag)
            return
        both = tracked & was_tracked
        if not both.any():
            return
        change = log_all(np.einsum("sji,sjk->sik", before[both], relative[both]))
        twist = np.einsum("si,si->s", change, self.axes[both])
        swing = np.linalg.norm(change - twist[:, None] * self.axes[both], axis=1)
        square = np.stack([twist ** 2, swing ** 2], axis=1) / self.lag ** 2
        self._mean_square[both] += self.learning * (square - self._mean_square[both])

    def weights_mm_per_rad(self, joint: int, frames_unseen: int) -> tuple[float, float]:
        """Prior weights (twist, swing) for a joint last seen ``frames_unseen`` frames ago: a smooth motion drifts
        in proportion to the time, so the expected deviation is the rate times the frames."""
        deviation = np.maximum(self.rate_rad[joint] * max(frames_unseen, 1), np.radians(FLOOR_DEG))
        return float(MARKER_SD_MM / deviation[0]), float(MARKER_SD_MM / deviation[1])
