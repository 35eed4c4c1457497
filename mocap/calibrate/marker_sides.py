"""Markers on the wrong side of a joint, and markers the calibration could not place on their segment.

    for found in across_joints(skeleton, reach_mm=28.6):
        print(found.marker, "on", found.segment, "lies", found.past_mm, "mm past the joint with", found.neighbour)
    for segment, marker in unplaced(skeleton):
        print(marker, "on", segment, "has no place on it")

The clustering puts a marker on a segment by the spread of its distances to the segment's markers. A marker of
the next part seen only while the joint between them was still keeps those distances as well as the segment's
own markers do, and nothing in the distances tells it apart. Where it lies does: a bone's markers lie along the
bone, between its proximal joint and its distal one, and a marker that projects onto the bone's axis well past
one of those joints lies where the neighbouring part is. "Well past" is the reach at which a turn of the joint
shows in the distances (`scoring.MIN_TURN_DEG`): a marker closer to the joint than that (an epicondyle, a
malleolus, a wrist bar) sits on the joint's axis, where either side is as good, and is not judged.

Both tests read the calibrated skeleton in its own reference pose: each segment's markers and joints in the
segment's coordinates, from one rigid shape, so no joint placed in another frame enters.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.skeleton import Skeleton


@dataclass(frozen=True)
class Misplaced:
    """A marker of ``segment`` lying ``past_mm`` beyond its joint with ``neighbour`` (along the bone)."""
    segment: str
    marker: str
    neighbour: str
    past_mm: float
    distal: bool        # past the segment's distal joint (True) or before its proximal one (False)

    @property
    def joint_segment(self) -> str:
        """The segment whose proximal joint the marker crossed: the neighbour past the distal end, else this one."""
        return self.neighbour if self.distal else self.segment


def across_joints(skeleton: Skeleton, reach_mm: float) -> list[Misplaced]:
    """The markers that lie more than ``reach_mm`` past a joint of their segment along its bone: the axis from
    its proximal joint to its distal one (the mean of its children's joints). Only segments with both are
    judged (not the root, nor an end segment: a hand, a foot, the head have no bone axis of their own).

    >>> from mocap.skeleton import Marker, Segment
    >>> def segment(name, parent, offset, markers):
    ...     return Segment(name, parent, None if offset is None else np.array(offset, float),
    ...                    [Marker(f"{name}_{k}", np.array(p, float)) for k, p in enumerate(markers)])
    >>> arm = Skeleton([segment("upper_arm_l", None, None, [[0, 0, 0]]),
    ...                 segment("forearm_l", "upper_arm_l", [0, 0, -300], [[30, 0, -100], [30, 0, -200],
    ...                                                                   [20, 0, -330]]),
    ...                 segment("hand_l", "forearm_l", [0, 0, -250], [[0, 0, -60]])], [], {})
    >>> [(m.marker, m.neighbour, round(m.past_mm)) for m in across_joints(arm, 28.6)]
    [('forearm_l_2', 'hand_l', 80)]
    """
    by_name = {s.name: s for s in skeleton.segments}
    children: dict[str, list] = {}
    for s in skeleton.segments:
        if s.parent is not None:
            children.setdefault(s.parent, []).append(s)
    found = []
    for s in skeleton.segments:
        kids = [c for c in children.get(s.name, []) if c.joint_offset_mm is not None
                and np.isfinite(c.joint_offset_mm).all()]
        if s.parent is None or s.parent not in by_name or not kids:
            continue
        distal_mm = np.mean([c.joint_offset_mm for c in kids], axis=0)
        length_mm = float(np.linalg.norm(distal_mm))
        if length_mm == 0.0:
            continue
        axis = distal_mm / length_mm
        for marker in s.markers:
            if marker.position_mm is None or not np.isfinite(marker.position_mm).all():
                continue            # `unplaced` says so
            along_mm = float(marker.position_mm @ axis)      # from the proximal joint (the origin)
            if along_mm > length_mm + reach_mm:
                nearest = min(kids, key=lambda c: float(np.linalg.norm(marker.position_mm - c.joint_offset_mm)))
                found.append(Misplaced(s.name, marker.name, nearest.name, along_mm - length_mm, True))
            elif along_mm < -reach_mm:
                found.append(Misplaced(s.name, marker.name, s.parent, -along_mm, False))
    return found


def unplaced(skeleton: Skeleton) -> list[tuple[str, str]]:
    """(segment, marker) for each marker with no position on its segment: never seen with enough of the
    segment's other points at once to be carried into its shape, so its fit error was never measured either and
    only pair distances put it there.

    >>> from mocap.skeleton import Marker, Segment
    >>> sk = Skeleton([Segment("head", None, None, [Marker("head_1", np.zeros(3)),
    ...                                             Marker("head_2", np.full(3, np.nan))])], [], {})
    >>> unplaced(sk)
    [('head', 'head_2')]
    """
    return [(s.name, m.name) for s in skeleton.segments for m in s.markers
            if m.position_mm is None or not np.isfinite(m.position_mm).all()]
