"""Small rigid fits the tracker makes many times per frame: a segment about its joint, the root by Horn, and the
two-segment inverse kinematics that fills an occluded inner segment (reference 4.3, steps 4 and 5).

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> turn = Rotation.from_euler("xyz", [20, -30, 50], degrees=True).as_matrix()
>>> local = np.array([[0, 100.0, 0], [30, 200, 10]])
>>> pivot = np.array([5.0, 6, 7])
>>> seen = pivot + local @ turn.T
>>> bool(np.allclose(fit_about(pivot, local, seen, np.eye(3)), turn))
True
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.track import kernels
from mocap.track.model import TrackingModel

DEGENERATE = 0.002     # second singular value (a squared extent) below this share of the first: (nearly) a line


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` to direction ``b`` (Rodrigues)."""
    a = a / np.sqrt(a @ a)
    b = b / np.sqrt(b @ b)
    axis = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    s = float(np.sqrt(axis @ axis))
    c = float(a @ b)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        helper = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
        axis = np.cross(a, helper)
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _rotation_from_covariance(covariance: np.ndarray) -> tuple[np.ndarray, bool]:
    u, singular, vt = np.linalg.svd(covariance)
    d = 1.0 if np.linalg.det(u @ vt) >= 0 else -1.0
    u[:, 2] *= d
    return u @ vt, bool(singular[1] > DEGENERATE * singular[0])


