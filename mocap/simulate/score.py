"""Judging a tracker against the simulator's ground truth: labelling F1, identity swaps, joint-angle errors.

>>> import numpy as np
>>> truth = np.array([[0, 1, -1]]); labels = np.array([[0, 2]])     # marker 1 was given the ghost's channel
>>> s = LabelScore(); s.add(labels[0], truth[0], [0, 1])
>>> s.true_positive, s.false_positive, s.false_negative
(1, 1, 1)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LabelScore:
    """Marker-frame counts: a label is right when its point really is that marker."""
    true_positive: int = 0
    false_positive: int = 0        # a label on the wrong point (another marker or a ghost)
    false_negative: int = 0        # a visible marker left unlabelled (or labelled wrongly)
    swaps: int = 0                 # a marker labelled as another marker that was labelled right the frame before
    marker_frames: int = 0
    _previous: dict[int, int] = field(default_factory=dict)

    def add(self, labels: np.ndarray, identity: np.ndarray, marker_index: list[int]) -> None:
        """``labels[m]``: channel given to skeleton marker m (or -1); ``identity[c]``: what channel c truly holds;
        ``marker_index[m]``: the simulator's index of skeleton marker m."""
        visible = set(int(i) for i in identity if i >= 0)
        current: dict[int, int] = {}
        for m, true_marker in enumerate(marker_index):
            label = int(labels[m])
            seen = true_marker in visible
            self.marker_frames += seen
            if label < 0:
                self.false_negative += seen
                continue
            got = int(identity[label])
            current[m] = got
            if got == true_marker:
                self.true_positive += 1
            else:
                self.false_positive += 1
                self.false_negative += seen
                if got >= 0 and self._previous.get(m) == true_marker:
                    self.swaps += 1
        self._previous = current

    @property
    def precision(self) -> float:
        return self.true_positive / max(1, self.true_positive + self.false_positive)

    @property
    def recall(self) -> float:
        return self.true_positive / max(1, self.true_positive + self.false_negative)

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / max(1e-12, p + r)

    @property
    def swaps_per_10k(self) -> float:
        return 1e4 * self.swaps / max(1, self.marker_frames)


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of the rotation between (..., 3, 3) rotations, in degrees."""
    relative = np.einsum("...ji,...jk->...ik", a, b)
    cosine = (np.trace(relative, axis1=-2, axis2=-1) - 1) / 2
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
