"""Head rotation relative to the upper torso, in the three clinical axes, with angular velocities and the cervical
range of motion of each movement (reference 4.3.3.1, 7.3.3 "Three Wind Gods").

The joint rotation of the head is expressed in the body's frame (forward, left, up: see `mocap.poi.body_frame`)
and decomposed flexion first, then lateral flexion, then axial rotation (intrinsic y-x-z, the order of the ISB's
joint coordinate systems). Signs follow the game: flexion positive chin down, lateral positive towards the left
shoulder, rotation positive to the left.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> frame = np.eye(3)                                  # forward, left, up are the world's x, y, z
>>> turned = Rotation.from_euler("z", 30, degrees=True).as_matrix()
>>> np.round(head_angles_deg(np.eye(3), turned, frame), 1).tolist()
[0.0, 0.0, 30.0]
>>> np.round(head_angles_deg(np.eye(3), Rotation.from_euler("y", 20, degrees=True).as_matrix(), frame), 1).tolist()
[20.0, 0.0, 0.0]
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.parameters.smoothness import sparc

AXES = ("flexion", "lateral", "rotation")
NEUTRAL_DEG = 5.0          # a movement starts when the head leaves +-5 degrees of neutral on an axis ...
MIN_MOVEMENT_DEG = 10.0    # ... and counts if it went at least this far before coming back


def head_angles_deg(torso_world: np.ndarray, head_world: np.ndarray, body_axes: np.ndarray) -> np.ndarray:
    """(flexion, lateral, rotation) in degrees; ``body_axes`` has forward, left, up as its columns."""
    relative = body_axes.T @ torso_world.T @ head_world @ body_axes
    # relative = Ry(flexion) Rx(lateral) Rz(rotation), in closed form (scipy's as_euler costs 0.14 ms a frame)
    lateral = np.arcsin(np.clip(-relative[1, 2], -1.0, 1.0))
    flexion, rotation = np.arctan2(relative[0, 2], relative[2, 2]), np.arctan2(relative[1, 0], relative[1, 1])
    return np.degrees(np.array([flexion, -lateral, rotation])) + 0.0      # + 0.0: no negative zero


@dataclass
class HeadMovement:
    axis: str
    start_s: float
    end_s: float
    peak_deg: float            # signed: the farthest the head went on this axis
    peak_speed_dps: float
    sparc: float


class HeadMovements:
    """Angular velocities per axis, and each completed movement away from neutral and back."""

    def __init__(self, rate_hz: float = 60.0) -> None:
        self.rate_hz = rate_hz
        self._previous: tuple[float, np.ndarray] | None = None
        self._open: dict[str, list[tuple[float, float]]] = {}
        self.range_deg = {axis: [0.0, 0.0] for axis in AXES}     # the session's extremes per axis (min, max)

    def update(self, time_s: float, angles_deg: np.ndarray) -> tuple[np.ndarray, list[HeadMovement]]:
        """Velocities (deg/s) per axis and the movements that ended on this frame."""
        velocity = np.zeros(3)
        if self._previous is not None and time_s > self._previous[0]:
            velocity = (angles_deg - self._previous[1]) / (time_s - self._previous[0])
        self._previous = (time_s, angles_deg.copy())
        done = []
        for k, axis in enumerate(AXES):
            angle = float(angles_deg[k])
            low, high = self.range_deg[axis]
            self.range_deg[axis] = [min(low, angle), max(high, angle)]
            samples = self._open.get(axis)
            if samples is None:
                if abs(angle) > NEUTRAL_DEG:
                    self._open[axis] = [(time_s, angle)]
                continue
            samples.append((time_s, angle))
            if abs(angle) <= NEUTRAL_DEG or np.sign(angle) != np.sign(samples[0][1]):
                del self._open[axis]
                values = np.array([a for _, a in samples])
                peak = float(values[np.argmax(np.abs(values))])
                if abs(peak) >= MIN_MOVEMENT_DEG:
                    speed = np.abs(np.diff(values)) * self.rate_hz
                    done.append(HeadMovement(axis, samples[0][0], time_s, peak,
                                             float(speed.max()) if len(speed) else 0.0, sparc(speed, self.rate_hz)))
        return velocity, done
