"""Step 1 of tracking: predict the next posture by double exponential smoothing (reference 4.3.1 and 3.1.6).

Every joint rotation (as a quaternion) and the root's position are smoothed twice (LaViola 2003); the
prediction one frame ahead is ``(2 + g) s1 - (1 + g) s2`` with ``g = alpha / (1 - alpha)``. A segment that was not
measured is fed its last estimate, so its predicted motion slows to a stop instead of spinning on.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> p = PosturePredictor(segments=1)
>>> for k in range(30):                        # turning 2 degrees per frame, moving 10 mm per frame
...     p.update(Rotation.from_euler("z", [2 * k], degrees=True).as_quat(), np.array([10.0 * k, 0, 0]))
>>> quats, position = p.predict()
>>> round(float(Rotation.from_quat(quats[0]).as_euler("xyz", degrees=True)[2]), 1), round(float(position[0]), 1)
(60.0, 300.0)
"""
from __future__ import annotations

import numpy as np

from mocap.track import kernels

ALPHA = 0.5        # the same smoothing as frame-to-frame correspondence: follows limb accelerations at 60 Hz


class PosturePredictor:
    compiled = True         # `mocap.track.kernels.smooth`; False: the array form (the reference)

    def __init__(self, segments: int, alpha: float = ALPHA) -> None:
        self.gain = alpha / (1 - alpha)
        self.alpha = alpha
        self.segments = segments
        self.reset()

    def reset(self) -> None:
        self._q1: np.ndarray | None = None      # (S, 4) smoothed once and twice
        self._q2: np.ndarray | None = None
        self._p1: np.ndarray | None = None      # (3,) the root position, likewise
        self._p2: np.ndarray | None = None

    @property
    def ready(self) -> bool:
        return self._q1 is not None

    def update(self, quats: np.ndarray, root_position_mm: np.ndarray, hold: np.ndarray | None = None) -> None:
        """Feed this frame's estimate: (S, 4) quaternions (x, y, z, w) and the root position. Segments in ``hold``
        (poorly seen this frame) lose their trend: they are predicted to stay, not to keep turning."""
        quats = np.asarray(quats, float).reshape(self.segments, 4).copy()
        if self._q1 is None or self._q2 is None or self._p1 is None or self._p2 is None:
            self._q1, self._q2 = quats.copy(), quats.copy()
            self._p1 = np.asarray(root_position_mm, float).copy()
            self._p2 = self._p1.copy()
            return
        if self.compiled:
            kernels.smooth(self._q1, self._q2, self._p1, self._p2, quats,
                           np.asarray(root_position_mm, dtype=float), self.alpha,
                           np.zeros(self.segments, dtype=np.bool_) if hold is None else hold)
            return
        # q and -q are the same rotation: keep the sign nearest the smoothed one, or the average flips.
        flip = np.einsum("si,si->s", quats, self._q1) < 0
        quats[flip] *= -1
        a = self.alpha
        self._q1 = a * quats + (1 - a) * self._q1
        self._q2 = a * self._q1 + (1 - a) * self._q2
        self._p1 = a * root_position_mm + (1 - a) * self._p1
        self._p2 = a * self._p1 + (1 - a) * self._p2
        if hold is not None and hold.any():
            self._q1[hold] = self._q2[hold] = quats[hold]

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Both smoothings of the quaternions (S, 4) and of the root position (3,), for a compiled prediction."""
        if self._q1 is None or self._q2 is None or self._p1 is None or self._p2 is None:
            raise RuntimeError("nothing to predict from: update() first (see ready)")
        return self._q1, self._q2, self._p1, self._p2

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """(S, 4) unit quaternions and the root position one frame ahead."""
        if self._q1 is None or self._q2 is None or self._p1 is None or self._p2 is None:
            raise RuntimeError("nothing to predict from: update() first (see ready)")
        g = self.gain
        q = (2 + g) * self._q1 - (1 + g) * self._q2
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return q, (2 + g) * self._p1 - (1 + g) * self._p2
