"""Double exponential smoothing prediction (DESP, reference 3.1.6; LaViola 2003) of one rigid body's pose.

The smoothing itself is the skeleton tracker's (`mocap.track.predict.PosturePredictor` with one segment: the
rotation as a quaternion, the position as a vector, both smoothed twice, ``q`` kept on the smoothed side of
``-q``). This adds what a rigid target needs on top: rotation matrices in and out, and *coasting*: a frame in which
the target was not found is fed its own prediction, so the trend carries the pose through a short occlusion
(at most ``max_coast_frames`` in a row, after which the prediction is no longer trusted and the track is dropped).

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> p = PosePredictor()
>>> for k in range(30):                  # turning 1 degree and moving 5 mm per frame
...     p.update(Rotation.from_euler("z", k, degrees=True).as_matrix(), np.array([5.0 * k, 0.0, 1000.0]))
>>> rotation, translation_mm = p.predict()
>>> round(float(Rotation.from_matrix(rotation).as_euler("xyz", degrees=True)[2]), 2), translation_mm.round(3)
(30.0, array([ 150.,    0., 1000.]))
>>> rotation, translation_mm = p.coast()      # a frame unseen: the prediction stands in for it
>>> p.coasting, round(float(translation_mm[0]), 3), round(float(p.predict()[1][0]), 3)
(1, 150.0, 155.0)
"""
from __future__ import annotations

import numpy as np

from mocap.track.predict import ALPHA, PosturePredictor

MAX_COAST_FRAMES = 2      # 33 ms at 60 Hz: longer, and a hand has had time to turn away from the trend


class PosePredictor:
    """DESP of a rigid body's rotation (3, 3) and translation (3,) mm, one frame at a time."""

    def __init__(self, alpha: float = ALPHA, max_coast_frames: int = MAX_COAST_FRAMES) -> None:
        self.max_coast_frames = max_coast_frames
        self._smoother = PosturePredictor(segments=1, alpha=alpha)
        self.coasting = 0            # frames in a row fed with the prediction instead of a measurement

    @property
    def ready(self) -> bool:
        """True once a pose was fed and the track was not dropped since."""
        return self._smoother.ready

    @property
    def can_coast(self) -> bool:
        return self.ready and self.coasting < self.max_coast_frames

    def reset(self) -> None:
        self._smoother.reset()
        self.coasting = 0

    def update(self, rotation: np.ndarray, translation_mm: np.ndarray) -> None:
        """Feed this frame's measured pose."""
        self._smoother.update(matrix_to_quat(np.asarray(rotation, float))[None], np.asarray(translation_mm, float))
        self.coasting = 0

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """The pose one frame ahead: rotation (3, 3), translation (3,) mm."""
        quats, translation_mm = self._smoother.predict()
        return quat_to_matrix(quats[0]), translation_mm

    def coast(self) -> tuple[np.ndarray, np.ndarray]:
        """A frame without a measurement: return the prediction and feed it back as the frame's estimate.

        Raises RuntimeError when there is nothing to coast on or the target has coasted ``max_coast_frames``
        already (see ``can_coast``); the track is then dropped (``ready`` turns False)."""
        if not self.can_coast:
            self.reset()
            raise RuntimeError("cannot coast: no pose yet, or coasted too long (see can_coast)")
        rotation, translation_mm = self.predict()
        coasting = self.coasting
        self.update(rotation, translation_mm)
        self.coasting = coasting + 1
        return rotation, translation_mm


# scipy's Rotation does the same with checks that cost more than the whole prediction; these run every frame.
def matrix_to_quat(rotation: np.ndarray) -> np.ndarray:
    """A rotation matrix as a unit quaternion (x, y, z, w), scipy's order (Shepperd's method: the largest of
    the four candidates is divided by, so it is exact near every angle).

    >>> matrix_to_quat(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])).round(4).tolist()   # 90 degrees about z
    [0.0, 0.0, 0.7071, 0.7071]
    """
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    choice = int(np.argmax([m[0, 0], m[1, 1], m[2, 2], trace]))
    q = np.empty(4)
    if choice == 3:
        q[3] = 1.0 + trace
        q[0], q[1], q[2] = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
    else:
        i, j, k = choice, (choice + 1) % 3, (choice + 2) % 3
        q[i] = 1.0 - trace + 2 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    return q / np.linalg.norm(q)


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """A quaternion (x, y, z, w) as a rotation matrix (normalised first).

    >>> quat_to_matrix(np.array([0.0, 0.0, 1.0, 1.0])).round(6).tolist()
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    x, y, z, w = quat / np.linalg.norm(quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
