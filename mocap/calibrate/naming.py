"""Step 6 of calibration: bone names, by matching the calibrated tree against a template (reference 4.1).

Templates give every bone its parent and the direction it points in the T-pose, in the subject's body frame
(x forward, y left, z up). The calibrated tree is matched to each template of the same size by recursive
assignment of children (`scipy.optimize.linear_sum_assignment`), trying eight headings for "forward"; feet make the
heading unique, and without them the ``facing`` hint (where the patient faces the screen) settles left and right.

>>> [t for t in TEMPLATES]
['full_body', 'upper_body', 'one_arm']
>>> TEMPLATES["upper_body"]["upper_torso"]
(None, (0.0, 0.0, 1.0))
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import linear_sum_assignment

_UP, _DOWN, _LEFT, _RIGHT, _FORWARD = (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), \
    (1.0, 0.0, -0.13)
_ARM_L = {"upper_arm_l": ("upper_torso", _LEFT), "forearm_l": ("upper_arm_l", _LEFT), "hand_l": ("forearm_l", _LEFT)}
_ARM_R = {"upper_arm_r": ("upper_torso", _RIGHT), "forearm_r": ("upper_arm_r", _RIGHT),
          "hand_r": ("forearm_r", _RIGHT)}
# name -> (parent, T-pose direction from the proximal joint to the distal end, body frame)
TEMPLATES: dict[str, dict[str, tuple[str | None, tuple[float, float, float]]]] = {
    "full_body": {
        "upper_torso": (None, _UP), "head": ("upper_torso", _UP), "lower_torso": ("upper_torso", _DOWN),
        **_ARM_L, **_ARM_R,
        "thigh_l": ("lower_torso", _DOWN), "shank_l": ("thigh_l", _DOWN), "foot_l": ("shank_l", _FORWARD),
        "thigh_r": ("lower_torso", _DOWN), "shank_r": ("thigh_r", _DOWN), "foot_r": ("shank_r", _FORWARD),
    },
    "upper_body": {"upper_torso": (None, _UP), "head": ("upper_torso", _UP), **_ARM_L, **_ARM_R},
    "one_arm": {"upper_torso": (None, _UP), **_ARM_L},
}
# The upper body may be captured with the pelvis too (a seated patient): the same names plus one bone.
MATCHABLE = dict(TEMPLATES, upper_body_pelvis={**TEMPLATES["upper_body"], "lower_torso": ("upper_torso", _DOWN)})


SIDE_COST = 0.5      # a left bone whose joint lies on the body's right costs up to this much ...
SIDE_MM = 40.0       # ... in full once it is this far over the midline


@dataclass
class Naming:
    template: str | None
    names: list[str]               # per calibrated segment
    root: int
    cost: float
    sides_from: str


def _children(template: dict) -> dict[str | None, list[str]]:
    out: dict[str | None, list[str]] = {}
    for name, (parent, _) in template.items():
        out.setdefault(parent, []).append(name)
    return out


def name_segments(edges: list[tuple[int, int]], count: int, joint_at, distal_point, up: np.ndarray,
                  facing: np.ndarray) -> Naming:
    """Name ``count`` segments connected by ``edges``.

    ``joint_at(a, b)`` gives the T-pose position of the joint between two segments, ``distal_point(u)`` the
    centroid of an end segment's markers.
    """
    neighbours: dict[int, list[int]] = {u: [] for u in range(count)}
    for a, b in edges:
        neighbours[a].append(b)
        neighbours[b].append(a)
    up = up / np.linalg.norm(up)
    facing = facing - up * (facing @ up)
    facing = facing / np.linalg.norm(facing) if np.linalg.norm(facing) > 1e-9 else _any_perpendicular(up)
    best = Naming(None, [f"segment_{u + 1}" for u in range(count)], _centre(neighbours), np.inf, "none")
    # Left and right legs point the same way in the T-pose: only which side of the body their joints are on
    # tells them apart, measured from the body's middle (the mean of all joints).
    middle = np.mean([joint_at(a, b) for a, b in edges], axis=0) if edges else np.zeros(3)
    for template_name, template in MATCHABLE.items():
        if len(template) != count:
            continue
        children = _children(template)
        root_name = children[None][0]
        for heading in range(8):
            angle = heading * np.pi / 4
            forward = np.cos(angle) * facing + np.sin(angle) * np.cross(up, facing)
            left = np.cross(up, forward)
            frame = np.stack([forward, left, up])

            @lru_cache(maxsize=None)
            def match(u: int, parent: int, v: str) -> tuple[float, tuple]:
                kids_u = [w for w in neighbours[u] if w != parent]
                kids_v = children.get(v, [])
                if len(kids_u) != len(kids_v):
                    return np.inf, ()
                cost = 0.0
                if parent >= 0:
                    start = joint_at(parent, u)
                    end = (np.mean([joint_at(u, w) for w in kids_u], axis=0) if kids_u else distal_point(u))
                    direction = frame @ (end - start)
                    norm = np.linalg.norm(direction)
                    if norm > 1e-9:
                        cost += 1.0 - float(direction @ np.array(template[v][1]) / norm /
                                            np.linalg.norm(template[v][1]))
                    side = 1.0 if v.endswith("_l") else -1.0 if v.endswith("_r") else 0.0
                    if side:
                        lateral = float(left @ (start - middle))
                        cost += SIDE_COST * float(np.clip(-side * lateral / SIDE_MM, 0.0, 1.0))
                if not kids_u:
                    return cost, ((u, v),)
                table = np.array([[match(w, u, x)[0] for x in kids_v] for w in kids_u])
                if not np.isfinite(table).all():
                    table = np.where(np.isfinite(table), table, 1e6)
                rows, cols = linear_sum_assignment(table)
                total = cost + table[rows, cols].sum()
                pairs: tuple = ((u, v),)
                for r, c in zip(rows, cols):
                    pairs += match(kids_u[r], u, kids_v[c])[1]
                return float(total), pairs

            # A small preference for the hinted heading breaks the mirror tie of a body without feet.
            bias = 0.01 * min(angle, 2 * np.pi - angle)
            for root in range(count):
                cost, pairs = match(root, -1, root_name)
                cost += bias
                if cost < best.cost and cost < 1e5:
                    names = [""] * count
                    for u, v in pairs:
                        names[u] = v
                    public = "upper_body" if template_name == "upper_body_pelvis" else template_name
                    best = Naming(public, names, root, cost,
                                  "feet" if "foot_l" in template else "facing hint")
    return best


def _centre(neighbours: dict[int, list[int]]) -> int:
    """The tree's centre (smallest greatest distance to a leaf): the torso of a body when names are unknown."""
    def eccentricity(start: int) -> int:
        seen, frontier, depth = {start}, [start], 0
        while frontier:
            frontier = [w for u in frontier for w in neighbours[u] if w not in seen]
            seen.update(frontier)
            depth += 1 if frontier else 0
        return depth
    return min(neighbours, key=eccentricity)


def _any_perpendicular(up: np.ndarray) -> np.ndarray:
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = helper - up * (helper @ up)
    return v / np.linalg.norm(v)
