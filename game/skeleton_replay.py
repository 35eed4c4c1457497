"""A calibrated skeleton tracking the trial it came from, for the therapist to look at before accepting it.

The calibration's numbers say how well the markers fit; the picture says whether the body is right: an arm that
moved as one, a foot hung on the wrong shank, a skeleton that loses its markers. `track_replay` runs the game's own
tracker (`mocap.track.tracker`) with the calibrated skeleton over the trial's unlabelled points, so what is shown is
what the game will get from this skeleton. Each bone runs from a segment's proximal joint to each child's joint; a
segment with no child (head, hands, feet) ends towards its markers (`end_site_mm`); the root's bones start at the
middle of the joints it carries.

>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> trial = simulate_trial(seed=3, motion="free", seconds=0.5)
>>> replay = track_replay(truth_skeleton(trial.body, trial.layout), trial.points_mm, trial.rate_hz)
>>> len(replay.bones), replay.markers_mm.shape[0] == len(trial.points_mm), replay.labelled_fraction > 0.8
(19, True, True)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from panda3d.core import NodePath

from assets.shapes import cylinder, sphere
from mocap.skeleton import Skeleton
from mocap.track.export import end_site_mm
from mocap.track.model import TrackingModel
from mocap.track.tracker import Tracker

BONE_RADIUS_M = 0.022      # thick enough to read on a projector from across the room
JOINT_RADIUS_M = 0.04


@dataclass
class Replay:
    """A tracked trial: every bone's start and end per frame (mm, tracker axes; NaN while the body is lost) and the
    markers the tracker identified (NaN where it found none)."""
    rate_hz: float
    bones: list[tuple[str, np.ndarray, np.ndarray]]     # (segment, start (frames, 3), end (frames, 3))
    markers_mm: np.ndarray                              # (frames, markers, 3)
    labelled_fraction: float                            # the share of marker-frames the tracker identified

    @property
    def frames(self) -> int:
        return self.markers_mm.shape[0]


def track_replay(skeleton: Skeleton, points_mm: np.ndarray, rate_hz: float) -> Replay:
    """Track (frames, channels, 3) unlabelled points with ``skeleton`` and keep what a picture of it needs."""
    model = TrackingModel.from_skeleton(skeleton, "the calibrated skeleton")
    tracker = Tracker(model)
    frames = len(points_mm)
    ends = [end_site_mm(model, skeleton, k) for k in range(model.segments)]
    pairs = []                      # (segment, start: (kind, index), end: (kind, index))
    for k in range(model.segments):
        if model.children[k]:
            start = ("middle", k) if model.parent[k] < 0 else ("joint", k)
            pairs += [(k, start, ("joint", c)) for c in model.children[k]]
        elif model.parent[k] >= 0:
            pairs.append((k, ("joint", k), ("end", k)))
    starts = np.full((len(pairs), frames, 3), np.nan)
    stops = np.full((len(pairs), frames, 3), np.nan)
    markers = np.full((frames, model.markers, 3), np.nan)
    labelled = 0.0
    for f, points in enumerate(points_mm):
        frame = tracker.step(points)
        labelled += frame.labelled_fraction
        if not frame.tracking:
            continue                # the posture is a guess while the body is lost: draw nothing rather than it
        markers[f, frame.observed] = frame.markers_mm[frame.observed]
        origin = frame.origin_mm

        def place(where: tuple[str, int], origin: np.ndarray = origin, frame=frame) -> np.ndarray:
            kind, k = where
            if kind == "joint":
                return origin[k]
            if kind == "middle":
                return origin[model.children[k]].mean(axis=0)
            return origin[k] + frame.world[k] @ ends[k]

        for b, (_, start, stop) in enumerate(pairs):
            starts[b, f], stops[b, f] = place(start), place(stop)
    bones = [(model.segment_names[k], starts[b], stops[b]) for b, (k, _, _) in enumerate(pairs)]
    return Replay(rate_hz, bones, markers, labelled / max(1, frames))


def to_scene(p_mm: np.ndarray) -> tuple[float, float, float]:
    """Tracker axes (x forward, y left, z up; mm) to the pane's (the patient faces us: their left is our right)."""
    return float(p_mm[1]) / 1000.0, float(-p_mm[0]) / 1000.0, float(p_mm[2]) / 1000.0


class SkeletonReplay:
    """The bones and joints of a `Replay` under ``parent``, placed as in frame ``k`` by `show_frame`."""

    def __init__(self, parent: NodePath, replay: Replay, colour: tuple[float, float, float, float]) -> None:
        self.replay = replay
        self.root = parent.attachNewNode("calibrated_skeleton")
        self.bones, self.joints = [], []
        for _ in replay.bones:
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
        if not self.replay.frames:
            return 0
        k %= self.replay.frames
        drawn = 0
        for (_, start, end), holder, ball in zip(self.replay.bones, self.bones, self.joints, strict=False):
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

    def remove(self) -> None:
        self.root.removeNode()
