"""One KERAAL trial seen by a Kinect, an optical system (Vicon/ART) and BlazePose, aligned in time and space, and
the measures the mini-games use compared between them (the table of issue 21, item 5).

KERAAL (nguyensmai/KeraalDataset) recorded group 3's trials with three systems at once:

- **Kinect v2** (`mocap.markerless.kinect_file`): 25 joints, camera space, 30 Hz;
- **Vicon** (an optical system with 17 ART rigid targets): one row per frame, 17 × (x y z mm, qx qy qz qw). Which
  target is which is given by the dataset's ``doc/readme_files_format.txt`` (section 1.1; `VICON_TARGETS` in that
  order: right forearm, left forearm, right arm, left arm, chest, right thigh, left thigh, right shoulder, left
  shoulder, right hand, left hand, right foot, left foot, hips, head, right tibia, left tibia), and the geometry
  agrees (head highest, feet at 0.12 m, tibias 0.27 m, thighs and hips 0.6 m for the seated subject, the left
  targets at +y). Its frame is the lab's: x forward (the subject faces +x), y left, z up, mm. The rate is not
  stored; it is found here (about 60 Hz);
- **BlazePose** (MediaPipe Pose on the trial's video, KERAAL's ``get_blazepose_skeleton.py``): 33 landmarks in
  normalised image coordinates (x, y in 0..1 of the width and height, z the relative depth in units of the width).
  That script flips each image left-right before detection, so its "Left_*" landmarks are the subject's right and
  x runs mirrored: both are undone here. Its video is taken as 16:9 (1920×1080, the Kinect v2's colour camera; the
  dataset's OpenPose files, quantised to 656×368, agree), so x is scaled by 16/9 against y. It numbers only the
  frames where a person was found, so its "time" is the detection count at the video's 30 Hz.

Alignment (`compare_trial`): the **time** offset and rate of each system against the Kinect by cross-correlating
frame-independent, z-scored signals (the distances hand-hand, hand-head and hand-pelvis: no axes or units needed),
over a grid of rates and offsets; then the **space**: each system's points onto the optical system's by a
weighted, outlier-down-weighting (IRLS) rigid fit (Kinect) or similarity fit (BlazePose: its units are not
metres, and its relative depth needs a scale of its own), over all aligned frames. The comparison is therefore
in the optical lab, on the Kinect's 30 Hz time base.
The rigid fit removes any constant offset between where a Kinect joint sits and where the ART target is stuck on
the body (the targets sit on the skin, the joints inside), so the positions compared are "after the best rigid
fit": what is left is the disagreement that changes over the trial.

The measures (`MEASURES`, each system its own way, as the game would get them from it):

- ``hand_l.height_m``, ``hand_r.height_m``: the hand above the floor (the reach games' height; ART's hand target,
  Kinect's HandLeft/Right, BlazePose's middle of index and little-finger knuckles);
- ``head.flexion_deg``, ``head.lateral_deg``, ``head.rotation_deg``: the head against the upper trunk, decomposed
  as `mocap.parameters.head.head_angles_deg` does, from the trial's first half second (the neutral posture): the
  optical system from its head and chest targets' orientations; BlazePose from its ears and nose against its
  shoulders and hips; the Kinect from the Neck→Head direction against its shoulders and spine -- the Kinect gives
  the head no orientation and no face points, so it has no head **rotation** (reported as unavailable, not made up);
- ``trunk.flexion_deg``, ``trunk.lateral_deg``, ``trunk.rotation_deg``: the upper trunk against the neutral
  posture, decomposed like the head: the optical system's chest target's orientation; the others' frame of
  pelvis→chest (up) and the shoulder line (left).

`compare_trial(...).table()` returns one dict per measure and system against the optical reference: bias (mean
difference), RMS difference, correlation, both systems' range (5th-95th percentile) and peak (the game's reach height
is the peak); positions add ``position.<point>_m`` rows (the RMS distance after the fit). `format_table` makes it
Markdown for the docs; ``python -m mocap.markerless.keraal FOLDER`` prints it as JSON.

>>> VICON_TARGETS[14], VICON_TARGETS[4], len(VICON_TARGETS)
('head', 'chest', 17)
>>> import numpy as np
>>> t = np.arange(0, 8, 1 / 30)
>>> reference = np.column_stack([np.sin(1.3 * t) ** 3, np.cos(0.7 * t)])         # a 30 Hz recording's signals
>>> other_t = np.arange(0, 8, 1 / 60)                                            # the same, 60 Hz, started 0.4 s late
>>> other = np.column_stack([np.sin(1.3 * (other_t + 0.4)) ** 3, np.cos(0.7 * (other_t + 0.4))])
>>> sync = find_sync(t, reference, np.arange(len(other_t)), other, rates_hz=np.arange(55.0, 65.0, 1.0),
...                  offsets_s=np.arange(-1.0, 1.0, 1 / 30))
>>> sync.rate_hz, round(sync.offset_s, 3), sync.correlation > 0.99
(60.0, 0.4, True)
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from mocap.horn import align
from mocap.markerless.joints import KINECT_V2_25, MEDIAPIPE_33
from mocap.markerless.kinect_file import KINECT_RATE_HZ, KinectRecording, read_kinect_file
from mocap.parameters.head import head_angles_deg

VICON_TARGETS: tuple[str, ...] = (
    "forearm_r", "forearm_l", "arm_r", "arm_l", "chest", "thigh_r", "thigh_l", "shoulder_r", "shoulder_l", "hand_r",
    "hand_l", "foot_r", "foot_l", "hips", "head", "tibia_r", "tibia_l")
VICON_ROW_VALUES = len(VICON_TARGETS) * 7
BLAZEPOSE_ASPECT = 16.0 / 9.0        # the video's width / height (see the module docstring)
VIDEO_RATE_HZ = 30.0
NEUTRAL_S = 0.5                      # the first half second of the aligned trial is the neutral posture
# The points the three systems share (the optical targets' names); the fits and the position rows use them.
POINTS: tuple[str, ...] = (
    "head", "chest", "hips", "shoulder_l", "shoulder_r", "arm_l", "arm_r", "forearm_l", "forearm_r", "hand_l",
    "hand_r", "thigh_l", "thigh_r", "tibia_l", "tibia_r", "foot_l", "foot_r")
MEASURES: tuple[tuple[str, str], ...] = (
    ("hand_l.height_m", "m"), ("hand_r.height_m", "m"), ("head.flexion_deg", "deg"), ("head.lateral_deg", "deg"),
    ("head.rotation_deg", "deg"), ("trunk.flexion_deg", "deg"), ("trunk.lateral_deg", "deg"),
    ("trunk.rotation_deg", "deg"))
KINECT_NO_HEAD_ROTATION = ("the Kinect v2 gives the head no orientation and no face points: axial head rotation "
                           "cannot be measured from it")
ROW_NOTES = {
    ("kinect", "head.flexion_deg"): "from the Neck→Head direction against the shoulders (no head orientation)",
    ("kinect", "head.lateral_deg"): "from the Neck→Head direction: a turned trunk or head reads as a sideways tilt",
    ("kinect", "trunk.rotation_deg"): "the shoulder line: the far shoulder is inferred when the trunk turns away",
    ("blazepose", "head.rotation_deg"): "ears and nose in the image plane",
    ("blazepose", "trunk.rotation_deg"): "the shoulder line in the image plane (its stored depth carries nothing)",
}


class KeraalError(ValueError):
    """A KERAAL file we cannot use; the text names the file, the line or field and the fix."""


# --- the files ---------------------------------------------------------------------------------------------------

@dataclass
class ViconRecording:
    name: str
    positions_m: np.ndarray          # (F, 17, 3) lab (x forward, y left, z up), NaN where lost
    orientations_xyzw: np.ndarray    # (F, 17, 4), NaN where lost

    @property
    def frames(self) -> int:
        return int(self.positions_m.shape[0])


def read_vicon_file(path: Path | str) -> ViconRecording:
    """KERAAL's Vicon file: one frame per line, 17 targets × (x y z mm, qx qy qz qw)."""
    path = Path(path)
    if not path.is_file():
        raise KeraalError(f"{path}: no such file; fix: give KERAAL's G3-Vicon-*.txt")
    rows = []
    for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        fields = line.replace(",", " ").split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != VICON_ROW_VALUES:
            raise KeraalError(f"{path}: line {number}: {len(fields)} numbers, a KERAAL Vicon row has "
                              f"{VICON_ROW_VALUES} (17 targets × x y z qx qy qz qw); fix: give one frame per line")
        rows.append([_number(f) for f in fields])
    if not rows:
        raise KeraalError(f"{path}: no frames; fix: give KERAAL's G3-Vicon-*.txt, one frame per line")
    data = np.array(rows, dtype=float).reshape(len(rows), len(VICON_TARGETS), 7)
    positions = data[:, :, :3] / 1000.0
    quaternions = data[:, :, 3:].copy()
    lost = ~np.isfinite(data).all(axis=2) | (np.abs(data[:, :, :3]).sum(axis=2) == 0.0)
    norms = np.linalg.norm(np.nan_to_num(quaternions), axis=2)
    lost |= norms < 0.5
    positions[lost] = np.nan
    quaternions[lost] = np.nan
    quaternions[~lost] /= norms[~lost][:, None]
    return ViconRecording(str(path), positions, quaternions)


