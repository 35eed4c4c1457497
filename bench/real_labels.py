"""The body part each real recording's marker labels name, to judge a calibration that never saw the labels.

Names follow the full-body template (`mocap.calibrate.naming`). Markers on a joint go to the bone they sit on, as
Plug-in-Gait defines them: the femoral epicondyles (KNE, KNI) on the thigh, the malleoli (ANK) on the shank, the
humeral epicondyles (ELB, IEL) on the upper arm, the acromion markers (SHO, FSH, BSH) on the thorax. Such markers
move with both bones a little, so even a perfect clustering may disagree with this map for one of them.

>>> part_of("Nick01:LKNE"), part_of("RFIN"), part_of("*152"), part_of("LHipAngles")
('thigh_l', 'hand_r', None, None)
>>> is_model_output("LFEO"), is_model_output("LFHD")
(True, False)
"""
from __future__ import annotations

import re

# Unsided marker names of Plug-in-Gait and of the nimblephysics "Nick" suit.
_CENTRAL = {"LFHD": "head", "RFHD": "head", "LBHD": "head", "RBHD": "head", "ARIEL": "head",
            "C7": "upper_torso", "T10": "upper_torso", "CLAV": "upper_torso", "STRN": "upper_torso",
            "RBAK": "upper_torso"}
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
        return part if part in ("upper_torso", "lower_torso") else f"{part}_{name[0].lower()}"
    return None


def is_model_output(label: str) -> bool:
    """A point a modelling step computed rather than a camera saw (Plug-in-Gait's bone axes)."""
    return bool(_PIG_BONE.match(label.split(":")[-1].strip()))
