"""The skeleton file: a calibrated subject's segments, markers, joints and points of interest, as versioned YAML.

Format (version 1; millimetres; every segment's frame has the world's axes in the calibration's reference pose,
the T-pose of the trial's first second, and its origin at the segment's proximal joint; the root's origin is the
centroid of its markers)::

    format: magupta-skeleton
    version: 1
    units: mm
    template: full_body            # the template that named the bones, or null
    root_origin_mm: [x, y, z]      # where the root's origin was in the reference pose (world)
    segments:                      # parents before children
      - name: upper_torso
        parent: null
        markers:                   # names only (a hand-written layout) or {name, position} in the segment frame
          - {name: upper_torso_1, position: [x, y, z]}
      - name: head
        parent: upper_torso
        joint_offset_mm: [x, y, z] # this segment's proximal joint in the parent's frame
        length_mm: 212.0           # proximal joint to distal joint (or to the marker centroid of an end segment)
        markers: [...]
    points_of_interest:            # position in the segment's frame; `set` groups a virtual marker set
      - {name: neck, segment: head, position: [0, 0, 0]}
      - {name: LASI, segment: lower_torso, position: [x, y, z], set: helen_hayes}
    calibration: {error_mm2: 3.1, trial: gym.c3d, date: 2026-12-14T10:00:00, ...}

>>> import tempfile, pathlib
>>> s = Skeleton([Segment("torso", None, None, [Marker("t1", np.zeros(3))]),
...               Segment("head", "torso", np.array([0, 0, 200.0]), [Marker("h1", np.array([0, 0, 90.0]))])])
>>> path = pathlib.Path(tempfile.mkdtemp()) / "s.yaml"
>>> s.save(path)
>>> [seg.name for seg in load_skeleton(path).segments]
['torso', 'head']
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from durable.atomic import atomic_write_text

FORMAT = "magupta-skeleton"
VERSION = 1


class SkeletonFileError(ValueError):
    """A skeleton file we cannot use; the message names the file and the field."""


@dataclass
class Marker:
    name: str
    position_mm: np.ndarray | None      # None in a hand-written layout (names only)


@dataclass
class Segment:
    name: str
    parent: str | None
    joint_offset_mm: np.ndarray | None
    markers: list[Marker]
    length_mm: float | None = None

    def offset_mm(self) -> np.ndarray:
        """The joint offset of a segment that must have one (every segment but the root, once calibrated)."""
        if self.joint_offset_mm is None:
            raise SkeletonFileError(f"segment {self.name!r} has no joint_offset_mm")
        return self.joint_offset_mm


@dataclass
class PointOfInterest:
    name: str
    segment: str
    position_mm: np.ndarray
    marker_set: str | None = None       # a virtual marker set's name (``helen_hayes`` ...), None for a plain POI


@dataclass
class Skeleton:
    segments: list[Segment]
    points_of_interest: list[PointOfInterest] = field(default_factory=list)
    calibration: dict[str, Any] = field(default_factory=dict)
    template: str | None = None
    root_origin_mm: np.ndarray | None = None

    def segment(self, name: str) -> Segment:
        return next(s for s in self.segments if s.name == name)

    @property
    def marker_names(self) -> list[str]:
        return [m.name for s in self.segments for m in s.markers]

    def to_dict(self) -> dict[str, Any]:
        def vec(v: np.ndarray | None) -> list[float] | None:
            return None if v is None else [round(float(x), 3) for x in v]
        segments = []
        for s in self.segments:
            entry: dict[str, Any] = {"name": s.name, "parent": s.parent}
            if s.parent is not None:
                entry["joint_offset_mm"] = vec(s.joint_offset_mm)
            if s.length_mm is not None:
                entry["length_mm"] = round(float(s.length_mm), 2)
            entry["markers"] = [m.name if m.position_mm is None else {"name": m.name, "position": vec(m.position_mm)}
                                for m in s.markers]
            segments.append(entry)
        return {"format": FORMAT, "version": VERSION, "units": "mm", "template": self.template,
                "root_origin_mm": vec(self.root_origin_mm), "segments": segments,
                "points_of_interest": [{"name": p.name, "segment": p.segment, "position": vec(p.position_mm),
                                        **({"set": p.marker_set} if p.marker_set else {})}
                                       for p in self.points_of_interest],
                "calibration": self.calibration}

    def save(self, path: Path | str) -> None:
        """Write atomically: a crash mid-write leaves the previous skeleton, never half a file."""
        atomic_write_text(Path(path), yaml.safe_dump(self.to_dict(), sort_keys=False, width=120,
                                                     default_flow_style=None))


def _vector(path: Path | str, where: str, value: Any) -> np.ndarray:
    if not (isinstance(value, (list, tuple)) and len(value) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise SkeletonFileError(f"{path}: {where} must be three numbers [x, y, z] in mm, not {value!r}")
    return np.array(value, dtype=float)


def load_skeleton(path: Path | str) -> Skeleton:
    """Read and check a skeleton file; every problem names the file and the field to fix."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise SkeletonFileError(f"{path}: no such skeleton file; calibrate one with `python -m mocap calibrate`") \
            from None
    except yaml.YAMLError as error:
        raise SkeletonFileError(f"{path}: not valid YAML ({error})") from error
    return skeleton_from_dict(doc, path)