@dataclass
class BlazePoseRecording:
    name: str
    frames: np.ndarray               # (F,) the file's frame numbers (1, 2, ...: detections counted)
    landmarks: np.ndarray            # (F, 33, 3) as written (normalised, mirrored: see the module docstring)


def read_blazepose_json(path: Path | str) -> BlazePoseRecording:
    """KERAAL's BlazePose JSON: ``{"positions": {frame: {Landmark_name: [x, y, z]}}}``; a landmark missing or not
    three numbers is NaN for that frame."""
    path = Path(path)
    if not path.is_file():
        raise KeraalError(f"{path}: no such file; fix: give KERAAL's G3-BP-*.json")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise KeraalError(f"{path}: not JSON ({error}); fix: give KERAAL's G3-BP-*.json") from None
    positions = data.get("positions") if isinstance(data, dict) else None
    if not isinstance(positions, dict) or not positions:
        raise KeraalError(f"{path}: field 'positions': missing or empty; fix: give a file of the form "
                          "{\"positions\": {\"1.0\": {\"Nose\": [x, y, z], ...}, ...}}")
    names = {name.lower(): k for k, name in enumerate(MEDIAPIPE_33)}
    frames, rows = [], []
    for key, joints in positions.items():
        try:
            frame = float(key)
        except ValueError:
            raise KeraalError(f"{path}: positions[{key!r}]: not a frame number; fix: key frames by their number, "
                              "e.g. \"1.0\"") from None
        row = np.full((len(MEDIAPIPE_33), 3), np.nan)
        if isinstance(joints, dict):
            for name, value in joints.items():
                k = names.get(str(name).lower())
                if k is not None and isinstance(value, list) and len(value) == 3:
                    row[k] = [_number(str(v)) for v in value]
        frames.append(frame)
        rows.append(row)
    order = np.argsort(frames)
    return BlazePoseRecording(str(path), np.asarray(frames)[order], np.stack(rows)[order])


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


