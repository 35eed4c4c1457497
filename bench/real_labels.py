"""The body part each real recording's marker labels name, to judge a calibration that never saw the labels.

Names follow the full-body template (`mocap.calibrate.naming`). Markers on a joint go to the bone they sit on, as
Plug-in-Gait defines them: the femoral epicondyles (KNE, KNI) on the thigh, the malleoli (ANK) on the shank, the
humeral epicondyles (ELB, IEL) on the upper arm, the acromion markers (SHO, FSH, BSH) on the thorax. Besides
Plug-in-Gait and the nimblephysics suit it knows the cluster set of auto-marker-label (Clouthier et al. 2021: plates
of four on each limb segment, a back plate and a pelvis plate) and the ISB landmarks with three-marker clusters of
biobuddy's functional trials, by the same rule. Such markers
move with both bones a little, so even a perfect clustering may disagree with this map for one of them.

>>> part_of("Nick01:LKNE"), part_of("RFIN"), part_of("*152"), part_of("LHipAngles")
('thigh_l', 'hand_r', None, None)
>>> part_of("LUAPA"), part_of("RHD"), part_of("LBUL"), part_of("RAMR1"), part_of("RLM"), part_of("OCC")
('upper_arm_l', 'head', 'upper_torso', 'upper_arm_r', 'shank_r', 'head')
>>> is_model_output("LFEO"), is_model_output("LFHD")
(True, False)

A rigid clustering can only find the parts that moved as rigid bodies in the recording. `motion_of_parts` says,
from the labelled trajectories, which parts did not (their own markers' distances varied by more than the rigid
threshold), which pairs of parts moved as one (a joint between them that never moved) and which markers moved with
another part more than with their own: the disagreements with the label map that no clustering could avoid.
"""
from __future__ import annotations

import re

import numpy as np

from mocap.calibrate.marker_sets import pair_stats

# Unsided marker names of Plug-in-Gait and of the nimblephysics "Nick" suit, then of auto-marker-label's cluster set
# (front and back of the head; the back plate, upper/lower left/right, on the thorax) and of ISB landmarks (the
# vertex, occiput and sellion; the suprasternal notch and the sternum).
_CENTRAL = {"LFHD": "head", "RFHD": "head", "LBHD": "head", "RBHD": "head", "ARIEL": "head",
            "C7": "upper_torso", "T10": "upper_torso", "CLAV": "upper_torso", "STRN": "upper_torso",
            "RBAK": "upper_torso",
            "FHD": "head", "BHD": "head", "LBUL": "upper_torso", "LBLL": "upper_torso", "LBUR": "upper_torso",
            "LBLR": "upper_torso", "PVUL": "lower_torso", "PVLL": "lower_torso", "PVLR": "lower_torso",
            "PVUR": "lower_torso",
            "HV": "head", "OCC": "head", "SEL": "head", "SUP": "upper_torso", "STR": "upper_torso"}
# Sided names without their L/R prefix.
_SIDED = {
    "SHO": "upper_torso", "FSH": "upper_torso", "BSH": "upper_torso",
    "UPA": "upper_arm", "ELB": "upper_arm", "IEL": "upper_arm",
    "FRM": "forearm", "WRE": "forearm", "WRA": "forearm", "WRB": "forearm", "OWR": "forearm", "IWR": "forearm",
    "FIN": "hand", "IHAND": "hand", "OHAND": "hand",
    "ASI": "lower_torso", "PSI": "lower_torso", "FWT": "lower_torso", "MWT": "lower_torso", "BWT": "lower_torso",
    "THI": "thigh", "HIP": "thigh", "KNE": "thigh", "KNI": "thigh",
    "TIB": "shank", "SHN": "shank", "ANK": "shank",
    "HEE": "foot", "HEL": "foot", "TOE": "foot", "MT1": "foot", "MT5": "foot",
    # auto-marker-label: plates of four (proximal/distal, anterior/posterior) on each limb segment, the acromion,
    # the radial and ulnar styloids, the lateral malleolus and three foot markers.
    "HD": "head", "AC": "upper_torso",
    **{f"{seg}{corner}": part for seg, part in (("UA", "upper_arm"), ("FA", "forearm"), ("TH", "thigh"),
                                                ("SH", "shank")) for corner in ("PA", "PP", "DP", "DA")},
    "RAD": "forearm", "ULN": "forearm", "HAND": "hand", "ANL": "shank", "FTB": "foot", "FTM": "foot", "FTF": "foot",
    # ISB landmarks (biobuddy): temple, acromion, humeral and femoral epicondyles, styloids, metacarpal heads and
    # fingertip, spines of the pelvis, greater trochanter, malleoli (lateral, sphyrion), tibial tuberosity,
    # calcaneus, metatarsal heads and toe tip; its technical clusters of three (one misspelt RAMR1 in the file).
    "TEMP": "head", "A": "upper_torso", "LHE": "upper_arm", "MHE": "upper_arm", "US": "forearm", "RS": "forearm",
    "HMH2": "hand", "HMH5": "hand", "FT3": "hand", "ASIS": "lower_torso", "PSIS": "lower_torso", "GT": "thigh",
    "LFE": "thigh", "MFE": "thigh", "LM": "shank", "SPH": "shank", "ATT": "shank", "CAL": "foot", "MFH1": "foot",
    "MFH5": "foot", "TT2": "foot",
    **{f"{cluster}{k}": part for cluster, part in (("ARM", "upper_arm"), ("AMR", "upper_arm"), ("FARM", "forearm"),
                                                   ("THI", "thigh"), ("LEG", "shank")) for k in "123"},
}
# Plug-in-Gait's bone axes (origin, anterior, lateral, proximal per bone): model outputs stored as points.
_PIG_BONE = re.compile(r"^(PEL|HED|TRX|[LR](FE|TI|FO|TO|CL|HU|RA|HN))[OALP]$")


