"""A calibrated skeleton played back over the trial it came from, for the therapist to look at before accepting.

The calibration's numbers say how well the markers fit; the picture says whether the body is right: an arm that
moved as one, a foot hung on the wrong shank, a joint off in some frames. `bone_tracks` turns a calibration into
bones, each a start and an end per frame (mm, tracker axes): from a segment's proximal joint to each child's joint,
or, for a segment with no child (head, hands, feet), to the middle of its markers; the root's bones start at the
middle of its children's joints.

>>> from types import SimpleNamespace
>>> from mocap.skeleton import Marker, Segment
>>> segments = [Segment("upper_torso", None, None, [Marker("a", None), Marker("b", None)]),
...             Segment("upper_arm_l", "upper_torso", None, [Marker("c", None)]),
...             Segment("forearm_l", "upper_arm_l", None, [Marker("d", None), Marker("e", None)])]
>>> frames = 2
>>> markers = np.array([[[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 600, 0], [0, 800, 0]]] * frames, float)
>>> result = SimpleNamespace(skeleton=SimpleNamespace(segments=segments), marker_names=list("abcde"),
...                          joint_centres_mm={"upper_arm_l": np.tile([0, 200.0, 0], (frames, 1)),
...                                            "forearm_l": np.tile([0, 500.0, 0], (frames, 1))},
...                          labelled_points=lambda: (list("abcde"), markers))
>>> [(name, start[0].tolist(), end[0].tolist()) for name, start, end in bone_tracks(result)]
[('upper_torso', [0.0, 200.0, 0.0], [0.0, 200.0, 0.0]), ('upper_arm_l', [0.0, 200.0, 0.0], [0.0, 500.0, 0.0]), \
('forearm_l', [0.0, 500.0, 0.0], [0.0, 700.0, 0.0])]
"""
from __future__ import annotations

import warnings

import numpy as np
from panda3d.core import NodePath

from assets.shapes import cylinder, sphere

BONE_RADIUS_M = 0.022      # thick enough to read on a projector from across the room
JOINT_RADIUS_M = 0.04


def bone_tracks(result) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(segment name, start (frames, 3), end (frames, 3)) for every bone of a calibration's skeleton; NaN where the
    calibration could not place an end in a frame."""
    names, points = result.labelled_points()
    frames = points.shape[0]
    segments = result.skeleton.segments
    column = {name: k for k, name in enumerate(result.marker_names)}
    children = {s.name: [c.name for c in segments if c.parent == s.name] for s in segments}
    joint = result.joint_centres_mm
    out = []
    for segment in segments:
        kid_joints = [joint[c] for c in children[segment.name] if c in joint]
        if segment.parent is not None and segment.name in joint:
            start = [joint[segment.name]]
        elif kid_joints:
            start = [np.mean(kid_joints, axis=0)]       # the root: the middle of the joints it carries
        else:
            continue
        if kid_joints:
            ends = kid_joints
        else:
            own = [column[m.name] for m in segment.markers if m.name in column]
            if not own:
                continue
            with warnings.catch_warnings():        # a frame with all its markers hidden leaves that end NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                ends = [np.nanmean(points[:, own], axis=1)]
        for end in ends:
            out.append((segment.name, start[0].reshape(frames, 3), end.reshape(frames, 3)))
    return out


def to_scene(p_mm: np.ndarray) -> tuple[float, float, float]:
    """Tracker axes (x forward, y left, z up; mm) to the pane's (the patient faces us: their left is our right)."""
    return float(p_mm[1]) / 1000.0, float(-p_mm[0]) / 1000.0, float(p_mm[2]) / 1000.0


class SkeletonReplay:
    """Bones and joints of one calibration under ``parent``, moved to frame ``k`` of its trial by `show_frame`."""

    def __init__(self, parent: NodePath, result, colour: tuple[float, float, float, float]) -> None:
        self.root = parent.attachNewNode("calibrated_skeleton")
        self.rate_hz = float(result.rate_hz) or 60.0
        self.tracks = bone_tracks(result)
        self.frames = self.tracks[0][1].shape[0] if self.tracks else 0
        self.bones, self.joints = [], []
        for _ in self.tracks:
            holder = self.root.attachNewNode("bone")
            rod = cylinder(BONE_RADIUS_M, 1.0, colour, segments=8)
            rod.reparentTo(holder)
            rod.setP(-90)               # the cylinder runs along +z; a holder looks along +y at the bone's end
            self.bones.append(holder)
            ball = sphere(JOINT_RADIUS_M, (1.0, 1.0, 1.0, 1.0), rings=4, segments=8)
            ball.reparentTo(self.root)
            self.joints.append(ball)

    def show_frame(self, k: int) -> int:
        """Place every bone as in frame ``k`` (wrapped around the trial); returns how many bones are drawn."""
        if not self.frames:
            return 0
        k %= self.frames
        drawn = 0
        for (_, start, end), holder, ball in zip(self.tracks, self.bones, self.joints):
            a, b = start[k], end[k]
            if not (np.isfinite(a).all() and np.isfinite(b).all()) or np.linalg.norm(b - a) < 1.0:
                holder.hide()
                ball.hide()
                continue
            holder.setPos(*to_scene(a))
            holder.lookAt(self.root, *to_scene(b))
            holder.setScale(1.0, float(np.linalg.norm(b - a)) / 1000.0, 1.0)
            ball.setPos(*to_scene(a))
            holder.show()
            ball.show()
            drawn += 1
        return drawn

    def play(self, elapsed_s: float) -> int:
        return self.show_frame(int(elapsed_s * self.rate_hz))

    def remove(self) -> None:
        self.root.removeNode()
