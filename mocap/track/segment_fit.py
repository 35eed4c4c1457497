"""Steps 2, 3 and 5 of tracking for one segment (reference 4.3): candidate points per marker, hypotheses that keep
the segment's distance table, pruning against the prediction, and the fit about the segment's joint.

The rigid clique search: each marker's candidates are the points within the gate of its predicted position that
also lie at the marker's distance from the joint the segment turns about (the continuous form of the thesis's
adjacent-segment lookup tables); the candidates are combined into assignments whose inter-marker distances match
the segment's distance table, and each gets a model alignment error.

>>> import numpy as np
>>> distance = np.array([[2.0, 60.0, 80.0], [70.0, 4.0, 5.0]])     # (marker, point) from the predictions
>>> unambiguous(distance).tolist()        # marker 1 has two points within RIVAL_MM: neither is beyond doubt
[0, -1]
"""
from __future__ import annotations

import numpy as np

from mocap.track import kernels
from mocap.track.fit import fit_about, fit_free
from mocap.track.model import TrackingModel
from mocap.track.posture import MEASURED, Estimate, angle_deg
from mocap.track.tolerances import (
    ANGLE_MM_PER_DEG,
    CLOSE_MM,
    MAX_CANDIDATES,
    PAIR_TOL_MM,
    PRUNE_DEG,
    RESIDUAL_MM,
    RIVAL_MM,
    SEARCH_SHELL_TOL_MM,
    SEARCH_TOL_MM,
    SHELL_TOL_MM,
    SINGLE_GATE_MM,
    SKIP_FIT_MM,
)

Hypothesis = tuple[list[int], list[int], float]     # marker slots in the segment's list, point indices, error
# A fitted hypothesis: markers kept, score, rotation, origin, marker slots, point indices.
_Fit = tuple[int, float, np.ndarray, np.ndarray, list[int], list[int]]


