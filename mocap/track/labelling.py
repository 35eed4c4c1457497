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

from mocap.track.inverse_kinematics import InverseKinematics
from mocap.track.model import TrackingModel
from mocap.track.posture import MEASURED, Estimate
from mocap.track.segment_fit import SegmentFitter
from mocap.track.tolerances import PAIR_TOL_MM, REACQUIRE_FRAMES, REACQUIRE_MAX_TURN_DEG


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
        self.order = list(range(model.segments))           # the skeleton lists parents first

    def run(self, points: np.ndarray, world: np.ndarray, origin: np.ndarray, marker_unseen: np.ndarray,
            last_world: np.ndarray | None, target: np.ndarray | None) -> Estimate:
        """Label ``points`` (n, 3) from the predicted posture (``world``, ``origin``). ``marker_unseen`` counts the
        frames each marker has gone unlabelled; ``last_world`` is the last frame's posture; inverse kinematics
        writes what it solves into ``target``, the final fit's pull."""
        model = self.model
        state = Estimate(model, world, origin, len(points))
        predicted_markers = model.marker_positions(world, origin)
        distance = np.linalg.norm(predicted_markers[:, None, :] - points[None, :, :], axis=2) if len(points) \
            else np.zeros((model.markers, 0))
        self.fitter.prepare(points, distance)
        done = np.zeros(model.segments, dtype=bool)
        for k in self.order:
            if done[k]:
                continue
            p = model.parent[k]
            if p >= 0:
                # The joint follows the parent as fitted now; the segment keeps its predicted joint rotation.
                self._follow_parent(state, k, world[p].T @ world[k])
            pivot = state.origin[k] if p >= 0 else None
            fitted = self.fitter.fit_segment(state, k, points, distance, pivot, gated=True, prior=state.world[k].copy())
            done[k] = True
            if not fitted and p >= 0:
                # Its children come later in the order and follow whatever this segment becomes.
                for child in model.children[k]:
                    if self.inverse_kinematics.solve(state, k, child, points, distance, self.fitter, last_world,
                                                      target):
                        done[child] = True
        self._reacquire(state, points, marker_unseen)
        self.adjacent.check(state)
        return state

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
            kept = (state.world[k].copy(), state.status[k], mine.copy())
            state.release(markers)
            self._follow_parent(state, k, state.world[p].T @ state.world[k])
            if not self.fitter.fit_segment(state, k, points, None, state.origin[k], gated=False,
                                           prior=state.world[k].copy(), least=max(2, got + 1),
                                           max_turn_deg=REACQUIRE_MAX_TURN_DEG):
                state.world[k], state.status[k] = kept[0], kept[1]
                state.assign(markers[kept[2] >= 0], list(kept[2][kept[2] >= 0]))
