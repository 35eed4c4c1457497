"""Augmentation of objects (6.5.2.7): a contact between the body and a game object becomes a direction and an
intensity on the tactors nearest the contact.

The contact comes from the game's collision test: the point, the normal (the direction in which the object pushes
the body, i.e. from the object into the limb) and either the depth of the overlap or an intensity. The tactors
that face the object (their axis against the normal) and sit nearest the point are buzzed, the nearest hardest:

>>> from haptics.layout import default_layout
>>> layout = default_layout([{"type": "vibrotactor_board", "name": "sleeve", "tactors": 12}])
>>> commands = contact_commands(layout, (0.0, -0.20, 0.05), (0.0, 0.0, -1.0), depth_m=0.01, segment="forearm_r")
>>> [(c.tactor, round(c.intensity, 2)) for c in commands]      # pressed from above near the wrist
[(8, 0.5), (4, 0.14)]

Given the segment's ``pose`` (position in m, 3x3 rotation; the tracked body), the point and normal are read as
world coordinates and brought into the segment frame first.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from haptics.commands import TactorCommand, clamp01
from haptics.layout import TactorLayout

FULL_DEPTH_M = 0.02        # an overlap this deep buzzes at full strength
SPREAD_M = 0.2             # tactors farther than this from the contact stay still
MIN_FACING = 0.25          # cos of the widest angle between a tactor's axis and the push still felt there
MAX_TACTORS = 2            # the nearest one and one neighbour: a point, with a hint of where it spreads
DURATION_MS = 80.0         # one contact's pulse; a lasting contact is repeated by the game each frame


def contact_commands(layout: TactorLayout, contact_point_m: Sequence[float], contact_normal: Sequence[float],
                     depth_m: float | None = None, intensity: float | None = None, segment: str = "",
                     strength: float = 1.0, pose: tuple[Sequence[float], np.ndarray] | None = None,
                     duration_ms: float = DURATION_MS) -> list[TactorCommand]:
    """The pulses for one contact on ``segment``; ``depth_m`` (scaled by FULL_DEPTH_M) or ``intensity`` (0..1)
    gives the force, ``strength`` (0..1) the therapist's setting for this mode."""
    if depth_m is None and intensity is None:
        raise ValueError("contact_commands needs depth_m (m) or intensity (0..1) of the contact")
    force = clamp01(depth_m / FULL_DEPTH_M) if depth_m is not None else clamp01(float(intensity or 0.0))
    level = force * clamp01(strength)
    placements = layout.on_segment(segment)
    if level <= 0 or not placements:
        return []
    point, normal = np.asarray(contact_point_m, dtype=float), np.asarray(contact_normal, dtype=float)
    if point.size != 3 or normal.size != 3:
        raise ValueError(f"contact_commands: contact_point_m {contact_point_m!r} and contact_normal "
                         f"{contact_normal!r} must be three numbers each (x, y, z)")
    point, normal = point.reshape(3), normal.reshape(3)
    if pose is not None:
        origin, rotation = np.asarray(pose[0], dtype=float).reshape(3), np.asarray(pose[1], dtype=float).reshape(3, 3)
        point, normal = rotation.T @ (point - origin), rotation.T @ normal
    norm = float(np.linalg.norm(normal))
    normal = normal / norm if norm > 1e-9 else np.zeros(3)
    scored = []
    for p in placements:
        distance = float(np.linalg.norm(np.asarray(p.position) - point))
        facing = -float(np.dot(p.axis_vector(), normal)) if norm > 1e-9 else 1.0
        if distance <= SPREAD_M and facing >= MIN_FACING:
            scored.append((distance - 0.05 * facing, distance, p))
    scored.sort(key=lambda s: (s[0], s[2].tactor))
    if not scored:
        return []
    nearest = scored[0][1]
    out = []
    for _, distance, p in scored[:MAX_TACTORS]:
        weight = 1.0 if distance <= nearest + 1e-9 else max(0.0, 1.0 - (distance - nearest) / (SPREAD_M - nearest))
        value = level * weight
        if value > 1e-3 and math.isfinite(value):
            out.append(TactorCommand(p.device, p.tactor, value, duration_ms, "augmentation"))
    return out