# --- each system's points, measures' raw material ----------------------------------------------------------------

@dataclass
class Track:
    """One system's view of the trial in its own frame and units: the shared `POINTS` (F, 3), times (F,) on its
    own clock, and what it has for the head (orientations or face points)."""
    system: str
    time_s: np.ndarray
    points: dict[str, np.ndarray]
    rotations: dict[str, Rotation] = field(default_factory=dict)     # optical: chest and head targets
    face: dict[str, np.ndarray] = field(default_factory=dict)        # BlazePose: nose, ear_l, ear_r
    neck: np.ndarray | None = None                                   # Kinect: its Neck joint (head flexion)


def kinect_track(recording: KinectRecording) -> Track:
    k = {name: i for i, name in enumerate(KINECT_V2_25)}
    p = recording.positions_m

    def mid(a: str, b: str) -> np.ndarray:
        return np.asarray((p[:, k[a]] + p[:, k[b]]) / 2.0)

    points = {"head": p[:, k["Head"]], "chest": p[:, k["SpineShoulder"]], "hips": p[:, k["SpineBase"]]}
    for side, name in (("l", "Left"), ("r", "Right")):
        points[f"shoulder_{side}"] = p[:, k[f"Shoulder{name}"]]
        points[f"arm_{side}"] = mid(f"Shoulder{name}", f"Elbow{name}")
        points[f"forearm_{side}"] = mid(f"Elbow{name}", f"Wrist{name}")
        points[f"hand_{side}"] = p[:, k[f"Hand{name}"]]
        points[f"thigh_{side}"] = mid(f"Hip{name}", f"Knee{name}")
        points[f"tibia_{side}"] = mid(f"Knee{name}", f"Ankle{name}")
        points[f"foot_{side}"] = p[:, k[f"Foot{name}"]]
    time_s = np.arange(recording.frames) / recording.rate_hz
    return Track("kinect", time_s, {n: np.asarray(v, dtype=float) for n, v in points.items()},
                 neck=np.asarray(p[:, k["Neck"]], dtype=float))


def arm_targets(recording: ViconRecording) -> tuple[dict[str, int], list[str]]:
    """Target name -> column, with each side's upper-arm and forearm targets told apart by geometry: the upper-arm
    target is the one nearer the shoulder target, the forearm's the one nearer the hand's (median distances over
    the trial). Returns the mapping and a sentence per side where the file's order disagrees with the
    documentation's (in the published RTK trial G3-…-P1T1 the left side's are swapped: "left forearm" is 27 cm from
    the left shoulder and 43 cm from the hand)."""
    index = {name: i for i, name in enumerate(VICON_TARGETS)}
    notes = []
    p = recording.positions_m

    def distance(a: int, b: int) -> float:
        d = np.linalg.norm(p[:, a] - p[:, b], axis=1)
        return float(np.nanmedian(d)) if np.isfinite(d).any() else math.nan

    for side in ("l", "r"):
        arm, forearm = index[f"arm_{side}"], index[f"forearm_{side}"]
        shoulder, hand = index[f"shoulder_{side}"], index[f"hand_{side}"]
        documented = distance(shoulder, arm) + distance(hand, forearm)
        swapped = distance(shoulder, forearm) + distance(hand, arm)
        if swapped < documented:
            index[f"arm_{side}"], index[f"forearm_{side}"] = forearm, arm
            notes.append(f"{'left' if side == 'l' else 'right'} arm/forearm targets swapped against the documented "
                         f"order (target {forearm} is {distance(shoulder, forearm) * 100:.0f} cm from the shoulder, "
                         f"target {arm} {distance(hand, arm) * 100:.0f} cm from the hand)")
    return index, notes


def vicon_track(recording: ViconRecording) -> Track:
    """The optical targets (arm and forearm told apart by `arm_targets`); times are frame numbers (its rate is
    found by `find_sync`)."""
    index, _ = arm_targets(recording)
    points = {name: recording.positions_m[:, index[name]] for name in POINTS}
    rotations = {}
    for name in ("chest", "head"):
        q = recording.orientations_xyzw[:, index[name]]
        rotations[name] = Rotation.from_quat(np.where(np.isfinite(q), q, [0.0, 0.0, 0.0, 1.0]))
    return Track("vicon", np.arange(recording.frames, dtype=float), points, rotations)


