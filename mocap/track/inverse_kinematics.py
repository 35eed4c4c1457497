"""Step 4 of tracking (reference 4.3): inverse kinematics for an inner segment whose markers are all hidden while
its child's are seen. What the child's markers leave open (the inner segment's twist) goes to the joint that
usually moves that way (`JointMotion`, learned while both sides of a joint are seen), each joint held near where it
was last seen whole.

>>> import numpy as np
>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> from mocap.track.model import TrackingModel
>>> trial = simulate_trial(seed=2, motion="free", seconds=0.1)
>>> model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
>>> ik = InverseKinematics(model)
>>> ik.remember(np.tile(np.eye(3), (model.segments, 1, 1)), model.parent >= 0)
>>> int(ik.joint_age.max()), ik.joint_prior(1, np.eye(3)).relative.tolist() == np.eye(3).tolist()
(1, True)
"""
from __future__ import annotations

import numpy as np

from mocap.track.fit import JointPrior, solve_two_segments
from mocap.track.joint_motion import JointMotion
from mocap.track.model import TrackingModel
from mocap.track.posture import INVERSE_KINEMATICS, MEASURED, Estimate, angle_deg
from mocap.track.segment_fit import SegmentFitter
from mocap.track.tolerances import (
    IK_CHILD_MAX_TURN_DEG,
    IK_GATE_MM,
    IK_MAX_TURN_DEG,
    MAX_CANDIDATES,
    PAIR_TOL_MM,
    RESIDUAL_MM,
    SHELL_TOL_MM,
)


class InverseKinematics:
    """Solves a hidden inner segment and its seen child together; remembers every joint as last seen whole."""

    def __init__(self, model: TrackingModel) -> None:
        self.model = model
        self.joint_seen = np.tile(np.eye(3), (model.segments, 1, 1))            # last joint rotation seen whole
        self.joint_ever_seen = np.zeros(model.segments, dtype=bool)             # ... if it ever was
        self.joint_age = np.zeros(model.segments, dtype=int)                   # ... this many frames ago
        self.joint_motion = JointMotion(twist_axes(model))

    def remember(self, relative: np.ndarray, both: np.ndarray) -> None:
        """After a frame: joint rotations (S, 3, 3), and ``both`` (S,) where both sides of the joint were
        measured."""
        self.joint_seen[both] = relative[both]
        self.joint_ever_seen |= both
        self.joint_age = np.where(both, 0, self.joint_age + 1)
        self.joint_motion.update(relative, both)

    def solve(self, state: Estimate, inner: int, child: int, points: np.ndarray, distance: np.ndarray,
              fitter: SegmentFitter, last_world: np.ndarray | None, target: np.ndarray | None) -> bool:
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
        inner_joint = self.joint_prior(inner, state.world[p].T @ state.world[inner])
        outer_joint = self.joint_prior(child, state.world[inner].T @ state.world[child])
        last_child = last_world[child] if last_world is not None else state.world[child]
        for slots, chosen, _ in fitter.hypotheses(child, candidates, points, PAIR_TOL_MM)[:4]:
            if len(slots) < 2:
                return False
            inner_r, outer_r, rms = solve_two_segments(pivot, state.world[p], state.world[inner],
                                                       model.offset_mm[child], state.world[child],
                                                       model.marker_local_mm[markers[slots]], points[chosen],
                                                       inner_joint, outer_joint)
            if rms > RESIDUAL_MM / 2 or angle_deg(inner_r, state.world[inner]) > IK_MAX_TURN_DEG \
                    or angle_deg(outer_r, last_child) > IK_CHILD_MAX_TURN_DEG:
                continue
            state.world[inner], state.world[child] = inner_r, outer_r
            if target is not None:
                # The final fit's pull goes to this solution, not back to the prediction it improved on.
                target[inner], target[child] = inner_r, outer_r
            state.origin[child] = pivot + inner_r @ model.offset_mm[child]
            state.status[inner] = INVERSE_KINEMATICS
            state.status[child] = MEASURED
            state.assign(markers[slots], chosen)
            return True
        return False

    def joint_prior(self, k: int, predicted: np.ndarray) -> JointPrior:
        """Joint ``k`` as last seen whole (else as predicted), held as firmly as its learned motion allows."""
        twist, swing = self.joint_motion.weights_mm_per_rad(k, int(self.joint_age[k]) + 1)
        return JointPrior(self.joint_seen[k] if self.joint_ever_seen[k] else predicted, self.joint_motion.axes[k],
                          twist, swing)


def twist_axes(model: TrackingModel) -> np.ndarray:
    """Each joint's twist axis in its segment's frame: towards its children's joints (the bone), or for an end
    segment along its own joint offset (a hand continues its forearm in the reference pose)."""
    axes = model.offset_mm.copy()
    for k in range(model.segments):
        if model.children[k]:
            axes[k] = model.offset_mm[model.children[k]].sum(axis=0)
    return axes
