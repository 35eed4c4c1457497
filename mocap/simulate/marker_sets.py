"""Marker sets real labs sew, on the simulated body: the thesis's 36-marker suit, Plug-in Gait's 39 anatomical
landmarks, CAST-style rigid clusters, and a sparse set.

Every builder returns a `MarkerLayout` (segment and local position of each marker, in the segment's T-pose frame,
metres from its proximal joint) and the plate each marker is mounted on (-1: straight on the skin). Plates matter
for soft tissue: a cluster plate slides on the skin as one rigid piece (`mocap.simulate.soft_tissue`).

Anatomical sets (Plug-in Gait) put each marker on a named landmark; ``placement_sd_mm`` is how far from the
landmark a clinician puts it (inter-examiner spread is about a centimetre: della Croce et al. 1999).

>>> import numpy as np
>>> from mocap.simulate.body import random_body
>>> rng = np.random.default_rng(2)
>>> body = random_body(rng)
>>> layout, plate = build_marker_set("plugin_gait", body, rng)
>>> len(layout.names), layout.names[:4]
(39, ['LFHD', 'RFHD', 'LBHD', 'RBHD'])
>>> body.names[layout.segment_index[layout.names.index("LKNE")]]
'thigh_l'
>>> layout, plate = build_marker_set("clusters", body, rng)
>>> len(layout.names), int(plate.max()) + 1
(52, 15)
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mocap.simulate.body import Body, Segment
from mocap.simulate.markers import MarkerLayout, place_markers

MIRROR = np.array([1.0, -1.0, 1.0])     # the right side is the left reflected in the sagittal plane


@dataclass(frozen=True)
class Landmark:
    """A marker on a named spot: ``along`` the bone (fraction from the proximal joint) and out by the limb's
    radius in ``radial`` (a direction in the T-pose frame), or, with ``at_child``, on top of that child's joint
    (the acromion above the shoulder). Written for the left side; `mirrored` gives the right."""
    name: str
    segment: str
    along: float
    radial: tuple[float, float, float]
    at_child: str | None = None
    reach: float = 1.0          # the radius scale: 0.6 on the narrow neck, 1.2 on the bony acromion


# Plug-in Gait full body (Vicon, "Plug-in Gait Reference Guide"): 39 markers. T-pose: arms along ±y, palms down,
# so the lateral side of an arm faces up (+z) and the thumb side forward (+x); a leg's lateral side faces ±y.
# Acromion markers ride on the thorax; elbow and knee markers on the distal end of the proximal bone; the wrist bar
# on the distal forearm; one marker on the hand (FIN): the hand is only defined with the wrist.
PLUGIN_GAIT_BILATERAL = (
    Landmark("FHD", "head", 0.7, (0.8, 0.5, 0.0)),
    Landmark("BHD", "head", 0.7, (-0.8, 0.5, 0.0)),
    Landmark("SHO", "upper_torso", 0.0, (0.0, 0.0, 1.0), at_child="upper_arm_l", reach=1.3),
    Landmark("UPA", "upper_arm_l", 0.5, (-0.5, 0.0, 1.0)),
    Landmark("ELB", "upper_arm_l", 0.97, (0.0, 0.0, 1.0)),
    Landmark("FRM", "forearm_l", 0.5, (-0.6, 0.0, 1.0)),
    Landmark("WRA", "forearm_l", 1.0, (1.0, 0.0, 0.0)),
    Landmark("WRB", "forearm_l", 1.0, (-1.0, 0.0, 0.0)),
    Landmark("FIN", "hand_l", 0.5, (0.3, 0.0, 1.0)),
    Landmark("ASI", "lower_torso", 0.25, (0.8, 0.75, 0.0)),
    Landmark("PSI", "lower_torso", 0.35, (-1.0, 0.3, 0.0)),
    Landmark("THI", "thigh_l", 0.6, (0.3, 1.0, 0.0)),
    Landmark("KNE", "thigh_l", 1.0, (0.0, 1.0, 0.0)),
    Landmark("TIB", "shank_l", 0.6, (0.4, 1.0, 0.0)),
    Landmark("ANK", "shank_l", 1.0, (0.0, 1.0, 0.0)),
    Landmark("HEE", "foot_l", -0.2, (-0.2, 0.0, -1.0)),
    Landmark("TOE", "foot_l", 0.75, (0.0, 0.0, 1.0)),
)
PLUGIN_GAIT_MIDLINE = (
    Landmark("C7", "upper_torso", 1.0, (-1.0, 0.0, 0.0), reach=0.6),
    Landmark("T10", "upper_torso", 0.3, (-1.0, 0.0, 0.0)),
    Landmark("CLAV", "upper_torso", 0.9, (1.0, 0.0, 0.0), reach=0.7),
    Landmark("STRN", "upper_torso", 0.5, (1.0, 0.0, 0.0)),
    Landmark("RBAK", "upper_torso", 0.6, (-0.9, -0.45, 0.0)),     # on the right scapula only: sides told apart
)
PLUGIN_GAIT_ORDER = ("LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK", "LSHO", "LUPA", "LELB",
                     "LFRM", "LWRA", "LWRB", "LFIN", "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN", "LASI",
                     "RASI", "LPSI", "RPSI", "LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE", "RTHI", "RKNE", "RTIB",
                     "RANK", "RHEE", "RTOE")     # the order Vicon Nexus writes them (pyCGM's sample trials)


@dataclass(frozen=True)
class Plate:
    """A rigid cluster: ``count`` markers on a plate centred ``along`` the bone, facing ``radial``, standing
    ``standoff_mm`` off the skin, its markers in an asymmetric pattern of ``size_mm`` (length along the bone,
    width across it) so that its orientation is never ambiguous."""
    name: str
    segment: str
    along: float
    radial: tuple[float, float, float]
    count: int
    size_mm: tuple[float, float]
    standoff_mm: float = 15.0


# CAST (Cappozzo et al. 1995) and the cluster sets of e.g. Clouthier et al. 2021: a plate of 3-4 markers on every
# segment, a head band, and the foot's markers on the shoe (heel and two metatarsal heads: rigid enough to act as
# one plate).
CLUSTER_PLATES = (
    Plate("HEAD", "head", 0.7, (1.0, 0.0, 0.0), 4, (60.0, 150.0), 0.0),
    Plate("BACK", "upper_torso", 0.6, (-1.0, 0.0, 0.0), 4, (120.0, 90.0)),
    Plate("SACR", "lower_torso", 0.3, (-1.0, 0.0, 0.0), 4, (90.0, 100.0)),
    Plate("UA", "upper_arm_l", 0.5, (0.0, 0.0, 1.0), 3, (70.0, 50.0)),
    Plate("FA", "forearm_l", 0.6, (0.0, 0.0, 1.0), 3, (60.0, 45.0)),
    Plate("HND", "hand_l", 0.45, (0.0, 0.0, 1.0), 3, (45.0, 40.0), 8.0),
    Plate("TH", "thigh_l", 0.55, (0.0, 1.0, 0.0), 4, (90.0, 70.0)),
    Plate("SH", "shank_l", 0.5, (0.7, 1.0, 0.0), 4, (80.0, 60.0)),
    Plate("FT", "foot_l", 0.35, (0.0, 0.0, 1.0), 3, (150.0, 70.0), 20.0),
)
# Positions in the plate's plane, as fractions of (length, width): an L with one corner missing, or a scalene
# triangle, so no rotation of the plate maps it onto itself.
_PATTERN = {3: ((-0.5, -0.5), (0.5, -0.3), (-0.1, 0.5)),
            4: ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.3, 0.4))}

SPARSE_PER_SEGMENT = 2         # the fewest markers that, with the joint, still fix a segment


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _radial(segment: Segment, direction: np.ndarray) -> np.ndarray:
    """``direction`` made perpendicular to the bone (a point on the limb's surface), unit length."""
    axis = _unit(segment.bone_m)
    d = direction - axis * (direction @ axis)
    return _unit(d if np.linalg.norm(d) > 1e-9 else direction)


def _side(name: str, side: str) -> str:
    if side == "l":
        return name
    return name[:-2] + "_r" if name.endswith("_l") else name


def _landmark_position(body: Body, lm: Landmark, side: str) -> tuple[int, np.ndarray]:
    segment = body.segments[body.index(_side(lm.segment, side))]
    radial = np.asarray(lm.radial, dtype=float) * (MIRROR if side == "r" else 1.0)
    if lm.at_child is not None:
        child = body.segments[body.index(_side(lm.at_child, side))]
        return body.index(segment.name), child.offset_m + lm.reach * child.radius_m * _unit(radial)
    position = segment.bone_m * lm.along + lm.reach * segment.radius_m * _radial(segment, radial)
    return body.index(segment.name), position


def plugin_gait(body: Body, rng: np.random.Generator, placement_sd_mm: float = 0.0
                ) -> tuple[MarkerLayout, np.ndarray]:
    """Plug-in Gait's 39 markers, each off its landmark by a Gaussian ``placement_sd_mm`` (3-D)."""
    where: dict[str, tuple[int, np.ndarray]] = {}
    for lm in PLUGIN_GAIT_BILATERAL:
        for side, prefix in (("l", "L"), ("r", "R")):
            where[prefix + lm.name] = _landmark_position(body, lm, side)
    for lm in PLUGIN_GAIT_MIDLINE:
        where[lm.name] = _landmark_position(body, lm, "l")
    names = list(PLUGIN_GAIT_ORDER)
    segment_index = np.array([where[n][0] for n in names])
    local = np.array([where[n][1] for n in names])
    local += rng.normal(scale=placement_sd_mm / 1000.0, size=local.shape)
    return MarkerLayout(names, segment_index, local), np.full(len(names), -1)


def clusters(body: Body, rng: np.random.Generator, placement_sd_mm: float = 0.0
             ) -> tuple[MarkerLayout, np.ndarray]:
    """CAST-style plates: 52 markers on 15 plates. Placement error moves and turns a whole plate (the plate is
    strapped on by eye), never one marker on it."""
    names: list[str] = []
    segment_index: list[int] = []
    local: list[np.ndarray] = []
    plate_of: list[int] = []
    plates = [(p, "l") for p in CLUSTER_PLATES if not p.segment.endswith("_l")]
    plates += [(p, s) for p in CLUSTER_PLATES if p.segment.endswith("_l") for s in ("l", "r")]
    for number, (plate, side) in enumerate(plates):
        segment = body.segments[body.index(_side(plate.segment, side))]
        radial = np.asarray(plate.radial, dtype=float) * (MIRROR if side == "r" else 1.0)
        normal = _radial(segment, radial)
        along = _unit(segment.bone_m)
        across = np.cross(normal, along)
        if side == "r":
            across = -across           # mirror the pattern, as a lab mirrors its plates
        # The plate is strapped on by eye: it sits off the intended spot and turned about its normal.
        shift = rng.normal(scale=placement_sd_mm / 1000.0, size=2)
        turn = rng.normal(scale=np.radians(10.0)) if placement_sd_mm > 0 else 0.0
        u = np.cos(turn) * along + np.sin(turn) * across
        v = np.cross(normal, u)
        centre = segment.bone_m * plate.along + shift[0] * along + shift[1] * across
        if plate.segment == "head":      # a head band goes round the head rather than lying flat on it
            for k, angle in enumerate(np.radians([40.0, -40.0, 140.0, -140.0])):
                direction = np.array([np.cos(angle), np.sin(angle), 0.0])
                names.append(f"{plate.name}{k + 1}")
                segment_index.append(body.index(segment.name))
                local.append(segment.bone_m * plate.along + segment.radius_m * direction
                             + segment.bone_m * (0.08 if k % 2 else -0.08))
                plate_of.append(number)
            continue
        length_m, width_m = (s / 1000.0 for s in plate.size_mm)
        lift = segment.radius_m + plate.standoff_mm / 1000.0
        for k, (a, b) in enumerate(_PATTERN[plate.count]):
            names.append(f"{side.upper() if plate.segment.endswith('_l') else ''}{plate.name}{k + 1}")
            segment_index.append(body.index(segment.name))
            local.append(centre + lift * normal + a * length_m * u + b * width_m * v)
            plate_of.append(number)
    return MarkerLayout(names, np.array(segment_index), np.array(local)), np.array(plate_of)


def thesis36(body: Body, rng: np.random.Generator, placement_sd_mm: float = 0.0
             ) -> tuple[MarkerLayout, np.ndarray]:
    """The thesis's suit, as the benchmarks sew it: 36 markers at random spots, 2-4 a segment (placement is
    random already, so ``placement_sd_mm`` has nothing to add)."""
    layout = place_markers(body, rng, total=36)
    return layout, np.full(len(layout.names), -1)


def sparse(body: Body, rng: np.random.Generator, placement_sd_mm: float = 0.0
           ) -> tuple[MarkerLayout, np.ndarray]:
    """Two markers a segment at random spots (30): what a lab with few markers or cameras gets by with."""
    count = SPARSE_PER_SEGMENT * len(body.segments)
    layout = place_markers(body, rng, total=count, per_segment=(SPARSE_PER_SEGMENT, SPARSE_PER_SEGMENT))
    return layout, np.full(len(layout.names), -1)


Builder = Callable[[Body, np.random.Generator, float], tuple[MarkerLayout, np.ndarray]]
BUILDERS: dict[str, Builder] = {"thesis36": thesis36, "plugin_gait": plugin_gait, "clusters": clusters,
                                "sparse": sparse}


def build_marker_set(name: str, body: Body, rng: np.random.Generator, placement_sd_mm: float = 0.0
                     ) -> tuple[MarkerLayout, np.ndarray]:
    """The layout of marker set ``name`` on ``body``, and each marker's plate (-1: on the skin)."""
    if name not in BUILDERS:
        raise ValueError(f"unknown marker set {name!r}; choose one of {', '.join(BUILDERS)}")
    return BUILDERS[name](body, rng, placement_sd_mm)