def blazepose_track(recording: BlazePoseRecording) -> Track:
    """BlazePose in a camera-like frame (x right, y down, z away; units of the image height), mirror and sides
    undone; times are detection counts (the rate is found by `find_sync`)."""
    mp = {name: i for i, name in enumerate(MEDIAPIPE_33)}
    raw = recording.landmarks
    xyz = np.stack([(1.0 - raw[:, :, 0]) * BLAZEPOSE_ASPECT, raw[:, :, 1], raw[:, :, 2] * BLAZEPOSE_ASPECT], axis=2)
    swapped = [mp[_other_side(name)] for name in MEDIAPIPE_33]       # the file's "left" is the subject's right
    xyz = xyz[:, swapped]

    def at(name: str) -> np.ndarray:
        return np.asarray(xyz[:, mp[name]])

    def mid(a: str, b: str) -> np.ndarray:
        return (at(a) + at(b)) / 2.0

    points = {"head": mid("left_ear", "right_ear"), "chest": mid("left_shoulder", "right_shoulder"),
              "hips": mid("left_hip", "right_hip")}
    for side, name in (("l", "left"), ("r", "right")):
        points[f"shoulder_{side}"] = at(f"{name}_shoulder")
        points[f"arm_{side}"] = mid(f"{name}_shoulder", f"{name}_elbow")
        points[f"forearm_{side}"] = mid(f"{name}_elbow", f"{name}_wrist")
        points[f"hand_{side}"] = mid(f"{name}_index", f"{name}_pinky")
        points[f"thigh_{side}"] = mid(f"{name}_hip", f"{name}_knee")
        points[f"tibia_{side}"] = mid(f"{name}_knee", f"{name}_ankle")
        points[f"foot_{side}"] = at(f"{name}_foot_index")
    face = {"nose": at("nose"), "ear_l": at("left_ear"), "ear_r": at("right_ear")}
    return Track("blazepose", recording.frames - recording.frames[0], points, face=face)


def _other_side(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    if name.endswith("_left"):
        return name[:-5] + "_right"
    if name.endswith("_right"):
        return name[:-6] + "_left"
    return name


# --- time -------------------------------------------------------------------------------------------------------

SYNC_PAIRS = (("hand_l", "hand_r"), ("hand_l", "head"), ("hand_r", "head"), ("hand_l", "hips"), ("hand_r", "hips"),
              ("forearm_l", "forearm_r"))


def sync_signals(track: Track, planar: bool = False) -> np.ndarray:
    """(F, 6) frame- and unit-free signals for the time alignment: distances hand-hand, hands-head, hands-pelvis,
    forearm-forearm, each z-scored (so a system's axes, units and scale do not matter; NaN becomes 0, the mean).
    ``planar``: in the image plane (x/z, y/z of a camera-space track; x, y of BlazePose's), for a system whose
    depth is poor -- BlazePose against the Kinect, whose colour camera filmed its video."""
    p = track.points
    if planar:
        if track.system == "blazepose":
            p = {n: v[:, :2] for n, v in p.items()}
        else:
            p = {n: v[:, :2] / v[:, 2:3] for n, v in p.items()}
    columns = [np.linalg.norm(p[a] - p[b], axis=1) for a, b in SYNC_PAIRS]
    out = np.column_stack(columns)
    out = (out - np.nanmean(out, axis=0)) / np.maximum(np.nanstd(out, axis=0), 1e-12)
    return np.nan_to_num(out, nan=0.0)


@dataclass
class Sync:
    rate_hz: float                  # the other system's frame rate
    offset_s: float                 # its frame 0 at this time on the reference's clock
    correlation: float              # of the signals over the overlap


def find_sync(reference_time_s: np.ndarray, reference: np.ndarray, frames: np.ndarray, signals: np.ndarray,
              rates_hz: Sequence[float] | np.ndarray, offsets_s: np.ndarray | None = None,
              min_overlap: float = 0.5) -> Sync:
    """The rate and offset putting ``signals`` (at ``frames``, counted on its own clock) best onto ``reference`` (at
    ``reference_time_s``): time = frame / rate + offset maximising the mean correlation of the columns over the
    overlap (at least ``min_overlap`` of the reference). A coarse grid, then a finer one around the best."""
    ref_t = np.asarray(reference_time_s, dtype=float)
    duration = float(ref_t[-1] - ref_t[0])
    rates = np.asarray(rates_hz, dtype=float)
    if offsets_s is None:
        offsets_s = np.arange(-duration / 2.0, duration / 2.0, 1.0 / 120.0)
    best = _grid(ref_t, reference, frames, signals, rates, offsets_s, min_overlap)
    step_rate = float(np.median(np.diff(rates))) if len(rates) > 1 else 0.0
    fine_rates = np.linspace(best.rate_hz - step_rate, best.rate_hz + step_rate, 21) if step_rate else rates
    fine_offsets = np.linspace(best.offset_s - 1 / 60.0, best.offset_s + 1 / 60.0, 21)
    fine = _grid(ref_t, reference, frames, signals, fine_rates[fine_rates > 0], fine_offsets, min_overlap)
    # The fine grid's steps are below what the signals can tell apart: keep the coarse point unless it is better.
    return fine if fine.correlation > best.correlation + 1e-6 else best


def _grid(ref_t: np.ndarray, reference: np.ndarray, frames: np.ndarray, signals: np.ndarray, rates: np.ndarray,
          offsets: np.ndarray, min_overlap: float) -> Sync:
    best = Sync(float(rates[0]), float(offsets[0]), -np.inf)
    frames = np.asarray(frames, dtype=float)
    needed = min_overlap * len(ref_t)
    for rate in rates:
        own_t = frames / rate
        for offset in offsets:
            shifted = own_t + offset
            inside = (ref_t >= shifted[0]) & (ref_t <= shifted[-1])
            if inside.sum() < needed:
                continue
            at = ref_t[inside]
            # Linear interpolation of every column at once (the same positions for all of them).
            j = np.clip(np.searchsorted(shifted, at), 1, len(shifted) - 1)
            w = ((at - shifted[j - 1]) / np.maximum(shifted[j] - shifted[j - 1], 1e-12))[:, None]
            b = signals[j - 1] * (1.0 - w) + signals[j] * w
            a = reference[inside]
            a = a - a.mean(axis=0)
            b = b - b.mean(axis=0)
            norm = np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0))
            valid = norm > 1e-12
            if not valid.any():
                continue
            score = float(np.mean((a * b).sum(axis=0)[valid] / norm[valid]))
            if score > best.correlation:
                best = Sync(float(rate), float(offset), score)
    return best


