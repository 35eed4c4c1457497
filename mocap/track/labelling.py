"""Steps 2-4 of tracking with a prediction (reference 4.3): the per-frame labelling pass down the tree.

Each segment, parents first, turns about the joint its parent has just been fitted to: its markers' hypotheses
are gated by the prediction and pruned against it (`SegmentFitter`). An inner segment none of whose markers are
found hands over to inverse kinematics with its child (`InverseKinematics`). Markers unseen for a while are then
looked for around their joint without the gate, and labelled pairs across a joint must keep their ``[dmin, dmax]``
(`AdjacentPairs`).

>>> import numpy as np
>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_posture, truth_skeleton
>>> from mocap.track.inverse_kinematics import InverseKinematics
>>> from mocap.track.model import TrackingModel
>>> from mocap.track.segment_fit import SegmentFitter
>>> trial = simulate_trial(seed=2, motion="free", seconds=0.1)
>>> skeleton = truth_skeleton(trial.body, trial.layout)
>>> model = TrackingModel.from_skeleton(skeleton)
>>> points = trial.points_mm[0][np.isfinite(trial.points_mm[0]).all(axis=1)]
>>> fitter = SegmentFitter(model, gate_mm=50.0)
>>> fitter.pair = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
>>> world, origin = (posture[0] for posture in truth_posture(trial, skeleton))   # a perfect prediction
>>> labelling = LabellingPass(model, fitter, InverseKinematics(model))
>>> state = labelling.run(points, world, origin, np.zeros(model.markers, dtype=int), None, None)
>>> bool(state.labelled_fraction() > 0.8)
True
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from mocap.track import kernels
from mocap.track.fit import fit_about_all
from mocap.track.inverse_kinematics import InverseKinematics
from mocap.track.model import TrackingModel
from mocap.track.posture import MEASURED, Estimate
from mocap.track.segment_fit import SegmentFitter
from mocap.track.tolerances import (
    PAIR_TOL_MM,
    PRUNE_DEG,
    REACQUIRE_FRAMES,
    REACQUIRE_MAX_TURN_DEG,
    SEARCH_SHELL_TOL_MM,
    SKIP_FIT_MM,
)


class AdjacentPairs:
    """Step 3's kinematic test: labelled marker pairs across a joint must keep their ``[dmin, dmax]``."""

    def __init__(self, model: TrackingModel, fitter: SegmentFitter) -> None:
        self.fitter = fitter
        pairs = list(model.adjacent_mm.items())
        self.first = np.array([a for (a, _), _ in pairs], dtype=int)
        self.second = np.array([b for (_, b), _ in pairs], dtype=int)
        self.low_mm = np.array([r[0] for _, r in pairs])
        self.high_mm = np.array([r[1] for _, r in pairs])

    def check(self, state: Estimate) -> None:
        """Unlabel both markers of every pair out of its range (distances from this frame's ``fitter.pair``)."""
        a, b, low, high = self.first, self.second, self.low_mm, self.high_mm
        pa, pb = state.labels[a], state.labels[b]
        both = (pa >= 0) & (pb >= 0)
        if not both.any():
            return
        d = self.fitter.pair[pa[both], pb[both]]
        bad = (d < low[both] - PAIR_TOL_MM) | (d > high[both] + PAIR_TOL_MM)
        if bad.any():
            state.labels[a[both][bad]] = -1
            state.labels[b[both][bad]] = -1


