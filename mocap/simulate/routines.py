"""Calibration routines as patients really do them: the gym motion one body part after another in any order,
some parts only partly, and the subject stepping to another spot in between.

`gym_motion` (motion.py) moves every joint at once through its full range. In a lab the therapist calls out the
parts ("now the arms ... now the left leg"), the patient does some of them half-heartedly, and walks a few steps
when told to turn round. `exercise_blocks` draws such a routine; `add_stepping` overlays steps between the blocks.

>>> import numpy as np
>>> from mocap.simulate.body import random_body
>>> rng = np.random.default_rng(5)
>>> body = random_body(rng)
>>> motion = exercise_blocks(body, rng, seconds=12.0, rate_hz=60.0, amplitude=(0.5, 1.0))
>>> motion.frames, motion.label.startswith("gym in blocks")
(720, True)
>>> add_stepping(body, motion, rng, bouts=2)
>>> float(np.ptp(motion.root_position_m[:, 0]) + np.ptp(motion.root_position_m[:, 1])) > 0.3
True
"""
from __future__ import annotations

import numpy as np

from mocap.simulate.body import Body
from mocap.simulate.motion import (
    RAMP_S,
    RANGE_OF_MOTION_DEG,
    T_POSE_S,
    Motion,
    _limb,
    _mirror,
    _ramp,
    _smooth_noise,
    _still,
    gait_angles,
    stride_frequency_hz,
)

# The parts a therapist calls out, each exercised on its own.
BLOCKS = (("upper_torso", "head"), ("upper_arm_l", "forearm_l", "hand_l"), ("upper_arm_r", "forearm_r", "hand_r"),
          ("thigh_l", "shank_l", "foot_l"), ("thigh_r", "shank_r", "foot_r"))
BLOCK_NAMES = ("trunk and head", "left arm", "right arm", "left leg", "right leg")
BACKGROUND = 0.15        # the parts not being exercised are never frozen: people sway and fidget
BLOCK_OVERLAP = 0.25     # the next part starts before the last one has quite stopped
STEP_S = (2.0, 3.5)      # a stepping bout: a few steps to a new spot
STEP_M = (0.4, 1.4)
STEP_TURN_DEG = 120.0


def exercise_blocks(body: Body, rng: np.random.Generator, seconds: float = 20.0, rate_hz: float = 60.0,
                    amplitude: tuple[float, float] = (1.0, 1.0), shuffle: bool = True) -> Motion:
    """T-pose, then each part of `BLOCKS` in turn (in a random order when ``shuffle``), each through a share of
    its range drawn from ``amplitude`` (1: the full range of `RANGE_OF_MOTION_DEG`), with the rest swaying."""
    t = np.arange(int(round(seconds * rate_hz))) / rate_hz
    motion = _still(body, len(t), rate_hz, "")
    order = rng.permutation(len(BLOCKS)) if shuffle else np.arange(len(BLOCKS))
    start = T_POSE_S + RAMP_S / 2
    slot = (seconds - start) / (len(BLOCKS) * (1 - BLOCK_OVERLAP) + BLOCK_OVERLAP)
    after_tpose = _ramp(t, T_POSE_S, RAMP_S)
    shares = rng.uniform(*amplitude, size=len(BLOCKS))
    envelope_of: dict[str, np.ndarray] = {}
    for k, block in enumerate(order):
        begin = start + k * slot * (1 - BLOCK_OVERLAP)
        rise = min(RAMP_S, slot / 3)
        envelope = _ramp(t, begin, rise) * (1 - _ramp(t, begin + slot - rise, rise)) * shares[block]
        for name in BLOCKS[block]:
            envelope_of[name] = np.maximum(envelope, BACKGROUND * after_tpose)
    for segment in body.segments[1:]:
        ranges = RANGE_OF_MOTION_DEG[_limb(segment.name)]
        angles = np.stack([np.radians(c + a * _smooth_noise(rng, t, 0.2, 0.6)) for c, a in ranges], axis=1)
        motion.joint_rotvec[segment.name] = _mirror(angles * envelope_of[segment.name][:, None], segment.name)
    motion.root_rotvec[:, 2] = np.radians(20) * _smooth_noise(rng, t, 0.03, 0.08) * after_tpose
    motion.root_position_m[:, :2] += 0.1 * np.stack([_smooth_noise(rng, t, 0.05, 0.1),
                                                      _smooth_noise(rng, t, 0.05, 0.1)], axis=1) * after_tpose[:, None]
    low, high = amplitude
    motion.label = (f"gym in blocks ({', '.join(BLOCK_NAMES[b] for b in order)})"
                    + (f", {low:.0%}-{high:.0%} of the range" if low < 1 else ""))
    return motion


def add_stepping(body: Body, motion: Motion, rng: np.random.Generator, bouts: int) -> None:
    """Overlay ``bouts`` walks of a few steps to a new spot (turning on the way), after the T-pose, in place.

    The pelvis travels 0.4-1.4 m and turns up to ±60°; the legs take over a gait cycle's hip, knee and ankle
    angles (`gait_angles`) at the bout's walking speed, blended in and out so nothing jumps."""
    if bouts <= 0:
        return
    rate_hz = motion.rate_hz
    t = np.arange(motion.frames) / rate_hz
    usable = t[-1] - (T_POSE_S + RAMP_S)
    if usable < STEP_S[0]:
        return
    starts = np.sort(rng.uniform(T_POSE_S + RAMP_S, t[-1] - STEP_S[0], size=bouts))
    for begin in starts:
        length = min(rng.uniform(*STEP_S), t[-1] - begin)
        distance = rng.uniform(*STEP_M)
        heading = rng.uniform(0, 2 * np.pi)
        progress = _ramp(t, begin, length)            # 0 before the bout, 1 after: the new spot is kept
        in_bout = np.clip(np.sin(np.pi * np.clip((t - begin) / length, 0, 1)) * 2.0, 0, 1)
        motion.root_position_m[:, 0] += distance * np.cos(heading) * progress
        motion.root_position_m[:, 1] += distance * np.sin(heading) * progress
        motion.root_rotvec[:, 2] += np.radians(rng.uniform(-STEP_TURN_DEG, STEP_TURN_DEG) / 2) * progress
        speed_kmh = 3.6 * distance / length * 1.3       # walking is faster than its average over the bout
        phase = stride_frequency_hz(speed_kmh) * np.clip(t - begin, 0, None)
        angles, _ = gait_angles(body, speed_kmh, phase)
        for name, angle in angles.items():
            current = motion.joint_rotvec[name][:, 1]
            motion.joint_rotvec[name][:, 1] = (1 - in_bout) * current + in_bout * angle
    motion.label += f", {bouts} stepping bouts"
