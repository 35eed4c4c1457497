"""What the tracker knows about a calibrated subject, precomputed once from the skeleton file (reference 4.3.2).

Arrays instead of objects, because the tracker reads them every frame: segments in parent-first order, each
marker's position in its segment's frame, the inter-marker distance table of every segment, each marker's distance
from its segment's proximal joint (the pivot it turns about), and the ``[dmin, dmax]`` table of marker pairs on
adjacent segments, which a ball joint allows.

Frames follow the skeleton file: every segment frame has the world's axes in the reference pose (the T-pose), so
all relative rotations are the identity in the T-pose; a child's origin is its proximal joint, the root's is the
centroid of its markers in the reference pose.

>>> import numpy as np
>>> from mocap.skeleton import Marker, Segment, Skeleton
>>> s = Skeleton([Segment("torso", None, None, [Marker("t1", np.zeros(3)), Marker("t2", np.array([0, 0, 100.0]))]),
...               Segment("arm", "torso", np.array([0, 150.0, 50]), [Marker("a1", np.array([0, 120.0, 0])),
...                                                                   Marker("a2", np.array([0, 200.0, 30]))])])
>>> model = TrackingModel.from_skeleton(s)
>>> float(model.pair_mm[0][0, 1]), round(float(model.radius_mm[2]), 1)
(100.0, 120.0)
>>> dmin, dmax = model.adjacent_mm[(0, 2)]          # torso marker t1 against arm marker a1
>>> bool(dmin < np.linalg.norm([0, 270, 50]) < dmax)
True
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.skeleton import Skeleton, SkeletonFileError


@dataclass
class TrackingModel:
    segment_names: list[str]
    parent: np.ndarray                 # (S,) parent index, -1 for the root
    offset_mm: np.ndarray              # (S, 3) proximal joint in the parent's frame (zeros for the root)
    marker_names: list[str]
    marker_segment: np.ndarray         # (M,)
    marker_local_mm: np.ndarray        # (M, 3) in the own segment's frame
    segment_markers: list[np.ndarray]  # per segment, its marker indices
    pair_mm: list[np.ndarray]          # per segment, (k, k) inter-marker distances
    radius_mm: np.ndarray              # (M,) distance from the own segment's origin
    adjacent_mm: dict[tuple[int, int], tuple[float, float]]   # (marker, marker) on adjacent segments
    children: list[list[int]]
    root_origin_mm: np.ndarray
    poi_names: list[str] = field(default_factory=list)
    poi_segment: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    poi_local_mm: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    template: str | None = None

    @property
    def segments(self) -> int:
        return len(self.segment_names)

    @property
    def markers(self) -> int:
        return len(self.marker_names)

    def index(self, name: str) -> int:
        return self.segment_names.index(name)

    @classmethod
    def from_skeleton(cls, skeleton: Skeleton, source: str = "skeleton") -> TrackingModel:
        """Check the skeleton can be tracked (every marker has a position) and build the tables."""
        names = [s.name for s in skeleton.segments]
        parent = np.array([-1 if s.parent is None else names.index(s.parent) for s in skeleton.segments])
        offsets = np.zeros((len(names), 3))
        marker_names, marker_segment, local = [], [], []
        for k, segment in enumerate(skeleton.segments):
            if segment.parent is not None:
                if segment.joint_offset_mm is None:
                    raise SkeletonFileError(f"{source}: segment {segment.name!r} has no joint_offset_mm; "
                                            "tracking needs a calibrated skeleton (python -m mocap calibrate)")
                offsets[k] = segment.joint_offset_mm
            for marker in segment.markers:
                if marker.position_mm is None:
                    raise SkeletonFileError(f"{source}: marker {marker.name!r} of {segment.name!r} has no position; "
                                            "a layout of names only cannot be tracked: calibrate it first")
                marker_names.append(marker.name)
                marker_segment.append(k)
                local.append(marker.position_mm)
        if not marker_names:
            raise SkeletonFileError(f"{source}: the skeleton has no markers to track")
        marker_segment_a = np.array(marker_segment)
        local_a = np.array(local, dtype=float)
        segment_markers = [np.flatnonzero(marker_segment_a == k) for k in range(len(names))]
        pair = [np.linalg.norm(local_a[m][:, None] - local_a[m][None], axis=2) for m in segment_markers]
        children = [[c for c in range(len(names)) if parent[c] == k] for k in range(len(names))]
        model = cls(names, parent, offsets, marker_names, marker_segment_a, local_a, segment_markers, pair,
                    np.linalg.norm(local_a, axis=1), {}, children,
                    np.zeros(3) if skeleton.root_origin_mm is None else np.asarray(skeleton.root_origin_mm, float),
                    template=skeleton.template)
        model.adjacent_mm = _adjacent_table(model)
        model._chains()
        pois = skeleton.points_of_interest
        model.poi_names = [p.name for p in pois]
        model.poi_segment = np.array([names.index(p.segment) for p in pois], dtype=int)
        model.poi_local_mm = np.array([p.position_mm for p in pois], dtype=float).reshape(-1, 3)
        return model

    root: int = 0
    chain_markers: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    chain_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    chain_children: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    chain_start: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    segment_start: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    segment_marker: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    jacobian_layout: tuple = ()
    _parent_or_self: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    levels: list[np.ndarray] = field(default_factory=list, repr=False)   # segments by depth, the root(s) first
    # Every segment's distance table as flat arrays (marker pairs on one segment, first < second), so one frame's
    # table checks run as one array operation across segments.
    pair_first: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    pair_second: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    pair_segment: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    pair_table_mm: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    _ancestry: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    joint_difference: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    joint_difference_gram: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)

    def _chains(self) -> None:
        """For every marker, each joint between it and the root: (marker, the joint's parent, its child)."""
        self.root = int(np.flatnonzero(self.parent < 0)[0])
        rows, parents, children = [], [], []
        for m, k in enumerate(self.marker_segment):
            c = int(k)
            while self.parent[c] >= 0:
                rows.append(m)
                parents.append(int(self.parent[c]))
                children.append(c)
                c = int(self.parent[c])
        self.chain_markers, self.chain_parents, self.chain_children = (np.array(v, dtype=int)
                                                                      for v in (rows, parents, children))
        # Marker m's joints are chain entries chain_start[m]:chain_start[m + 1] (the compiled final fit reads them).
        self.chain_start = np.searchsorted(self.chain_markers, np.arange(self.markers + 1)).astype(np.int64)
        # Where the 3x3 blocks of the final fit's Jacobian go (rows: marker xyz; columns: segment rotations, then
        # the root's translation), as flat indices into a (3M, 3S + 3) array.
        width = 3 * self.segments + 3
        i, j = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")

        def blocks(markers: np.ndarray, segments: np.ndarray) -> np.ndarray:
            return ((3 * markers[:, None, None] + i) * width + 3 * segments[:, None, None] + j).ravel()

        self.jacobian_layout = (blocks(np.arange(self.markers), self.marker_segment),
                                blocks(self.chain_markers, self.chain_parents), self.chain_children, width)
        self._parent_or_self = np.where(self.parent < 0, np.arange(self.segments), self.parent)
        # Segments by their depth in the tree: a level's segments hang only on the level above, so forward
        # kinematics and the labelling pass handle a whole level in one array operation.
        depth = np.zeros(self.segments, dtype=int)
        for k in range(self.segments):
            c = k
            while self.parent[c] >= 0:
                depth[k] += 1
                c = int(self.parent[c])
        self.levels = [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1)]
        # The segments' marker lists as one array: segment k's markers are segment_marker[segment_start[k]:...[k + 1]].
        self.segment_start = np.cumsum([0] + [len(m) for m in self.segment_markers]).astype(np.int64)
        self.segment_marker = np.concatenate(self.segment_markers).astype(np.int64)
        first, second = [], []
        for markers in self.segment_markers:
            low, high = np.triu_indices(len(markers), 1)
            first.append(markers[low])
            second.append(markers[high])
        self.pair_first = np.concatenate(first).astype(int)
        self.pair_second = np.concatenate(second).astype(int)
        self.pair_segment = self.marker_segment[self.pair_first]
        self.pair_table_mm = np.linalg.norm(self.marker_local_mm[self.pair_first]
                                            - self.marker_local_mm[self.pair_second], axis=1)
        # (3S, 3S): a step in world rotations (3 per segment) changes joint k's rotation by d_k - d_parent; the
        # root's own row is its world rotation. The final fit's joint prior is built from it.
        self.joint_difference = np.eye(3 * self.segments)
        for k in range(self.segments):
            if self.parent[k] >= 0:
                q = int(self.parent[k])
                self.joint_difference[3 * k:3 * k + 3, 3 * q:3 * q + 3] = -np.eye(3)
        self.joint_difference_gram = self.joint_difference.T @ self.joint_difference
        # _ancestry[c, j] = 1 when joint j (segment j's proximal joint) lies between the root and segment c
        self._ancestry = np.zeros((self.segments, self.segments))
        for c in range(self.segments):
            joint = c
            while self.parent[joint] >= 0:
                self._ancestry[c, joint] = 1.0
                joint = int(self.parent[joint])

    # --- forward kinematics -------------------------------------------------------------------------
    def forward(self, relative: np.ndarray, root_rotation: np.ndarray, root_position_mm: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (S, 3, 3) and origins (S, 3) from relative rotations (S, 3, 3) and the root's pose.

        ``relative[root]`` is ignored; ``root_rotation`` takes its place.
        """
        world = np.empty_like(relative)
        origin = np.empty((self.segments, 3))
        world[self.levels[0]] = root_rotation
        origin[self.levels[0]] = root_position_mm
        for level in self.levels[1:]:
            p = self.parent[level]
            world[level] = world[p] @ relative[level]
            origin[level] = origin[p] + (world[p] @ self.offset_mm[level][:, :, None])[:, :, 0]
        return world, origin

    def marker_positions(self, world: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """(M, 3) world positions of every marker for a pose."""
        seg = self.marker_segment
        return origin[seg] + (world[seg] @ self.marker_local_mm[:, :, None])[:, :, 0]

    def poi_positions(self, world: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """(P, 3) world positions of every point of interest (reference 4.3.3)."""
        seg = self.poi_segment
        return origin[seg] + np.einsum("pij,pj->pi", world[seg], self.poi_local_mm)

    def relative_from_world(self, world: np.ndarray) -> np.ndarray:
        """Joint rotations (S, 3, 3) from world rotations; the root's entry stays its world rotation."""
        relative = world[self._parent_or_self].transpose(0, 2, 1) @ world
        relative[self.root] = world[self.root]
        return relative

    def origins_from_world(self, world: np.ndarray, root_origin_mm: np.ndarray) -> np.ndarray:
        """(S, 3) origins from world rotations: the root's origin plus the joint vectors down each chain."""
        joint_vector = (world[self._parent_or_self] @ self.offset_mm[:, :, None])[:, :, 0]
        return root_origin_mm + self._ancestry @ joint_vector


def _adjacent_table(model: TrackingModel) -> dict[tuple[int, int], tuple[float, float]]:
    """``[dmin, dmax]`` for every marker pair on a parent and a child (reference 4.3.2, figure 4.8a).

    The child's marker stays at a fixed distance ``r`` from the joint, and the parent's at ``q``, so a ball joint
    keeps their distance within ``[|q - r|, q + r]``.
    """
    table: dict[tuple[int, int], tuple[float, float]] = {}
    for child in range(model.segments):
        p = model.parent[child]
        if p < 0:
            continue
        joint = model.offset_mm[child]
        for a in model.segment_markers[p]:
            q = float(np.linalg.norm(model.marker_local_mm[a] - joint))
            for b in model.segment_markers[child]:
                r = float(model.radius_mm[b])
                table[(int(a), int(b))] = (abs(q - r), q + r)
    return table
