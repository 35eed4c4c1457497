"""The simulated patient's gym motion, captured by a simulated passive tracker as unlabelled points (mm).

>>> capture = SimulatedCapture(seed=3, seconds=1.0)
>>> capture.begin(0)
>>> capture.frames, capture.recorded(0.5), capture.latest(10).shape[1]
(60, 30, 3)
"""
from __future__ import annotations

from typing import Any

import numpy as np

from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial

TAKE_S = 20.0              # "about 10-20 seconds" of gym motion (reference 4.1); the assistant says how long
# The simulated lab: a well set-up tracker loses a few markers now and then and sees a stray reflection.
LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.1)


class SimulatedCapture:
    """The simulated patient's gym motion, captured as unlabelled points (mm), one trial per ``seed`` offset."""

    def __init__(self, seed: int, seconds: float = TAKE_S, rate_hz: float = 60.0,
                 artefacts: Artefacts = LAB, still_joints: tuple[str, ...] = ()) -> None:
        self.seed, self.seconds, self.rate_hz, self.artefacts = seed, seconds, rate_hz, artefacts
        self.still_joints = still_joints      # a patient who keeps these joints still (``knee_l`` ...)
        self.points_mm = np.zeros((0, 0, 3))
        self._trial: Any = None

    def begin(self, trial: int) -> None:
        """Start take ``trial`` (0, 1, ...): the same person every time (the seed is their body), moving anew."""
        if trial == 0 or self._trial is None:
            self._trial = simulate_trial(seed=self.seed, seconds=self.seconds, rate_hz=self.rate_hz,
                                         artefacts=self.artefacts, still_joints=self.still_joints)
            self.points_mm = self._trial.points_mm
        else:
            self.points_mm = _another_take(self._trial, np.random.default_rng(self.seed * 100 + trial),
                                           self.artefacts, self.still_joints)

    @property
    def frames(self) -> int:
        return int(self.points_mm.shape[0])

    def recorded(self, elapsed_s: float) -> int:
        """Frames of the take so far: the simulated take plays at its rate."""
        return min(self.frames, int(elapsed_s * self.rate_hz))

    def take(self) -> np.ndarray:
        return self.points_mm.copy()

    def latest(self, frame: int) -> np.ndarray:
        return self.points_mm[min(frame, self.frames - 1)] if self.frames else np.zeros((0, 3))


def _another_take(trial: Any, rng: np.random.Generator, artefacts: Artefacts,
                  still_joints: tuple[str, ...] = ()) -> np.ndarray:
    """Another take of the same subject: fresh noise and occlusions over the same body and layout."""
    from mocap.simulate.markers import capture, marker_positions_mm
    from mocap.simulate.motion import gym_motion, pose
    from mocap.simulate.trial import hold_still, shuffle_channels
    motion = gym_motion(trial.body, rng, trial.motion.frames / trial.rate_hz, trial.rate_hz)
    hold_still(motion, still_joints)
    centres, rotations = pose(trial.body, motion)
    exact = marker_positions_mm(trial.layout, centres, rotations)
    captured = capture(exact, trial.rate_hz, artefacts, rng)
    points, _ = shuffle_channels(captured.positions_mm, captured.ghosts_mm, rng)
    return np.asarray(points)