# --- space ------------------------------------------------------------------------------------------------------

@dataclass
class Fit:
    rotation: np.ndarray            # (3, 3) own -> lab
    translation_m: np.ndarray       # (3,)
    scale: float                    # 1 for a rigid fit
    rms_m: float                    # of the points after the fit (inliers and outliers)
    depth_scale: float = 1.0        # the own z axis's extra scale (BlazePose's relative depth is not x's scale)

    def apply(self, points: np.ndarray) -> np.ndarray:
        own = points * [1.0, 1.0, self.depth_scale]
        return np.asarray(self.scale * own @ self.rotation.T + self.translation_m)


DEPTH_SCALES = np.round(np.arange(0.0, 1.51, 0.05), 2)      # 0: the depth is worth nothing


def fit_points(own: np.ndarray, lab: np.ndarray, scale: bool = False, iterations: int = 10,
               depth_scale: bool = False) -> Fit:
    """lab ≈ s R own + t over (n, 3) pairs (NaN rows ignored), outliers down-weighted (Huber-like IRLS with a
    scale from the median residual). ``depth_scale``: also a scale k of own's z axis (lab ≈ s R diag(1, 1, k)
    own + t), the best of `DEPTH_SCALES` by the median residual -- for an image-based pose whose depth is
    relative (on KERAAL's video the best is 0: BlazePose's stored z only adds error, so it is compared in the image
    plane, scaled to metres)."""
    if depth_scale:
        fits = [fit_points(own * [1.0, 1.0, k], lab, scale, iterations) for k in DEPTH_SCALES]
        medians = [_median_residual(f, own * [1.0, 1.0, k], lab) for f, k in zip(fits, DEPTH_SCALES, strict=True)]
        best = int(np.argmin(medians))
        found = fits[best]
        return Fit(found.rotation, found.translation_m, found.scale, found.rms_m, float(DEPTH_SCALES[best]))
    ok = np.isfinite(own).all(axis=1) & np.isfinite(lab).all(axis=1)
    a, b = own[ok], lab[ok]
    if len(a) < 3:
        raise KeraalError(f"fit: {len(a)} point pairs seen by both systems, at least 3 needed; fix: check that the "
                          "files are the same trial")
    weights = np.ones(len(a))
    s = 1.0
    rotation, translation = np.eye(3), np.zeros(3)
    for _ in range(iterations):
        if scale:
            centre_a = np.average(a, axis=0, weights=weights)
            centre_b = np.average(b, axis=0, weights=weights)
            rot = align((a - centre_a)[None], (b - centre_b)[None], weights[None])[0][0]
            rotated = (a - centre_a) @ rot.T
            s = float(np.sum(weights[:, None] * rotated * (b - centre_b)) / np.sum(weights[:, None] * rotated ** 2))
            rotation, translation = rot, centre_b - s * rot @ centre_a
        else:
            r, t = align(a[None], b[None], weights[None])
            rotation, translation = r[0], t[0]
        residual = np.linalg.norm(s * a @ rotation.T + translation - b, axis=1)
        limit = max(1.5 * float(np.median(residual)), 1e-6)
        weights = np.where(residual <= limit, 1.0, limit / np.maximum(residual, 1e-12))
    residual = np.linalg.norm(s * a @ rotation.T + translation - b, axis=1)
    return Fit(rotation, translation, s, float(np.sqrt(np.mean(residual ** 2))))


def _median_residual(fit: Fit, own: np.ndarray, lab: np.ndarray) -> float:
    residual = np.linalg.norm(fit.apply(own) - lab, axis=1)
    return float(np.nanmedian(residual))


# --- the measures -----------------------------------------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v / np.linalg.norm(v, axis=-1, keepdims=True))