class LabellingPass:
    """One frame's labelling with a prediction: segments in parent-first order, each fitted about its joint."""

    def __init__(self, model: TrackingModel, fitter: SegmentFitter, inverse_kinematics: InverseKinematics) -> None:
        self.model = model
        self.fitter = fitter
        self.inverse_kinematics = inverse_kinematics
        self.adjacent = AdjacentPairs(model, fitter)
        self._has_children = np.array([bool(c) for c in model.children])
        self._has_markers = np.array([len(m) > 0 for m in model.segment_markers])

    def run(self, points: np.ndarray, world: np.ndarray, origin: np.ndarray, marker_unseen: np.ndarray,
            last_world: np.ndarray | None, target: np.ndarray | None) -> Estimate:
        """Label ``points`` (n, 3) from the predicted posture (``world``, ``origin``). ``marker_unseen`` counts the
        frames each marker has gone unlabelled; ``last_world`` is the last frame's posture; inverse kinematics
        writes what it solves into ``target``, the final fit's pull.

        The tree is walked a level at a time (a level's segments hang only on segments already fitted): the
        level's joints follow their parents at once, the segments whose every marker has a point beyond doubt
        are taken (and posed) together, and only the rest go through the per-segment hypothesis search."""
        model = self.model
        state = Estimate(model, world, origin, len(points))
        predicted_markers = model.marker_positions(world, origin)
        distance = cdist(predicted_markers, points) if len(points) else np.zeros((model.markers, 0))
        self.fitter.prepare(points, distance)
        quick, partial, far = self._easy_segments(distance)
        easy = self.fitter.easy
        if easy is None or not len(points):
            easy = np.full(model.markers, -1, dtype=np.int64)
        done = np.zeros(model.segments, dtype=bool)
        for level in model.levels:
            todo = level[~done[level]]
            if not len(todo):
                continue
            done[self._level_step(state, todo, quick, partial, far, easy, points, world)] = True
            for k in todo[~done[todo]]:
                p = model.parent[k]
                pivot = state.origin[k] if p >= 0 else None
                fitted = self.fitter.fit_segment(state, k, points, distance, pivot, gated=True,
                                                 prior=state.world[k].copy())
                done[k] = True
                if not fitted and p >= 0:
                    # Its children come in the next level and follow whatever this segment becomes.
                    for child in model.children[k]:
                        if self.inverse_kinematics.solve(state, k, child, points, distance, self.fitter,
                                                          last_world, target):
                            done[child] = True
        self._reacquire(state, points, marker_unseen)
        self.adjacent.check(state)
        return state

    def _level_step(self, state: Estimate, todo: np.ndarray, quick: np.ndarray, partial: np.ndarray,
                    far: np.ndarray, easy: np.ndarray, points: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """One level before its searches: the joints follow their parents as fitted now (the segments keep their
        predicted joint rotations), and the quick segments are taken and posed; returns those taken. Compiled
        (`mocap.track.kernels.level_step`); `_level_step_arrays` is the array form."""
        model = self.model
        taken = kernels.level_step(todo, quick, partial, far, easy, points, predicted, state.world, state.origin,
                                   state.status, state.labels, state.claimed, model.parent, model.offset_mm,
                                   model.segment_start, model.segment_marker, model.marker_local_mm, PRUNE_DEG,
                                   MEASURED)
        return todo[taken]

    def _level_step_arrays(self, state: Estimate, todo: np.ndarray, quick: np.ndarray, partial: np.ndarray,
                           far: np.ndarray, easy: np.ndarray, points: np.ndarray, predicted: np.ndarray
                           ) -> np.ndarray:
        """`_level_step` in array form, one numpy operation per step (the reference)."""
        inner = todo[self.model.parent[todo] >= 0]
        if len(inner):
            self._follow_parents(state, inner, predicted)
        return self._take_easy(state, todo[quick[todo]], partial, far, points)

    def _easy_segments(self, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The usual case, checked for all segments at once: (S,) segments whose every marker either has a point
        beyond doubt (`SegmentFitter.prepare`) or no point within the gate at all (hidden), with at least one of
        the first kind, whose points keep the segment's distance table; (S,) which of them have a hidden marker;
        (S,) which have children and a point SKIP_FIT_MM or more from its prediction. For such a segment the
        hypothesis search has one hypothesis, these points, so it is skipped."""
        model = self.model
        easy = self.fitter.easy
        none = np.zeros(model.segments, dtype=bool)
        if easy is None or distance.shape[1] < 2:
            return none, none, none
        return kernels.easy_segments(distance, easy, self.fitter.pair, self.fitter.gate_mm, PAIR_TOL_MM, SKIP_FIT_MM,
                                     model.marker_segment, model.pair_first, model.pair_second, model.pair_table_mm,
                                     self._has_children, model.segments)

    def _easy_segments_arrays(self, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_easy_segments` in array form (the reference the compiled one is tested against)."""
        model = self.model
        easy = self.fitter.easy
        none = np.zeros(model.segments, dtype=bool)
        if easy is None or distance.shape[1] < 2:
            return none, none, none
        seen = easy >= 0
        hidden = ~seen & (distance.min(axis=1) >= self.fitter.gate_mm)
        count = model.segments
        quick = np.bincount(model.marker_segment[~seen & ~hidden], minlength=count) == 0
        quick &= np.bincount(model.marker_segment[seen], minlength=count) > 0
        first, second = easy[model.pair_first], easy[model.pair_second]
        both = (first >= 0) & (second >= 0)
        miss = np.abs(self.fitter.pair[first[both], second[both]] - model.pair_table_mm[both]) > PAIR_TOL_MM
        quick &= np.bincount(model.pair_segment[both][miss], minlength=count) == 0
        partial = quick & (np.bincount(model.marker_segment[hidden], minlength=count) > 0)
        off = np.flatnonzero(seen)
        off = off[distance[off, easy[off]] >= SKIP_FIT_MM]
        far = (np.bincount(model.marker_segment[off], minlength=count) > 0) & self._has_children
        return quick, partial, far

    def _take_easy(self, state: Estimate, segments: np.ndarray, partial: np.ndarray, far_segments: np.ndarray,
                   points: np.ndarray) -> np.ndarray:
        """Label ``segments`` (of one level, each quick in `_easy_segments`) with their points beyond doubt, unless
        a segment fitted before took one of them. As the per-segment fit would: a segment with children is posed
        from its points when its prediction misses by SKIP_FIT_MM or more (its children turn about its distal
        joints; the final fit poses the rest), and a segment with hidden markers is posed and must lie within
        PRUNE_DEG of its prediction. Returns the segments taken; the others go through the full search."""
        if not len(segments):
            return segments
        model, easy = self.model, self.fitter.easy
        assert easy is not None
        wanted = np.zeros(model.segments, dtype=bool)
        wanted[segments] = True
        markers = np.flatnonzero(wanted[model.marker_segment] & (easy >= 0))
        clash = state.claimed[easy[markers]]
        if clash.any():
            wanted[model.marker_segment[markers[clash]]] = False
            segments = segments[wanted[segments]]
            markers = markers[wanted[model.marker_segment[markers]]]
            if not len(segments):
                return segments
        far = far_segments[segments]
        posed = far | partial[segments]
        accept = np.ones(len(segments), dtype=bool)
        if posed.any():
            chosen_segments = segments[posed]
            prior = state.world[chosen_segments]
            rotation = np.empty((len(chosen_segments), 3, 3))
            root_origin = {}
            root = model.parent[chosen_segments] < 0
            for n in np.flatnonzero(root):
                k = chosen_segments[n]
                mine = markers[model.marker_segment[markers] == k]
                rotation[n], root_origin[n] = self.fitter.pose(None, model.marker_local_mm[mine], points[easy[mine]],
                                                               prior[n], state.origin[k])
            if (~root).any():
                inner = chosen_segments[~root]
                slot = np.full(model.segments, -1)
                slot[inner] = np.arange(len(inner))
                mine = markers[slot[model.marker_segment[markers]] >= 0]
                rotation[~root] = fit_about_all(state.origin[inner], model.marker_local_mm[mine], points[easy[mine]],
                                                slot[model.marker_segment[mine]], prior[~root])
            turned = np.degrees(np.arccos(np.clip((np.einsum("nij,nij->n", rotation, prior) - 1) / 2, -1.0, 1.0)))
            accept[posed] = ~partial[chosen_segments] | (turned <= PRUNE_DEG)
            write = far[posed] & accept[posed]
            state.world[chosen_segments[write]] = rotation[write]
            for n, origin in root_origin.items():
                if write[n]:
                    state.origin[chosen_segments[n]] = origin
        if not accept.all():
            segments = segments[accept]
            kept = np.zeros(model.segments, dtype=bool)
            kept[segments] = True
            markers = markers[kept[model.marker_segment[markers]]]
        chosen = easy[markers]
        state.status[segments] = MEASURED
        state.labels[markers] = chosen
        state.claimed[chosen] = True
        return segments

    def _follow_parents(self, state: Estimate, segments: np.ndarray, predicted: np.ndarray) -> None:
        """``segments`` (of one level) keep their predicted joint rotations under their parents as fitted now."""
        p = self.model.parent[segments]
        relative = predicted[p].transpose(0, 2, 1) @ predicted[segments]
        state.world[segments] = state.world[p] @ relative
        state.origin[segments] = state.origin[p] + (state.world[p] @ self.model.offset_mm[segments][:, :, None])[..., 0]

    def _follow_parent(self, state: Estimate, k: int, relative: np.ndarray) -> None:
        p = self.model.parent[k]
        state.world[k] = state.world[p] @ relative
        state.origin[k] = state.origin[p] + state.world[p] @ self.model.offset_mm[k]

    def _reacquire(self, state: Estimate, points: np.ndarray, marker_unseen: np.ndarray) -> None:
        """Markers unseen long enough for the prediction to be stale are looked for around their joint, which the
        parent places, without the prediction's gate (a local re-initialisation), among the points no segment
        took in the gated pass. It must find more of the segment's markers than before, and at least two."""
        model = self.model
        stale = (state.labels < 0) & (marker_unseen >= REACQUIRE_FRAMES)
        if not stale.any():
            return
        for k in np.unique(model.marker_segment[stale]):
            p = model.parent[k]
            markers = model.segment_markers[k]
            if p < 0 or state.status[p] != MEASURED:
                continue
            mine = state.labels[markers]
            got = int((mine >= 0).sum())
            stale_markers = int((marker_unseen[markers] >= REACQUIRE_FRAMES).sum())
            if got == len(markers) or stale_markers == 0 or got >= 2 + stale_markers:
                continue
            # The search needs got + 1 markers (and two): besides its own, a point no one took on one of its
            # markers' shells around the joint. Without one the search cannot succeed, so it is not run.
            pivot = state.origin[p] + state.world[p] @ model.offset_mm[k]
            free = points[~state.claimed] - pivot
            shell = np.abs(np.sqrt(np.einsum("ni,ni->n", free, free))[None, :] - model.radius_mm[markers][:, None])
            on_shell = int((shell < SEARCH_SHELL_TOL_MM).any(axis=0).sum())
            if on_shell == 0 or on_shell + got < 2:
                continue
            kept = (state.world[k].copy(), state.status[k], mine.copy())
            state.release(markers)
            self._follow_parent(state, k, state.world[p].T @ state.world[k])
            if not self.fitter.fit_segment(state, k, points, None, state.origin[k], gated=False,
                                           prior=state.world[k].copy(), least=max(2, got + 1),
                                           max_turn_deg=REACQUIRE_MAX_TURN_DEG):
                state.world[k], state.status[k] = kept[0], kept[1]
                state.assign(markers[kept[2] >= 0], list(kept[2][kept[2] >= 0]))
