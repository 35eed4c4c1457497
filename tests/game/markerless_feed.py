"""A fake markerless root for the game's tests: the bus values ``markerless_root`` publishes (the contract's
``markerless.cells``, ``.fused``, ``.coverage``, ``.people``, ``.measures``), made up from a standing patient seen
by three sensors side by side as in reference 5.4.4.1 / Fig. 5.6: each arm is seen by one sensor only, one leg by one
node only, the middle one sees the trunk and the head.

    values = three_cells()                     # {signal: value}
    publish(bus, values)                       # onto a SignalBus
    publish(bus, three_cells(measures={"head.rotation": "no ear, eye or nose seen"}))

Lab axes (x forward, y left, z up, metres); the patient at the origin facing +x.
"""
from __future__ import annotations

import math
from typing import Any

from mocap.markerless.joints import LIMBS

#: a standing patient, arms slightly away from the body, in lab axes
STANDING = {
    "pelvis": (0.0, 0.0, 1.0), "spine_mid": (0.0, 0.0, 1.25), "neck": (0.0, 0.0, 1.5), "head": (0.0, 0.0, 1.66),
    "nose": (0.1, 0.0, 1.65), "eye_l": (0.08, 0.03, 1.69), "eye_r": (0.08, -0.03, 1.69),
    "ear_l": (0.0, 0.075, 1.66), "ear_r": (0.0, -0.075, 1.66),
    "shoulder_l": (0.0, 0.2, 1.45), "elbow_l": (0.0, 0.27, 1.17), "wrist_l": (0.02, 0.31, 0.93),
    "hand_l": (0.03, 0.32, 0.85),
    "shoulder_r": (0.0, -0.2, 1.45), "elbow_r": (0.0, -0.27, 1.17), "wrist_r": (0.02, -0.31, 0.93),
    "hand_r": (0.03, -0.32, 0.85),
    "hip_l": (0.0, 0.1, 0.95), "knee_l": (0.03, 0.11, 0.52), "ankle_l": (0.0, 0.11, 0.09),
    "heel_l": (-0.05, 0.11, 0.04), "foot_l": (0.13, 0.11, 0.03),
    "hip_r": (0.0, -0.1, 0.95), "knee_r": (0.03, -0.11, 0.52), "ankle_r": (0.0, -0.11, 0.09),
    "heel_r": (-0.05, -0.11, 0.04), "foot_r": (0.13, -0.11, 0.03),
}
#: per cell, per limb: the confidence it sees that limb with (missing: not seen at all)
SEES = {
    "kinect_left": {"torso": 1.0, "head": 1.0, "arm_l": 1.0, "leg_l": 1.0, "leg_r": 0.5},
    "kinect_middle": {"torso": 1.0, "head": 1.0, "leg_l": 1.0, "arm_l": 0.3, "arm_r": 0.3},
    "kinect_right": {"torso": 1.0, "arm_r": 1.0, "leg_r": 0.3},
}


def pose(time_s: float = 0.0, heading_deg: float = 0.0, at_m: tuple[float, float] = (0.0, 0.0),
         raise_left: float = 0.0) -> dict[str, tuple[float, float, float]]:
    """The standing patient turned by ``heading_deg`` about z and moved to ``at_m``, the left arm raised by
    ``raise_left`` (0..1: forward to shoulder height) and swaying a little with ``time_s``."""
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    out = {}
    for name, (x, y, z) in STANDING.items():
        if raise_left and name in ("elbow_l", "wrist_l", "hand_l"):
            reach = {"elbow_l": 0.28, "wrist_l": 0.53, "hand_l": 0.62}[name] * raise_left
            x, z = x + reach, z + (1.45 - z) * raise_left
        y += 0.01 * math.sin(time_s)
        out[name] = (at_m[0] + c * x - s * y, at_m[1] + s * x + c * y, z)
    return out


def three_cells(time_s: float = 0.0, measures: dict[str, Any] | None = None, heading_deg: float = 0.0,
                sees: dict[str, dict[str, float]] | None = None, ages_s: dict[str, float] | None = None,
                people: int = 1, raise_left: float = 0.0) -> dict[str, Any]:
    """The markerless root's bus values for the patient seen by the cells of ``sees`` (default :data:`SEES`)."""
    sees = SEES if sees is None else sees
    truth = pose(time_s, heading_deg, raise_left=raise_left)
    cells: dict[str, Any] = {}
    coverage: dict[str, list[str]] = {limb: [] for limb in LIMBS}
    for i, (cell, limbs) in enumerate(sees.items()):
        joints = {}
        for limb, confidence in limbs.items():
            for joint in LIMBS[limb]:
                x, y, z = truth[joint]
                offset = 0.02 * (i - 1)            # each cell a little off the truth, as a real one is
                joints[joint] = [x + offset, y - offset, z + 0.5 * offset, confidence]
            if confidence >= 0.5:
                coverage[limb].append(cell)
        cells[cell] = {"joints": joints, "age_s": (ages_s or {}).get(cell, 0.03)}
    fused = {"joints": {name: [*xyz, 1.0] for name, xyz in truth.items()}, "person": 7}
    return {"markerless.cells": cells, "markerless.fused": fused, "markerless.coverage": coverage,
            "markerless.people": people,
            "markerless.measures": {"gait.speed_kmh": None, "reach": None, "head.flexion": None,
                                    "head.lateral": None, "head.rotation": None, "trunk": None,
                                    **(measures or {})}}


def publish(bus, values: dict[str, Any]) -> None:
    for name, value in values.items():
        bus.publish(name, value)
