"""A whole simulated trial: a subject, a marker layout, a motion, the capture, and the ground truth beside it.

>>> import numpy as np
>>> trial = simulate_trial(seed=4, motion="gym", seconds=4.0)
>>> trial.points_mm.shape[0], trial.points_mm.shape[2]
(240, 3)
>>> int((trial.identity >= 0).sum(axis=1).max()) <= 36
True
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mocap.poi import JOINT_POIS
from mocap.simulate.body import Body, random_body
from mocap.simulate.markers import Artefacts, MarkerLayout, capture, marker_positions_mm, place_markers
from mocap.simulate.motion import (
    Motion,
    free_motion,
    gym_motion,
    head_movements,
    overhead_reaches,
    pose,
    treadmill_walk,
)

EMPTY, GHOST = -2, -1      # identity codes of a channel that holds nothing, or a ghost

UPPER_BODY = ["lower_torso", "upper_torso", "head", "upper_arm_l", "forearm_l", "hand_l", "upper_arm_r",
              "forearm_r", "hand_r"]
ONE_ARM = ["upper_torso", "upper_arm_l", "forearm_l", "hand_l"]
MARKER_SETS = {"full": None, "upper": UPPER_BODY, "arm": ONE_ARM}
MOTIONS = ("gym", "free", "walk", "reach", "head")
# The segment whose rotation turns each joint: the simulated body is rooted at the pelvis, so the waist turns the
# upper torso (the templates, rooted at the upper torso, put it at the lower torso's top).
_TURNED_BY = {**JOINT_POIS, "waist": "upper_torso"}


@dataclass
class Trial:
    """Unlabelled points as a passive optical tracker delivers them, and what they really were."""
    rate_hz: float
    points_mm: np.ndarray        # (frames, channels, 3), shuffled per frame, NaN in empty channels
    identity: np.ndarray         # (frames, channels): marker index, GHOST or EMPTY
    body: Body
    layout: MarkerLayout
    motion: Motion
    joint_centres_mm: np.ndarray  # (frames, segments, 3): each segment's proximal joint
    markers_mm: np.ndarray       # (frames, markers, 3): the captured (noisy) markers by identity


def make_motion(kind: str, body: Body, rng: np.random.Generator, seconds: float, rate_hz: float,
                speed_kmh: float = 3.0) -> Motion:
    """Any motion of `MOTIONS` by name; every one starts with a T-pose second, as calibration wants."""
    if kind == "gym":
        return gym_motion(body, rng, seconds, rate_hz)
    if kind == "free":
        return free_motion(body, rng, seconds, rate_hz)
    if kind == "walk":
        return treadmill_walk(body, speed_kmh, seconds, rate_hz)
    if kind == "reach":
        return overhead_reaches(body, rng, max(1, int(seconds // 4)), rate_hz)
    if kind == "head":
        return head_movements(body, rate_hz, seconds / 3.0)
    raise ValueError(f"unknown motion {kind!r}; choose one of {', '.join(MOTIONS)}")


def _check_joints(joints: tuple[str, ...]) -> None:
    unknown = [j for j in joints if j not in JOINT_POIS]
    if unknown:
        raise ValueError(f"unknown joint {unknown[0]!r} in still_joints; choose from {', '.join(JOINT_POIS)}")


def hold_still(motion: Motion, joints: tuple[str, ...]) -> None:
    """Keep ``joints`` (names of `mocap.poi.JOINT_POIS`) at their T-pose angle throughout ``motion``."""
    _check_joints(joints)
    for joint in joints:
        motion.joint_rotvec[_TURNED_BY[joint]][:] = 0.0
    if joints:
        motion.label += f", still: {', '.join(joints)}"


def simulate_trial(seed: int = 0, motion: str = "gym", seconds: float = 20.0, rate_hz: float = 60.0,
                   markers: int = 36, marker_set: str = "full", artefacts: Artefacts | None = None,
                   height_m: float | None = None, speed_kmh: float = 3.0,
                   fixed_markers: dict[str, int] | None = None, still_joints: tuple[str, ...] = ()) -> Trial:
    """A random subject doing ``motion``; reproducible from ``seed``. ``fixed_markers`` pins some segments'
    marker counts (see `place_markers`); ``still_joints`` (names of `mocap.poi.JOINT_POIS`: ``knee_l`` ...) never
    move, as in a patient who keeps a painful joint still, so the calibration must say they lacked motion.

    >>> trial = simulate_trial(seed=4, seconds=4.0, still_joints=("knee_l",))
    >>> float(abs(trial.motion.joint_rotvec["shank_l"]).max())
    0.0
    >>> simulate_trial(seed=4, seconds=4.0, still_joints=("knee",))
    Traceback (most recent call last):
    ...
    ValueError: unknown joint 'knee' in still_joints; choose from neck, waist, shoulder_l, elbow_l, wrist_l, \
