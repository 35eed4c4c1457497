"""Bone names, by matching the calibrated tree against a template (reference 4.1); the `bone_naming` stage.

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

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from mocap.calibrate.template_tree import canonical, parents, template_shapes
from mocap.poi import JOINT_POIS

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
_SHAPES = template_shapes(MATCHABLE)


SIDE_COST = 0.5      # a left bone whose joint lies on the body's right costs up to this much ...
SIDE_MM = 40.0       # ... in full once it is this far over the midline
# A tree no template matches exactly is read against the nearest one, at a price per departure (the scale of a
# bone pointing 90 degrees off its T-pose direction):
MERGE_COST = 1.0     # one segment holding two bones in a row: the joint between them never moved
EXTRA_COST = 1.0     # a segment holding no bone: a shoulder blade moving on its own, a part seen in two pieces
MISSING_COST = 1.0   # a bone no segment holds
MAX_HELD = 4         # bones in a row one segment may hold (a whole arm that moved with the trunk)
# Bones between two joints, as fractions of body height (Winter 2009): weighed once the height is known.
BONE_LENGTH = {"lower_torso": 0.11, "upper_arm_l": 0.186, "forearm_l": 0.146, "upper_arm_r": 0.186,
               "forearm_r": 0.146, "thigh_l": 0.245, "shank_l": 0.246, "thigh_r": 0.245, "shank_r": 0.246}
LENGTH_COST = 0.5    # a bone this far off its length costs this much in full ...
LENGTH_RATIO = 1.5   # ... once 1.5 times (or two thirds of) what the height says
# An end segment has no distal joint to measure its length by, but its markers say how far it reaches from its
# proximal joint: a row of bones that ends above a joint of the template (a forearm, the hand not found) holds
# nothing beyond that joint, and one that ends in a last bone (forearm and hand) has markers beyond the joint above
# it. A reach on the wrong side of that joint is weighed on the length's scale (LENGTH_COST, LENGTH_RATIO): it is
# what tells a hand joined to its forearm from a hand no segment holds, which point the same way. Nor does any
# marker lie past the far end of the row's last bone (the fingertips, the toes, the top of the head: Winter 2009's
# hand, foot and neck-to-vertex lengths as fractions of height), which tells a forearm and hand from a hand alone.
END_LENGTH = {"hand_l": 0.108, "hand_r": 0.108, "foot_l": 0.152, "foot_r": 0.152, "head": 0.182}
# The templates' T-pose directions are the body's axes (up, down, left, right, forward): a bone within 45 degrees of
# its own is nearer it than any direction perpendicular to it, so it points as in the T-pose; a reading in which most
# bones do not was made in some other posture.
TPOSE_BONE_DEG = 45.0
_NEVER = 1e5         # the price of a departure an exact reading may not make
_IMPOSSIBLE = 1e12   # an assignment that cannot be
JOINT_OF = {segment: joint for joint, segment in JOINT_POIS.items()}   # a bone -> the joint at its proximal end


@dataclass
class Naming:
    """Bone names per segment, or, when the tree is no template's (``template`` None), its nearest reading: the
    ``nearest`` template (a key of `MATCHABLE`), the bones each segment holds (``held``), the segments holding
    none (``extra``) and the bones no segment holds (``missing``)."""
    template: str | None
    names: list[str]               # per calibrated segment
    root: int
    cost: float
    sides_from: str
    nearest: str | None = None
    held: dict[int, tuple[str, ...]] = field(default_factory=dict)
    extra: list[int] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)     # per segment in the reading's tree (-1: the root)
    heading: int = 0                                      # eighths of a turn "forward" was turned from the hint
    tpose_angles_deg: dict[str, float] = field(default_factory=dict)   # each held bone's angle off the T-pose
    at_shoulder: list[int] = field(default_factory=list)   # extra segments joined at an upper arm's shoulder end

    def stands_in_tpose(self) -> bool:
        """Whether most bones of a reading point as in a T-pose: within `TPOSE_BONE_DEG` of their template
        direction (a segment holding a row of bones: its first). The reading compares directions in the T-pose
        frame; when that frame holds another posture (a trial that never started in the T-pose), the cheapest
        reading still names every bone, but by chance.

        >>> Naming("one_arm", [], 0, 0.0, "none", tpose_angles_deg={"upper_arm_l": 10.0, "forearm_l": 80.0,
        ...        "hand_l": 30.0}).stands_in_tpose()
        True
        >>> Naming("one_arm", [], 0, 0.0, "none", tpose_angles_deg={"upper_arm_l": 90.0, "forearm_l": 80.0,
        ...        "hand_l": 30.0}).stands_in_tpose()
        False
        """
        angles = list(self.tpose_angles_deg.values())
        return not angles or bool(np.mean(np.array(angles) <= TPOSE_BONE_DEG) > 0.5)

    @property
    def still_joints(self) -> list[str]:
        """Joints inside a segment of the nearest reading: they never moved, so the bones either side are one.

        >>> Naming(None, [], 0, 0.0, "none", "full_body", {3: ("thigh_l", "shank_l", "foot_l")}).still_joints
        ['knee_l', 'ankle_l']
        """
        return [JOINT_OF[bone] for bones in self.held.values() for bone in bones[1:]]

    @property
    def girdles(self) -> list[int]:
        """Extra segments read as shoulder girdles: on each side, the first segment holding no bone that lies at
        the shoulder end of the segment holding that side's upper arm (`at_shoulder`). A real body has a girdle
        on each side (clavicle and scapula) that the template lacks; acromion markers ride it, and it moves on the
        thorax whenever the arm rises past the shoulder's height.

        >>> Naming(None, [], 0, 0.0, "none", "full_body", {0: ("upper_torso",), 1: ("upper_arm_l",)}, [2, 3],
        ...        [], [-1, 0, 1, 1], at_shoulder=[2, 3]).girdles
        [2]
        """
        arm_of = {u: bones[0][-1] for u, bones in self.held.items() if bones[0] in ("upper_arm_l", "upper_arm_r")}
        found: dict[str, int] = {}
        for u in self.extra:
            if u not in self.at_shoulder:
                continue
            up = self.parents[u] if u < len(self.parents) else -1
            below = [w for w, p in enumerate(self.parents) if p == u]
            for side in [arm_of[w] for w in [up, *below] if w in arm_of]:
                found.setdefault(side, u)
        return sorted(set(found.values()))

    @property
    def departures(self) -> int:
        """How far the nearest reading is from its template: bones held together, segments extra (a shoulder
        girdle is the body's own, not a departure), bones missing."""
        return len(self.still_joints) + len(self.extra) - len(self.girdles) + len(self.missing)

    @property
    def credible(self) -> bool:
        """A reading close enough to its template to say what went wrong (at most a third of it departs), made in
        a T-pose (`stands_in_tpose`: in another posture its bones are matched by chance)."""
        return (self.template is None and self.nearest is not None and self.stands_in_tpose()
                and self.departures <= max(2, len(MATCHABLE[self.nearest]) // 3))

    def lacking(self) -> list[str]:
        """The joints the nearest reading says did not move: those inside a segment, and those at the top of a
        missing bone hanging from a found one (it may instead have carried no markers)."""
        if not self.credible or self.nearest is None:
            return []
        found = {bone for bones in self.held.values() for bone in bones}
        template = MATCHABLE[self.nearest]
        joints = self.still_joints + [JOINT_OF[bone] for bone in self.missing if template[bone][0] in found]
        return sorted(joints, key=list(JOINT_POIS).index)          # head to foot, as a therapist reads a body

    def describe(self, spread_mm: Mapping[int, float] | None = None, rigid_mm: float | None = None) -> str:
        """What the nearest reading says, for a refusal (empty when there is none worth telling): each part that
        could not be told from its neighbour and the joint between them that has to move, each part no segment
        holds, each segment that holds no bone. ``spread_mm`` (per segment: how much its markers' distances varied,
        as the calibration measured it) and ``rigid_mm`` (the spread under which markers count as one rigid part)
        say how little a joint inside a segment moved.

        >>> Naming(None, ["segment_1", "segment_2", "segment_3"], 0, 3.0, "none", "one_arm",
        ...        {0: ("upper_torso",), 1: ("upper_arm_l", "forearm_l")}, [], ["hand_l"], [-1, 0, 1]).describe(
        ...        {1: 0.84}, 1.5)
        'read as one arm: the left forearm could not be told from the upper arm: the left elbow barely moved (the \
distances between the markers of both varied by 0.8 mm at most; the calibration tells parts apart from 1.5 mm); \
no segment holds the left hand (the left wrist barely moved, or the hand carried too few markers in view)'
        """
        if not self.credible or self.nearest is None:
            return ""
        spread_mm = spread_mm or {}
        parts = []
        for u, bones in self.held.items():
            for above, bone in zip(bones, bones[1:], strict=False):
                measured = (f" (the distances between the markers of both varied by {spread_mm[u]:.1f} mm at "
                            f"most; the calibration tells parts apart from {rigid_mm:.1f} mm)"
                            ) if u in spread_mm and rigid_mm else ""
                parts.append(f"the {spoken(bone)} could not be told from the {spoken(above, sided=False)}: the "
                             f"{spoken(JOINT_OF[bone])} barely moved{measured}")
        for u in self.extra:
            up = self.parents[u] if u < len(self.parents) else -1
            where = f" beside the {spoken(self.held[up][-1])}" if up in self.held else ""
            parts.append(f"{self.names[u]}{where} holds no bone of the body (a shoulder blade moving on its own, "
                         "or a part seen in two pieces)")
        found = {bone for bones in self.held.values() for bone in bones}
        template = MATCHABLE[self.nearest]
        for bone in self.missing:
            if template[bone][0] in found:
                parts.append(f"no segment holds the {spoken(bone)} (the {spoken(JOINT_OF[bone])} barely moved, "
                             f"or the {spoken(bone, sided=False)} carried too few markers in view)")
            else:
                parts.append(f"no segment holds the {spoken(bone)}")
        return f"read as {spoken(self.nearest.replace('_pelvis', ''))}: " + "; ".join(parts)


def spoken(name: str, sided: bool = True) -> str:
    """``upper_arm_l`` -> ``left upper arm``, for messages a therapist reads."""
    base, side = (name[:-2], {"_l": "left ", "_r": "right "}[name[-2:]]) if name.endswith(("_l", "_r")) else (name, "")
    return (side if sided else "") + base.replace("_", " ")


def _children(template: dict) -> dict[str | None, list[str]]:
    out: dict[str | None, list[str]] = {}
    for name, (parent, _) in template.items():
        out.setdefault(parent, []).append(name)
    return out


def _rows(children: dict, bone: str, longest: int) -> list[tuple[str, ...]]:
    """Every run of bones from ``bone`` down the template, each the child of the one before, up to ``longest``."""
    runs: list[tuple[str, ...]] = [(bone,)]
    if longest > 1:
        for child in children.get(bone, []):
            runs += [(bone,) + run for run in _rows(children, child, longest - 1)]
    return runs


def name_segments(edges: list[tuple[int, int]], count: int, joint_at: Callable[[int, int], np.ndarray],
                  distal_point: Callable[[int], np.ndarray], up: np.ndarray, facing: np.ndarray,
                  end_markers: Callable[[int], np.ndarray] | None = None) -> Naming:
    """Name ``count`` segments connected by ``edges``.

    ``joint_at(a, b)`` gives the T-pose position of the joint between two segments, ``distal_point(u)`` the
    centroid of an end segment's markers, ``end_markers(u)`` (optional) those markers, (n, 3), in the T-pose: how
    far they reach tells an end segment holding two bones from one whose last bone is missing. A tree that matches
    a template only with segments holding several bones, segments holding none or bones missing gets no names, but
    its nearest reading (see `Naming`). A tree shaped like a template is only ever read exactly: a bone's T-pose
    direction is measured too loosely to prefer departures to it. The nearest reading is made twice: the first
    gives the subject's height, by which the second also weighs bone lengths (and end segments' reach), since the
    directions alone cannot tell a still elbow from a still wrist, nor a still wrist from a hand not found.
    """
    tree = _Tree(edges, count, joint_at, distal_point, up, facing, end_markers)
    # An exact reading exists only for a tree shaped like a template: for any other the search is skipped.
    if canonical(edges, count) in _SHAPES:
        exact = tree.read(None, departures=False)
        if exact.template is not None:
            exact.tpose_angles_deg = tree.tpose_angles_deg(exact)
            return exact
    first = tree.read(None, departures=True)
    height_mm = tree.height_mm(first)
    nearest = tree.read(height_mm, departures=True) if height_mm else first
    nearest.tpose_angles_deg = tree.tpose_angles_deg(nearest)
    nearest.at_shoulder = tree.at_shoulder(nearest)
    return nearest


class _Tree:
    """The calibrated tree, its joints in the T-pose, and its readings against the templates."""

    def __init__(self, edges: list[tuple[int, int]], count: int, joint_at: Callable[[int, int], np.ndarray],
                 distal_point: Callable[[int], np.ndarray], up: np.ndarray, facing: np.ndarray,
                 end_markers: Callable[[int], np.ndarray] | None = None) -> None:
        self.count = count
        self.neighbours: dict[int, list[int]] = {u: [] for u in range(count)}
        for a, b in edges:
            self.neighbours[a].append(b)
            self.neighbours[b].append(a)
        self.up = up / np.linalg.norm(up)
        facing = facing - self.up * (facing @ self.up)
        self.facing = facing / np.linalg.norm(facing) if np.linalg.norm(facing) > 1e-9 else _any_perpendicular(self.up)
        self.joints = {(a, b): np.asarray(joint_at(a, b), float) for a, b in edges}
        self.joints.update({(b, a): p for (a, b), p in list(self.joints.items())})
        self.distal = {u: np.asarray(distal_point(u), float) for u in range(count) if len(self.neighbours[u]) <= 1}
        self.end_markers = {u: np.asarray(end_markers(u), float).reshape(-1, 3) for u in self.distal} \
            if end_markers is not None else {}
        # Left and right legs point the same way in the T-pose: only which side of the body their joints are on
        # tells them apart, measured from the body's middle (the mean of all joints).
        self.middle = np.mean([self.joints[e] for e in edges], axis=0) if edges else np.zeros(3)
        self.sizes: dict[tuple[int, int], int] = {}

    def size(self, u: int, parent: int) -> int:
        """Segments in u's subtree, seen from ``parent``."""
        if (u, parent) not in self.sizes:
            self.sizes[(u, parent)] = 1 + sum(self.size(w, u) for w in self.neighbours[u] if w != parent)
        return self.sizes[(u, parent)]

    def length_mm(self, u: int, parent: int) -> float | None:
        """From u's proximal joint to the middle of its distal ones (None for an end segment or the root)."""
        kids = [w for w in self.neighbours[u] if w != parent]
        if parent < 0 or not kids:
            return None
        return float(np.linalg.norm(np.mean([self.joints[(u, w)] for w in kids], axis=0) - self.joints[(parent, u)]))

    def height_mm(self, naming: Naming) -> float | None:
        """The subject's height from the segments that hold one bone of known length (median of two or more)."""
        parent = parents(self.neighbours, naming.root)
        guesses = [length / BONE_LENGTH[bones[0]] for u, bones in naming.held.items()
                   if len(bones) == 1 and bones[0] in BONE_LENGTH
                   for length in [self.length_mm(u, parent[u])] if length]
        return float(np.median(guesses)) if len(guesses) >= 2 else None

    def tpose_angles_deg(self, naming: Naming) -> dict[str, float]:
        """For each segment of ``naming`` holding a bone, but the root, the angle between the direction it points in
        the T-pose frame and the template's T-pose direction for its (first) bone, in degrees."""
        if naming.nearest is None:
            return {}
        reading = _Heading(self, MATCHABLE[naming.nearest], naming.heading, None, (_NEVER,) * 3)
        out = {}
        for u, parent in enumerate(naming.parents):
            if parent < 0 or u not in naming.held:
                continue
            bone = naming.held[u][0]            # a segment holding a row of bones points along its first
            unit, norm, _ = reading._geometry(u, parent, [w for w in self.neighbours[u] if w != parent])
            if norm > 1e-9:
                out[bone] = float(np.degrees(np.arccos(np.clip(unit @ reading.unit[bone], -1.0, 1.0))))
        return out

    def at_shoulder(self, naming: Naming) -> list[int]:
        """The extra segments of ``naming`` joined to a segment holding an upper arm at its shoulder end: above it
        (between it and the trunk), or hanging from it at a joint nearer its proximal joint than its distal one."""
        arms = {u for u, bones in naming.held.items() if bones[0] in ("upper_arm_l", "upper_arm_r")}
        out = []
        for u in naming.extra:
            for arm in (a for a in self.neighbours[u] if a in arms):
                up = naming.parents[arm]
                down = [w for w in self.neighbours[arm] if w not in (u, up)]
                if up == u:
                    out.append(u)
                    break
                if up < 0 or not down:
                    continue
                joint = self.joints[(u, arm)]
                to_shoulder = float(np.linalg.norm(joint - self.joints[(up, arm)]))
                to_elbow = min(float(np.linalg.norm(joint - self.joints[(w, arm)])) for w in down)
                if to_shoulder < to_elbow:
                    out.append(u)
                    break
        return out

    def read(self, height_mm: float | None, departures: bool) -> Naming:
        """The cheapest reading against every template; with ``departures`` False, exact readings only."""
        count, neighbours = self.count, self.neighbours
        penalty = (MERGE_COST, EXTRA_COST, MISSING_COST) if departures else (_NEVER,) * 3
        best = Naming(None, [f"segment_{u + 1}" for u in range(count)], _centre(neighbours), np.inf, "none")
        # A template this many segments away costs at least that many departures: those past the best are skipped.
        for template_name, template in sorted(MATCHABLE.items(), key=lambda t: abs(len(t[1]) - count)):
            if abs(len(template) - count) * min(penalty) >= min(best.cost, _NEVER):
                continue
            for heading in range(8):
                found = self._read_heading(template_name, template, heading, height_mm, penalty)
                if found.cost < best.cost:
                    best = found
        return best

    def _read_heading(self, template_name: str, template: dict[str, tuple[str | None, tuple[float, float, float]]],
                      heading: int, height_mm: float | None, penalty: tuple[float, float, float]) -> Naming:
        count, neighbours = self.count, self.neighbours
        reading = _Heading(self, template, heading, height_mm, penalty)
        root_name = reading.children[None][0]
        angle = reading.angle
        # A small preference for the hinted heading breaks the mirror tie of a body without feet.
        bias = 0.01 * min(angle, 2 * np.pi - angle)
        best = Naming(None, [f"segment_{u + 1}" for u in range(count)], _centre(neighbours), np.inf, "none")
        for root in range(count):
            cost, pairs, extra, missing = reading.match(root, -1, root_name)
            cost += bias
            if cost < best.cost and cost < _NEVER:
                held = {u: bones for u, bones in pairs}
                exact = not extra and not missing and all(len(b) == 1 for b in held.values())
                names = [held[u][0] for u in range(count)] if exact else [f"segment_{u + 1}" for u in range(count)]
                public = "upper_body" if template_name == "upper_body_pelvis" else template_name
                feet = all(any(f in b for b in held.values()) for f in ("foot_l", "foot_r"))
                parent = parents(neighbours, root)
                best = Naming(public if exact else None, names, root, cost, "feet" if feet else "facing hint",
                              template_name, held, sorted(extra), sorted(missing, key=list(template).index),
                              [parent[u] for u in range(count)], heading)
        return best


# The cheapest reading of a subtree: (cost, ((segment, bones held), ...), extra segments, missing bones).
_Reading = tuple[float, tuple[tuple[int, tuple[str, ...]], ...], tuple[int, ...], tuple[str, ...]]


class _Heading:
    """The tree read against one template with "forward" turned ``heading`` eighths of a turn from the hint."""

    def __init__(self, tree: _Tree, template: dict[str, tuple[str | None, tuple[float, float, float]]],
                 heading: int, height_mm: float | None, penalty: tuple[float, float, float]) -> None:
        self.tree, self.template, self.height_mm = tree, template, height_mm
        self.merge_cost, self.extra_cost, self.missing_cost = penalty
        self.children = _children(template)
        self.rows = {bone: _rows(self.children, bone, MAX_HELD) for bone in template}
        self.bones_under = {bone: len(_subtree_bones(self.children, bone)) for bone in template}
        self.angle = heading * np.pi / 4
        forward = np.cos(self.angle) * tree.facing + np.sin(self.angle) * np.cross(tree.up, tree.facing)
        self.left = np.cross(tree.up, forward)
        self.frame = np.stack([forward, self.left, tree.up])
        self.readings: dict[tuple[int, int, str], _Reading] = {}
        self.geometry: dict[tuple[int, int], tuple[np.ndarray, float, float]] = {}
        self.unit = {bone: np.array(d) / np.linalg.norm(d) for bone, (_, d) in template.items()}

    def bone_cost(self, u: int, parent: int, held: tuple[str, ...], kids_u: list[int]) -> float:
        """How far segment u, holding the bones ``held``, departs from them: direction, side and length."""
        if parent < 0:
            return 0.0
        children, height_mm = self.children, self.height_mm
        v = held[0]
        cost = 0.0
        direction, norm, lateral = self._geometry(u, parent, kids_u)
        if norm > 1e-9:
            cost += 1.0 - float(direction @ self.unit[v])
        side = 1.0 if v.endswith("_l") else -1.0 if v.endswith("_r") else 0.0
        if side:
            cost += SIDE_COST * min(1.0, max(0.0, -side * lateral / SIDE_MM))
        # Lengths are compared only along a row of bones, whose end is the last one's distal joint.
        in_a_row = all(len(children.get(b, [])) == 1 for b in held[:-1])
        if height_mm and kids_u and in_a_row and all(b in BONE_LENGTH for b in held):
            expected = height_mm * sum(BONE_LENGTH[b] for b in held)
            off = abs(np.log(norm / expected)) if norm > 1e-9 else np.inf
            cost += LENGTH_COST * float(min(1.0, off / np.log(LENGTH_RATIO)))
        elif height_mm and not kids_u and in_a_row:
            cost += self._reach_cost(u, parent, held, height_mm)
        return cost

    def _reach_cost(self, u: int, parent: int, held: tuple[str, ...], height_mm: float) -> float:
        """An end segment's markers against the joint that closes its row of bones (see END_LENGTH's note):
        beyond it when the row ends above a joint; short of it, or past the last bone's far end, when the row ends
        in a last bone."""
        last_has_children = bool(self.children.get(held[-1]))
        measured = held if last_has_children else held[:-1]
        if not all(b in BONE_LENGTH for b in measured):
            return 0.0
        reach = self._reach_mm(u, parent)
        if reach is None:
            return 0.0
        joint_mm = height_mm * sum(BONE_LENGTH[b] for b in measured)
        if last_has_children:
            off = np.log(reach / joint_mm)
        else:
            short = np.log(joint_mm / reach) if measured else 0.0
            past = np.log(reach / (joint_mm + height_mm * END_LENGTH[held[-1]])) if held[-1] in END_LENGTH else 0.0
            off = max(short, past)
        return LENGTH_COST * float(min(1.0, max(0.0, off) / np.log(LENGTH_RATIO)))

    def _reach_mm(self, u: int, parent: int) -> float | None:
        """How far end segment u's farthest marker lies from its proximal joint in the T-pose (None: unknown)."""
        markers = self.tree.end_markers.get(u)
        if markers is None or not len(markers):
            return None
        reach = float(np.max(np.linalg.norm(markers - self.tree.joints[(parent, u)], axis=1)))
        return reach if reach > 1e-9 else None

    def _geometry(self, u: int, parent: int, kids_u: list[int]) -> tuple[np.ndarray, float, float]:
        """Segment u seen from ``parent`` in this heading's body frame: its unit direction from the proximal joint
        to its distal end, that length, and how far left of the body's middle its proximal joint lies. The same
        for every bone it may hold, so computed once (the matching asks for it thousands of times)."""
        key = (u, parent)
        if key not in self.geometry:
            joints = self.tree.joints
            start = joints[(parent, u)]
            end = np.mean([joints[(u, w)] for w in kids_u], axis=0) if kids_u else self.tree.distal[u]
            direction = self.frame @ (end - start)
            norm = float(np.linalg.norm(direction))
            unit = direction / norm if norm > 1e-9 else direction
            self.geometry[key] = (unit, norm, float(self.left @ (start - self.tree.middle)))
        return self.geometry[key]

    def match(self, u: int, parent: int, v: str) -> _Reading:
        """The cheapest reading of u's subtree (seen from ``parent``) with u's proximal end at bone v."""
        key = (u, parent, v)
        if key not in self.readings:
            self.readings[key] = self._match(u, parent, v)
        return self.readings[key]

    def _match(self, u: int, parent: int, v: str) -> _Reading:
        neighbours, children = self.tree.neighbours, self.children
        kids_u = [w for w in neighbours[u] if w != parent]
        found: _Reading = (np.inf, (), (), ())
        for held in self.rows[v]:
            hanging = [c for bone in held for c in children.get(bone, []) if c not in held]
            cost = (len(held) - 1) * self.merge_cost + self.bone_cost(u, parent, held, kids_u)
            if cost >= found[0]:
                continue
            n, m = len(kids_u), len(hanging)
            # Square assignment: a kid may take a hanging bone, or be left over, extra with all below it; a
            # hanging bone may be left missing with all below it.
            table = np.full((n + m, n + m), _IMPOSSIBLE)
            table[n:, m:] = 0.0
            for i, w in enumerate(kids_u):
                for j, x in enumerate(hanging):
                    table[i, j] = min(self.match(w, u, x)[0], _IMPOSSIBLE)
                table[i, m + i] = self.extra_cost * self.tree.size(w, u)
            for j, x in enumerate(hanging):
                table[n + j, j] = self.missing_cost * self.bones_under[x]
            picked_rows, picked_cols = linear_sum_assignment(table)
            total = cost + float(table[picked_rows, picked_cols].sum())
            if total >= found[0]:
                continue
            pairs: tuple[tuple[int, tuple[str, ...]], ...] = ((u, held),)
            extra: tuple[int, ...] = ()
            missing: tuple[str, ...] = ()
            for r, c in zip(picked_rows, picked_cols, strict=True):
                if r < n and c < m:
                    _, p, e, miss = self.match(kids_u[r], u, hanging[c])
                    pairs, extra, missing = pairs + p, extra + e, missing + miss
                elif r < n:
                    extra += tuple(_subtree(neighbours, kids_u[r], u))
                elif c < m:
                    missing += tuple(_subtree_bones(children, hanging[c]))
            found = (total, pairs, extra, missing)
        if parent >= 0 and len(kids_u) == 1:        # u holds no bone, between its parent and v
            cost, pairs, extra, missing = self.match(kids_u[0], u, v)
            if cost + self.extra_cost < found[0]:
                found = (cost + self.extra_cost, pairs, (u,) + extra, missing)
        return found


def _subtree(neighbours: dict[int, list[int]], u: int, parent: int) -> list[int]:
    return [u] + [x for w in neighbours[u] if w != parent for x in _subtree(neighbours, w, u)]


def _subtree_bones(children: dict, bone: str) -> list[str]:
    return [bone] + [x for c in children.get(bone, []) for x in _subtree_bones(children, c)]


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
