"""Re-initialisation (reference 4.3): when most markers go unlabelled (the body left the volume, a long occlusion),
search the whole cloud for a segment with three or more markers (the clique search without a prediction) and grow
the skeleton from it along the joints, up and down the tree. A body with no segment of three (a sparse marker set)
is found from two adjacent segments of two markers each and the joint they share, placed where both pairs keep
their distances from it: two markers and the joint fix a segment.

>>> import numpy as np
>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> from mocap.track.labelling import AdjacentPairs
>>> from mocap.track.model import TrackingModel
>>> from mocap.track.posture import MEASURED, Estimate
>>> from mocap.track.segment_fit import SegmentFitter
>>> trial = simulate_trial(seed=2, motion="free", seconds=0.1)
>>> model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
>>> points = trial.points_mm[0][np.isfinite(trial.points_mm[0]).all(axis=1)]
>>> fitter = SegmentFitter(model, gate_mm=50.0)
>>> fitter.pair = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
>>> start = Estimate(model, *model.forward(np.tile(np.eye(3), (model.segments, 1, 1)), np.eye(3),
...                                        model.root_origin_mm), len(points))
>>> found = CloudSearch(model, fitter, AdjacentPairs(model, fitter)).run(points, start)
>>> bool(found.labelled_fraction() > 0.8)
True
"""
from __future__ import annotations

import numpy as np

from mocap.track.fit import fit_free
from mocap.track.labelling import AdjacentPairs
from mocap.track.model import TrackingModel
from mocap.track.posture import MEASURED, Estimate
from mocap.track.segment_fit import SegmentFitter
from mocap.track.tolerances import LOST_FRACTION, MAX_CLIQUES, SEARCH_TOL_MM


