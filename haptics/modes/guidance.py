"""Position and rotation guidance (6.5.2.7, Fig. 6.9 left): two tactors per degree of freedom pull a limb towards a
target posture.

A `GuidanceDof` is one degree of freedom the therapist switched on for a limb: a position along, or a rotation
about, one of the lab's axes (x forward, y left, z up). The error function compares the current and the target
value: inside the dead zone nothing buzzes; beyond it the intensity rises linearly to full at ``full_scale`` and
the tactor on the side the limb should move towards buzzes (of the DOF's two tactors, the one whose axis, turned
with the limb, points most along that way):

>>> import numpy as np
>>> from haptics.layout import default_layout
>>> layout = default_layout([{"type": "vibrotactor_board", "name": "sleeve", "tactors": 12}])
>>> lift = GuidanceDof("forearm_r", "position", "z", dead_zone=0.02, strength=1.0)
>>> now = {"forearm_r": (np.array([0.3, -0.4, 1.2]), np.eye(3))}
>>> target = {"forearm_r": (np.array([0.3, -0.4, 1.3]), None)}
>>> [(c.tactor, round(c.intensity, 2)) for c in guidance_commands(layout, [lift], now, target) if c.intensity]
[(4, 1.0), (8, 1.0)]
>>> target = {"forearm_r": (np.array([0.3, -0.4, 1.21]), None)}        # inside the dead zone: all still
>>> [c.intensity for c in guidance_commands(layout, [lift], now, target)]
[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

Every tactor on a guided segment gets a command each call (0 for those that should be still), so a tactor that
was pulling a moment ago stops as soon as the limb arrives: the newer command cuts the older one off.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from haptics.commands import TactorCommand, clamp01
from haptics.layout import TactorLayout, bone_axis

LAB_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
KINDS = ("rotation", "position")
FULL_SCALE = {"position": 0.10, "rotation": math.radians(30.0)}   # an error this large buzzes at full strength
DURATION_MS = 150.0        # each call's pulse; the game calls every frame, so a pulse outlives a few frames
MIN_ALIGNMENT = 0.5        # a tactor pointing more than 60 degrees off the wanted direction is not used


@dataclass(frozen=True)
class GuidanceDof:
    segment: str                 # the limb, a mocap segment name ("forearm_r")
    kind: str                    # "rotation" (about ``axis``, rad) | "position" (along ``axis``, m)
    axis: str                    # "x" | "y" | "z": the lab's axis
    target: float | None = None  # a fixed target (m, or rad from the T-pose) when the call gives none
    dead_zone: float = 0.0       # m or rad: errors this small are "there"
    strength: float = 1.0        # 0..1, the therapist's setting for this DOF
    full_scale: float | None = None   # m or rad where the intensity reaches 1 (FULL_SCALE by default)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"GuidanceDof.kind {self.kind!r} must be 'rotation' or 'position'")
        if self.axis not in LAB_AXES:
            raise ValueError(f"GuidanceDof.axis {self.axis!r} must be 'x', 'y' or 'z' (the lab's axes)")
        if not 0 <= self.dead_zone < self.scale():
            raise ValueError(f"GuidanceDof.dead_zone {self.dead_zone!r} must be >= 0 and below full_scale "
                             f"{self.scale():g}")

    def scale(self) -> float:
        return self.full_scale if self.full_scale is not None else FULL_SCALE[self.kind]


Pose = tuple[Sequence[float] | np.ndarray, np.ndarray]
Target = tuple[Sequence[float] | np.ndarray | None, np.ndarray | None]


def _position(value: Sequence[float] | np.ndarray | None) -> np.ndarray | None:
    """``value`` as a finite 3-vector, or None (a lost marker's NaN, a wrong shape)."""
    if value is None:
        return None
    array = np.asarray(value, dtype=float)
    return array if array.shape == (3,) and bool(np.all(np.isfinite(array))) else None


def _rotation(value: np.ndarray | None) -> np.ndarray | None:
    """``value`` as a finite, proper 3x3 rotation (det near 1), or None."""
    if value is None:
        return None
    array = np.asarray(value, dtype=float)
    if array.shape != (3, 3) or not bool(np.all(np.isfinite(array))) or abs(float(np.linalg.det(array)) - 1) > 0.1:
        return None
    return array


def dof_error(dof: GuidanceDof, current: Pose, target: Target | None) -> float | None:
    """Target minus current along or about the DOF's axis (m or rad); None when there is no target, or when the
    tracked pose or the target is unusable (NaN from a lost marker, not a rotation): nothing pulls then.

    >>> dof_error(GuidanceDof("forearm_r", "position", "z"), ([0, 0, float("nan")], np.eye(3)), ([0, 0, 1], None))
    """
    axis = LAB_AXES[dof.axis]
    position, rotation = _position(current[0]), _rotation(current[1])
    if position is None or rotation is None:
        return None
    if dof.kind == "position":
        if target is not None and target[0] is not None:
            goal = _position(target[0])
            return None if goal is None else float(np.dot(goal - position, axis))
        return None if dof.target is None else float(dof.target - np.dot(position, axis))
    if target is not None and target[1] is not None:
        goal_rotation = _rotation(target[1])
        if goal_rotation is None:
            return None
        delta = goal_rotation @ rotation.T
        return float(np.dot(Rotation.from_matrix(delta).as_rotvec(), axis))
    if dof.target is None:
        return None
    return float(dof.target - np.dot(Rotation.from_matrix(rotation).as_rotvec(), axis))


def pull_direction(dof: GuidanceDof, error: float, rotation: np.ndarray) -> np.ndarray:
    """The world direction the limb should move: along the axis, or the way a rotation about it moves the limb's
    far end (for a rotation about the bone itself: the way its top side turns)."""
    axis = LAB_AXES[dof.axis] * math.copysign(1.0, error)
    if dof.kind == "position":
        return axis
    bone = rotation @ np.asarray(bone_axis(dof.segment))
    moved = np.cross(axis, bone)
    if np.linalg.norm(moved) < 0.3:
        top = rotation @ np.array([0.0, 0.0, 1.0])
        top = top if abs(np.dot(top, bone)) < 0.9 else rotation @ np.array([1.0, 0.0, 0.0])
        moved = np.cross(axis, top)
    return moved / max(float(np.linalg.norm(moved)), 1e-9)


def guidance_commands(layout: TactorLayout, dofs: Sequence[GuidanceDof], current: Mapping[str, Pose],
                      targets: Mapping[str, Target] | None = None, strength: float = 1.0,
                      duration_ms: float = DURATION_MS) -> list[TactorCommand]:
    """The pulses that pull each guided segment (``current``: segment -> (position m, 3x3 rotation)) towards
    ``targets`` (segment -> (position or None, rotation or None)); ``strength`` is the mode's overall setting."""
    levels: dict[tuple[str, int], float] = {}
    for dof in dofs:
        if dof.segment not in current:
            continue
        placements = layout.on_segment(dof.segment)
        for p in placements:
            levels.setdefault((p.device, p.tactor), 0.0)
        error = dof_error(dof, current[dof.segment], (targets or {}).get(dof.segment))
        if error is None or abs(error) <= dof.dead_zone or not placements:
            continue
        rotation = np.asarray(current[dof.segment][1], dtype=float)
        want = pull_direction(dof, error, rotation)
        best, best_dot = None, MIN_ALIGNMENT
        for p in placements:
            dot = float(np.dot(rotation @ np.asarray(p.axis_vector()), want))
            if dot > best_dot + 1e-9:
                best, best_dot = p, dot
        if best is None:
            continue
        ramp = (abs(error) - dof.dead_zone) / (dof.scale() - dof.dead_zone)
        level = clamp01(ramp) * clamp01(dof.strength) * clamp01(strength)
        for p in placements:             # the segment's tactors pointing the same way (one per ring) share it
            if p.axis == best.axis:
                key = (p.device, p.tactor)
                levels[key] = max(levels[key], level)
    return [TactorCommand(device, tactor, level, duration_ms, "guidance")
            for (device, tactor), level in sorted(levels.items())]