def _frames(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(F, 3, 3) frames with columns forward, left, up from a left and an up direction (up kept, left made
    orthogonal to it)."""
    up = _unit(up)
    left = _unit(left - np.sum(left * up, axis=1, keepdims=True) * up)
    forward = np.cross(left, up)
    return np.stack([forward, left, up], axis=2)


def _relative_to_neutral(frames: np.ndarray | Rotation, neutral: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotations since the neutral posture: R_t R_0ᵀ (R_0 the mean over the neutral frames)."""
    matrices = frames.as_matrix() if isinstance(frames, Rotation) else frames
    ok = neutral & np.isfinite(matrices).all(axis=(1, 2))
    mean = Rotation.from_matrix(matrices[ok]).mean().as_matrix()
    return np.asarray(matrices @ mean.T)


def measures(track_lab: Track, neutral: np.ndarray, body_axes: np.ndarray) -> dict[str, np.ndarray]:
    """Each `MEASURES` entry (F,) for a track already in the lab (m); NaN where the system cannot give it."""
    p = track_lab.points
    frames = len(track_lab.time_s)
    out: dict[str, np.ndarray] = {"hand_l.height_m": p["hand_l"][:, 2], "hand_r.height_m": p["hand_r"][:, 2]}
    # The upper trunk: pelvis -> chest up, the shoulder line left (every system has these points); the optical
    # system's chest target has its own orientation, which is better than a line between two skin targets (the
    # chest's on the sternum, the hips' on the sacrum: that line leans forward, and turning it reads as tilting).
    trunk_up = p["chest"] - p["hips"]
    trunk_left = p["shoulder_l"] - p["shoulder_r"]
    torso = _frames(trunk_left, trunk_up)
    if track_lab.rotations:
        torso_r: np.ndarray | Rotation = track_lab.rotations["chest"]
        head_r: np.ndarray | Rotation = track_lab.rotations["head"]
        rotation_ok = True
    elif track_lab.face:
        # The head against the trunk, each system its own way: BlazePose from its ears and nose ...
        face = track_lab.face
        ears = (face["ear_l"] + face["ear_r"]) / 2.0
        head_left = face["ear_l"] - face["ear_r"]
        head_forward = face["nose"] - ears
        head_up = np.cross(head_forward, head_left)
        torso_r, head_r = torso, _frames(head_left, head_up)
        rotation_ok = True
    else:
        # ... the Kinect from its Neck -> Head direction alone (no twist about it: no head rotation).
        neck = track_lab.neck if track_lab.neck is not None else p["chest"]
        head_up = p["head"] - neck
        torso_r, head_r = torso, _frames(trunk_left, head_up)
        rotation_ok = False
    torso_t, head_t = _relative_to_neutral(torso_r, neutral), _relative_to_neutral(head_r, neutral)
    trunk = np.full((frames, 3), np.nan)
    angles = np.full((frames, 3), np.nan)
    for k in range(frames):
        if np.isfinite(torso_t[k]).all():
            # The trunk against the lab since the neutral posture, decomposed as the head is (flexion, lateral,
            # rotation about the body's left, forward and up axes).
            trunk[k] = head_angles_deg(np.eye(3), torso_t[k], body_axes)
            if np.isfinite(head_t[k]).all():
                angles[k] = head_angles_deg(torso_t[k], head_t[k], body_axes)
    out["trunk.flexion_deg"], out["trunk.lateral_deg"] = trunk[:, 0], trunk[:, 1]
    out["trunk.rotation_deg"] = np.degrees(np.unwrap(np.radians(trunk[:, 2])))
    out["head.flexion_deg"], out["head.lateral_deg"] = angles[:, 0], angles[:, 1]
    out["head.rotation_deg"] = angles[:, 2] if rotation_ok else np.full(frames, np.nan)
    return out


# --- the comparison ---------------------------------------------------------------------------------------------

@dataclass
class TrialComparison:
    trial: str
    time_s: np.ndarray                                   # the Kinect's clock, where all systems overlap
    sync: dict[str, Sync]                                # system -> against the Kinect
    fits: dict[str, Fit]                                 # system -> into the optical lab
    points: dict[str, dict[str, np.ndarray]]             # system -> point -> (F, 3) lab m
    series: dict[str, dict[str, np.ndarray]]             # system -> measure -> (F,)
    reference: str = "vicon"
    notes: dict[str, str] = field(default_factory=dict)

    def kinect_placement(self) -> dict[str, Any]:
        """Where the Kinect stood in the optical lab (m, deg: yaw about z, 0 along +x; pitch up positive), from the
        rigid fit: its own tilt, which the recording does not store."""
        fit = self.fits["kinect"]
        forward = fit.rotation @ [0.0, 0.0, 1.0]          # the Kinect's optical axis (camera-space z)
        up = fit.rotation @ [0.0, 1.0, 0.0]
        return {"position_m": [round(float(v), 3) for v in fit.translation_m],
                "yaw_deg": round(math.degrees(math.atan2(forward[1], forward[0])), 2),
                "pitch_deg": round(math.degrees(math.asin(float(np.clip(forward[2], -1, 1)))), 2),
                "up_tilt_deg": round(math.degrees(math.acos(float(np.clip(up[2], -1, 1)))), 2),
                "fit_rms_m": round(fit.rms_m, 4)}

    def table(self) -> list[dict[str, Any]]:
        """One row per measure (and shared point) and system, against the optical reference."""
        rows: list[dict[str, Any]] = []
        reference = self.series[self.reference]
        for system in (s for s in self.series if s != self.reference):
            for measure, unit in MEASURES:
                a, b = reference[measure], self.series[system][measure]
                row = _row(measure, unit, system, self.reference, a, b,
                           KINECT_NO_HEAD_ROTATION if system == "kinect" and measure == "head.rotation_deg" else "")
                if not row["note"]:
                    row["note"] = ROW_NOTES.get((system, measure), "")
                rows.append(row)
            for point in POINTS:
                rows.append(self._position_row(system, point))
        return rows

    def _position_row(self, system: str, point: str) -> dict[str, Any]:
        """How far the system puts ``point`` from the optical system: after the fit (``rms``, ``median``, ``p95``)
        and with the point's own constant offset taken out (``rms_about_mean``: a Kinect joint sits inside the
        limb, the ART target on its skin; what the games feel is the part that changes)."""
        difference = self.points[system][point] - self.points[self.reference][point]
        ok = np.isfinite(difference).all(axis=1)
        row: dict[str, Any] = {"measure": f"position.{point}_m", "unit": "m", "system": system,
                               "reference": self.reference, "frames": int(ok.sum()),
                               "note": "after the best rigid fit" if system == "kinect" else
                               "after the best similarity fit, its depth scaled apart (BlazePose has no metric "
                               "scale)"}
        if ok.sum() < 3:
            row.update({"rms": None, "median": None, "p95": None, "rms_about_mean": None})
            return row
        distance = np.linalg.norm(difference[ok], axis=1)
        varying = np.linalg.norm(difference[ok] - difference[ok].mean(axis=0), axis=1)
        row.update({"rms": _round(float(np.sqrt(np.mean(distance ** 2))), 4),
                    "median": _round(float(np.median(distance)), 4),
                    "p95": _round(float(np.percentile(distance, 95)), 4),
                    "rms_about_mean": _round(float(np.sqrt(np.mean(varying ** 2))), 4)})
        return row

    def summary(self) -> dict[str, Any]:
        return {"trial": self.trial, "frames": int(len(self.time_s)),
                "duration_s": round(float(np.ptp(self.time_s)), 3),
                "sync": {s: {"rate_hz": round(v.rate_hz, 2), "offset_s": round(v.offset_s, 3),
                             "correlation": round(v.correlation, 3)} for s, v in self.sync.items()},
                "fits": {s: {"scale": round(f.scale, 4), "depth_scale": f.depth_scale, "rms_m": round(f.rms_m, 4)}
                         for s, f in self.fits.items()},
                "kinect_placement": self.kinect_placement(), "notes": self.notes}


def _round(value: float, digits: int) -> float | None:
    return None if not math.isfinite(value) else round(value, digits) + 0.0


def _row(measure: str, unit: str, system: str, reference: str, a: np.ndarray, b: np.ndarray,
         unavailable: str) -> dict[str, Any]:
    digits = 3 if unit == "m" else 1
    ok = np.isfinite(a) & np.isfinite(b)
    row: dict[str, Any] = {"measure": measure, "unit": unit, "system": system, "reference": reference,
                           "frames": int(ok.sum())}
    if unavailable or ok.sum() < 3:
        row.update({"bias": None, "rms": None, "r": None, "range_reference": None, "range_system": None,
                    "peak_reference": None, "peak_system": None,
                    "note": unavailable or "fewer than 3 frames where both systems give it"})
        return row
    difference = b[ok] - a[ok]

    def spread(x: np.ndarray) -> float:
        return float(np.percentile(x, 95) - np.percentile(x, 5))

    def peak(x: np.ndarray) -> float:
        return float(x[np.argmax(np.abs(x))]) if unit == "deg" else float(np.max(x))

    r = float(np.corrcoef(a[ok], b[ok])[0, 1]) if np.std(a[ok]) > 0 and np.std(b[ok]) > 0 else math.nan
    row.update({"bias": _round(float(np.mean(difference)), digits),
                "rms": _round(float(np.sqrt(np.mean(difference ** 2))), digits), "r": _round(r, 3),
                "range_reference": _round(spread(a[ok]), digits), "range_system": _round(spread(b[ok]), digits),
                "peak_reference": _round(peak(a[ok]), digits), "peak_system": _round(peak(b[ok]), digits),
                "note": ""})
    return row


def compare_trial(kinect_path: Path | str, vicon_path: Path | str, blazepose_path: Path | str | None = None,
                  trial: str = "") -> TrialComparison:
    """The same trial from the three systems (BlazePose optional), aligned; see the module docstring."""
    kinect = kinect_track(read_kinect_file(kinect_path))
    vicon = read_vicon_file(vicon_path)
    tracks = {"vicon": vicon_track(vicon)}
    if blazepose_path is not None:
        tracks["blazepose"] = blazepose_track(read_blazepose_json(blazepose_path))
    sync: dict[str, Sync] = {}
    for system, track in tracks.items():
        planar = system == "blazepose"
        # The optical system's rate is unknown (KERAAL's files do not say); the video's is 30 Hz give or take.
        rates = np.arange(20.0, 130.0, 1.0) if system == "vicon" else np.arange(27.0, 33.01, 0.5)
        sync[system] = find_sync(kinect.time_s, sync_signals(kinect, planar), track.time_s,
                                 sync_signals(track, planar), rates,
                                 offsets_s=np.arange(-2.0, 2.0, 1.0 / KINECT_RATE_HZ))
    # The comparison's time base: the Kinect's frames every system covers.
    start = max(s.offset_s for s in sync.values())
    end = min(s.offset_s + (tracks[n].time_s[-1]) / s.rate_hz for n, s in sync.items())
    keep = (kinect.time_s >= start) & (kinect.time_s <= end)
    time_s = kinect.time_s[keep]
    resampled = {"kinect": _take(kinect, keep)}
    for system, track in tracks.items():
        resampled[system] = _resample(track, time_s, sync[system])
    # Space: every system into the optical lab.
    lab = resampled["vicon"]
    stacked_lab = np.concatenate([lab.points[p] for p in POINTS])
    fits = {"vicon": Fit(np.eye(3), np.zeros(3), 1.0, 0.0)}
    for system in (s for s in resampled if s != "vicon"):
        own = np.concatenate([resampled[system].points[p] for p in POINTS])
        fits[system] = fit_points(own, stacked_lab, scale=system == "blazepose", depth_scale=system == "blazepose")
    in_lab = {s: _transformed(t, fits[s]) for s, t in resampled.items()}
    neutral = time_s <= time_s[0] + NEUTRAL_S
    body_axes = _body_axes(in_lab["vicon"], neutral)
    series = {s: measures(t, neutral, body_axes) for s, t in in_lab.items()}
    notes = {"time_base": "the Kinect's 30 Hz frames that every system covers",
             "neutral": f"the first {NEUTRAL_S:g} s of that span (angles are changes from it)",
             "vicon_targets": "KeraalDataset doc/readme_files_format.txt 1.1 (order of the 17 ART targets)",
             "blazepose": "mirror and sides undone; 16:9 video assumed; a similarity fit with its own depth scale "
                          "gives it metres"}
    swaps = arm_targets(vicon)[1]
    if swaps:
        notes["vicon_target_check"] = "; ".join(swaps)
    return TrialComparison(trial or Path(kinect_path).stem, time_s, sync, fits,
                           {s: t.points for s, t in in_lab.items()}, series, notes=notes)


def _take(track: Track, keep: np.ndarray) -> Track:
    return Track(track.system, track.time_s[keep], {n: v[keep] for n, v in track.points.items()},
                 {n: r[np.flatnonzero(keep)] for n, r in track.rotations.items()},
                 {n: v[keep] for n, v in track.face.items()}, None if track.neck is None else track.neck[keep])


def _resample(track: Track, time_s: np.ndarray, sync: Sync) -> Track:
    own_t = track.time_s / sync.rate_hz + sync.offset_s

    def at(values: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(time_s, own_t, values[:, c], left=np.nan, right=np.nan) for c in range(3)])

    rotations = {}
    for name, rotation in track.rotations.items():
        rotations[name] = Slerp(own_t, rotation)(np.clip(time_s, own_t[0], own_t[-1]))
    return Track(track.system, time_s.copy(), {n: at(v) for n, v in track.points.items()}, rotations,
                 {n: at(v) for n, v in track.face.items()}, None if track.neck is None else at(track.neck))


