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
for a segment with three or more markers (the clique search without a prediction) and grows the skeleton from it
along the joints, up and down the tree; no prediction is trusted until that works.

>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> trial = simulate_trial(seed=2, motion="free", seconds=2.0)
>>> tracker = Tracker(TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout)))
>>> frames = [tracker.step(points) for points in trial.points_mm]
>>> bool(sum(f.observed.mean() for f in frames) / len(frames) > 0.85)
True
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.track.fit import JointPrior, fit_about, fit_free, refine_posture, solve_two_segments
from mocap.track.joint_motion import JointMotion
from mocap.track.model import TrackingModel
from mocap.track.predict import PosturePredictor

GATE_MM = 50.0              # a marker moves at most this far from its prediction (the thesis's jump threshold)
IK_GATE_MM = 150.0          # the end effector of an occluded inner segment may drift this far from its prediction
PAIR_TOL_MM = 12.0          # inter-marker distance table tolerance: noise, soft tissue, calibration error
SHELL_TOL_MM = 40.0         # distance from the joint the segment turns about, with a prediction to go by (the
                            # joint comes from the parent's own fit, which a parent with two markers may twist)
SEARCH_SHELL_TOL_MM = 12.0  # ... and without one
PRUNE_DEG = 12.0            # a hypothesis turned farther than this from the prediction is pruned (reference 4.3)
RESIDUAL_MM = 15.0          # after the fit, a marker farther than this from its model position is not its marker
SEARCH_TOL_MM = 8.0         # clique search without a prediction: a tighter distance-table tolerance
LOST_FRACTION = 0.3         # below this share of markers labelled, the body counts as lost
LOST_FRAMES = 3             # ... for this many frames in a row: search the whole cloud again
SEARCH_EVERY_FRAMES = 6     # while nothing is found, search every 6th frame (10 Hz at 60 Hz): the frame budget holds
MAX_CANDIDATES = 6          # per marker, nearest first; more only slows the combination search
MAX_CLIQUES = 30            # anchor hypotheses tried per re-initialisation
ANGLE_MM_PER_DEG = 0.2      # ranking hypotheses: a degree away from the prediction weighs like 0.2 mm of misfit
CLOSE_MM = 10.0             # a candidate this near its prediction passes without the joint-distance check
SKIP_FIT_MM = 3.0           # every marker this near its prediction: the prediction places the children well
SINGLE_GATE_MM = 30.0       # a segment seen by one marker only: that point must be this near its prediction
SMOOTHING_MM_PER_RAD = 25.0  # the final fit's pull of every joint towards its prediction: damps what few markers
                             # see (a twist)
RIVAL_MM = 20.0             # a candidate this much farther from the prediction than the nearest is dropped
REACQUIRE_MAX_TURN_DEG = 60.0   # ... and must lie within this of where the prediction put it
IK_MAX_TURN_DEG = 30.0      # inverse kinematics may turn the hidden segment this far from its prediction per frame
IK_CHILD_MAX_TURN_DEG = 10.0  # ... and its child this far from the last frame: two markers leave the child's roll
                              # about their line to the priors, and a jump is the other solution the wrist circles to
REACQUIRE_FRAMES = 3        # a segment unseen this long is looked for around its joint without the gate

PREDICTED, MEASURED, INVERSE_KINEMATICS = 0, 1, 2


@dataclass
class TrackedFrame:
    """One frame's posture: rotations and joint centres, which point is which marker, and the virtual markers."""
    world: np.ndarray            # (S, 3, 3) segment rotations relative to the reference pose
    origin_mm: np.ndarray        # (S, 3) each segment's proximal joint (the root: its marker-centroid origin)
    relative: np.ndarray         # (S, 3, 3) joint rotations (the root's entry: its world rotation)
    status: np.ndarray           # (S,) PREDICTED, MEASURED or INVERSE_KINEMATICS
    labels: np.ndarray           # (M,) index of the point (in the frame's input order) of each marker, or -1
    markers_mm: np.ndarray       # (M, 3) seen position of each labelled marker, the model position otherwise
    observed: np.ndarray         # (M,) bool: the marker was labelled in this frame
    residual_mm: float           # RMS distance of labelled markers from their model positions
    reinitialised: bool          # the whole cloud was searched this frame
    tracking: bool               # False while the body is lost (the posture is a guess)

    @property
    def labelled_fraction(self) -> float:
        return float(self.observed.mean()) if len(self.observed) else 0.0