class SegmentFitter:
    """Poses one segment at a time into an `Estimate`; `Tracker` sets ``pair`` every frame and the labelling pass
    calls ``prepare`` with its prediction's distances."""

    compiled = True         # poses and the hypotheses' fits by `mocap.track.kernels`; False: the array forms

    def __init__(self, model: TrackingModel, gate_mm: float) -> None:
        self._no_pivot = np.zeros(3)
        self._no_distance = np.zeros((1, 1))
        self.model = model
        self.gate_mm = gate_mm
        self.pair = np.zeros((0, 0))                # this frame's point-to-point distances (mm)
        self.easy: np.ndarray | None = None         # per marker, its point beyond doubt in the last gated pass
        self.easy_points = np.zeros((0, 3))         # ... the points that pass saw

    def prepare(self, points: np.ndarray, distance: np.ndarray) -> None:
        """Before a gated pass: each marker's unambiguous point, from (marker, point) predicted distances."""
        self.easy = kernels.unambiguous(distance, CLOSE_MM, RIVAL_MM) if distance.size else unambiguous(distance)
        self.easy_points = points

    def candidates(self, markers: np.ndarray, points: np.ndarray, distance: np.ndarray | None,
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
        for row, good in zip(score, ok, strict=True):
            idx = np.flatnonzero(good)
            if len(idx) > 1:
                idx = idx[np.argsort(row[idx])][:MAX_CANDIDATES]
                if distance is not None:
                    # With a prediction, a point far worse than the nearest is not a rival worth a hypothesis.
                    idx = idx[row[idx] <= row[idx[0]] + RIVAL_MM]
            out.append(idx.tolist())
        return out

    def hypotheses(self, k: int, candidates: list[list[int]], points: np.ndarray, tol: float,
                   markers: np.ndarray | None = None) -> list[Hypothesis]:
        """Assignments of candidates to the segment's markers (or leave a marker out) that keep the distance table.

        Returns (marker positions in the segment's list, point indices, model alignment error) with the most
        markers first, then the smallest error; depth-first, pruning a branch as soon as one pair disagrees.
        """
        table = self.model.pair_mm[k]
        pair = self.pair
        found: list[Hypothesis] = []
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
                for c, q in zip(chosen, taken, strict=True):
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

    def fit_segment(self, state: Estimate, k: int, points: np.ndarray, distance: np.ndarray | None,
                    pivot: np.ndarray | None, gated: bool, prior: np.ndarray,
                    local: np.ndarray | None = None, least: int = 1, max_turn_deg: float = np.inf) -> bool:
        """Steps 2, 3 and 5 for one segment: hypotheses, pruning, the fit. True when the segment was measured.

        ``distance`` (marker, point) from the predicted markers comes with ``gated`` (every caller with a prediction
        gates); ``local`` are the markers' vectors from the pivot in the segment's frame (its own marker positions
        when it turns about its proximal joint; shifted when it is posed from a child, during a search).
        """
        model = self.model
        markers = model.segment_markers[k]
        if len(markers) == 0:
            return False
        local = model.marker_local_mm[markers] if local is None else local
        radii = np.linalg.norm(local, axis=1)
        if gated and distance is not None and self.easy is not None:
            # In a search this is the last gated pass's table, which may be an earlier frame's (as it always was).
            easy = self.easy[markers]
            if least <= len(markers) and (easy >= 0).all() and not state.claimed[easy].any() \
                    and self._fit_unambiguous(state, k, markers, easy, local, pivot, prior, distance):
                return True
        candidates = self.candidates(markers, points, distance, pivot, radii, state.claimed,
                                     self.gate_mm if gated else np.inf,
                                     SHELL_TOL_MM if gated else SEARCH_SHELL_TOL_MM)
        tol = PAIR_TOL_MM if gated else SEARCH_TOL_MM
        hypotheses = self.hypotheses(k, candidates, points, tol)
        if gated and distance is not None and hypotheses \
                and least <= len(hypotheses[0][0]) == sum(map(len, candidates)) \
                and all(len(c) <= 1 for c in candidates):
            if self._take_only(state, k, markers, hypotheses[0], local, points, distance, pivot, prior):
                return True
            hypotheses = []     # pruned against the prediction (a lone marker has no distances to check)
        best = self._best_fit(state, k, hypotheses, local, points, distance, pivot, gated, prior, least,
                              max_turn_deg)
        if best is None:
            return False
        _, _, rotation, origin, slots, chosen = best
        state.world[k] = rotation
        state.origin[k] = origin if pivot is None else state.origin[k]
        state.status[k] = MEASURED
        state.assign(markers[slots], chosen)
        return True

    def _take_only(self, state: Estimate, k: int, markers: np.ndarray, hypothesis: Hypothesis, local: np.ndarray,
                   points: np.ndarray, distance: np.ndarray, pivot: np.ndarray | None, prior: np.ndarray) -> bool:
        """Unambiguous: each marker has one point near its prediction and they keep the distance table. The final
        fit (step 5) poses the segment; its prediction serves its children meanwhile. False when pruned."""
        slots, chosen, _ = hypothesis
        partial = len(slots) < len(markers)
        near = distance[markers[slots], chosen].max() < SKIP_FIT_MM
        if (self.model.children[k] and not near) or partial:
            # Its children turn about its distal joints: place them from the markers, not the prediction.
            rotation, origin = self.pose(pivot, local[slots], points[chosen], prior, state.origin[k])
            lone = len(slots) == 1 and distance[markers[slots[0]], chosen[0]] > SINGLE_GATE_MM
            if not (partial and (lone or angle_deg(rotation, prior) > PRUNE_DEG)):
                if self.model.children[k] and not near:
                    state.world[k] = rotation
                    if pivot is None:
                        state.origin[k] = origin
                state.status[k] = MEASURED
                state.assign(markers[slots], chosen)
                return True
            return False
        state.status[k] = MEASURED
        state.assign(markers[slots], chosen)
        return True

    def _best_fit(self, state: Estimate, k: int, hypotheses: list[Hypothesis], local: np.ndarray,
                  points: np.ndarray, distance: np.ndarray | None, pivot: np.ndarray | None, gated: bool,
                  prior: np.ndarray, least: int, max_turn_deg: float) -> _Fit | None:
        """Fit the leading hypotheses, dropping the worst marker until the rest fit; the most markers, then the best
        score, wins (compiled: `mocap.track.kernels.best_fit`; `_best_fit_arrays` is the array form)."""
        if not self.compiled:
            return self._best_fit_arrays(state, k, hypotheses, local, points, distance, pivot, gated, prior, least,
                                         max_turn_deg)
        leading = hypotheses[:8]
        if not leading:
            return None
        markers = self.model.segment_markers[k]
        width = max(len(h[0]) for h in leading)
        slots = np.zeros((len(leading), width), dtype=np.int64)
        chosen = np.zeros((len(leading), width), dtype=np.int64)
        lengths = np.array([len(h[0]) for h in leading], dtype=np.int64)
        for row, (hypothesis_slots, hypothesis_chosen, _) in enumerate(leading):
            slots[row, :len(hypothesis_slots)] = hypothesis_slots
            chosen[row, :len(hypothesis_chosen)] = hypothesis_chosen
        count, rotation, origin, best_slots, best_chosen = kernels.best_fit(
            slots, chosen, lengths, np.ascontiguousarray(local, dtype=float), points, markers,
            self._no_distance if distance is None else distance, distance is not None,
            self._no_pivot if pivot is None else pivot, pivot is not None, gated, np.ascontiguousarray(prior),
            state.origin[k].copy(), least, float(max_turn_deg), RESIDUAL_MM, PRUNE_DEG, SINGLE_GATE_MM,
            ANGLE_MM_PER_DEG)
        if count == 0:
            return None
        return count, 0.0, rotation, origin, best_slots.tolist(), best_chosen.tolist()

    def _best_fit_arrays(self, state: Estimate, k: int, hypotheses: list[Hypothesis], local: np.ndarray,
                         points: np.ndarray, distance: np.ndarray | None, pivot: np.ndarray | None, gated: bool,
                         prior: np.ndarray, least: int, max_turn_deg: float) -> _Fit | None:
        """`_best_fit` in array form (the reference)."""
        markers = self.model.segment_markers[k]
        best: _Fit | None = None
        for hypothesis_slots, hypothesis_chosen, _ in hypotheses[:8]:
            if len(hypothesis_slots) < least or (best is not None and len(hypothesis_slots) < best[0]):
                break
            slots = list(hypothesis_slots)
            chosen = list(hypothesis_chosen)
            while len(slots) >= least:
                rotation, origin = self.pose(pivot, local[slots], points[chosen], prior, state.origin[k])
                predicted = origin + local[slots] @ rotation.T
                miss = np.linalg.norm(predicted - points[chosen], axis=1)
                worst = int(np.argmax(miss))
                if miss[worst] <= RESIDUAL_MM:
                    break
                del slots[worst], chosen[worst]
            if len(slots) < least or len(slots) == 0:
                continue
            turned = angle_deg(rotation, prior)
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
        return best

    def _fit_unambiguous(self, state: Estimate, k: int, markers: np.ndarray, taken: np.ndarray, local: np.ndarray,
                         pivot: np.ndarray | None, prior: np.ndarray, distance: np.ndarray) -> bool:
        """The usual case, quickly: every marker of the segment has one point beyond doubt (`unambiguous`). Kept
        when they keep the distance table; the segment is posed from them only when children hang on it and the
        prediction is not already within SKIP_FIT_MM (the final fit poses it anyway)."""
        if len(markers) > 1 and (np.abs(self.pair[taken[:, None], taken] - self.model.pair_mm[k]) > PAIR_TOL_MM).any():
            return False
        if self.model.children[k] and distance[markers, taken].max() >= SKIP_FIT_MM:
            rotation, origin = self.pose(pivot, local, self.easy_points[taken], prior, state.origin[k])
            state.world[k] = rotation
            if pivot is None:
                state.origin[k] = origin
        state.status[k] = MEASURED
        state.assign(markers, taken.tolist())
        return True

    def pose(self, pivot: np.ndarray | None, local: np.ndarray, seen: np.ndarray, prior: np.ndarray,
             prior_origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and the origin of the marker frame ``local`` (the pivot when there is one)."""
        if self.compiled:
            return kernels.pose(self._no_pivot if pivot is None else pivot, pivot is not None,
                                np.ascontiguousarray(local, dtype=float), np.ascontiguousarray(seen, dtype=float),
                                np.ascontiguousarray(prior, dtype=float), np.asarray(prior_origin, dtype=float))
        if pivot is None:
            return fit_free(local, seen, prior, prior_origin)
        return fit_about(pivot, local, seen, prior), pivot


def unambiguous(distance: np.ndarray) -> np.ndarray:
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

