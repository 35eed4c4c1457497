"""What hides a joint from a sensor: the people's bodies as capsules, and walls.

Each person's body is a set of capsules built from their joints (`CAPSULES`: the torso from the pelvis to the neck,
the shoulder and hip girdles, the head as a ball, every limb bone), with typical adult radii. A joint is hidden
when the line of sight from the sensor to it passes through a capsule the joint is not part of (`ATTACHED`: the
elbow is part of the upper arm and the forearm, so those never hide it; the torso hides the far arm). Face points
sit on the head's surface: they are hidden when they face away from the sensor (`facing_away`). Walls are vertical
rectangles over a floor segment.

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX, JOINTS
>>> joints = np.zeros((len(JOINTS), 3))
>>> joints[INDEX["pelvis"]], joints[INDEX["neck"]] = (0, 0, 1.0), (0, 0, 1.5)
>>> joints[INDEX["elbow_l"]] = (0.0, 0.2, 1.2)          # beside the torso, on the person's left (+y)
>>> caps = body_capsules([joints])
>>> hidden, _ = caps.hidden(np.array([0.0, -3.0, 1.2]), joints[None, INDEX["elbow_l"]], np.array([0]),
...                         np.array([INDEX["elbow_l"]]))
>>> bool(hidden[0])                                     # seen from the right side: behind the torso
True
>>> hidden, _ = caps.hidden(np.array([3.0, 0.0, 1.2]), joints[None, INDEX["elbow_l"]], np.array([0]),
...                         np.array([INDEX["elbow_l"]]))
>>> bool(hidden[0])                                     # seen from the front
False
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS

J = len(JOINTS)

# (name, from joint, to joint, radius m, joints that are part of it). Radii are typical adult values: half the
# chest depth for the torso (whose width the girdles add), limb radii from the anthropometric tables of
# mocap.simulate.body for a 1.75 m person.
_SPEC: list[tuple[str, str, str, float, tuple[str, ...]]] = [
    ("torso", "pelvis", "neck", 0.12, ("pelvis", "spine_mid", "neck", "hip_l", "hip_r")),
    ("head", "head", "head", 0.085, ("head", "neck", "nose", "eye_l", "eye_r", "ear_l", "ear_r")),
]
for _s in ("l", "r"):
    _SPEC += [
        (f"girdle_{_s}", "neck", f"shoulder_{_s}", 0.06, ("neck", f"shoulder_{_s}")),
        (f"hips_{_s}", "pelvis", f"hip_{_s}", 0.08, ("pelvis", f"hip_{_s}")),
        (f"upper_arm_{_s}", f"shoulder_{_s}", f"elbow_{_s}", 0.05, (f"shoulder_{_s}", f"elbow_{_s}")),
        (f"forearm_{_s}", f"elbow_{_s}", f"wrist_{_s}", 0.04, (f"elbow_{_s}", f"wrist_{_s}")),
        (f"hand_{_s}", f"wrist_{_s}", f"hand_{_s}", 0.035, (f"wrist_{_s}", f"hand_{_s}")),
        (f"thigh_{_s}", f"hip_{_s}", f"knee_{_s}", 0.07, (f"hip_{_s}", f"knee_{_s}")),
        (f"shank_{_s}", f"knee_{_s}", f"ankle_{_s}", 0.05, (f"knee_{_s}", f"ankle_{_s}")),
        (f"foot_{_s}", f"heel_{_s}", f"foot_{_s}", 0.035, (f"ankle_{_s}", f"heel_{_s}", f"foot_{_s}")),
    ]
CAPSULES: tuple[str, ...] = tuple(s[0] for s in _SPEC)
_FROM = np.array([INDEX[s[1]] for s in _SPEC])
_TO = np.array([INDEX[s[2]] for s in _SPEC])
CAPSULE_ENDS = (_FROM, _TO)       # each capsule's two joints (indices into JOINTS)
RADII_M = np.array([s[3] for s in _SPEC])
ATTACHED = np.zeros((J, len(_SPEC)), dtype=bool)    # joint j is part of capsule c
for _c, _spec in enumerate(_SPEC):
    for _name in _spec[4]:
        ATTACHED[INDEX[_name], _c] = True
# The torso's core joints are placed from the whole silhouette: the person's own limbs never hide them (an arm
# hanging in front of the trunk, seen from the side, does not make a tracker lose the spine), nor their arms the
# hips. Someone else in front still does.
for _name in ("pelvis", "spine_mid", "neck"):
    ATTACHED[INDEX[_name], :] = True
for _c, _spec in enumerate(_SPEC):
    if _spec[0].startswith(("upper_arm", "forearm", "hand")):
        ATTACHED[INDEX["hip_l"], _c] = ATTACHED[INDEX["hip_r"], _c] = True
FACE = np.array([INDEX[n] for n in ("nose", "eye_l", "eye_r", "ear_l", "ear_r")])
FACING_LIMIT_COS = float(np.cos(np.radians(95.0)))   # a face point is seen while its surface faces the sensor


@dataclass(frozen=True)
class Wall:
    """A vertical wall over the floor segment ``start_m`` -> ``end_m`` ((x, y)), from the floor to ``height_m``."""
    start_m: tuple[float, float]
    end_m: tuple[float, float]
    height_m: float = 2.5


@dataclass
class Capsules:
    """Everyone's capsules: axis ends (C, 3), radii (C,), whose (C,) and which capsule of the body (C,)."""
    a_m: np.ndarray
    b_m: np.ndarray
    radius_m: np.ndarray
    owner: np.ndarray            # index into the people list the capsules were built from
    kind: np.ndarray             # index into CAPSULES
    # (rows, capsules) -> the same-owner and may-hide masks, when every joint of every person is tested against
    # every capsule (the usual case): they depend on the head count only.
    _pairs: tuple[tuple[int, int], np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def hidden(self, eye_m: np.ndarray, points_m: np.ndarray, owner: np.ndarray, joint: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """For lab points (N, 3) of people ``owner`` (N,), joints ``joint`` (N,), seen from ``eye_m``: (hidden (N,)
        bool, how far in front of the point (m, along the line of sight) the first occluder starts (N,), 0 where
        not hidden). The capsules are in lab coordinates too."""
        eye = np.asarray(eye_m, dtype=float)
        centre = np.asarray(points_m, dtype=float).mean(axis=0) - eye
        rotation = look_frame(centre)
        here = self.moved(eye, rotation)
        hidden, gap, _ = here.hidden_by((np.asarray(points_m, dtype=float) - eye) @ rotation, owner, joint)
        return hidden, gap

    def moved(self, eye_m: np.ndarray, rotation: np.ndarray) -> Capsules:
        """These capsules in a viewer's frame: ``rotation`` (3, 3) viewer -> lab, the viewer at ``eye_m``."""
        return Capsules((self.a_m - eye_m) @ rotation, (self.b_m - eye_m) @ rotation, self.radius_m, self.owner,
                        self.kind)

    def subset(self, keep: np.ndarray) -> Capsules:
        return Capsules(self.a_m[keep], self.b_m[keep], self.radius_m[keep], self.owner[keep], self.kind[keep])

    def hidden_by(self, points: np.ndarray, owner: np.ndarray, joint: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """In a viewer's frame (the eye at the origin looking along +x; capsules and points alike): (hidden (N,),
        gap (N,) m, hidden by someone else's body (N,)).

        Worked in the image: each capsule's axis is projected, the point's distance from it in the image scaled
        back to metres at the capsule's depth, and the capsule hides the point when that is below its radius and
        its axis lies more than its radius in front of the point (so a hand on the chest stays visible). Ufuncs
        only (no np.clip, no errstate): this runs for every sensor and frame."""
        n = len(points)
        keep = (self.a_m[:, 0] > 0.05) & (self.b_m[:, 0] > 0.05)     # capsules behind the eye hide nothing in view
        if n == 0 or not keep.any():
            return np.zeros(n, dtype=bool), np.zeros(n), np.zeros(n, dtype=bool)
        a, b = self.a_m[keep], self.b_m[keep]
        radius, cap_owner, kind = self.radius_m[keep], self.owner[keep], self.kind[keep]
        xp = np.maximum(points[:, 0:1], 1e-6)                         # (N, 1)
        up, vp = points[:, 1:2] / xp, points[:, 2:3] / xp
        ua, va = (a[:, 1] / a[:, 0])[None, :], (a[:, 2] / a[:, 0])[None, :]
        du, dv = b[:, 1] / b[:, 0] - ua[0], b[:, 2] / b[:, 0] - va[0]
        dd = np.maximum(du * du + dv * dv, 1e-12)
        dx, dy = up - ua, vp - va                                     # (N, C)
        t = np.minimum(np.maximum((dx * du + dy * dv) / dd, 0.0), 1.0)
        ex, ey = dx - t * du, dy - t * dv
        depth = a[:, 0] + t * (b[:, 0] - a[:, 0])
        lateral2 = (ex * ex + ey * ey) * (depth * depth)
        r2 = radius * radius
        if (self._pairs is not None and self._pairs[0] == (len(points), len(a))
                and np.array_equal(owner, self._pairs[3]) and np.array_equal(joint, self._pairs[4])):
            same, free = self._pairs[1], self._pairs[2]
        else:
            same = cap_owner[None, :] == owner[:, None]
            free = ~(same & ATTACHED[joint][:, kind])          # pairs where the capsule may hide the point
        blocks = (lateral2 < r2) & (depth < xp - radius) & free
        hidden = blocks.any(axis=1)
        by_others = (blocks & ~same).any(axis=1)
        gap = np.zeros(n)
        if hidden.any():
            entry = np.where(blocks, depth - np.sqrt(np.maximum(r2 - lateral2, 0.0)), np.inf).min(axis=1)
            gap = np.where(hidden, np.maximum(xp[:, 0] - entry, 0.0), 0.0)
        return hidden, gap, by_others


def look_frame(forward: np.ndarray) -> np.ndarray:
    """(3, 3) viewer -> lab with x along ``forward`` (y left, z up as far as possible)."""
    x = np.asarray(forward, dtype=float) / max(float(np.linalg.norm(forward)), 1e-12)
    up = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    y = np.cross(up, x)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


_LAYOUT: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_PAIRS: dict[int, tuple[tuple[int, int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def _pairs_for(count: int) -> tuple[tuple[int, int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The masks `Capsules.hidden_by` needs for all ``count`` people's joints against all their capsules."""
    if count not in _PAIRS:
        owner = np.repeat(np.arange(count), J)
        joint = np.tile(np.arange(J), count)
        cap_owner = np.repeat(np.arange(count), len(_SPEC))
        kind = np.tile(np.arange(len(_SPEC)), count)
        same = cap_owner[None, :] == owner[:, None]
        _PAIRS[count] = ((count * J, count * len(_SPEC)), same, ~(same & ATTACHED[joint][:, kind]), owner, joint)
    return _PAIRS[count]


def body_capsules(people_joints: Sequence[np.ndarray] | np.ndarray) -> Capsules:
    """Capsules of every person ((J, 3) joints each, or one (P, J, 3) array); a capsule with an unknown end is
    left out."""
    joints = np.asarray(people_joints, dtype=float).reshape(-1, J, 3)
    count = len(joints)
    if count not in _LAYOUT:           # owner, kind, radius of each row: the same few head counts recur
        _LAYOUT[count] = (np.repeat(np.arange(count), len(_SPEC)), np.tile(np.arange(len(_SPEC)), count),
                          np.tile(RADII_M, count))
    owner, kind, radius = _LAYOUT[count]
    a = joints[:, _FROM].reshape(-1, 3)
    b = joints[:, _TO].reshape(-1, 3)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    if ok.all():
        return Capsules(a, b, radius, owner, kind, _pairs_for(count))
    return Capsules(a[ok], b[ok], radius[ok], owner[ok], kind[ok])


def facing_away(eye_m: np.ndarray, face_m: np.ndarray, head_m: np.ndarray) -> np.ndarray:
    """(N,) bool: face points (N, 3) on a head centred at ``head_m`` (N, 3) whose surface turns from the eye."""
    normal = face_m - head_m
    view = eye_m - face_m
    dot = (normal * view).sum(axis=1)
    norms = np.sqrt((normal * normal).sum(axis=1) * (view * view).sum(axis=1))
    return np.asarray(~(dot > FACING_LIMIT_COS * norms))


def wall_hidden(eye_m: np.ndarray, points_m: np.ndarray, walls: Sequence[Wall]) -> np.ndarray:
    """(N,) bool: the line of sight from ``eye_m`` to each point crosses a wall below its top."""
    n = len(points_m)
    if not walls or n == 0:
        return np.zeros(n, dtype=bool)
    w0 = np.array([w.start_m for w in walls], dtype=float)      # (W, 2)
    w1 = np.array([w.end_m for w in walls], dtype=float)
    top = np.array([w.height_m for w in walls], dtype=float)
    p = eye_m[:2]
    r = points_m[:, :2] - p                                      # (N, 2)
    s = w1 - w0                                                  # (W, 2)
    cross = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]      # (N, W)
    q = w0 - p                                                   # (W, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (q[None, :, 0] * s[None, :, 1] - q[None, :, 1] * s[None, :, 0]) / cross   # along the sight line
        v = (q[None, :, 0] * r[:, None, 1] - q[None, :, 1] * r[:, None, 0]) / cross   # along the wall
        z = eye_m[2] + u * (points_m[:, None, 2] - eye_m[2])
        crosses = (np.abs(cross) > 1e-12) & (u > 0) & (u < 1) & (v >= 0) & (v <= 1) & (z < top[None, :])
    return np.asarray(crosses.any(axis=1))
