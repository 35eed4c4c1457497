"""What the 6-DOF desktop devices share: turning push/twist velocities into a pose and bus samples.

Our axes everywhere: x right, y forward (away from the user), z up; heading about z, pitch about x,
roll about y, in degrees. ``pointer.velocity`` is the six axes normalised to -1..1; ``pointer.pose``
integrates them into (x, y, z, h, p, r), clamped to a working volume so it never runs away.

>>> pose = PoseIntegrator(speed_m_s=1.0, turn_dps=90.0)
>>> pose.step((0, 1, 0, 0, 0, 0), 0.5)
(0.0, 0.5, 0.0, 0.0, 0.0, 0.0)
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from input_plugins.sample import Sample

LIMIT_M = 2.0          # the integrated position stays within +-2 m of where it started
DEADZONE = 0.04        # a resting hand on the cap is not a command


class PoseIntegrator:
    def __init__(self, speed_m_s: float = 0.5, turn_dps: float = 90.0) -> None:
        self.speed_m_s, self.turn_dps = speed_m_s, turn_dps
        self.pose = np.zeros(6)

    def step(self, velocity: Sequence[float], dt_s: float) -> tuple[float, ...]:
        v = np.clip(np.asarray(velocity, dtype=float), -1, 1)
        v[np.abs(v) < DEADZONE] = 0.0
        self.pose[:3] = np.clip(self.pose[:3] + v[:3] * self.speed_m_s * dt_s, -LIMIT_M, LIMIT_M)
        self.pose[3:] = (self.pose[3:] + v[3:] * self.turn_dps * dt_s + 180.0) % 360.0 - 180.0
        return tuple(round(float(x), 6) for x in self.pose)


def pointer_samples(now_s: float, velocity: Sequence[float], pose: Sequence[float], buttons: int) -> list[Sample]:
    return [Sample(now_s, "pointer.velocity", tuple(float(v) for v in velocity)),
            Sample(now_s, "pointer.pose", tuple(pose), "m, deg"),
            Sample(now_s, "pointer.buttons", int(buttons))]