def skeleton_from_dict(doc: Any, path: Path | str = "skeleton") -> Skeleton:
    """Check and build a skeleton from its parsed form (a file's YAML, or one sent over the input graph)."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise SkeletonFileError(f"{path}: 'format' must be {FORMAT!r}; this is not a skeleton file")
    if doc.get("version") != VERSION:
        raise SkeletonFileError(f"{path}: version {doc.get('version')!r} is not supported (this reads {VERSION})")
    if doc.get("units", "mm") != "mm":
        raise SkeletonFileError(f"{path}: units must be 'mm', not {doc.get('units')!r}")
    raw_segments = doc.get("segments")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise SkeletonFileError(f"{path}: 'segments' must be a non-empty list of {{name, parent, markers}}")
    segments: list[Segment] = []
    seen_segments: set[str] = set()
    seen_markers: set[str] = set()
    for k, entry in enumerate(raw_segments):
        where = f"segments[{k}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise SkeletonFileError(f"{path}: {where} needs a 'name' (text)")
        name = entry["name"]
        if name in seen_segments:
            raise SkeletonFileError(f"{path}: {where}: segment {name!r} appears twice")
        parent = entry.get("parent")
        if parent is not None and parent not in seen_segments:
            raise SkeletonFileError(f"{path}: {where} ({name}): parent {parent!r} is not a segment listed before it")
        if parent is None and segments:
            raise SkeletonFileError(f"{path}: {where} ({name}): only the first segment may be the root "
                                    "(parent: null)")
        if parent is not None and not segments:
            raise SkeletonFileError(f"{path}: {where} ({name}): the first segment must be the root (parent: null)")
        offset = entry.get("joint_offset_mm")
        offset = None if offset is None else _vector(path, f"{where}.joint_offset_mm", offset)
        markers = []
        for j, m in enumerate(entry.get("markers") or []):
            if isinstance(m, str):
                marker = Marker(m, None)
            elif isinstance(m, dict) and isinstance(m.get("name"), str):
                position = m.get("position")
                marker = Marker(m["name"], None if position is None else
                                _vector(path, f"{where}.markers[{j}].position", position))
            else:
                raise SkeletonFileError(f"{path}: {where}.markers[{j}] must be a name or {{name, position}}")
            if marker.name in seen_markers:
                raise SkeletonFileError(f"{path}: {where}.markers[{j}]: marker {marker.name!r} appears twice")
            seen_markers.add(marker.name)
            markers.append(marker)
        length = entry.get("length_mm")
        segments.append(Segment(name, parent, offset, markers, None if length is None else float(length)))
        seen_segments.add(name)
    pois = []
    for k, entry in enumerate(doc.get("points_of_interest") or []):
        if not isinstance(entry, dict) or entry.get("segment") not in seen_segments:
            raise SkeletonFileError(f"{path}: points_of_interest[{k}] needs a name and a 'segment' that exists")
        pois.append(PointOfInterest(str(entry.get("name")), entry["segment"],
                                    _vector(path, f"points_of_interest[{k}].position", entry.get("position")),
                                    entry.get("set")))
    origin = doc.get("root_origin_mm")
    return Skeleton(segments, pois, doc.get("calibration") or {}, doc.get("template"),
                    None if origin is None else _vector(path, "root_origin_mm", origin))
