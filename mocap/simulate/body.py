"""Random articulated humans with ball joints: the ground truth the simulator poses and the calibration is judged by.

World frame (metres inside the simulator, millimetres in files): x forward, y left, z up; the subject stands in the
T-pose at the origin with arms along ±y. Every segment's local frame is the world frame in the T-pose, so a joint
rotation of identity means "as in the T-pose".

>>> import numpy as np
>>> body = random_body(np.random.default_rng(1))
>>> len(body.segments), body.segments[0].name
(15, 'lower_torso')
>>> round(body.height_m, 2) > 1.4
True
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Anthropometric fractions of body height (Winter, "Biomechanics and motor control of human movement", 4th ed.,
# fig. 4.1), rounded. Each segment: (name, parent, joint offset from the parent's proximal joint in the T-pose,
# bone vector from its proximal joint to its distal end, radius of the limb where markers sit).
_SEGMENTS_BY_HEIGHT = (
    ("lower_torso", None, (0.0, 0.0, 0.0), (0.0, 0.0, 0.10), 0.09),
    ("upper_torso", "lower_torso", (0.0, 0.0, 0.10), (0.0, 0.0, 0.20), 0.08),
    ("head", "upper_torso", (0.0, 0.0, 0.20), (0.0, 0.0, 0.13), 0.055),
    ("upper_arm_l", "upper_torso", (0.0, 0.12, 0.17), (0.0, 0.186, 0.0), 0.030),
    ("forearm_l", "upper_arm_l", (0.0, 0.186, 0.0), (0.0, 0.146, 0.0), 0.025),
    ("hand_l", "forearm_l", (0.0, 0.146, 0.0), (0.0, 0.090, 0.0), 0.020),
    ("upper_arm_r", "upper_torso", (0.0, -0.12, 0.17), (0.0, -0.186, 0.0), 0.030),
    ("forearm_r", "upper_arm_r", (0.0, -0.186, 0.0), (0.0, -0.146, 0.0), 0.025),
    ("hand_r", "forearm_r", (0.0, -0.146, 0.0), (0.0, -0.090, 0.0), 0.020),
    ("thigh_l", "lower_torso", (0.0, 0.05, -0.01), (0.0, 0.0, -0.245), 0.045),
    ("shank_l", "thigh_l", (0.0, 0.0, -0.245), (0.0, 0.0, -0.246), 0.035),
    ("foot_l", "shank_l", (0.0, 0.0, -0.246), (0.15, 0.0, -0.02), 0.025),
    ("thigh_r", "lower_torso", (0.0, -0.05, -0.01), (0.0, 0.0, -0.245), 0.045),
    ("shank_r", "thigh_r", (0.0, 0.0, -0.245), (0.0, 0.0, -0.246), 0.035),
    ("foot_r", "shank_r", (0.0, 0.0, -0.246), (0.15, 0.0, -0.02), 0.025),
)
ANKLE_HEIGHT = 0.039      # ankle joint above the floor, fraction of height
PROPORTION_JITTER = 0.08  # each segment's size varies ±8 % (uniform) around the anthropometric mean


@dataclass
class Segment:
    """One rigid body part; vectors in metres, in the T-pose world frame."""
    name: str
    parent: str | None
    offset_m: np.ndarray        # this segment's proximal joint relative to the parent's proximal joint
    bone_m: np.ndarray          # proximal joint -> distal end
    radius_m: float


@dataclass
class Body:
    """An articulated subject: segments in parent-before-child order."""
    height_m: float
    segments: list[Segment]
    root_height_m: float
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {segment.name: i for i, segment in enumerate(self.segments)}

    def index(self, name: str) -> int:
        return self._index[name]

    @property
    def names(self) -> list[str]:
        return [segment.name for segment in self.segments]

    def parent_index(self) -> list[int]:
        return [-1 if s.parent is None else self._index[s.parent] for s in self.segments]


def random_body(rng: np.random.Generator, height_m: float | None = None, *,
                height_range_m: tuple[float, float] = (1.50, 1.95), proportion_jitter: float = PROPORTION_JITTER,
                joint_jitter: float = 0.0) -> Body:
    """A subject between 1.50 and 1.95 m with jittered proportions (left and right alike, as in people).

    The keywords widen the population (`mocap.simulate.worlds`): ``height_range_m`` (children to tall adults),
    ``proportion_jitter`` (each limb's size, uniform ±), and ``joint_jitter``: hip and shoulder widths vary by up to
    that fraction, and knees, ankles, elbows and wrists sit off their parent bone's line by up to a fifth of it
    times the bone's length, as real joint centres do. The defaults draw exactly what they always drew.

    >>> wide = random_body(np.random.default_rng(1), height_range_m=(1.05, 1.45), proportion_jitter=0.15,
    ...                    joint_jitter=0.15)
    >>> 1.05 <= wide.height_m <= 1.45
    True
    """
    low, high = height_range_m
    if not 0.5 <= low <= high <= 2.5:
        raise ValueError(f"height_range_m {height_range_m} is not a range of human heights in metres (0.5-2.5)")
    height = float(height_m if height_m is not None else rng.uniform(low, high))
    scale_by_limb: dict[str, float] = {}
    segments = []
    for name, parent, offset, bone, radius in _SEGMENTS_BY_HEIGHT:
        limb = _limb(name)
        scale = scale_by_limb.setdefault(limb, 1.0 + rng.uniform(-proportion_jitter, proportion_jitter))
        segments.append(Segment(name, parent, np.array(offset) * height * _parent_scale(parent, scale_by_limb),
                                np.array(bone) * height * scale, radius * height / 1.75))
    # Joint offsets must follow the parent's actual bone length, or limbs would come apart.
    by_name = {s.name: s for s in segments}
    for s in segments:
        if s.parent is not None and s.parent not in ("lower_torso", "upper_torso"):
            s.offset_m = by_name[s.parent].bone_m.copy()
        elif s.parent == "lower_torso" and s.name == "upper_torso":
            s.offset_m = by_name["lower_torso"].bone_m.copy()
        elif s.parent == "upper_torso" and s.name == "head":
            s.offset_m = by_name["upper_torso"].bone_m.copy()
    if joint_jitter > 0:
        _shift_joints(segments, by_name, rng, joint_jitter)
    hip_to_ankle = by_name["thigh_l"].offset_m[2] + by_name["thigh_l"].bone_m[2] + by_name["shank_l"].bone_m[2]
    root_height = -hip_to_ankle + ANKLE_HEIGHT * height
    return Body(height, segments, float(root_height))


def _shift_joints(segments: list[Segment], by_name: dict[str, Segment], rng: np.random.Generator,
                  jitter: float) -> None:
    """Move joint centres off the idealised lines, the same on both sides (the right side mirrors the left)."""
    mirror = np.array([1.0, -1.0, 1.0])
    for s in segments:
        if s.name.endswith("_r") or s.parent is None or s.name in ("upper_torso", "head"):
            continue
        if s.parent in ("lower_torso", "upper_torso"):        # hip and shoulder: a wider or narrower girdle
            shift = s.offset_m * rng.uniform(-jitter, jitter, size=3)
        else:                                                 # knee, ankle, elbow, wrist: off the bone's line
            bone = by_name[s.parent].bone_m
            axis = bone / np.linalg.norm(bone)
            sideways = rng.normal(size=3)
            sideways -= axis * (sideways @ axis)
            sideways *= rng.uniform(0, 0.2 * jitter) * np.linalg.norm(bone) / np.linalg.norm(sideways)
            shift = sideways
        s.offset_m = s.offset_m + shift
        twin = by_name.get(s.name[:-2] + "_r") if s.name.endswith("_l") else None
        if twin is not None:
            twin.offset_m = twin.offset_m + shift * mirror


def _limb(name: str) -> str:
    """'forearm_l' -> 'forearm': both sides of a person share proportions."""
    return name[:-2] if name.endswith(("_l", "_r")) else name


def _parent_scale(parent: str | None, scales: dict[str, float]) -> float:
    return 1.0 if parent is None else scales.get(_limb(parent), 1.0)
