"""The one joint set every markerless source is mapped to, and the mappings from the joint sets users have.

`JOINTS` is the canonical set (the person's own left and right, suffixes ``_l``/``_r`` as the skeleton's points
of interest in `mocap.poi`). A source fills what it sees and leaves the rest NaN with confidence 0:

- MediaPipe Pose's 33 landmarks (`MEDIAPIPE_33`, its index order): everything but ``spine_mid``; ``pelvis`` is the
  middle of the hips, ``neck`` the middle of the shoulders, ``head`` the middle of the ears, ``hand`` the middle of
  the index and little-finger knuckles, ``foot`` the foot index (toe);
- COCO-17 (`COCO_17`): the face points, shoulders to wrists, hips to ankles (no hands, heels or feet);
- Kinect v2's 25 joints (`KINECT_V2_25`, the SDK's order, as KERAAL stores them): no face points or heels;
  ``neck`` is the SDK's Neck, ``pelvis`` its SpineBase.

>>> import numpy as np
>>> xyz = np.arange(33 * 3, dtype=float).reshape(33, 3)
>>> positions, confidence = from_mediapipe(xyz, np.ones(33))
>>> positions.shape, int(confidence.sum()) == int(np.isfinite(positions[:, 0]).sum())
((27, 3), True)
>>> positions[INDEX["pelvis"]].tolist() == ((xyz[23] + xyz[24]) / 2).tolist()
True
>>> sorted(to_coco17(positions, confidence))[:3]
['left_ankle', 'left_ear', 'left_elbow']
>>> p, c = from_names({"left_wrist": (0.1, 0.2, 1.0, 0.9), "SpineBase": (0.0, 0.0, 0.9, 1.0)})
>>> p[INDEX["wrist_l"]].tolist(), float(c[INDEX["pelvis"]])
([0.1, 0.2, 1.0], 1.0)
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

JOINTS: tuple[str, ...] = (
    "pelvis", "spine_mid", "neck", "head", "nose", "eye_l", "eye_r", "ear_l", "ear_r",
    "shoulder_l", "elbow_l", "wrist_l", "hand_l", "shoulder_r", "elbow_r", "wrist_r", "hand_r",
    "hip_l", "knee_l", "ankle_l", "heel_l", "foot_l", "hip_r", "knee_r", "ankle_r", "heel_r", "foot_r")
INDEX: dict[str, int] = {name: k for k, name in enumerate(JOINTS)}

# The stick figure: (parent, child).
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "spine_mid"), ("spine_mid", "neck"), ("neck", "head"), ("head", "nose"),
    ("nose", "eye_l"), ("nose", "eye_r"), ("eye_l", "ear_l"), ("eye_r", "ear_r"),
    ("neck", "shoulder_l"), ("shoulder_l", "elbow_l"), ("elbow_l", "wrist_l"), ("wrist_l", "hand_l"),
    ("neck", "shoulder_r"), ("shoulder_r", "elbow_r"), ("elbow_r", "wrist_r"), ("wrist_r", "hand_r"),
    ("pelvis", "hip_l"), ("hip_l", "knee_l"), ("knee_l", "ankle_l"), ("ankle_l", "heel_l"), ("ankle_l", "foot_l"),
    ("pelvis", "hip_r"), ("hip_r", "knee_r"), ("knee_r", "ankle_r"), ("ankle_r", "heel_r"), ("ankle_r", "foot_r"))

# The body parts a therapist asks about ("which sensor sees the left arm?").
LIMBS: dict[str, tuple[str, ...]] = {
    "head": ("neck", "head", "nose", "eye_l", "eye_r", "ear_l", "ear_r"),
    "torso": ("pelvis", "spine_mid", "neck", "shoulder_l", "shoulder_r", "hip_l", "hip_r"),
    "arm_l": ("shoulder_l", "elbow_l", "wrist_l", "hand_l"),
    "arm_r": ("shoulder_r", "elbow_r", "wrist_r", "hand_r"),
    "leg_l": ("hip_l", "knee_l", "ankle_l", "heel_l", "foot_l"),
    "leg_r": ("hip_r", "knee_r", "ankle_r", "heel_r", "foot_r"),
}

MEDIAPIPE_33: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye", "right_eye_outer",
    "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "left_pinky", "right_pinky", "left_index", "right_index",
    "left_thumb", "right_thumb", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index")

COCO_17: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
    "right_ankle")

KINECT_V2_25: tuple[str, ...] = (
    "SpineBase", "SpineMid", "Neck", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft", "ShoulderRight",
    "ElbowRight", "WristRight", "HandRight", "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft", "HipRight", "KneeRight",
    "AnkleRight", "FootRight", "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight")


def _side(name: str) -> tuple[str, str]:
    """'wrist_l' -> ('left', 'wrist')."""
    base, suffix = name.rsplit("_", 1)
    return ("left" if suffix == "l" else "right"), base


def _mediapipe_sources() -> dict[str, tuple[int, ...]]:
    """Canonical joint -> the MediaPipe landmarks it is the mean of."""
    mp = {name: k for k, name in enumerate(MEDIAPIPE_33)}
    out: dict[str, tuple[int, ...]] = {
        "pelvis": (mp["left_hip"], mp["right_hip"]), "neck": (mp["left_shoulder"], mp["right_shoulder"]),
        "head": (mp["left_ear"], mp["right_ear"]), "nose": (mp["nose"],)}
    for name in JOINTS:
        if not name.endswith(("_l", "_r")):
            continue
        side, base = _side(name)
        if base == "hand":
            out[name] = (mp[f"{side}_index"], mp[f"{side}_pinky"])
        elif base == "foot":
            out[name] = (mp[f"{side}_foot_index"],)
        elif f"{side}_{base}" in mp:
            out[name] = (mp[f"{side}_{base}"],)
    return out


def _coco_sources() -> dict[str, tuple[int, ...]]:
    coco = {name: k for k, name in enumerate(COCO_17)}
    out: dict[str, tuple[int, ...]] = {
        "pelvis": (coco["left_hip"], coco["right_hip"]), "neck": (coco["left_shoulder"], coco["right_shoulder"]),
        "head": (coco["left_ear"], coco["right_ear"]), "nose": (coco["nose"],)}
    for name in JOINTS:
        if name.endswith(("_l", "_r")):
            side, base = _side(name)
            if f"{side}_{base}" in coco:
                out[name] = (coco[f"{side}_{base}"],)
    return out


_KINECT_NAMES = {"pelvis": "SpineBase", "spine_mid": "SpineMid", "neck": "Neck", "head": "Head"}
for _name in JOINTS:
    if _name.endswith(("_l", "_r")):
        _s, _b = _side(_name)
        _KINECT_NAMES[_name] = _b.capitalize() + _s.capitalize()


def _kinect_sources() -> dict[str, tuple[int, ...]]:
    kinect = {name: k for k, name in enumerate(KINECT_V2_25)}
    return {name: (kinect[source],) for name, source in _KINECT_NAMES.items() if source in kinect}


_SOURCES = {"mediapipe": _mediapipe_sources(), "coco": _coco_sources(), "kinect": _kinect_sources()}
_SIZES = {"mediapipe": len(MEDIAPIPE_33), "coco": len(COCO_17), "kinect": len(KINECT_V2_25)}


def _convert(kind: str, xyz: ArrayLike, confidence: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    points = np.asarray(xyz, dtype=float)
    conf = np.asarray(confidence, dtype=float).reshape(-1)
    size = _SIZES[kind]
    if points.shape != (size, 3) or conf.shape != (size,):
        raise ValueError(f"{kind} joints: expected ({size}, 3) positions and {size} confidences, "
                         f"got {points.shape} and {conf.shape}")
    positions = np.full((len(JOINTS), 3), np.nan)
    out_conf = np.zeros(len(JOINTS))
    usable = np.isfinite(points).all(axis=1) & (conf > 0)
    for name, parts in _SOURCES[kind].items():
        idx = list(parts)
        if usable[idx].all():
            k = INDEX[name]
            positions[k] = points[idx].mean(axis=0)
            out_conf[k] = float(np.clip(conf[idx].min(), 0.0, 1.0))
    return positions, out_conf


def from_mediapipe(xyz: ArrayLike, visibility: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """MediaPipe's 33 landmarks (any units, any axes) and their visibility -> canonical (J, 3), (J,)."""
    return _convert("mediapipe", xyz, visibility)