shoulder_r, elbow_r, wrist_r, hip_l, knee_l, ankle_l, hip_r, knee_r, ankle_r"""
    _check_joints(still_joints)
    rng = np.random.default_rng(seed)
    body = random_body(rng, height_m)
    segments = MARKER_SETS[marker_set]
    total = markers if segments is None else min(markers, 4 * len(segments))     # None: the full set
    layout = place_markers(body, rng, total=total, segments=segments, fixed=fixed_markers)
    moving = make_motion(motion, body, rng, seconds, rate_hz, speed_kmh)
    hold_still(moving, still_joints)    # after the motion is drawn, so the other joints move as without it
    centres_m, rotations = pose(body, moving)
    exact = marker_positions_mm(layout, centres_m, rotations)
    captured = capture(exact, rate_hz, artefacts or Artefacts(), rng)
    points, identity = shuffle_channels(captured.positions_mm, captured.ghosts_mm, rng)
    return Trial(rate_hz, points, identity, body, layout, moving, centres_m * 1000.0, captured.positions_mm)


def shuffle_channels(markers_mm: np.ndarray, ghosts_mm: list[np.ndarray],
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Pack each frame's visible points into anonymous channels in random order, as a tracker's point cloud."""
    frames = markers_mm.shape[0]
    every = np.concatenate([markers_mm] + [g[:, None, :] for g in ghosts_mm], axis=1)
    codes = np.concatenate([np.arange(markers_mm.shape[1]), np.full(len(ghosts_mm), GHOST)])
    visible = np.isfinite(every).all(axis=2)
    channels = int(visible.sum(axis=1).max())
    points = np.full((frames, channels, 3), np.nan)
    identity = np.full((frames, channels), EMPTY)
    for f in range(frames):
        present = np.flatnonzero(visible[f])
        order = rng.permutation(present)
        points[f, :len(order)] = every[f, order]
        identity[f, :len(order)] = codes[order]
    return points, identity


def save_trial(trial: Trial, prefix: Path) -> tuple[Path, Path, Path]:
    """``PREFIX.c3d`` (the anonymous points a tracker would send: channels ``M000``..., no labels) and the truth of
    :func:`save_truth`; returns the three paths. The folder is made if missing."""
    from mocap.io import write_c3d
    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    c3d = prefix.with_name(prefix.name + ".c3d")
    write_c3d(c3d, [f"M{c:03d}" for c in range(trial.points_mm.shape[1])], trial.points_mm, trial.rate_hz)
    npz, yml = save_truth(trial, prefix)
    return c3d, npz, yml


def save_truth(trial: Trial, prefix: Path) -> tuple[Path, Path]:
    """``PREFIX.truth.npz`` (arrays) and ``PREFIX.truth.yaml`` (the subject, readable); returns both paths."""
    prefix = Path(prefix)
    npz = prefix.with_name(prefix.name + ".truth.npz")
    names = trial.body.names
    arrays: dict[str, Any] = dict(
        identity=trial.identity, markers_mm=trial.markers_mm, joint_centres_mm=trial.joint_centres_mm,
        marker_names=np.array(trial.layout.names), marker_segment=trial.layout.segment_index,
        segment_names=np.array(names), segment_parent=np.array(trial.body.parent_index()),
        **{f"angle_{name}": rot for name, rot in trial.motion.joint_rotvec.items()})
    np.savez_compressed(npz, **arrays)
    doc = {
        "format": "magupta-simulated-truth", "version": 1,
        "motion": trial.motion.label, "rate_hz": trial.rate_hz, "frames": int(trial.points_mm.shape[0]),
        "height_m": round(trial.body.height_m, 4),
        "belt_speed_kmh": trial.motion.belt_speed_kmh,
        "segments": [{"name": s.name, "parent": s.parent,
                      "offset_mm": [round(float(v) * 1000, 2) for v in s.offset_m],
                      "length_mm": round(float(np.linalg.norm(s.bone_m)) * 1000, 2),
                      "markers": [trial.layout.names[m] for m in np.flatnonzero(trial.layout.segment_index == i)]}
                     for i, s in enumerate(trial.body.segments)],
        "markers": {name: {"segment": names[int(k)], "local_mm": [round(float(v) * 1000, 2) for v in loc]}
                    for name, k, loc in zip(trial.layout.names, trial.layout.segment_index, trial.layout.local_m,
                                            strict=True)},
    }
    yml = prefix.with_name(prefix.name + ".truth.yaml")
    yml.write_text(yaml.safe_dump(doc, sort_keys=False))
    return npz, yml
