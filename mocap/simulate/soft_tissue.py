"""Soft-tissue artefact: skin (and the plates strapped on it) sliding over the bone as the joints beside it turn.

Skin motion is not noise: it follows the angles of the joints at both ends of the segment (Cappozzo et al. 1996;
Leardini et al. 2005, "Human movement analysis using stereophotogrammetry, part 3"), reaching a few millimetres on
the shank and a centimetre or more on the thigh. Here each skin marker gets a displacement, in its segment's frame,
that is a fixed random linear function of those joint angles (rotation vectors, rad), squashed by ``tanh`` so it
never exceeds the marker's amplitude (between half and all of ``amplitude_mm``). A plate moves as one piece: every
marker of a plate shares a displacement and a small rotation, so the cluster stays rigid while the bone moves
under it.

>>> import numpy as np
>>> from mocap.simulate.body import random_body
>>> from mocap.simulate.markers import place_markers
>>> from mocap.simulate.motion import gym_motion
>>> rng = np.random.default_rng(0)
>>> body = random_body(rng)
>>> layout = place_markers(body, rng)
>>> shift = skin_displacement_m(body, layout, np.full(36, -1), gym_motion(body, rng, 4.0), 8.0, rng)
>>> shift.shape, bool(np.linalg.norm(shift, axis=2).max() < 0.008)
((240, 36, 3), True)
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.simulate.body import Body
from mocap.simulate.markers import MarkerLayout
from mocap.simulate.motion import Motion

TYPICAL_ANGLE_RAD = 0.6      # joint excursion at which the skin has slid about three-quarters of its amplitude
PLATE_TURN_DEG_PER_CM = 3.0  # a plate's rotation on the skin per centimetre of its sliding (Cappozzo 1996: 2-5°)


def joint_drive(body: Body, motion: Motion, segment: int) -> np.ndarray:
    """The angles that move a segment's skin (frames, 3k): its own proximal joint and those of its children."""
    name = body.segments[segment].name
    joints = [name] if name in motion.joint_rotvec else []
    joints += [s.name for s in body.segments if s.parent == name]
    if not joints:
        return np.zeros((motion.frames, 3))
    return np.concatenate([motion.joint_rotvec[j] for j in joints], axis=1)


def _squashed(drive: np.ndarray, rng: np.random.Generator, amplitude_m: float) -> np.ndarray:
    """A random linear map of the joint angles to a 3-D slide, bounded by ``amplitude_m``."""
    weights = rng.normal(size=(drive.shape[1], 3)) / np.sqrt(drive.shape[1])
    v = drive @ weights / TYPICAL_ANGLE_RAD
    size = np.linalg.norm(v, axis=1, keepdims=True)
    scale = np.divide(np.tanh(size), size, out=np.ones_like(size), where=size > 1e-12)
    return amplitude_m * v * scale


def skin_displacement_m(body: Body, layout: MarkerLayout, plate_of: np.ndarray, motion: Motion,
                        amplitude_mm: float, rng: np.random.Generator) -> np.ndarray:
    """Each marker's slide over its bone (frames, markers, 3), metres, in its segment's T-pose frame."""
    frames, markers = motion.frames, len(layout.names)
    out = np.zeros((frames, markers, 3))
    if amplitude_mm <= 0:
        return out
    for m in np.flatnonzero(plate_of < 0):
        drive = joint_drive(body, motion, int(layout.segment_index[m]))
        out[:, m] = _squashed(drive, rng, amplitude_mm / 1000.0 * rng.uniform(0.5, 1.0))
    for plate in np.unique(plate_of[plate_of >= 0]):
        members = np.flatnonzero(plate_of == plate)
        drive = joint_drive(body, motion, int(layout.segment_index[members[0]]))
        amplitude_m = amplitude_mm / 1000.0 * rng.uniform(0.5, 1.0)
        slide = _squashed(drive, rng, amplitude_m)
        turn = _squashed(drive, rng, np.radians(PLATE_TURN_DEG_PER_CM) * amplitude_mm / 10.0)
        centre = layout.local_m[members].mean(axis=0)
        arms = layout.local_m[members] - centre
        turned = Rotation.from_rotvec(turn).as_matrix()                    # (frames, 3, 3)
        out[:, members] = slide[:, None] + np.einsum("fij,mj->fmi", turned, arms) - arms
    return out


def positions_with_skin_mm(layout: MarkerLayout, centres_m: np.ndarray, rotations: list[Rotation],
                           displacement_m: np.ndarray) -> np.ndarray:
    """Marker positions (frames, markers, 3), mm, with each marker slid by ``displacement_m`` in its segment."""
    matrices = np.stack([r.as_matrix().reshape(-1, 3, 3) for r in rotations], axis=1)   # (frames, S, 3, 3)
    seg = layout.segment_index
    local = layout.local_m[None] + displacement_m
    out = centres_m[:, seg] + np.einsum("fmij,fmj->fmi", matrices[:, seg], local)
    return out * 1000.0