def from_coco17(xyz: ArrayLike, confidence: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """COCO's 17 keypoints (any units: use (x, y, 0) for image points) -> canonical (J, 3), (J,)."""
    return _convert("coco", xyz, confidence)


def from_kinect_v2(xyz: ArrayLike, confidence: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Kinect v2's 25 joints -> canonical (J, 3), (J,)."""
    return _convert("kinect", xyz, confidence)


def to_coco17(positions: ArrayLike, confidence: ArrayLike) -> dict[str, tuple[float, float, float, float]]:
    """Canonical joints -> {COCO name: (x, y, z, confidence)}; joints not seen are left out."""
    points = np.asarray(positions, dtype=float)
    conf = np.asarray(confidence, dtype=float)
    coco = _SOURCES["coco"]
    out: dict[str, tuple[float, float, float, float]] = {}
    for name, parts in coco.items():
        if len(parts) != 1:
            continue
        k = INDEX[name]
        if conf[k] > 0 and np.isfinite(points[k]).all():
            x, y, z = (float(v) for v in points[k])
            out[COCO_17[parts[0]]] = (x, y, z, float(conf[k]))
    return out


_KNOWN = set(JOINTS) | set(MEDIAPIPE_33) | set(KINECT_V2_25)


def unknown_names(names: Iterable[str]) -> list[str]:
    """The names `from_names` cannot place (sorted)."""
    return sorted(set(names) - _KNOWN)


def from_names(named: Mapping[str, Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """{joint name: (x, y, z, confidence)} in canonical, COCO, MediaPipe or Kinect v2 names -> canonical arrays.

    A canonical name wins over one derived from another set (``pelvis`` given beats the middle of the hips);
    names none of the sets know are ignored (`unknown_names` lists them)."""
    positions = np.full((len(JOINTS), 3), np.nan)
    confidence = np.zeros(len(JOINTS))
    mediapipe = np.full((len(MEDIAPIPE_33), 4), np.nan)
    kinect = np.full((len(KINECT_V2_25), 4), np.nan)
    mp_index = {n: k for k, n in enumerate(MEDIAPIPE_33)}
    kinect_index = {n: k for k, n in enumerate(KINECT_V2_25)}
    direct = np.zeros(len(JOINTS), dtype=bool)
    for name, value in named.items():
        row = np.asarray(value, dtype=float).reshape(-1)
        if row.shape != (4,):
            raise ValueError(f"joint {name!r}: expected (x, y, z, confidence), got {row.tolist()}")
        if name in INDEX:
            positions[INDEX[name]], confidence[INDEX[name]] = row[:3], row[3]
            direct[INDEX[name]] = True
        elif name in mp_index:
            mediapipe[mp_index[name]] = row
        elif name in kinect_index:
            kinect[kinect_index[name]] = row
    for rows, kind in ((mediapipe, "mediapipe"), (kinect, "kinect")):
        if np.isfinite(rows[:, 3]).any():
            p, c = _convert(kind, rows[:, :3], np.nan_to_num(rows[:, 3]))
            take = ~direct & (c > confidence)
            positions[take], confidence[take] = p[take], c[take]
    confidence = np.where(np.isfinite(positions).all(axis=1), np.clip(confidence, 0.0, 1.0), 0.0)
    positions[confidence <= 0] = np.nan
    return positions, confidence