def fit_about(pivot: np.ndarray, local: np.ndarray, observed: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """World rotation of a segment turning about ``pivot`` so that ``pivot + R @ local`` meets ``observed``.

    Two or more points not in line with the pivot fix the rotation; one point (or a line) fixes only the
    direction, and the twist about it is kept from ``prior`` (the predicted rotation).
    """
    seen = observed - pivot
    if len(local) >= 2:
        rotation, unique = _rotation_from_covariance(seen.T @ local)
        if unique:
            return rotation
    predicted = local @ prior.T
    return minimal_rotation(predicted.sum(axis=0), seen.sum(axis=0)) @ prior


def minimal_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`minimal_rotation` for (n, 3) pairs of directions at once."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=1)
    c = np.einsum("ni,ni->n", a, b)
    k = _skew(axis / np.where(s < 1e-9, 1.0, s)[:, None])
    out = np.eye(3) + s[:, None, None] * k + (1 - c)[:, None, None] * (k @ k)
    for n in np.flatnonzero(s < 1e-9):           # (anti)parallel: the loop form handles the half turn
        out[n] = minimal_rotation(a[n], b[n])
    return out


def fit_about_all(pivot: np.ndarray, local: np.ndarray, observed: np.ndarray, group: np.ndarray,
                  prior: np.ndarray) -> np.ndarray:
    """`fit_about` for several segments at once: ``pivot`` (n, 3) and ``prior`` (n, 3, 3) per segment, ``local``
    and ``observed`` (m, 3) per marker, ``group`` (m,) the segment (0..n-1) each marker belongs to. One batched
    SVD instead of one per segment; segments whose markers leave the twist open fall back to the prior's twist.

    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> turns = Rotation.from_rotvec([[0.2, 0.1, -0.4], [1.0, 0, 0]]).as_matrix()
    >>> local = np.array([[0, 100.0, 0], [30, 200, 10], [0, 0, 150.0]])
    >>> group = np.array([0, 0, 1])
    >>> pivots = np.array([[1.0, 2, 3], [4, 5, 6]])
    >>> seen = pivots[group] + np.einsum("mij,mj->mi", turns[group], local)
    >>> fitted = fit_about_all(pivots, local, seen, group, np.tile(np.eye(3), (2, 1, 1)))
    >>> bool(np.allclose(fitted[0], turns[0])), bool(np.allclose(fitted[1] @ local[2], turns[1] @ local[2]))
    (True, True)
    """
    n = len(pivot)
    seen = observed - pivot[group]
    # Sums over each segment's markers as one product with a (segment, marker) indicator matrix.
    member = np.zeros((n, len(group)))
    member[group, np.arange(len(group))] = 1.0
    covariance = (member @ (seen[:, :, None] * local[:, None, :]).reshape(-1, 9)).reshape(n, 3, 3)
    u, singular, vt = np.linalg.svd(covariance)
    flip = np.linalg.det(u @ vt) < 0
    u[flip, :, 2] *= -1
    rotation = u @ vt
    line = (member.sum(axis=1) < 2) | ~(singular[:, 1] > DEGENERATE * singular[:, 0])
    if line.any():
        predicted = member @ (prior[group] @ local[:, :, None])[:, :, 0]
        rotation[line] = minimal_rotations(predicted[line], (member @ seen)[line]) @ prior[line]
    return rotation


def fit_free(local: np.ndarray, observed: np.ndarray, prior: np.ndarray, prior_origin: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of a free segment (the root) from its seen markers, with ``observed ≈ o + R @ local``."""
    if len(local) == 0:
        return prior, prior_origin
    if len(local) == 1:
        return prior, observed[0] - prior @ local[0]
    lc, oc = local.mean(axis=0), observed.mean(axis=0)
    rotation = None
    if len(local) >= 3:
        rotation, unique = _rotation_from_covariance((observed - oc).T @ (local - lc))
        if not unique:
            rotation = None
    if rotation is None:
        a, b = (local[-1] - local[0]) @ prior.T, observed[-1] - observed[0]
        rotation = minimal_rotation(a, b) @ prior
    return rotation, oc - rotation @ lc


# A vector's cross-product matrix, flattened row by row: which component goes where, and with which sign (negated:
# the final fit's Jacobian blocks are -[v]x).
_SKEW_INDEX = np.array([0, 2, 1, 2, 0, 0, 1, 0, 0])
_MINUS_SKEW_SIGN = -np.array([0.0, -1, 1, 1, 0, -1, -1, 1, 0])


def _skew(v: np.ndarray) -> np.ndarray:
    """(n, 3) vectors -> (n, 3, 3) cross-product matrices."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _exp(omega: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(omega))
    if angle < 1e-12:
        return np.eye(3)
    k = _skew(omega / angle)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


@dataclass
class JointPrior:
    """Where a joint is expected to be: its rotation relative to its parent, the joint's twist axis (in the
    child's frame) and how firmly each kind of motion is held (mm of marker misfit per radian)."""
    relative: np.ndarray
    axis: np.ndarray
    twist_mm_per_rad: float
    swing_mm_per_rad: float

    def weight(self, child_world: np.ndarray) -> np.ndarray:
        """The 3x3 weight on a world-frame rotation error: the twist axis and the plane across it apart."""
        u = child_world @ self.axis
        along = np.outer(u, u)
        return self.twist_mm_per_rad * along + self.swing_mm_per_rad * (np.eye(3) - along)


def solve_two_segments(pivot: np.ndarray, parent: np.ndarray, inner_prior: np.ndarray, child_offset: np.ndarray,
                       outer_prior: np.ndarray, outer_local: np.ndarray, observed: np.ndarray,
                       inner_joint: JointPrior, outer_joint: JointPrior,
                       iterations: int = 8) -> tuple[np.ndarray, np.ndarray, float]:
    """`solve_two_segments_arrays`, compiled (`mocap.track.kernels.solve_two_segments`)."""
    def c(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=float)
    return kernels.solve_two_segments(c(pivot), c(parent), c(inner_prior), c(child_offset), c(outer_prior),
                                      c(outer_local), c(observed), c(inner_joint.relative), c(inner_joint.axis),
                                      float(inner_joint.twist_mm_per_rad), float(inner_joint.swing_mm_per_rad),
                                      c(outer_joint.relative), c(outer_joint.axis),
                                      float(outer_joint.twist_mm_per_rad), float(outer_joint.swing_mm_per_rad),
                                      int(iterations))


def solve_two_segments_arrays(pivot: np.ndarray, parent: np.ndarray, inner_prior: np.ndarray,
                              child_offset: np.ndarray, outer_prior: np.ndarray, outer_local: np.ndarray,
                              observed: np.ndarray, inner_joint: JointPrior, outer_joint: JointPrior,
                              iterations: int = 8) -> tuple[np.ndarray, np.ndarray, float]:
    """Inverse kinematics for an occluded inner segment whose child (the end effector) is seen.

    The inner segment turns about ``pivot`` (its proximal joint, placed by ``parent``, the parent's world
    rotation); the child's joint sits at ``child_offset`` in the inner frame, and the child's seen markers at
    ``outer_local`` in its own frame. The child's markers leave the inner segment's twist about its own axis
    unseen, and with two markers nearly so the child's roll about their line: Gauss-Newton on both world
    rotations weighs the markers against each joint's prior (`JointPrior`, the Kalman filter's prediction), so
    what no marker sees goes to the joint that usually moves that way. Returns both world rotations and the RMS
    marker residual in mm.
    """
    inner, outer = inner_prior.copy(), outer_prior.copy()
    count = len(outer_local)
    for _ in range(iterations):
        arm = inner @ child_offset
        reach = outer_local @ outer.T
        residual = (pivot + arm + reach - observed).ravel()
        jacobian = np.concatenate([-np.broadcast_to(_skew(arm), (count, 3, 3)), -_skew(reach)], axis=2)
        jacobian = jacobian.reshape(-1, 6)
        lhs = jacobian.T @ jacobian
        rhs = -(jacobian.T @ residual)
        # The inner joint: inner = exp(e) parent rel, so a step d moves its error to e + d.
        e_inner = log_all((inner @ (parent @ inner_joint.relative).T)[None])[0]
        w_inner = inner_joint.weight(inner)
        w2 = w_inner.T @ w_inner
        lhs[:3, :3] += w2
        rhs[:3] -= w2 @ e_inner
        # The outer joint: outer = exp(e) inner rel, so steps (d_inner, d_outer) move its error to
        # e + d_outer - d_inner.
        e_outer = log_all((outer @ (inner @ outer_joint.relative).T)[None])[0]
        w_outer = outer_joint.weight(outer)
        w2 = w_outer.T @ w_outer
        lhs[:3, :3] += w2
        lhs[3:, 3:] += w2
        lhs[:3, 3:] -= w2
        lhs[3:, :3] -= w2
        rhs[:3] += w2 @ e_outer
        rhs[3:] -= w2 @ e_outer
        step = np.linalg.solve(lhs, rhs)
        inner = _exp(step[:3]) @ inner
        outer = _exp(step[3:]) @ outer
        if np.abs(step).max() < 1e-6:
            break
    final = pivot + inner @ child_offset + outer_local @ outer.T - observed
    return inner, outer, float(np.sqrt((final ** 2).sum(axis=1).mean()))


def rotate_all(delta: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Left-multiply each (S, 3, 3) rotation by exp of its (S, 3) rotation vector (Rodrigues, batched)."""
    angle = np.linalg.norm(delta, axis=1)
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = _skew(delta / safe[:, None])
    s = np.sin(angle)[:, None, None]
    c = (1 - np.cos(angle))[:, None, None]
    step = np.eye(3) + s * k + c * (k @ k)
    step[angle <= 1e-12] = np.eye(3)
    return step @ world


def log_all(rotations: np.ndarray) -> np.ndarray:
    """(S, 3, 3) rotations -> (S, 3) rotation vectors (batched matrix logarithm, for angles below 180 degrees)."""
    cosine = np.clip((rotations[:, 0, 0] + rotations[:, 1, 1] + rotations[:, 2, 2] - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cosine)
    axis = np.stack([rotations[:, 2, 1] - rotations[:, 1, 2], rotations[:, 0, 2] - rotations[:, 2, 0],
                     rotations[:, 1, 0] - rotations[:, 0, 1]], axis=1)
    sine = np.sin(angle)
    scale = np.where(sine > 1e-9, angle / (2 * np.where(sine > 1e-9, sine, 1.0)), 0.5)
    return axis * scale[:, None]


def refine_posture(model: TrackingModel, world: np.ndarray, root_origin: np.ndarray, seen_mm: np.ndarray,
                   seen: np.ndarray, iterations: int = 2, prior_mm_per_rad: float = 2.0,
                   target: np.ndarray | None = None, target_mm_per_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Step 5's final fit (`refine_posture_arrays`, compiled: `mocap.track.kernels.refine`)."""
    if not seen.any():
        return world, model.origins_from_world(world, root_origin)
    pull = target_mm_per_rad ** 2 if target is not None and target_mm_per_rad > 0 else 0.0
    return kernels.refine(np.ascontiguousarray(world, dtype=float), np.asarray(root_origin, dtype=float),
                          np.ascontiguousarray(seen_mm, dtype=float), np.asarray(seen, dtype=np.bool_),
                          int(iterations), float(prior_mm_per_rad) ** 2,
                          world if target is None else np.ascontiguousarray(target, dtype=float), pull,
                          model.marker_segment, model.marker_local_mm, model.offset_mm, model._parent_or_self,
                          model.chain_start, model.chain_parents, model.chain_children, model._ancestry,
                          model.joint_difference, model.joint_difference_gram, model.root)


def refine_posture_arrays(model: TrackingModel, world: np.ndarray, root_origin: np.ndarray, seen_mm: np.ndarray,
                          seen: np.ndarray, iterations: int = 2, prior_mm_per_rad: float = 2.0,
                          target: np.ndarray | None = None, target_mm_per_rad: float = 0.0
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Step 5's final fit: all segment rotations and the root position at once, by Gauss-Newton on the labelled
    markers' distances from their model positions (the model alignment error of reference 4.2.4.1).

    The hierarchical fit places each joint from the parent's markers only, so errors add up down a limb; here
    every marker pulls on every joint above it. A weak pull to the start keeps unseen rotations where they were;
    ``target_mm_per_rad`` adds a pull of every joint angle towards the one ``target`` (the predicted world
    rotations) gives it, which damps what few markers see (the twist of a segment whose two markers lie almost in
    line with its joint) the way a Kalman filter's prediction would, and barely moves what many markers see.
    Returns world rotations (S, 3, 3) and origins (S, 3).
    """
    seg = model.marker_segment
    count = int(seen.sum())
    if count == 0:
        return world, model.origins_from_world(world, root_origin)
    own_index, chain_index, chain_child, width = model.jacobian_layout
    rows = np.repeat(seen, 3)
    diagonal = np.diag_indices(width)
    jacobian = np.zeros((3 * model.markers, width))
    jacobian[np.arange(3 * model.markers), width - 3 + np.tile(np.arange(3), model.markers)] = 1.0
    offset = model.offset_mm[:, :, None]
    local = model.marker_local_mm[:, :, None]
    for _ in range(iterations):
        joint_vector = (world[model._parent_or_self] @ offset)[:, :, 0]
        origin = root_origin + model._ancestry @ joint_vector
        own = (world[seg] @ local)[:, :, 0]
        residual = (origin[seg] + own - seen_mm)[seen].ravel()
        jacobian.flat[own_index] = (own[:, _SKEW_INDEX] * _MINUS_SKEW_SIGN).ravel()
        jacobian.flat[chain_index] = (joint_vector[chain_child][:, _SKEW_INDEX] * _MINUS_SKEW_SIGN).ravel()
        used = jacobian[rows]
        lhs = used.T @ used
        lhs[diagonal] += prior_mm_per_rad ** 2
        rhs = -(used.T @ residual)
        if target is not None and target_mm_per_rad > 0:
            _pull_to_joints(model, world, target, target_mm_per_rad ** 2, lhs, rhs)
        step = np.linalg.solve(lhs, rhs)
        world = rotate_all(step[:-3].reshape(-1, 3), world)
        root_origin = root_origin + step[-3:]
    return world, model.origins_from_world(world, root_origin)


def _pull_to_joints(model: TrackingModel, world: np.ndarray, target: np.ndarray, pull: float, lhs: np.ndarray,
                    rhs: np.ndarray) -> None:
    """Add to the normal equations a pull of every joint rotation towards the one ``target`` gives it (and the
    root towards its target rotation). The residual of joint k is e = log(W_k (W_p T_p^T T_k)^T), in the world
    frame; steps d move it to e + d_k - d_p (`TrackingModel.joint_difference`). A joint prior, not a world one:
    a hand whose forearm turned keeps its wrist angle, rather than being held where the prediction put it."""
    parent = model._parent_or_self
    expected = world[parent] @ target[parent].transpose(0, 2, 1) @ target
    expected[model.root] = target[model.root]
    error = log_all(world @ expected.transpose(0, 2, 1)).ravel()
    rotations = len(error)
    lhs[:rotations, :rotations] += pull * model.joint_difference_gram
    rhs[:rotations] -= pull * (error @ model.joint_difference)
