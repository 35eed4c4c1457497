"""Where a sensor stands in the lab: a rig entry's pose (``position_m``, ``yaw_deg``, ``pitch_deg``) as a transform.

The cells place their poses with it, the webcam worker its camera, `place` writes a fitted pose back in these terms.

>>> import numpy as np
>>> np.round(lab_from_sensor([0.0, 0.0, 1.0], 0.0, -90.0) @ [1.0, 0.0, 0.0, 1.0], 6).tolist()   # looking down
[0.0, 0.0, 0.0, 1.0]
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def lab_from_sensor(position_m: Any, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """4×4 transform taking a sensor's points (x forward along its view, y left, z up) into the lab.

    >>> lab_from_sensor([1.0, 0.0, 1.3], 90.0, 0.0) @ [1.0, 0.0, 0.0, 1.0]     # 1 m ahead of a sensor facing +y
    array([1. , 1. , 1.3, 1. ])
    """
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    # Pitch about the sensor's y (left) axis; negative tilts the view down.
    ry = np.array([[math.cos(pitch), 0.0, -math.sin(pitch)], [0.0, 1.0, 0.0], [math.sin(pitch), 0.0, math.cos(pitch)]])
    out = np.eye(4)
    out[:3, :3] = rz @ ry
    out[:3, 3] = np.asarray(position_m, dtype=float).reshape(3)
    return out.round(12) + 0.0
