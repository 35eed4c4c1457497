"""The markerless pose message: what a cell (one sensor) or a node (a merge of cells) says about the people it sees.

Positions are metres in the lab's axes (x forward, y left, z up, the floor at z = 0: the optical lab's frame); each
joint of `mocap.markerless.joints.JOINTS` has a confidence 0..1 (0: not seen, position NaN) and, where the sensor
gives one, an orientation as a quaternion (x, y, z, w) in lab axes. A message with no people means "I see nobody"
(a node clears that cell). A node's message carries its children's latest messages in ``sources`` (the therapist's
panel draws each cell's view beside the fused one).

On the wire (`to_wire`, msgpack or JSON) arrays become flat lists, NaN becomes None, and the joint names travel
with the message, so a receiver maps them by name.

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX, JOINTS
>>> positions = np.full((len(JOINTS), 3), np.nan)
>>> confidence = np.zeros(len(JOINTS))
>>> positions[INDEX["head"]], confidence[INDEX["head"]] = (0.1, 0.0, 1.7), 1.0
>>> message = PoseMessage("kinect_left", 12.5, 375, [PersonPose(3, positions, confidence)])
>>> back = PoseMessage.from_wire(message.to_wire())
>>> back.people[0].joint("head")
(array([0.1, 0. , 1.7]), 1.0)
>>> back.people[0].joint("wrist_l") is None
True
>>> PoseMessage.from_wire({"cell": "k", "time_s": "soon"})
Traceback (most recent call last):
...
mocap.markerless.pose.PoseMessageError: pose message: 'time_s' must be a number (the sensor time in seconds), got 'soon'
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS


class PoseMessageError(ValueError):
    """A pose message we cannot use; the text names the field and what it should hold."""


@dataclass
class PersonPose:
    person_id: int                                   # the cell's own track id, stable while it follows the person
    positions_m: np.ndarray                          # (J, 3), lab axes, NaN where not seen
    confidence: np.ndarray                           # (J,), 0..1, 0 where not seen
    orientations_xyzw: np.ndarray | None = None      # (J, 4) in lab axes, NaN rows where unknown

    @classmethod
    def empty(cls, person_id: int = 0) -> PersonPose:
        return cls(person_id, np.full((len(JOINTS), 3), np.nan), np.zeros(len(JOINTS)))

    def seen(self) -> np.ndarray:
        """(J,) bool: joints with a confidence above 0 and a finite position."""
        return np.asarray((self.confidence > 0) & np.isfinite(self.positions_m).all(axis=1))

    def joint(self, name: str) -> tuple[np.ndarray, float] | None:
        """(position_m, confidence) of a canonical joint, or None when it is not seen."""
        k = INDEX[name]
        if not self.seen()[k]:
            return None
        return self.positions_m[k].copy(), float(self.confidence[k])

    def to_wire(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": int(self.person_id), "positions_m": _flat(self.positions_m),
                               "confidence": np.round(np.asarray(self.confidence, dtype=float), 4).tolist()}
        if self.orientations_xyzw is not None:
            out["orientations_xyzw"] = _flat(self.orientations_xyzw)
        return out


@dataclass
class PoseMessage:
    cell: str                                        # the cell (or node) it came from
    time_s: float                                    # sensor time, on the clock of the graph that triggered it
    frame: int
    people: list[PersonPose]                         # empty: the cell sees nobody
    sources: list[PoseMessage] = field(default_factory=list)

    def to_wire(self) -> dict[str, Any]:
        """Plain lists and numbers (msgpack- and JSON-able)."""
        return {"cell": self.cell, "time_s": float(self.time_s), "frame": int(self.frame), "joints": list(JOINTS),
                "people": [p.to_wire() for p in self.people], "sources": [s.to_wire() for s in self.sources]}

    @classmethod
    def from_wire(cls, value: Any) -> PoseMessage:
        """The message `to_wire` wrote; anything else raises PoseMessageError naming the field."""
        if not isinstance(value, dict):
            raise PoseMessageError(f"pose message: expected a mapping, got {type(value).__name__}")
        cell = value.get("cell")
        if not isinstance(cell, str) or not cell:
            raise PoseMessageError(f"pose message: 'cell' must name the sending cell, got {cell!r}")
        time_s = value.get("time_s")
        if isinstance(time_s, bool) or not isinstance(time_s, int | float) or not math.isfinite(time_s):
            raise PoseMessageError(f"pose message: 'time_s' must be a number (the sensor time in seconds), "
                                   f"got {time_s!r}")
        frame = value.get("frame", 0)
        if isinstance(frame, bool) or not isinstance(frame, int):
            raise PoseMessageError(f"pose message from {cell}: 'frame' must be an integer, got {frame!r}")
        names = value.get("joints", list(JOINTS))
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise PoseMessageError(f"pose message from {cell}: 'joints' must list the joint names")
        people = value.get("people", [])
        if not isinstance(people, list):
            raise PoseMessageError(f"pose message from {cell}: 'people' must be a list")
        sources = value.get("sources", [])
        if not isinstance(sources, list):
            raise PoseMessageError(f"pose message from {cell}: 'sources' must be a list")
        return cls(cell, float(time_s), frame, [_person(cell, k, p, names) for k, p in enumerate(people)],
                   [cls.from_wire(s) for s in sources])


def _flat(array: np.ndarray) -> list[float | None]:
    # Rounded by numpy, then NaN to None: five times faster than per value (a cell encodes ~100 per person).
    values: list[float] = np.round(np.asarray(array, dtype=float).ravel(), 5).tolist()
    return [v if math.isfinite(v) else None for v in values]


def _array(cell: str, where: str, values: Any, rows: int, width: int) -> np.ndarray:
    if not isinstance(values, list) or len(values) != rows * width:
        raise PoseMessageError(f"pose message from {cell}: {where} must hold {rows} × {width} numbers "
                               f"(None where unknown)")
    try:
        return np.array(values, dtype=float).reshape(rows, width)     # numpy reads None as NaN
    except (TypeError, ValueError) as error:
        raise PoseMessageError(f"pose message from {cell}: {where} holds a value that is not a number") from error


def _person(cell: str, k: int, value: Any, names: list[str]) -> PersonPose:
    where = f"people[{k}]"
    if not isinstance(value, dict):
        raise PoseMessageError(f"pose message from {cell}: {where} must be a mapping")
    person_id = value.get("id", k)
    if isinstance(person_id, bool) or not isinstance(person_id, int):
        raise PoseMessageError(f"pose message from {cell}: {where}.id must be an integer")
    n = len(names)
    positions = _array(cell, f"{where}.positions_m", value.get("positions_m"), n, 3)
    confidence = _array(cell, f"{where}.confidence", value.get("confidence"), n, 1).reshape(n)
    orientations = None
    if value.get("orientations_xyzw") is not None:
        orientations = _array(cell, f"{where}.orientations_xyzw", value["orientations_xyzw"], n, 4)
    if names == list(JOINTS):
        person = PersonPose(person_id, positions, confidence, orientations)
    else:                                         # another joint list: place by name, drop names we do not know
        person = PersonPose.empty(person_id)
        if orientations is not None:
            person.orientations_xyzw = np.full((len(JOINTS), 4), np.nan)
        for j, name in enumerate(names):
            if name in INDEX:
                person.positions_m[INDEX[name]] = positions[j]
                person.confidence[INDEX[name]] = confidence[j]
                if orientations is not None and person.orientations_xyzw is not None:
                    person.orientations_xyzw[INDEX[name]] = orientations[j]
    person.confidence = np.where(np.isfinite(person.confidence), np.clip(person.confidence, 0.0, 1.0), 0.0)
    return person