def part_of(label: str) -> str | None:
    """The template segment a marker label names, or None for an unnamed or non-marker channel."""
    name = label.split(":")[-1].strip()
    if name in _CENTRAL:
        return _CENTRAL[name]
    if len(name) > 1 and name[0] in "LR" and name[1:] in _SIDED:
        part = _SIDED[name[1:]]
        return part if part in ("upper_torso", "lower_torso", "head") else f"{part}_{name[0].lower()}"
    return None


def is_model_output(label: str) -> bool:
    """A point a modelling step computed rather than a camera saw (Plug-in-Gait's bone axes)."""
    return bool(_PIG_BONE.match(label.split(":")[-1].strip()))


def motion_of_parts(points_mm: np.ndarray, labels: list[str], rigid_mm: float) -> dict:
    """How the labelled body parts of a recording moved, judged by the SD of each marker pair's distance.

    ``points_mm`` is (frames, markers, 3) with NaN where hidden, ``labels`` the markers' names. A part whose own
    markers' median SD exceeds ``rigid_mm`` is not rigid (soft tissue, a spine that bends). Two parts moved as one
    when three quarters of their marker pairs stay under it: markers beside the joint between them always would,
    so the median alone calls a bending knee still. A marker whose median SD to another part is under ``rigid_mm``
    and under that to its own moved with that part (a marker over a joint). ``as_moved`` names, for each marker,
    the part it moved with, parts that moved as one joined by "+": the map a rigid clustering could agree with.

    >>> t = np.linspace(0, 2 * np.pi, 200)[:, None]
    >>> swing = np.concatenate([np.cos(t), np.sin(t), 0 * t], axis=1) * 300   # a shank turning about the knee
    >>> thigh = [np.tile([200, 0, 100.0], (200, 1)), np.tile([100, 50, 150.0], (200, 1))]
    >>> shank = [swing * 0.5, swing]
    >>> labels = ["LTHI", "LKNE", "LTIB", "LANK"]
    >>> out = motion_of_parts(np.stack(thigh + shank, axis=1), labels, rigid_mm=8.0)
    >>> out["parts_moved_as_one"], out["parts_not_rigid"], out["as_moved"]["LANK"]
    ([], {}, 'shank_l')
    >>> still = motion_of_parts(np.stack(thigh + [s[:1].repeat(200, 0) for s in shank], 1), labels, rigid_mm=8.0)
    >>> still["parts_moved_as_one"], still["as_moved"]["LANK"]
    ([['shank_l', 'thigh_l', 0.0]], 'shank_l+thigh_l')
    """
    parts = [part_of(label) for label in labels]
    named = [k for k, part in enumerate(parts) if part is not None]
    sd = pair_stats(points_mm[:, named]).sd_mm
    parts = [parts[k] for k in named]
    names = [labels[k].split(":")[-1].strip() for k in named]
    members: dict[str, list[int]] = {}
    for i, part in enumerate(parts):
        members.setdefault(part, []).append(i)

    def spread(a: list[int], b: list[int], percent: float = 50) -> float:
        values = sd[np.ix_(a, b)]
        values = values[np.isfinite(values) & (np.subtract.outer(a, b) != 0)]
        return float(np.percentile(values, percent)) if values.size else np.nan

    not_rigid = {part: round(spread(m, m), 1) for part, m in sorted(members.items())
                 if len(m) > 1 and spread(m, m) > rigid_mm}
    as_one = [[a, b, round(spread(members[a], members[b], 75), 1)] for a in sorted(members) for b in sorted(members)
              if a < b and spread(members[a], members[b], 75) <= rigid_mm]
    elsewhere = {}
    for i, part in enumerate(parts):
        own = spread([i], members[part]) if len(members[part]) > 1 else np.nan
        others = {p: spread([i], m) for p, m in members.items() if p != part}
        others = {p: v for p, v in others.items() if np.isfinite(v)}
        if not others:
            continue
        best = min(others, key=others.get)
        if others[best] <= rigid_mm and not others[best] >= own:
            elsewhere[names[i]] = {"part": part, "own_sd_mm": None if np.isnan(own) else round(own, 1),
                                   "moved_with": best, "sd_mm": round(others[best], 1)}
    # Parts that moved as one are joined, most rigid pair first, only where every pair of the joined parts moved
    # as one (an arm whose elbow and wrist never moved): rigidity at a threshold is not transitive, and a chain
    # would join an upper body whose arms each moved with the trunk but not with each other.
    together = {frozenset((a, b)) for a, b, _ in as_one}
    group = {part: frozenset([part]) for part in members}
    for a, b, _ in sorted(as_one, key=lambda pair: pair[2]):
        if group[a] != group[b] and all(frozenset((x, y)) in together for x in group[a] for y in group[b]):
            joined = group[a] | group[b]
            for part in joined:
                group[part] = joined
    as_moved = {}
    for name, part in zip(names, parts, strict=True):
        moved = elsewhere[name]["moved_with"] if name in elsewhere else part
        as_moved[name] = "+".join(sorted(group[moved]))
    return {"rigid_mm": rigid_mm, "parts_not_rigid": not_rigid, "parts_moved_as_one": as_one,
            "markers_with_another_part": elsewhere, "as_moved": as_moved}