class CloudSearch:
    """Finds the body in a cloud of unlabelled points with no prediction to go by."""

    def __init__(self, model: TrackingModel, fitter: SegmentFitter, adjacent: AdjacentPairs) -> None:
        self.model = model
        self.fitter = fitter
        self.adjacent = adjacent
        root = int(np.flatnonzero(model.parent < 0)[0])
        self.anchors = sorted((k for k in range(model.segments) if len(model.segment_markers[k]) >= 3),
                              key=lambda k: (-len(model.segment_markers[k]), k != root))
        self.neighbours = [([int(model.parent[k])] if model.parent[k] >= 0 else []) + model.children[k]
                           for k in range(model.segments)]
        # Two markers and the joint fix a segment: a parent and a child of two markers each, with the joint they
        # share, are an anchor too (a sparse marker set has no segment of three). Nearest the root first.
        depth = [0] * model.segments
        for level, members in enumerate(model.levels):
            for k in members:
                depth[int(k)] = level
        self.joint_anchors = sorted(((int(model.parent[c]), c) for c in range(model.segments)
                                     if model.parent[c] >= 0 and len(model.segment_markers[c]) >= 2
                                     and len(model.segment_markers[int(model.parent[c])]) >= 2),
                                    key=lambda pc: (depth[pc[0]], -len(model.segment_markers[pc[0]])
                                                    - len(model.segment_markers[pc[1]])))

    def run(self, points: np.ndarray, start: Estimate) -> Estimate | None:
        """The best posture grown from a clique of an anchor segment, or None when it labels too little. ``start``
        holds the rotations the segments keep until they are fitted (the last posture, else the T-pose)."""
        model = self.model
        if len(points) < 3 or not (self.anchors or self.joint_anchors):
            return None
        pair = self.fitter.pair
        best: Estimate | None = None
        for anchor in self.anchors[:3]:
            markers = model.segment_markers[anchor]
            for chosen, slots in self.cliques(anchor, points, pair):
                state = Estimate(model, start.world, start.origin, len(points))
                rotation, origin = fit_free(model.marker_local_mm[markers[slots]], points[chosen], np.eye(3),
                                            np.zeros(3))
                # The clique placed the segment; its other markers are then looked for where they must be.
                distance = np.full((model.markers, len(points)), np.inf)
                distance[markers] = np.linalg.norm((origin + model.marker_local_mm[markers] @ rotation.T)[:, None]
                                                   - points[None], axis=2)
                state.world[anchor], state.origin[anchor] = rotation, origin
                if not self.fitter.fit_segment(state, anchor, points, distance, None, gated=True, prior=rotation):
                    continue
                self.grow_from(state, anchor, points)
                if best is None or (state.labels >= 0).sum() > (best.labels >= 0).sum():
                    best = state
            if best is not None and best.labelled_fraction() > 0.8:
                break
        for parent, child in self.joint_anchors[:3] if best is None or best.labelled_fraction() <= 0.8 else []:
            for marker_slots, taken, poses in self.joint_cliques(parent, child, points, pair):
                state = Estimate(model, start.world, start.origin, len(points))
                for k, (rotation, origin), mine, seen in zip((parent, child), poses, marker_slots, taken, strict=True):
                    state.world[k], state.origin[k] = rotation, origin
                    state.status[k] = MEASURED
                    state.assign(model.segment_markers[k][mine], seen)
                self.grow_from(state, parent, points, fitted={parent, child})
                if best is None or (state.labels >= 0).sum() > (best.labels >= 0).sum():
                    best = state
            if best is not None and best.labelled_fraction() > 0.8:
                break
        if best is None or best.labelled_fraction() < LOST_FRACTION:
            return None
        self.adjacent.check(best)
        return best

    def cliques(self, k: int, points: np.ndarray, pair: np.ndarray) -> list[tuple[list[int], list[int]]]:
        """Triples of points whose distances match the segment's three most spread markers, best first."""
        table = self.model.pair_mm[k]
        n = len(table)
        triples = [(a, b, c) for a in range(n) for b in range(a + 1, n) for c in range(b + 1, n)]
        a, b, c = max(triples, key=lambda t: table[t[0], t[1]] * table[t[0], t[2]] * table[t[1], t[2]])
        tol = SEARCH_TOL_MM
        first, second = np.nonzero(np.abs(pair - table[a, b]) < tol)
        out = []
        for i, j in zip(first, second, strict=True):
            if i == j:
                continue
            ok = (np.abs(pair[i] - table[a, c]) < tol) & (np.abs(pair[j] - table[b, c]) < tol)
            for m in np.flatnonzero(ok):
                error = abs(pair[i, j] - table[a, b]) + abs(pair[i, m] - table[a, c]) + abs(pair[j, m] - table[b, c])
                out.append((error, [int(i), int(j), int(m)], [a, b, c]))
        out.sort(key=lambda e: e[0])
        return [(chosen, slots) for _, chosen, slots in out[:MAX_CLIQUES]]

    def joint_cliques(self, parent: int, child: int, points: np.ndarray, pair: np.ndarray
                      ) -> list[tuple[list[list[int]], list[list[int]], list[tuple[np.ndarray, np.ndarray]]]]:
        """Two points for each of two adjacent segments' most spread markers whose distances match them, with the
        joint between placed where both pairs keep their distances from it; best first. Each: per segment, the
        marker slots and points taken, and its pose (rotation, origin) from its two markers and the joint."""
        model = self.model
        tol = SEARCH_TOL_MM
        joint_in_parent = model.offset_mm[child]
        sides = []
        for k, joint in ((parent, joint_in_parent), (child, np.zeros(3))):
            table = model.pair_mm[k]
            a, b = np.unravel_index(np.argmax(table), table.shape)
            local = model.marker_local_mm[model.segment_markers[k][[a, b]]]
            first, second = np.nonzero(np.abs(pair - table[a, b]) < tol)
            keep = first != second
            sides.append(([int(a), int(b)], local, np.linalg.norm(local - joint, axis=1), first[keep], second[keep]))
        (slots_p, local_p, radius_p, i, j), (slots_c, local_c, radius_c, k, m) = sides
        if len(i) == 0 or len(k) == 0:
            return []
        # Every combination of a parent pair and a child pair of four distinct points, kept while each cross
        # distance lies within the ball joint's [|q - r|, q + r] (reference 4.3.2).
        grid_p, grid_c = np.meshgrid(np.arange(len(i)), np.arange(len(k)), indexing="ij")
        pi, ci = grid_p.ravel(), grid_c.ravel()
        quad = np.stack([i[pi], j[pi], k[ci], m[ci]], axis=1)
        distinct = (quad[:, :2, None] != quad[:, None, 2:]).all(axis=(1, 2))
        quad = quad[distinct]
        for x in range(2):
            for y in range(2):
                d = pair[quad[:, x], quad[:, 2 + y]]
                quad = quad[(d >= abs(radius_p[x] - radius_c[y]) - tol) & (d <= radius_p[x] + radius_c[y] + tol)]
        if len(quad) == 0:
            return []
        centres, error = _joint_between(points[quad[:, 0]], points[quad[:, 1]], radius_p, points[quad[:, 2]],
                                        points[quad[:, 3]], radius_c)
        good = np.flatnonzero(error < tol)
        out = []
        for q in good[np.argsort(error[good])][:MAX_CLIQUES]:
            joint = centres[q]
            rotation_p, origin_p = fit_free(np.vstack([local_p, joint_in_parent]),
                                            np.vstack([points[quad[q, :2]], joint]), np.eye(3), np.zeros(3))
            rotation_c, _ = fit_free(np.vstack([local_c, np.zeros(3)]), np.vstack([points[quad[q, 2:]], joint]),
                                     np.eye(3), np.zeros(3))
            out.append(([slots_p, slots_c], [[int(quad[q, 0]), int(quad[q, 1])], [int(quad[q, 2]), int(quad[q, 3])]],
                        [(rotation_p, origin_p), (rotation_c, joint)]))
        return out

    def grow_from(self, state: Estimate, anchor: int, points: np.ndarray, fitted: set[int] | None = None) -> None:
        """Pose every segment reachable from a fitted one, child or parent, turning about their shared joint
        (``fitted``: the segments posed already, the anchor's included)."""
        model = self.model
        queue = [anchor] + sorted((fitted or set()) - {anchor})
        seen = {anchor} | (fitted or set())
        while queue:
            k = queue.pop(0)
            for n in self.neighbours[k]:
                if n in seen:
                    continue
                seen.add(n)
                if model.parent[n] == k:          # a child turns about its proximal joint
                    pivot = state.origin[k] + state.world[k] @ model.offset_mm[n]
                    local = None
                    state.origin[n] = pivot
                    state.world[n] = state.world[k]
                else:                              # the parent turns about this segment's proximal joint
                    pivot = state.origin[k]
                    local = model.marker_local_mm[model.segment_markers[n]] - model.offset_mm[k]
                    state.world[n] = state.world[k]
                # Without a prediction one point at the right distance from the joint proves nothing: two at least.
                self.fitter.fit_segment(state, n, points, None, pivot, gated=False, prior=state.world[n],
                                        local=local, least=min(2, len(model.segment_markers[n])))
                if model.parent[n] != k:
                    state.origin[n] = pivot - state.world[n] @ model.offset_mm[k]
                # Unfitted segments keep their neighbour's rotation (the T-pose between them), so the tree stays
                # whole and the growth goes on through them.
                queue.append(n)


