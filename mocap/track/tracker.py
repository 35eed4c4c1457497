"""Real-time skeleton tracking of unlabelled markers, frame by frame (reference 4.3): the same code for a file and
for a live stream.

Per frame:

1. **Predict** the posture (`PosturePredictor`: DESP on every joint quaternion and the root).
2. **Hypotheses per segment**, the rigid clique search: each marker's candidates are the points within 50 mm of its
   predicted position that also lie at the marker's distance from the segment's joint, which is already placed by
   the parent (the continuous form of the thesis's adjacent-segment lookup tables); the candidates are combined
   into assignments whose inter-marker distances match the segment's distance table, and each gets a model
   alignment error.
3. **Pruning** against the prediction (a segment turned more than 12 degrees from it is not taken) and against the
   kinematic constraints (a fitted marker farther than 15 mm from its model position is dropped; the joint keeps
   parent and child together by construction; marker pairs across a joint must keep their ``[dmin, dmax]``).
4. **Inverse kinematics** for an inner segment whose markers are all hidden while its child's are seen; what the
   child's markers leave open (the inner segment's twist) goes to the joint that usually moves that way
   (`JointMotion`, learned while both are seen).
5. **Posture**: the best hypothesis per segment, fitted about its joint; hidden markers become virtual markers at
   their model positions.

When most markers go unlabelled (the body left the volume, a long occlusion) the tracker searches the whole cloud
for a segment with three or more markers (the clique search without a prediction), or two adjacent segments of two
and their joint, and grows the skeleton from it along the joints, up and down the tree; no prediction is trusted
until that works.

This module runs the frame loop and the final fit; the steps live in `labelling` (steps 2-4 down the tree),
`segment_fit` (one segment's hypotheses, pruning and fit), `inverse_kinematics` (step 4), `search`
(re-initialisation) and `tolerances` (every gate); `kernels` compiles their per-frame arithmetic. `TrackedFrame`
and the status codes come from `posture`.

>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> trial = simulate_trial(seed=2, motion="free", seconds=2.0)
>>> tracker = Tracker(TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout)))
>>> frames = [tracker.step(points) for points in trial.points_mm]
>>> bool(sum(f.observed.mean() for f in frames) / len(frames) > 0.85)
True
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from mocap.track import kernels
from mocap.track.fit import refine_posture
from mocap.track.inverse_kinematics import InverseKinematics
from mocap.track.joint_motion import JointMotion
from mocap.track.labelling import LabellingPass
from mocap.track.model import TrackingModel
from mocap.track.posture import INVERSE_KINEMATICS, MEASURED, PREDICTED, Estimate, TrackedFrame
from mocap.track.predict import PosturePredictor
from mocap.track.rotations import matrices_from_quaternions, quaternions_from_matrices
from mocap.track.search import CloudSearch
from mocap.track.segment_fit import SegmentFitter
from mocap.track.tolerances import (
    GATE_MM,
    LOST_FRACTION,
    LOST_FRAMES,
    RESIDUAL_MM,
    SEARCH_EVERY_FRAMES,
    SMOOTHING_MM_PER_RAD,
)

# Re-exported: callers import the frame and the status codes from here.
__all__ = ["GATE_MM", "INVERSE_KINEMATICS", "MEASURED", "PREDICTED", "SMOOTHING_MM_PER_RAD", "TrackedFrame", "Tracker"]


class Tracker:
    """Feed ``step(points_mm)`` one frame of unlabelled points (n, 3) at a time; NaN rows are ignored."""

    def __init__(self, model: TrackingModel, gate_mm: float = GATE_MM,
                 smoothing_mm_per_rad: float = SMOOTHING_MM_PER_RAD) -> None:
        kernels.warm_up()           # the compiled kernels, before the first frame (once per process)
        self.model = model
        self.smoothing_mm_per_rad = smoothing_mm_per_rad
        self._target: np.ndarray | None = None
        self.fitter = SegmentFitter(model, gate_mm)
        self.predictor = PosturePredictor(model.segments)
        self.reinitialisations = 0
        self._lost_for = LOST_FRAMES
        self._last: TrackedFrame | None = None
        self._marker_unseen = np.zeros(model.markers, dtype=int)
        self._search_wait = 0
        self.inverse_kinematics = InverseKinematics(model)
        self.labelling = LabellingPass(model, self.fitter, self.inverse_kinematics)
        self.search = CloudSearch(model, self.fitter, self.labelling.adjacent)
        self._root = int(np.flatnonzero(model.parent < 0)[0])
        self._has_parent = model.parent >= 0
        self._parent_or_self = np.where(self._has_parent, model.parent, np.arange(model.segments))
        self._order = np.concatenate(model.levels).astype(np.int64)          # parents first

    @property
    def gate_mm(self) -> float:
        """A marker moves at most this far from its prediction."""
        return self.fitter.gate_mm

    @property
    def joint_motion(self) -> JointMotion:
        """Each joint's learned rates of twist and swing (the inverse kinematics' priors)."""
        return self.inverse_kinematics.joint_motion

    # --- the frame loop ---------------------------------------------------------------------------
    def step(self, points_mm: np.ndarray) -> TrackedFrame:
        cloud = np.asarray(points_mm, dtype=float).reshape(-1, 3)
        keep = np.flatnonzero(np.isfinite(cloud).all(axis=1))
        points = cloud[keep]
        self.fitter.pair = cdist(points, points)
        result, searched = self._estimate(points)
        self._final_fit(result, points)
        frame = self._finish(result, points, keep, searched)
        self._learn(frame)
        self._last = frame
        return frame

    def _estimate(self, points: np.ndarray) -> tuple[Estimate, bool]:
        """This frame's labelling: from the prediction while tracking, from the whole cloud when lost; and
        whether the cloud was searched."""
        result: Estimate | None = None
        searched = False
        self._target = None
        if self._lost_for < LOST_FRAMES and self.predictor.ready:
            world, origin = self._predicted_pose()
            self._target = world.copy()        # inverse kinematics replaces its entries with what it solved
            result = self.labelling.run(points, world, origin, self._marker_unseen,
                                        self._last.world if self._last is not None else None, self._target)
            if result.labelled_fraction() < LOST_FRACTION:
                self._lost_for += 1
        if self._lost_for >= LOST_FRAMES and self._search_wait > 0:
            self._search_wait -= 1            # lost: the whole-cloud search runs a few times a second, not always
        elif self._lost_for >= LOST_FRAMES:
            found = self.search.run(points, self._guess(len(points)))
            searched = True
            self._search_wait = 0 if found is not None else SEARCH_EVERY_FRAMES - 1
            if found is not None and (result is None or found.labelled_fraction() > result.labelled_fraction()):
                result = found
                self._target = None
                self._lost_for = 0
                self.reinitialisations += 1
                self.predictor.reset()          # the motion before the loss says nothing about now
        elif result is not None and result.labelled_fraction() >= LOST_FRACTION:
            self._lost_for = 0
        if result is None:
            result = self._guess(len(points))
        return result, searched

    def _learn(self, frame: TrackedFrame) -> None:
        """After a frame: what each marker and joint was last seen doing, and the predictor's next input."""
        self._marker_unseen = np.where(frame.observed, 0, self._marker_unseen + 1)
        measured = frame.status == MEASURED
        both = self._has_parent & measured & measured[self._parent_or_self]
        self.inverse_kinematics.remember(frame.relative, both)
        if frame.tracking:
            quats = kernels.quaternions_from_matrices(frame.relative) if self.predictor.compiled \
                else quaternions_from_matrices(frame.relative)
            # A segment seen by fewer than two markers (or not at all) has a joint rotation partly guessed: it is
            # predicted to hold still rather than to keep turning, or its unseen twist would drift away.
            seen = np.bincount(self.model.marker_segment[frame.observed], minlength=self.model.segments)
            # So is the joint of a segment whose parent is guessed (a hand below a hidden forearm).
            guessed = ~measured | (self._has_parent & ~measured[self._parent_or_self])
            self.predictor.update(quats, frame.origin_mm[self._root], hold=(seen < 2) | guessed)

    def _predicted_pose(self) -> tuple[np.ndarray, np.ndarray]:
        if self.predictor.compiled:
            model = self.model
            return kernels.predict_pose(*self.predictor.state(), self.predictor.gain, self._order, model.parent,
                                        model.offset_mm, self._root)
        quats, root_position = self.predictor.predict()
        relative = matrices_from_quaternions(quats)
        return self.model.forward(relative, relative[self._root], root_position)

    def _guess(self, points: int) -> Estimate:
        """No body found: hold the last posture (or the T-pose where it was calibrated) and label nothing."""
        if self._last is not None:
            return Estimate(self.model, self._last.world, self._last.origin_mm, points)
        model = self.model
        return Estimate(model, *model.forward(np.tile(np.eye(3), (model.segments, 1, 1)), np.eye(3),
                                              model.root_origin_mm), points)

    def _final_fit(self, state: Estimate, points: np.ndarray) -> None:
        """Step 5: fit the whole posture to the labelled markers; drop a label that still does not fit, refit."""
        model = self.model
        seen = state.labels >= 0
        if not seen.any():
            return
        seen_mm = np.zeros((model.markers, 3))
        seen_mm[seen] = points[state.labels[seen]]
        start_world = state.world
        world, origin = refine_posture(model, start_world, state.origin[model.root], seen_mm, seen,
                                       target=self._target, target_mm_per_rad=self.smoothing_mm_per_rad)
        miss = np.linalg.norm(model.marker_positions(world, origin) - seen_mm, axis=1)
        bad = seen & (miss > RESIDUAL_MM)
        if bad.any():
            state.labels[bad] = -1
            world, origin = refine_posture(model, start_world, state.origin[model.root], seen_mm, seen & ~bad,
                                           target=self._target, target_mm_per_rad=self.smoothing_mm_per_rad)
        state.world, state.origin = world, origin

    # --- output ---------------------------------------------------------------------------------------------
    def _finish(self, state: Estimate, points: np.ndarray, keep: np.ndarray, searched: bool) -> TrackedFrame:
        model = self.model
        virtual = model.marker_positions(state.world, state.origin)
        observed = state.labels >= 0
        markers = virtual.copy()
        markers[observed] = points[state.labels[observed]]
        residual = float(np.sqrt(((markers[observed] - virtual[observed]) ** 2).sum(axis=1).mean())) \
            if observed.any() else float("nan")
        labels = np.where(observed, keep[np.maximum(state.labels, 0)], -1) if len(keep) else state.labels.copy()
        tracking = self._lost_for < LOST_FRAMES and observed.mean() >= LOST_FRACTION
        return TrackedFrame(state.world, state.origin, model.relative_from_world(state.world), state.status,
                            labels, markers, observed, residual, searched, bool(tracking))