def _transformed(track: Track, fit: Fit) -> Track:
    rotations = {n: Rotation.from_matrix(fit.rotation) * r for n, r in track.rotations.items()}
    return Track(track.system, track.time_s, {n: fit.apply(v) for n, v in track.points.items()}, rotations,
                 {n: fit.apply(v) for n, v in track.face.items()},
                 None if track.neck is None else fit.apply(track.neck))


def _body_axes(lab: Track, neutral: np.ndarray) -> np.ndarray:
    """The subject's forward, left, up (columns) in the neutral posture: left along the optical shoulder line,
    level; up the lab's z."""
    left = np.nanmean((lab.points["shoulder_l"] - lab.points["shoulder_r"])[neutral], axis=0)
    left[2] = 0.0
    left /= np.linalg.norm(left)
    up = np.array([0.0, 0.0, 1.0])
    return np.column_stack([np.cross(left, up), left, up])


def keraal_files(folder: Path | str, exercise: str = "RTK", trial: str = "P1T1") -> dict[str, Path]:
    """The three files of one trial in a folder of KERAAL files (the dataset's own names, with or
    without a ``keraal_`` prefix); missing ones are left out."""
    folder = Path(folder)
    out = {}
    for system, pattern in (("kinect", "G3-Kinect-{e}-{t}-*.txt"), ("vicon", "G3-Vicon-{e}-{t}-*.txt"),
                            ("blazepose", "G3-BP-{e}-{t}-*.json")):
        found = sorted(folder.glob(pattern.format(e=exercise, t=trial))) + \
            sorted(folder.glob("keraal_" + pattern.format(e=exercise, t=trial)))
        if found:
            out[system] = found[0]
    return out


