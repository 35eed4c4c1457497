"""Re-initialisation (reference 4.3): when most markers go unlabelled (the body left the volume, a long occlusion),
search the whole cloud for a segment with three or more markers (the clique search without a prediction) and grow
the skeleton from it along the joints, up and down the tree.

>>> import numpy as np
>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> from mocap.track.labelling import AdjacentPairs
>>> from mocap.track.model import TrackingModel
>>> from mocap.track.posture import Estimate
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
from mocap.track.posture import Estimate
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

    def run(self, points: np.ndarray, start: Estimate) -> Estimate | None:
        """The best posture grown from a clique of an anchor segment, or None when it labels too little. ``start``
        holds the rotations the segments keep until they are fitted (the last posture, else the T-pose)."""
        model = self.model
        if len(points) < 3 or not self.anchors:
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

    def grow_from(self, state: Estimate, anchor: int, points: np.ndarray) -> None:
        """Pose every segment reachable from a fitted one, child or parent, turning about their shared joint."""
        model = self.model
        queue = [anchor]
        seen = {anchor}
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