class _Pass:
    """The working state of one posture estimate: fitted rotations, origins, assignments."""

    def __init__(self, model: TrackingModel, world: np.ndarray, origin: np.ndarray, points: int) -> None:
        self.world = world.copy()
        self.origin = origin.copy()
        self.status = np.zeros(model.segments, dtype=np.int8)
        self.labels = np.full(model.markers, -1)
        self.claimed = np.zeros(points, dtype=bool)

    def assign(self, markers: np.ndarray, points: list[int]) -> None:
        self.labels[markers] = points
        self.claimed[points] = True

    def release(self, markers: np.ndarray) -> None:
        mine = self.labels[markers]
        self.claimed[mine[mine >= 0]] = False
        self.labels[markers] = -1


class Tracker:
    """Feed ``step(points_mm)`` one frame of unlabelled points (n, 3) at a time; NaN rows are ignored."""

    def __init__(self, model: TrackingModel, gate_mm: float = GATE_MM,
                 smoothing_mm_per_rad: float = SMOOTHING_MM_PER_RAD) -> None:
        self.model = model
        self.smoothing_mm_per_rad = smoothing_mm_per_rad
        self._target: np.ndarray | None = None
        self._easy: np.ndarray | None = None
        self._points = np.zeros((0, 3))
        self.gate_mm = gate_mm
        self.predictor = PosturePredictor(model.segments)
        self.reinitialisations = 0
        self._lost_for = LOST_FRAMES
        self._last: TrackedFrame | None = None
        self._marker_unseen = np.zeros(model.markers, dtype=int)
        self._search_wait = 0
        self._joint_seen: list[np.ndarray | None] = [None] * model.segments   # last joint rotation seen whole
        self._joint_age = np.zeros(model.segments, dtype=int)                   # ... this many frames ago
        self.joint_motion = JointMotion(_twist_axes(model))
        pairs = list(model.adjacent_mm.items())
        self._adjacent = (np.array([a for (a, _), _ in pairs], dtype=int), np.array([b for (_, b), _ in pairs], dtype=int),
                          np.array([r[0] for _, r in pairs]), np.array([r[1] for _, r in pairs]))
        self._pair = np.zeros((0, 0))
        self._root = int(np.flatnonzero(model.parent < 0)[0])
        self._has_parent = model.parent >= 0
        self._parent_or_self = np.where(self._has_parent, model.parent, np.arange(model.segments))
        self._anchors = sorted((k for k in range(model.segments) if len(model.segment_markers[k]) >= 3),
                               key=lambda k: (-len(model.segment_markers[k]), k != self._root))
        self._order = list(range(model.segments))           # the skeleton lists parents first
        self._neighbours = [([int(model.parent[k])] if model.parent[k] >= 0 else []) + model.children[k]
                            for k in range(model.segments)]

    # --- the frame loop ---------------------------------------------------------------------------
    def step(self, points_mm: np.ndarray) -> TrackedFrame:
        cloud = np.asarray(points_mm, dtype=float).reshape(-1, 3)
        keep = np.flatnonzero(np.isfinite(cloud).all(axis=1))
        points = cloud[keep]
        self._pair = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
        result: _Pass | None = None
        searched = False
        self._target = None
        if self._lost_for < LOST_FRAMES and self.predictor.ready:
            world, origin = self._predicted_pose()
            self._target = world.copy()        # inverse kinematics replaces its entries with what it solved
            result = self._track(points, world, origin)
            if self._labelled(result) < LOST_FRACTION:
                self._lost_for += 1
        if self._lost_for >= LOST_FRAMES and self._search_wait > 0:
            self._search_wait -= 1            # lost: the whole-cloud search runs a few times a second, not always
        elif self._lost_for >= LOST_FRAMES:
            found = self._search(points)
            searched = True
            self._search_wait = 0 if found is not None else SEARCH_EVERY_FRAMES - 1
            if found is not None and (result is None or self._labelled(found) > self._labelled(result)):
                result = found
                self._target = None
                self._lost_for = 0
                self.reinitialisations += 1
                self.predictor.reset()          # the motion before the loss says nothing about now
        elif result is not None and self._labelled(result) >= LOST_FRACTION:
            self._lost_for = 0
        if result is None:
            result = self._guess(len(points))
        self._final_fit(result, points)
        frame = self._finish(result, points, keep, searched)
        self._marker_unseen = np.where(frame.observed, 0, self._marker_unseen + 1)
        measured = frame.status == MEASURED
        both = self._has_parent & measured & measured[self._parent_or_self]
        for k in np.flatnonzero(both):
            self._joint_seen[k] = frame.relative[k]
        self._joint_age = np.where(both, 0, self._joint_age + 1)
        self.joint_motion.update(frame.relative, both)
        if frame.tracking:
            quats = Rotation.from_matrix(frame.relative).as_quat()
            # A segment seen by fewer than two markers (or not at all) has a joint rotation partly guessed: it is
            # predicted to hold still rather than to keep turning, or its unseen twist would drift away.
            seen = np.bincount(self.model.marker_segment[frame.observed], minlength=self.model.segments)
            # So is the joint of a segment whose parent is guessed (a hand below a hidden forearm).
            guessed = ~measured | (self._has_parent & ~measured[self._parent_or_self])
            self.predictor.update(quats, frame.origin_mm[self._root], hold=(seen < 2) | guessed)
        self._last = frame
        return frame

    def _labelled(self, result: _Pass) -> float:
        return float((result.labels >= 0).mean())

    def _predicted_pose(self) -> tuple[np.ndarray, np.ndarray]:
        quats, root_position = self.predictor.predict()
        relative = Rotation.from_quat(quats).as_matrix()
        return self.model.forward(relative, relative[self._root], root_position)

    def _guess(self, points: int) -> _Pass:
        """No body found: hold the last posture (or the T-pose where it was calibrated) and label nothing."""
        if self._last is not None:
            return _Pass(self.model, self._last.world, self._last.origin_mm, points)
        model = self.model
        return _Pass(model, *model.forward(np.tile(np.eye(3), (model.segments, 1, 1)), np.eye(3),
                                           model.root_origin_mm), points)

    # --- step 2-5 with a prediction ------------------------------------------------------------------
    def _track(self, points: np.ndarray, world: np.ndarray, origin: np.ndarray) -> _Pass:
        model = self.model
        state = _Pass(model, world, origin, len(points))
        predicted_markers = model.marker_positions(world, origin)
        distance = np.linalg.norm(predicted_markers[:, None, :] - points[None, :, :], axis=2) if len(points) \
            else np.zeros((model.markers, 0))
        self._easy = _unambiguous(distance)
        self._points = points
        done = np.zeros(model.segments, dtype=bool)
        for k in self._order:
            if done[k]:
                continue
            p = model.parent[k]
            if p >= 0:
                # The joint follows the parent as fitted now; the segment keeps its predicted joint rotation.
                self._follow_parent(state, k, world[p].T @ world[k])
            pivot = state.origin[k] if p >= 0 else None
            fitted = self._fit_segment(state, k, points, distance, pivot, gated=True, prior=state.world[k].copy())
            done[k] = True
            if not fitted and p >= 0:
                # Its children come later in the order and follow whatever this segment becomes.
                for child in model.children[k]:
                    if self._inverse_kinematics(state, k, child, points, distance):
                        done[child] = True
        self._reacquire(state, points)
        self._check_adjacent(state, points)
        return state

    def _follow_parent(self, state: _Pass, k: int, relative: np.ndarray) -> None:
        p = self.model.parent[k]
        state.world[k] = state.world[p] @ relative
        state.origin[k] = state.origin[p] + state.world[p] @ self.model.offset_mm[k]

    def _reacquire(self, state: _Pass, points: np.ndarray) -> None:
        """Markers unseen long enough for the prediction to be stale are looked for around their joint, which the
        parent places, without the prediction's gate (a local re-initialisation), among the points no segment
        took in the gated pass. It must find more of the segment's markers than before, and at least two."""
        model = self.model
        stale = (state.labels < 0) & (self._marker_unseen >= REACQUIRE_FRAMES)
        if not stale.any():
            return
        for k in np.unique(model.marker_segment[stale]):
            p = model.parent[k]
            markers = model.segment_markers[k]
            if p < 0 or state.status[p] != MEASURED:
                continue
            mine = state.labels[markers]
            got = int((mine >= 0).sum())
            stale = int((self._marker_unseen[markers] >= REACQUIRE_FRAMES).sum())
            if got == len(markers) or stale == 0 or got >= 2 + stale:
                continue
            kept = (state.world[k].copy(), state.status[k], mine.copy())
            state.release(markers)
            self._follow_parent(state, k, state.world[p].T @ state.world[k])
            if not self._fit_segment(state, k, points, None, state.origin[k], gated=False,
                                     prior=state.world[k].copy(), least=max(2, got + 1),
                                     max_turn_deg=REACQUIRE_MAX_TURN_DEG):
                state.world[k], state.status[k] = kept[0], kept[1]
                state.assign(markers[kept[2] >= 0], list(kept[2][kept[2] >= 0]))

    def _candidates(self, markers: np.ndarray, points: np.ndarray, distance: np.ndarray | None,
                    pivot: np.ndarray | None, radii: np.ndarray, claimed: np.ndarray, gate: float,
                    shell_tol: float) -> list[list[int]]:
        """Per marker, the unclaimed points that pass the gate and lie on the marker's shell around the pivot,
        best first."""
        if distance is not None:
            score = distance[markers]
            ok = (score < gate) & ~claimed
        else:
            score = None
            ok = np.broadcast_to(~claimed, (len(markers), len(points))).copy()
        if pivot is not None:
            diff = points - pivot
            shell = np.abs(np.sqrt(np.einsum("ni,ni->n", diff, diff))[None, :] - radii[:, None])
            if score is None:
                ok &= shell < shell_tol
                score = shell
            else:
                # A point this near its prediction needs no joint to vouch for it: the joint comes from the
                # parent's own fit, which a parent with two markers in line with its joint can twist away.
                ok &= (shell < shell_tol) | (score < CLOSE_MM)
        out = []
        for row, good in zip(score, ok):
            idx = np.flatnonzero(good)
            if len(idx) > 1:
                idx = idx[np.argsort(row[idx])][:MAX_CANDIDATES]
                if distance is not None:
                    # With a prediction, a point far worse than the nearest is not a rival worth a hypothesis.
                    idx = idx[row[idx] <= row[idx[0]] + RIVAL_MM]
            out.append(idx.tolist())
        return out

    def _hypotheses(self, k: int, candidates: list[list[int]], points: np.ndarray, tol: float,
                    markers: np.ndarray | None = None) -> list[tuple[list[int], list[int], float]]:
        """Assignments of candidates to the segment's markers (or leave a marker out) that keep the distance table.

        Returns (marker positions in the segment's list, point indices, model alignment error) with the most
        markers first, then the smallest error; depth-first, pruning a branch as soon as one pair disagrees.
        """
        table = self.model.pair_mm[k]
        pair = self._pair
        found: list[tuple[list[int], list[int], float]] = []
        slots = len(candidates)
        if all(len(c) <= 1 for c in candidates):
            # The usual case with a good prediction: one candidate per marker. Keep them if they agree.
            chosen = [j for j, c in enumerate(candidates) if c]
            taken = [candidates[j][0] for j in chosen]
            if len(set(taken)) == len(taken):
                miss = np.abs(pair[taken][:, taken] - table[chosen][:, chosen])
                if not (miss > tol).any():
                    return [(chosen, taken, float(miss.max(initial=0.0)))] if chosen else []

        def extend(j: int, chosen: list[int], taken: list[int], error: float) -> None:
            if j == slots:
                if chosen:
                    found.append((chosen.copy(), taken.copy(), error))
                return
            for point in candidates[j]:
                if point in taken:
                    continue
                worst = 0.0
                for c, q in zip(chosen, taken):
                    miss = abs(pair[point, q] - table[j, c])
                    worst = max(worst, miss)
                    if miss > tol:
                        break
                else:
                    chosen.append(j)
                    taken.append(point)
                    extend(j + 1, chosen, taken, error + worst)
                    chosen.pop()
                    taken.pop()
            extend(j + 1, chosen, taken, error)

        extend(0, [], [], 0.0)
        found.sort(key=lambda h: (-len(h[0]), h[2]))
        return found

    def _fit_segment(self, state: _Pass, k: int, points: np.ndarray, distance: np.ndarray | None,
                     pivot: np.ndarray | None, gated: bool, prior: np.ndarray,
                     local: np.ndarray | None = None, least: int = 1, max_turn_deg: float = np.inf) -> bool:
        """Steps 2, 3 and 5 for one segment: hypotheses, pruning, the fit. True when the segment was measured.

        ``local`` are the markers' vectors from the pivot in the segment's frame (its own marker positions when it
        turns about its proximal joint; shifted when it is posed from a child, during a search).
        """
        model = self.model
        markers = model.segment_markers[k]
        if len(markers) == 0:
            return False
        local = model.marker_local_mm[markers] if local is None else local
        radii = np.linalg.norm(local, axis=1)
        easy = self._easy[markers] if gated and distance is not None and self._easy is not None else None
        if easy is not None and least <= len(markers) and (easy >= 0).all() and not state.claimed[easy].any() \
                and self._fit_unambiguous(state, k, markers, easy, local, pivot, prior, distance):
            return True
        candidates = self._candidates(markers, points, distance, pivot, radii, state.claimed,
                                      self.gate_mm if gated else np.inf,
                                      SHELL_TOL_MM if gated else SEARCH_SHELL_TOL_MM)
        tol = PAIR_TOL_MM if gated else SEARCH_TOL_MM
        hypotheses = self._hypotheses(k, candidates, points, tol)
        if gated and hypotheses and least <= len(hypotheses[0][0]) == sum(map(len, candidates)) \
                and all(len(c) <= 1 for c in candidates):
            # Unambiguous: each marker has one point near its prediction and they keep the distance table. The
            # final fit (step 5) poses the segment; its prediction serves its children meanwhile.
            slots, chosen, _ = hypotheses[0]
            partial = len(slots) < len(markers)
            near = distance[markers[slots], chosen].max() < SKIP_FIT_MM
            if (self.model.children[k] and not near) or partial:
                # Its children turn about its distal joints: place them from the markers, not the prediction.
                rotation, origin = self._pose(pivot, local[slots], points[chosen], prior, state.origin[k])
                lone = len(slots) == 1 and distance[markers[slots[0]], chosen[0]] > SINGLE_GATE_MM
                if not (partial and (lone or _angle_deg(rotation, prior) > PRUNE_DEG)):
                    if self.model.children[k] and not near:
                        state.world[k] = rotation
                        if pivot is None:
                            state.origin[k] = origin
                    state.status[k] = MEASURED
                    state.assign(markers[slots], chosen)
                    return True
                hypotheses = []     # pruned against the prediction (a lone marker has no distances to check)
            else:
                state.status[k] = MEASURED
                state.assign(markers[slots], chosen)
                return True
        best = None
        for slots, chosen, _ in hypotheses[:8]:
            if len(slots) < least or (best is not None and len(slots) < best[0]):
                break
            slots = list(slots)
            chosen = list(chosen)
            while len(slots) >= least:
                rotation, origin = self._pose(pivot, local[slots], points[chosen], prior, state.origin[k])
                predicted = origin + local[slots] @ rotation.T
                miss = np.linalg.norm(predicted - points[chosen], axis=1)
                worst = int(np.argmax(miss))
                if miss[worst] <= RESIDUAL_MM:
                    break
                del slots[worst], chosen[worst]
            if len(slots) < least or len(slots) == 0:
                continue
            turned = _angle_deg(rotation, prior)
            if turned > max_turn_deg:
                continue          # a re-acquired segment must not flip: a symmetric pair fits half a turn round
            if gated and turned > PRUNE_DEG and len(slots) < len(markers):
                continue          # pruned against the prediction; a fully seen segment is believed instead
            if gated and len(slots) == 1 and distance is not None and \
                    distance[markers[slots[0]], chosen[0]] > SINGLE_GATE_MM:
                continue          # a lone marker has no distance table to vouch for it: it must be near
            # A symmetric marker pair fits as well swapped (the segment turned half a turn): of equally complete
            # hypotheses, the one nearest the prediction wins.
            score = float(np.sqrt((miss ** 2).mean())) + ANGLE_MM_PER_DEG * turned
            if best is None or len(slots) > best[0] or score < best[1]:
                best = (len(slots), score, rotation, origin, slots, chosen)
        if best is None:
            return False
        _, _, rotation, origin, slots, chosen = best
        state.world[k] = rotation
        state.origin[k] = origin if pivot is None else state.origin[k]
        state.status[k] = MEASURED
        state.assign(markers[slots], chosen)
        return True

    def _fit_unambiguous(self, state: _Pass, k: int, markers: np.ndarray, taken: np.ndarray, local: np.ndarray,
                         pivot: np.ndarray | None, prior: np.ndarray, distance: np.ndarray) -> bool:
        """The usual case, quickly: every marker of the segment has one point beyond doubt (`_unambiguous`). Kept
        when they keep the distance table; the segment is posed from them only when children hang on it and the
        prediction is not already within SKIP_FIT_MM (the final fit poses it anyway)."""
        if len(markers) > 1 and (np.abs(self._pair[taken[:, None], taken] - self.model.pair_mm[k]) > PAIR_TOL_MM).any():
            return False
        if self.model.children[k] and distance[markers, taken].max() >= SKIP_FIT_MM:
            rotation, origin = self._pose(pivot, local, self._points[taken], prior, state.origin[k])
            state.world[k] = rotation
            if pivot is None:
                state.origin[k] = origin
        state.status[k] = MEASURED
        state.assign(markers, taken.tolist())
        return True

    def _pose(self, pivot: np.ndarray | None, local: np.ndarray, seen: np.ndarray, prior: np.ndarray,
              prior_origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and the origin of the marker frame ``local`` (the pivot when there is one)."""
        if pivot is None:
            return fit_free(local, seen, prior, prior_origin)
        return fit_about(pivot, local, seen, prior), pivot

    def _inverse_kinematics(self, state: _Pass, inner: int, child: int, points: np.ndarray,
                            distance: np.ndarray) -> bool:
        """Step 4: ``inner`` is hidden; find its child's markers near their prediction and solve both rotations."""
        model = self.model
        markers = model.segment_markers[child]
        pivot = state.origin[inner]
        reach = np.linalg.norm(model.offset_mm[child]) + model.radius_mm[markers]
        candidates = []
        for j, m in enumerate(markers):
            ok = (distance[m] < IK_GATE_MM) & (np.linalg.norm(points - pivot, axis=1) < reach[j] + SHELL_TOL_MM)
            idx = np.flatnonzero(ok)
            idx = idx[~state.claimed[idx]]
            candidates.append([int(i) for i in idx[np.argsort(distance[m][idx])][:MAX_CANDIDATES]])
        p = model.parent[inner]
        inner_joint = self._joint_prior(inner, state.world[p].T @ state.world[inner])
        outer_joint = self._joint_prior(child, state.world[inner].T @ state.world[child])
        last_child = self._last.world[child] if self._last is not None else state.world[child]
        for slots, chosen, _ in self._hypotheses(child, candidates, points, PAIR_TOL_MM)[:4]:
            if len(slots) < 2:
                return False
            inner_r, outer_r, rms = solve_two_segments(pivot, state.world[p], state.world[inner],
                                                       model.offset_mm[child], state.world[child],
                                                       model.marker_local_mm[markers[slots]], points[chosen],
                                                       inner_joint, outer_joint)
            if rms > RESIDUAL_MM / 2 or _angle_deg(inner_r, state.world[inner]) > IK_MAX_TURN_DEG \
                    or _angle_deg(outer_r, last_child) > IK_CHILD_MAX_TURN_DEG:
                continue
            state.world[inner], state.world[child] = inner_r, outer_r
            if self._target is not None:
                # The final fit's pull goes to this solution, not back to the prediction it improved on.
                self._target[inner], self._target[child] = inner_r, outer_r
            state.origin[child] = pivot + inner_r @ model.offset_mm[child]
            state.status[inner] = INVERSE_KINEMATICS
            state.status[child] = MEASURED
            state.assign(markers[slots], chosen)
            return True
        return False

    def _joint_prior(self, k: int, predicted: np.ndarray) -> JointPrior:
        """Joint ``k`` as last seen whole (else as predicted), held as firmly as its learned motion allows."""
        seen = self._joint_seen[k]
        twist, swing = self.joint_motion.weights_mm_per_rad(k, int(self._joint_age[k]) + 1)
        return JointPrior(seen if seen is not None else predicted, self.joint_motion.axes[k], twist, swing)

    def _check_adjacent(self, state: _Pass, points: np.ndarray) -> None:
        """Step 3's kinematic test: labelled marker pairs across a joint must keep their ``[dmin, dmax]``."""
        a, b, low, high = self._adjacent
        pa, pb = state.labels[a], state.labels[b]
        both = (pa >= 0) & (pb >= 0)
        if not both.any():
            return
        d = self._pair[pa[both], pb[both]]
        bad = (d < low[both] - PAIR_TOL_MM) | (d > high[both] + PAIR_TOL_MM)
        if bad.any():
            state.labels[a[both][bad]] = -1
            state.labels[b[both][bad]] = -1

    # --- re-initialisation: the clique search without a prediction -----------------------------------------
    def _search(self, points: np.ndarray) -> _Pass | None:
        model = self.model
        if len(points) < 3 or not self._anchors:
            return None
        pair = self._pair
        best: _Pass | None = None
        start = self._guess(len(points))
        for anchor in self._anchors[:3]:
            markers = model.segment_markers[anchor]
            for chosen, slots in self._cliques(anchor, points, pair):
                state = _Pass(model, start.world, start.origin, len(points))
                rotation, origin = fit_free(model.marker_local_mm[markers[slots]], points[chosen], np.eye(3),
                                            np.zeros(3))
                # The clique placed the segment; its other markers are then looked for where they must be.
                distance = np.full((model.markers, len(points)), np.inf)
                distance[markers] = np.linalg.norm((origin + model.marker_local_mm[markers] @ rotation.T)[:, None]
                                                   - points[None], axis=2)
                state.world[anchor], state.origin[anchor] = rotation, origin
                if not self._fit_segment(state, anchor, points, distance, None, gated=True, prior=rotation):
                    continue
                self._grow_from(state, anchor, points)
                if best is None or (state.labels >= 0).sum() > (best.labels >= 0).sum():
                    best = state
            if best is not None and self._labelled(best) > 0.8:
                break
        if best is None or self._labelled(best) < LOST_FRACTION:
            return None
        self._check_adjacent(best, points)
        return best

    def _cliques(self, k: int, points: np.ndarray, pair: np.ndarray) -> list[tuple[list[int], list[int]]]:
        """Triples of points whose distances match the segment's three most spread markers, best first."""
        table = self.model.pair_mm[k]
        n = len(table)
        triples = [(a, b, c) for a in range(n) for b in range(a + 1, n) for c in range(b + 1, n)]
        a, b, c = max(triples, key=lambda t: table[t[0], t[1]] * table[t[0], t[2]] * table[t[1], t[2]])
        tol = SEARCH_TOL_MM
        first, second = np.nonzero(np.abs(pair - table[a, b]) < tol)
        out = []
        for i, j in zip(first, second):
            if i == j:
                continue
            ok = (np.abs(pair[i] - table[a, c]) < tol) & (np.abs(pair[j] - table[b, c]) < tol)
            for m in np.flatnonzero(ok):
                error = abs(pair[i, j] - table[a, b]) + abs(pair[i, m] - table[a, c]) + abs(pair[j, m] - table[b, c])
                out.append((error, [int(i), int(j), int(m)], [a, b, c]))
        out.sort(key=lambda e: e[0])
        return [(chosen, slots) for _, chosen, slots in out[:MAX_CLIQUES]]

    def _grow_from(self, state: _Pass, anchor: int, points: np.ndarray) -> None:
        """Pose every segment reachable from a fitted one, child or parent, turning about their shared joint."""
        model = self.model
        queue = [anchor]
        seen = {anchor}
        while queue:
            k = queue.pop(0)
            for n in self._neighbours[k]:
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
                self._fit_segment(state, n, points, None, pivot, gated=False, prior=state.world[n], local=local,
                                  least=min(2, len(model.segment_markers[n])))
                if model.parent[n] != k:
                    state.origin[n] = pivot - state.world[n] @ model.offset_mm[k]
                # Unfitted segments keep their neighbour's rotation (the T-pose between them), so the tree stays
                # whole and the growth goes on through them.
                queue.append(n)

    def _final_fit(self, state: _Pass, points: np.ndarray) -> None:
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
    def _finish(self, state: _Pass, points: np.ndarray, keep: np.ndarray, searched: bool) -> TrackedFrame:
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


def _unambiguous(distance: np.ndarray) -> np.ndarray:
    """Per marker, the point that is its only candidate beyond doubt, else -1: within CLOSE_MM of its prediction
    (so no joint need vouch for it), every other point more than RIVAL_MM farther, and no other marker predicted
    within RIVAL_MM of it. Most markers in most frames; their segments skip the candidate search."""
    markers, points = distance.shape
    if points < 2 or markers < 2:
        return np.full(markers, -1)
    nearest = np.argmin(distance, axis=1)
    two = np.partition(distance, 1, axis=1)
    first, second = two[:, 0], two[:, 1]
    by_point = np.partition(distance, 1, axis=0)
    mine = distance[np.arange(markers), nearest]
    other_marker = np.where(by_point[0, nearest] < mine, by_point[0, nearest], by_point[1, nearest])
    clear = (first < CLOSE_MM) & (second > first + RIVAL_MM) & (other_marker > first + RIVAL_MM)
    return np.where(clear, nearest, -1)


def _twist_axes(model: TrackingModel) -> np.ndarray:
    """Each joint's twist axis in its segment's frame: towards its children's joints (the bone), or for an end
    segment along its own joint offset (a hand continues its forearm in the reference pose)."""
    axes = model.offset_mm.copy()
    for k in range(model.segments):
        if model.children[k]:
            axes[k] = model.offset_mm[model.children[k]].sum(axis=0)
    return axes


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cosine = (float((a * b).sum()) - 1) / 2          # trace(a.T @ b)
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