ANGLES = 72                # the joint looked for around the parent's marker axis, every 5 degrees, then refined


def _joint_between(a: np.ndarray, b: np.ndarray, radius_ab: np.ndarray, c: np.ndarray, d: np.ndarray,
                   radius_cd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For n cases of two points (a, b) of one segment and two (c, d) of the next: the joint at distances
    ``radius_ab`` from a and b (a circle about the line ab) that best keeps ``radius_cd`` from c and d, and its
    RMS miss (mm). (n, 3) arrays; the circle is searched every 5 degrees and refined by a parabola.

    >>> a, b = np.array([[0.0, 0, 0]]), np.array([[100.0, 0, 0]])
    >>> joint = np.array([50.0, 30, 40])
    >>> c, d = np.array([[50.0, 30, 140]]), np.array([[120.0, 30, 40]])
    >>> found, miss = _joint_between(a, b, np.linalg.norm(joint - [a[0], b[0]], axis=1), c, d,
    ...                              np.linalg.norm(joint - [c[0], d[0]], axis=1))
    >>> bool(np.linalg.norm(found[0] - joint) < 1.0 and miss[0] < 0.5)
    True
    """
    axis = b - a
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    unit = axis / np.maximum(length, 1e-9)
    along = (radius_ab[0] ** 2 - radius_ab[1] ** 2 + length[:, 0] ** 2) / (2 * np.maximum(length[:, 0], 1e-9))
    ring = np.sqrt(np.maximum(radius_ab[0] ** 2 - along ** 2, 0.0))
    helper = np.where(np.abs(unit[:, :1]) < 0.9, [[1.0, 0, 0]], [[0.0, 1, 0]])
    u = np.cross(unit, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(unit, u)
    centre = a + along[:, None] * unit

    def at(theta: np.ndarray) -> np.ndarray:
        return centre[:, None] + ring[:, None, None] * (np.cos(theta)[..., None] * u[:, None]
                                                        + np.sin(theta)[..., None] * v[:, None])

    def miss(joint: np.ndarray) -> np.ndarray:
        return np.sqrt(0.5 * ((np.linalg.norm(joint - c[:, None], axis=2) - radius_cd[0]) ** 2
                              + (np.linalg.norm(joint - d[:, None], axis=2) - radius_cd[1]) ** 2))
    step = 2 * np.pi / ANGLES
    theta = np.broadcast_to(np.arange(ANGLES) * step, (len(a), ANGLES))
    errors = miss(at(theta))
    best = np.argmin(errors, axis=1)
    rows = np.arange(len(a))
    e0, e1, e2 = (errors[rows, (best + shift) % ANGLES] for shift in (-1, 0, 1))
    curvature = e0 - 2 * e1 + e2
    shift = np.where(curvature > 1e-12, 0.5 * (e0 - e2) / np.maximum(curvature, 1e-12), 0.0)
    refined = ((best + np.clip(shift, -1, 1)) * step)[:, None]
    joint = at(refined)
    return joint[:, 0], miss(joint)[:, 0]
