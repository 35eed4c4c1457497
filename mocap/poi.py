"""Points of interest and virtual marker sets (reference 4.3.3), for skeletons whose bones are named.

A point of interest (POI) is a point fixed on a segment, given in that segment's frame (origin at its proximal
joint). `standard_pois` gives every named skeleton the joint centres (``wrist_l`` ...), the heels the walking-speed
measure follows and the shoulder tops; `add_virtual_marker_set` adds a set of virtual markers under the names of a
clinical marker set, so a gait-lab tool gets the same labels whatever suit the patient wore:

- ``helen_hayes``: the lower-body set of Kadaba et al. (1990): SACR, LASI/RASI, LTHI, LKNE, LTIB, LANK, LHEE, LTOE
  (and the right side);
- ``upper_body``: Plug-in-Gait upper-body names: C7, CLAV, STRN, L/RFHD, L/RBHD, L/RSHO, L/RELB, L/RWRA, L/RFIN.

Their places are anthropometric guesses scaled by the subject's segment lengths, in the body's own frame (worked out
from the skeleton: up from the pelvis to the head, left from the right hip or shoulder to the left): a stable
label, not a palpated landmark.

>>> import numpy as np
>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> trial = simulate_trial(seed=1, seconds=1.0)
>>> skeleton = truth_skeleton(trial.body, trial.layout)
>>> add_virtual_marker_set(skeleton, "helen_hayes")
>>> sorted(p.name for p in skeleton.points_of_interest if p.marker_set == "helen_hayes")[:4]
['LANK', 'LASI', 'LHEE', 'LKNE']
>>> forward, left, up = body_frame(skeleton)
>>> np.round(up, 1).tolist()
[0.0, 0.0, 1.0]
"""
from __future__ import annotations

import numpy as np

from mocap.skeleton import PointOfInterest, Skeleton

# Joint centres: the POI name and the segment whose proximal joint it is.
JOINT_POIS = {"neck": "head", "waist": "lower_torso", "shoulder_l": "upper_arm_l", "elbow_l": "forearm_l",
              "wrist_l": "hand_l", "shoulder_r": "upper_arm_r", "elbow_r": "forearm_r", "wrist_r": "hand_r",
              "hip_l": "thigh_l", "knee_l": "shank_l", "ankle_l": "foot_l", "hip_r": "thigh_r",
              "knee_r": "shank_r", "ankle_r": "foot_r"}

# Virtual markers: name -> (segment, the joint they hang from: "proximal" or "distal", offset in the body frame as
# fractions of a reference length: (forward, left, up), and the reference segment whose length scales it).
# Left-side entries; the right side mirrors "left".
_HELEN_HAYES = {
    "SACR": ("lower_torso", "proximal", (-0.55, 0.0, -0.35), "thigh"),
    "ASI": ("lower_torso", "hip", (0.35, 0.05, 0.15), "thigh"),
    "THI": ("thigh", "proximal", (0.0, 0.2, -0.5), "thigh"),
    "KNE": ("shank", "proximal", (0.0, 0.12, 0.0), "shank"),
    "TIB": ("shank", "proximal", (0.0, 0.12, -0.5), "shank"),
    "ANK": ("foot", "proximal", (0.0, 0.09, 0.0), "shank"),
    "HEE": ("foot", "proximal", (-0.1, 0.0, -0.12), "shank"),
    "TOE": ("foot", "proximal", (0.55, 0.0, -0.1), "shank"),
}
_UPPER_BODY = {
    "C7": ("upper_torso", "neck", (-0.35, 0.0, -0.05), "upper_arm"),
    "CLAV": ("upper_torso", "neck", (0.3, 0.0, -0.2), "upper_arm"),
    "STRN": ("upper_torso", "neck", (0.35, 0.0, -0.7), "upper_arm"),
    "FHD": ("head", "proximal", (0.35, 0.25, 0.75), "upper_arm"),
    "BHD": ("head", "proximal", (-0.35, 0.25, 0.75), "upper_arm"),
    "SHO": ("upper_arm", "proximal", (0.0, 0.05, 0.22), "upper_arm"),
    "ELB": ("forearm", "proximal", (-0.15, 0.0, 0.0), "upper_arm"),
    "WRA": ("hand", "proximal", (0.0, 0.0, 0.12), "forearm"),
    "FIN": ("hand", "proximal", (0.0, 0.45, 0.0), "forearm"),
}
MARKER_SETS = {"helen_hayes": _HELEN_HAYES, "upper_body": _UPPER_BODY}
_CENTRAL = {"SACR", "C7", "CLAV", "STRN"}


