"""The simulated subject's true skeleton, in the skeleton file's format, and the true posture per frame.

Tracking is judged apart from calibration by tracking with the skeleton the simulator built. The tree is re-rooted
at the upper torso, as calibration roots it (reference 4.3), so a segment's origin is the joint towards the new root.

>>> import numpy as np
>>> from mocap.simulate.trial import simulate_trial
>>> trial = simulate_trial(seed=1, seconds=1.0)
>>> skeleton = truth_skeleton(trial.body, trial.layout)
>>> skeleton.segments[0].name, skeleton.segment("lower_torso").parent
('upper_torso', 'upper_torso')
>>> world, origin = truth_posture(trial, skeleton)
>>> world.shape, origin.shape
((60, 15, 3, 3), (60, 15, 3))
"""
from __future__ import annotations

import numpy as np

from mocap.poi import ensure_standard_pois
from mocap.simulate.body import ANKLE_HEIGHT, Body
from mocap.simulate.markers import MarkerLayout
from mocap.simulate.motion import Motion, pose
from mocap.simulate.trial import Trial
from mocap.skeleton import Marker, Segment, Skeleton

ROOT = "upper_torso"
def _tpose_joints(body: Body) -> np.ndarray:
    """Each segment's proximal joint (simulator's tree) in the T-pose, metres."""
    joints = np.zeros((len(body.segments), 3))
    joints[0] = (0.0, 0.0, body.root_height_m)
    parents = body.parent_index()
    for k, s in enumerate(body.segments[1:], start=1):
        joints[k] = joints[parents[k]] + s.offset_m
    return joints


def new_parents(body: Body, root: str = ROOT) -> list[int]:
    """Parent index of every segment in the tree re-rooted at ``root``."""
    old = body.parent_index()
    parent = list(old)
    path = [body.index(root)]
    while old[path[-1]] >= 0:
        path.append(old[path[-1]])
    parent[path[0]] = -1
    for child, up in zip(path, path[1:], strict=False):      # consecutive pairs
        parent[up] = child
    return parent


def truth_skeleton(body: Body, layout: MarkerLayout, root: str = ROOT) -> Skeleton:
    """The subject's exact skeleton: segment frames with the world's axes in the T-pose, millimetres."""
    old = body.parent_index()
    parent = new_parents(body, root)
    joints = _tpose_joints(body) * 1000.0
    markers_tpose = (joints[layout.segment_index] + layout.local_m * 1000.0)
    origin = np.zeros_like(joints)
    for k in range(len(body.segments)):
        if parent[k] < 0:
            origin[k] = markers_tpose[layout.segment_index == k].mean(axis=0)
        elif old[k] == parent[k]:
            origin[k] = joints[k]
        else:                                   # reversed edge: the joint is the old child's proximal joint
            origin[k] = joints[parent[k]]
    order = _parents_first(parent)
    segments = []
    for k in order:
        s = body.segments[k]
        mine = np.flatnonzero(layout.segment_index == k)
        markers = [Marker(layout.names[m], markers_tpose[m] - origin[k]) for m in mine]
        offset = None if parent[k] < 0 else origin[k] - origin[parent[k]]
        segments.append(Segment(s.name, None if parent[k] < 0 else body.segments[parent[k]].name, offset, markers,
                                float(np.linalg.norm(s.bone_m) * 1000.0)))
    skeleton = Skeleton(segments, [], {"source": "simulator ground truth", "height_m": round(body.height_m, 4)},
                        "full_body", origin[body.index(root)])
    ensure_standard_pois(skeleton)
    for poi in skeleton.points_of_interest:
        if poi.name.startswith("heel_"):
            # The simulated heel is known: behind the ankle, on the floor (ANKLE_HEIGHT of body height below it).
            poi.position_mm = np.array([-0.025, 0.0, -ANKLE_HEIGHT]) * body.height_m * 1000.0
    return skeleton


def _parents_first(parent: list[int]) -> list[int]:
    order: list[int] = []
    pending = list(range(len(parent)))
    while pending:
        for k in list(pending):
            if parent[k] < 0 or parent[k] in order:
                order.append(k)
                pending.remove(k)
    return order


def truth_posture(trial: Trial, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, every skeleton segment's world rotation (F, S, 3, 3) and origin (F, S, 3) in mm."""
    return posture_of(trial.body, trial.motion, skeleton, trial.layout)


def posture_of(body: Body, motion: Motion, skeleton: Skeleton, layout: MarkerLayout) -> tuple[np.ndarray, np.ndarray]:
    centres, rotations = pose(body, motion)
    centres = centres * 1000.0
    frames = motion.frames
    world = np.empty((frames, len(skeleton.segments), 3, 3))
    origin = np.empty((frames, len(skeleton.segments), 3))
    tpose = _tpose_joints(body) * 1000.0
    for j, segment in enumerate(skeleton.segments):
        k = body.index(segment.name)
        world[:, j] = rotations[k].as_matrix()
        # The origin is a fixed point of the segment: where it was in the T-pose, carried by the segment's pose.
        anchor_tpose = skeleton_origin_tpose(skeleton, j)
        origin[:, j] = centres[:, k] + np.einsum("fij,j->fi", world[:, j], anchor_tpose - tpose[k])
    return world, origin


def skeleton_origin_tpose(skeleton: Skeleton, j: int) -> np.ndarray:
    """Where segment ``j``'s origin is in the reference pose (world, mm), summing joint offsets from the root."""
    names = [s.name for s in skeleton.segments]
    position = np.zeros(3)
    while True:
        segment = skeleton.segments[j]
        if segment.parent is None:
            return position + (np.zeros(3) if skeleton.root_origin_mm is None else skeleton.root_origin_mm)
        position = position + segment.offset_mm()
        j = names.index(segment.parent)