def compare_folder(folder: Path | str, exercise: str = "RTK", trial: str = "P1T1") -> TrialComparison:
    files = keraal_files(folder, exercise, trial)
    missing = [s for s in ("kinect", "vicon") if s not in files]
    if missing:
        raise KeraalError(f"{folder}: no {' or '.join(missing)} file for {exercise} {trial}; fix: give the folder "
                          "with KERAAL's G3-Kinect-*, G3-Vicon-* (and G3-BP-*) files of that trial")
    return compare_trial(files["kinect"], files["vicon"], files.get("blazepose"), f"{exercise}-{trial}")


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The measure rows as a Markdown table (position rows are left to the JSON)."""
    lines = ["| measure | system | frames | bias | RMS | r | range (ref / sys) | peak (ref / sys) | note |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]

    def show(value: Any) -> str:
        return "–" if value is None else f"{value:g}"

    for row in rows:
        if row["measure"].startswith("position."):
            continue
        lines.append(f"| {row['measure']} | {row['system']} | {row['frames']} | {show(row['bias'])} | "
                     f"{show(row['rms'])} | {show(row['r'])} | {show(row['range_reference'])} / "
                     f"{show(row['range_system'])} | {show(row['peak_reference'])} / {show(row['peak_system'])} | "
                     f"{row['note']} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mocap.markerless.keraal FOLDER [--exercise RTK] [--trial P1T1] [--markdown]``."""
    import argparse
    import sys
    parser = argparse.ArgumentParser(prog="python -m mocap.markerless.keraal",
                                     description="One KERAAL trial: Kinect and BlazePose against the optical system.")
    parser.add_argument("folder")
    parser.add_argument("--exercise", default="RTK")
    parser.add_argument("--trial", default="P1T1")
    parser.add_argument("--markdown", action="store_true", help="the measures as a Markdown table instead of JSON")
    args = parser.parse_args(argv)
    try:
        comparison = compare_folder(args.folder, args.exercise, args.trial)
    except (KeraalError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.markdown:
        print(format_table(comparison.table()))
    else:
        print(json.dumps({**comparison.summary(), "table": comparison.table()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
