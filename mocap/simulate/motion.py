"""Motions for the simulated subject: joint rotations over time and the forward kinematics that poses the body.

A `Motion` holds, per frame, the root's position and rotation and a rotation vector (radians, T-pose frame) for
every joint. `pose(body, motion)` turns it into joint centres and segment rotations.

>>> import numpy as np
>>> from mocap.simulate.body import random_body
>>> rng = np.random.default_rng(0)
>>> body = random_body(rng)
>>> m = gym_motion(body, rng, seconds=3.0, rate_hz=60.0)
>>> centres, rotations = pose(body, m)
>>> centres.shape
(180, 15, 3)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.simulate.body import ANKLE_HEIGHT as ANKLE_HEIGHT_FRACTION
from mocap.simulate.body import Body

# Range of motion per joint for the left side, in degrees: (centre, amplitude) about the x (forward), y (left) and
# z (up) axes of the T-pose. Right-side joints are mirrored. Every joint gets some motion on all three axes, as the
# gym motion of a real patient does: a pure hinge would leave its centre undefined along the axis. The arm's long
# axis is y: the forearm pronates and supinates about it, while the wrist (radiocarpal) joint itself turns only a
# few degrees about it (flexion and deviation are its motions), hence the hand's 5 degrees there.
RANGE_OF_MOTION_DEG = {
    "upper_torso": ((0, 15), (10, 20), (0, 25)),
    "head": ((0, 30), (0, 35), (0, 60)),
    "upper_arm": ((-35, 55), (0, 40), (-20, 45)),
    "forearm": ((0, 10), (0, 50), (-55, 55)),
    "hand": ((0, 25), (0, 5), (0, 60)),
    "thigh": ((10, 20), (-25, 40), (0, 25)),
    "shank": ((0, 8), (50, 50), (0, 15)),
    "foot": ((0, 25), (10, 35), (0, 20)),
}
T_POSE_S = 1.0            # every calibration trial starts in the T-pose (reference 4.1)
RAMP_S = 1.0              # from the T-pose into full motion


@dataclass
class Motion:
    """What the body does: per frame, root position (m), root rotation vector, joint rotation vectors (rad)."""
    rate_hz: float
    root_position_m: np.ndarray          # (frames, 3)
    root_rotvec: np.ndarray              # (frames, 3)
    joint_rotvec: dict[str, np.ndarray]  # segment name -> (frames, 3), rotation at its proximal joint
    label: str = ""
    belt_speed_kmh: float | None = None  # treadmill walking: the true walking speed

    @property
    def frames(self) -> int:
        return len(self.root_position_m)

    def concatenate(self, other: Motion) -> Motion:
        return Motion(self.rate_hz, np.vstack([self.root_position_m, other.root_position_m]),
                      np.vstack([self.root_rotvec, other.root_rotvec]),
                      {k: np.vstack([v, other.joint_rotvec[k]]) for k, v in self.joint_rotvec.items()},
                      f"{self.label}+{other.label}")


def _limb(name: str) -> str:
    return name[:-2] if name.endswith(("_l", "_r")) else name


def _mirror(rotvec: np.ndarray, name: str) -> np.ndarray:
    """Left-side rotations mirrored to the right: reflecting y flips the x and z parts of an axial vector."""
    if name.endswith("_r"):
        return rotvec * np.array([-1.0, 1.0, -1.0])
    return rotvec


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, low_hz: float, high_hz: float) -> np.ndarray:
    """Two sinusoids with random frequencies and phases, clipped to [-1, 1] so the extremes of the range are held."""
    out = np.zeros_like(t)
    for _ in range(2):
        out += np.sin(2 * np.pi * rng.uniform(low_hz, high_hz) * t + rng.uniform(0, 2 * np.pi))
    return np.clip(0.75 * out, -1.0, 1.0)


def _ramp(t: np.ndarray, start_s: float, length_s: float) -> np.ndarray:
    x = np.clip((t - start_s) / length_s, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _still(body: Body, frames: int, rate_hz: float, label: str) -> Motion:
    return Motion(rate_hz, np.tile([0.0, 0.0, body.root_height_m], (frames, 1)), np.zeros((frames, 3)),
                  {s.name: np.zeros((frames, 3)) for s in body.segments[1:]}, label)


def gym_motion(body: Body, rng: np.random.Generator, seconds: float = 20.0, rate_hz: float = 60.0,
               amplitude: float = 1.0) -> Motion:
    """T-pose, then every joint moves through its range on all axes at once (0.15-0.5 Hz), the body turning slowly."""
    t = np.arange(int(round(seconds * rate_hz))) / rate_hz
    motion = _still(body, len(t), rate_hz, "gym")
    envelope = _ramp(t, T_POSE_S, RAMP_S) * amplitude
    for segment in body.segments[1:]:
        ranges = RANGE_OF_MOTION_DEG[_limb(segment.name)]
        angles = np.stack([np.radians(c + a * _smooth_noise(rng, t, 0.15, 0.5)) for c, a in ranges], axis=1)
        motion.joint_rotvec[segment.name] = _mirror(angles * envelope[:, None], segment.name)
    motion.root_rotvec[:, 2] = np.radians(30) * _smooth_noise(rng, t, 0.03, 0.08) * envelope
    motion.root_position_m[:, :2] += 0.15 * np.stack([_smooth_noise(rng, t, 0.05, 0.1),
                                                       _smooth_noise(rng, t, 0.05, 0.1)], axis=1) * envelope[:, None]
    return motion


def free_motion(body: Body, rng: np.random.Generator, seconds: float = 20.0, rate_hz: float = 60.0) -> Motion:
    """Everyday movement: smaller joint excursions, the body wandering a metre or so and turning."""
    motion = gym_motion(body, rng, seconds, rate_hz, amplitude=0.6)
    t = np.arange(motion.frames) / rate_hz
    motion.root_rotvec[:, 2] = np.radians(120) * _smooth_noise(rng, t, 0.02, 0.05)
    motion.root_position_m[:, :2] += 0.8 * np.stack([_smooth_noise(rng, t, 0.02, 0.05),
                                                      _smooth_noise(rng, t, 0.02, 0.05)], axis=1)
    motion.label = "free"
    return motion


def stance_fraction(speed_kmh: float) -> float:
    """Share of a stride a foot is on the belt: about 62 % when strolling, falling with speed (Perry & Burnfield)."""
    return float(np.clip(0.62 - 0.02 * speed_kmh, 0.45, 0.62))


STEP_CLEARANCE_M = 0.05   # how high the swinging foot lifts


def stride_frequency_hz(speed_kmh: float) -> float:
    """Strides per second at a walking speed; cadence rises with speed (about 54 strides/min at 4 km/h)."""
    return 0.5 + 0.1 * speed_kmh


def stance_travel_m(speed_kmh: float) -> float:
    """How far a foot travels backwards with the belt while it stands on it: belt speed times stance time."""
    return speed_kmh / 3.6 * stance_fraction(speed_kmh) / stride_frequency_hz(speed_kmh)


def gait_angles(body: Body, speed_kmh: float, phase: np.ndarray, hip_height_m: float | None = None
                ) -> tuple[dict[str, np.ndarray], float]:
    """Hip, knee and ankle rotations (rad, about y) for each leg at gait ``phase`` (cycles; right leg half a
    cycle later), and the pelvis height that keeps the leg feasible.

    The ankle path relative to the hip: on the belt it moves backwards at the belt speed with the foot flat; in
    swing it comes forward, lifted. Two-link inverse kinematics gives hip and knee.
    """
    thigh = body.segments[body.index("thigh_l")]
    shank = body.segments[body.index("shank_l")]
    l1, l2 = -thigh.bone_m[2], -shank.bone_m[2]
    travel = stance_travel_m(speed_kmh)
    ankle_height = ANKLE_HEIGHT_FRACTION * body.height_m
    if hip_height_m is None:
        vertical = np.sqrt((0.995 * (l1 + l2)) ** 2 - (travel / 2) ** 2)
        hip_height_m = ankle_height + vertical
    out: dict[str, np.ndarray] = {}
    on_belt = stance_fraction(speed_kmh)
    for side, offset in (("l", 0.0), ("r", 0.5)):
        u = np.mod(phase + offset, 1.0)
        stance = u < on_belt
        s_stance = u / on_belt
        s_swing = (u - on_belt) / (1 - on_belt)
        smooth = 0.5 - 0.5 * np.cos(np.pi * s_swing)
        x = np.where(stance, travel / 2 - travel * s_stance, -travel / 2 + travel * smooth)
        lift = np.where(stance, 0.0, STEP_CLEARANCE_M * np.sin(np.pi * s_swing))
        dx, dz = x, -(hip_height_m - ankle_height - lift)
        reach = np.minimum(np.hypot(dx, dz), 0.999 * (l1 + l2))
        knee = np.arccos(np.clip((reach ** 2 - l1 ** 2 - l2 ** 2) / (2 * l1 * l2), -1.0, 1.0))
        # R_y(theta) turns the leg's (x, z) direction by theta, measured as atan2(x, z)
        hip = np.arctan2(dx, dz) - np.arctan2(-l2 * np.sin(knee), -l1 - l2 * np.cos(knee))
        hip = np.mod(hip + np.pi, 2 * np.pi) - np.pi
        toe_up = np.where(stance, 0.0, np.radians(10) * np.sin(np.pi * s_swing))
        out[f"thigh_{side}"], out[f"shank_{side}"], out[f"foot_{side}"] = hip, knee, -(hip + knee) - toe_up
    return out, float(hip_height_m)


def treadmill_walk(body: Body, speed_kmh: float, seconds: float = 20.0, rate_hz: float = 60.0) -> Motion:
    """Walking on a treadmill at a belt speed: the pelvis stays; a standing foot moves back with the belt, flat,
    so its heel moves at exactly the belt speed (the truth the walking-speed measure is judged by)."""
    t = np.arange(int(round(seconds * rate_hz))) / rate_hz
    motion = _still(body, len(t), rate_hz, f"walk {speed_kmh:g} km/h")
    motion.belt_speed_kmh = speed_kmh
    f = stride_frequency_hz(speed_kmh)
    phase = f * t
    angles, hip_height = gait_angles(body, speed_kmh, phase)
    for name, angle in angles.items():
        motion.joint_rotvec[name][:, 1] = angle
    hip_offset_z = body.segments[body.index("thigh_l")].offset_m[2]
    motion.root_position_m[:, 2] = hip_height - hip_offset_z
    for side, offset in (("l", 0.0), ("r", 0.5)):
        arm = np.radians(20) * np.sin(2 * np.pi * (phase + offset))   # arms swing against the leg of their side
        motion.joint_rotvec[f"upper_arm_{side}"] = _mirror(np.stack(
            [np.full_like(t, np.radians(-80)), np.zeros_like(t), arm], axis=1), f"upper_arm_{side}")
    return motion


def overhead_reaches(body: Body, rng: np.random.Generator, reaches: int = 6, rate_hz: float = 60.0,
                     seconds_per_reach: float = 4.0) -> Motion:
    """Alternating one-arm reaches from the side to overhead and back (Face of Cronos)."""
    t = np.arange(int(round(reaches * seconds_per_reach * rate_hz))) / rate_hz
    motion = _still(body, len(t), rate_hz, "reaches")
    for segment in ("upper_arm_l", "upper_arm_r"):          # arms hang by the sides between reaches
        motion.joint_rotvec[segment][:] = _mirror(np.array([np.radians(-80), 0.0, 0.0]), segment)
    for k in range(reaches):
        side = "l" if k % 2 == 0 else "r"
        height = rng.uniform(0.8, 1.0)
        phase = np.clip((t - k * seconds_per_reach) / seconds_per_reach, 0, 1)
        lift = np.sin(np.pi * phase) ** 2 * height
        rotvec = np.stack([np.radians(-80 + 165 * lift), np.zeros_like(t), np.radians(-10) * lift], axis=1)
        active = (phase > 0) & (phase < 1)
        motion.joint_rotvec[f"upper_arm_{side}"][active] = _mirror(rotvec, f"upper_arm_{side}")[active]
        motion.joint_rotvec[f"forearm_{side}"][active, 2] = _mirror(
            np.stack([0 * t, 0 * t, np.radians(-15) * lift], axis=1), f"forearm_{side}")[active, 2]
    return motion


def head_movements(body: Body, rate_hz: float = 60.0, seconds_per_axis: float = 6.0,
                   range_deg: tuple[float, float, float] = (35, 40, 70)) -> Motion:
    """Lateral flexion, flexion/extension, then axial rotation of the head, each twice to both sides."""
    per_axis = int(round(seconds_per_axis * rate_hz))
    t = np.arange(per_axis) / rate_hz
    motion = _still(body, 3 * per_axis, rate_hz, "head")
    for axis in range(3):
        motion.joint_rotvec["head"][axis * per_axis:(axis + 1) * per_axis, axis] = (
            np.radians(range_deg[axis]) * np.sin(2 * np.pi * 2 * t / seconds_per_axis))
    return motion


def pose(body: Body, motion: Motion) -> tuple[np.ndarray, list[Rotation]]:
    """Forward kinematics: proximal joint centres (frames, segments, 3) in metres and each segment's rotation."""
    frames = motion.frames
    centres = np.zeros((frames, len(body.segments), 3))
    rotations: list[Rotation] = []
    for i, segment in enumerate(body.segments):
        if segment.parent is None:
            rotation = Rotation.from_rotvec(motion.root_rotvec)
            centres[:, i] = motion.root_position_m
        else:
            p = body.index(segment.parent)
            rotation = rotations[p] * Rotation.from_rotvec(motion.joint_rotvec[segment.name])
            centres[:, i] = centres[:, p] + rotations[p].apply(segment.offset_m)
        rotations.append(rotation)
    return centres, rotations