def _names(skeleton: Skeleton) -> set[str]:
    return {s.name for s in skeleton.segments}


def reference_position(skeleton: Skeleton, name: str) -> np.ndarray:
    """Segment ``name``'s origin in the reference pose (mm, world axes), summing joint offsets from the root."""
    by_name = {s.name: s for s in skeleton.segments}
    position = np.zeros(3)
    segment = by_name[name]
    while segment.parent is not None:
        position = position + segment.offset_mm()
        segment = by_name[segment.parent]
    return position + (np.zeros(3) if skeleton.root_origin_mm is None else skeleton.root_origin_mm)


def body_frame(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The subject's forward, left and up directions in the reference pose (unit vectors, world axes)."""
    names = _names(skeleton)
    if {"head", "lower_torso"} <= names:
        up = reference_position(skeleton, "head") - reference_position(skeleton, "lower_torso")
    elif "head" in names:
        up = skeleton.segment("head").joint_offset_mm
    else:
        up = np.array([0.0, 0.0, 1.0])
    for pair in (("thigh_l", "thigh_r"), ("upper_arm_l", "upper_arm_r")):
        if set(pair) <= names:
            left = reference_position(skeleton, pair[0]) - reference_position(skeleton, pair[1])
            break
    else:
        left = np.array([0.0, 1.0, 0.0])
    up = up / np.linalg.norm(up)
    left = left - (left @ up) * up
    left /= np.linalg.norm(left)
    return np.cross(left, up), left, up


def _length(skeleton: Skeleton, name: str) -> float:
    """A segment's length: the distance to its child's joint, else its recorded length."""
    children = [s for s in skeleton.segments if s.parent == name]
    if children:
        return float(np.linalg.norm(children[0].offset_mm()))
    length = skeleton.segment(name).length_mm
    return float(length) if length else 100.0


def standard_pois(skeleton: Skeleton) -> list[PointOfInterest]:
    """Joint centres, heels and shoulder tops for the named bones this skeleton has."""
    names = _names(skeleton)
    forward, left, up = body_frame(skeleton)
    pois = [PointOfInterest(poi, segment, np.zeros(3)) for poi, segment in JOINT_POIS.items() if segment in names]
    for side in ("l", "r"):
        if f"foot_{side}" in names and f"shank_{side}" in names:
            shank = _length(skeleton, f"shank_{side}")
            pois.append(PointOfInterest(f"heel_{side}", f"foot_{side}", (-0.1 * forward - 0.16 * up) * shank))
        if f"upper_arm_{side}" in names:
            arm = _length(skeleton, f"upper_arm_{side}")
            pois.append(PointOfInterest(f"shoulder_top_{side}", f"upper_arm_{side}", 0.22 * arm * up))
    return pois


def ensure_standard_pois(skeleton: Skeleton) -> None:
    """Add the standard POIs a skeleton lacks (by name); ones the user defined are kept as they are."""
    have = {p.name for p in skeleton.points_of_interest}
    skeleton.points_of_interest.extend(p for p in standard_pois(skeleton) if p.name not in have)


def add_virtual_marker_set(skeleton: Skeleton, marker_set: str) -> None:
    """Add the virtual markers of ``marker_set`` (see `MARKER_SETS`) as POIs for the bones the skeleton has."""
    if marker_set not in MARKER_SETS:
        raise ValueError(f"unknown virtual marker set {marker_set!r}; choose one of {', '.join(MARKER_SETS)}")
    names = _names(skeleton)
    forward, left, up = body_frame(skeleton)
    have = {p.name for p in skeleton.points_of_interest}
    for base, (limb, anchor, (f, lft, u), scale_limb) in MARKER_SETS[marker_set].items():
        for side, sign in (("l", 1.0), ("r", -1.0)):
            if base in _CENTRAL and side == "r":
                continue
            segment = limb if limb in names else f"{limb}_{side}"
            scale_name = scale_limb if scale_limb in names else f"{scale_limb}_{side}"
            label = base if base in _CENTRAL else ("L" if side == "l" else "R") + base
            if segment not in names or scale_name not in names or label in have:
                continue
            scale = _length(skeleton, scale_name)
            offset = (f * forward + sign * lft * left + u * up) * scale
            origin = reference_position(skeleton, segment)
            if anchor == "hip":
                origin = reference_position(skeleton, f"thigh_{side}") if f"thigh_{side}" in names else origin
            elif anchor == "neck":
                origin = reference_position(skeleton, "head") if "head" in names else origin
            position = origin + offset - reference_position(skeleton, segment)
            skeleton.points_of_interest.append(PointOfInterest(label, segment, position, marker_set))
