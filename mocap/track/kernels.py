"""The tracker's per-frame arithmetic compiled by numba: the same formulas as the array code in `fit`,
`labelling`, `segment_fit`, `rotations` and `joint_motion`, written as loops over a few segments and markers.

Why compiled: a frame is some 15 segments and 36-53 markers, so every numpy call works on a handful of numbers and
costs its fixed overhead (a microsecond or more); the frame loop made some 1 500 of them. Here each step is one
call. The array forms stay where they were, as the reference: the tests check these kernels against them.

Compiled once per machine (``cache=True`` keeps the machine code next to this file, or in ``NUMBA_CACHE_DIR``);
`warm_up` compiles them before the first frame is timed.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> m = Rotation.from_rotvec([[0.1, -2.0, 0.3], [0, 0, 3.1]]).as_matrix()
>>> bool(np.allclose(matrices_from_quaternions(quaternions_from_matrices(m)), m))
True
"""
from __future__ import annotations

import time

import numpy as np
from numba import njit

DEGENERATE = 0.002      # as `mocap.track.fit.DEGENERATE`: second singular value below this share of the first


# --- small rotations ------------------------------------------------------------------------------------------
@njit(cache=True)
def _rodrigues(omega: np.ndarray, out: np.ndarray) -> None:
    """exp of a rotation vector into ``out`` (3, 3), as `mocap.track.fit.rotate_all` does it."""
    angle = np.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2])
    if angle <= 1e-12:
        for i in range(3):
            for j in range(3):
                out[i, j] = 1.0 if i == j else 0.0
        return
    x, y, z = omega[0] / angle, omega[1] / angle, omega[2] / angle
    s, c = np.sin(angle), 1 - np.cos(angle)
    # k = [u]x; k @ k = u u^T - I
    out[0, 0] = 1 + c * (x * x - 1)
    out[0, 1] = -s * z + c * x * y
    out[0, 2] = s * y + c * x * z
    out[1, 0] = s * z + c * x * y
    out[1, 1] = 1 + c * (y * y - 1)
    out[1, 2] = -s * x + c * y * z
    out[2, 0] = -s * y + c * x * z
    out[2, 1] = s * x + c * y * z
    out[2, 2] = 1 + c * (z * z - 1)


@njit(cache=True)
def _log(r: np.ndarray, out: np.ndarray) -> None:
    """The rotation vector of ``r`` (3, 3) into ``out`` (3,), as `mocap.track.fit.log_all`."""
    cosine = (r[0, 0] + r[1, 1] + r[2, 2] - 1) / 2
    cosine = min(1.0, max(-1.0, cosine))
    angle = np.arccos(cosine)
    sine = np.sin(angle)
    scale = angle / (2 * sine) if sine > 1e-9 else 0.5
    out[0] = (r[2, 1] - r[1, 2]) * scale
    out[1] = (r[0, 2] - r[2, 0]) * scale
    out[2] = (r[1, 0] - r[0, 1]) * scale


@njit(cache=True)
def _mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def _mul_t(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """a @ b.T"""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[j, 0] + a[i, 1] * b[j, 1] + a[i, 2] * b[j, 2]


@njit(cache=True)
def _t_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """a.T @ b"""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]


@njit(cache=True)
def _apply(r: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    for i in range(3):
        out[i] = r[i, 0] * v[0] + r[i, 1] * v[1] + r[i, 2] * v[2]


# --- the final fit ----------------------------------------------------------------------------------------
@njit(cache=True)
def origins(world: np.ndarray, root_origin: np.ndarray, offset: np.ndarray, parent_or_self: np.ndarray,
            ancestry: np.ndarray) -> np.ndarray:
    """`TrackingModel.origins_from_world`: the root's origin plus the joint vectors down each chain."""
    segments = len(offset)
    out = np.empty((segments, 3))
    _origins_into(world, root_origin, offset, parent_or_self, ancestry, np.empty((segments, 3)), out)
    return out


@njit(cache=True)
def _origins_into(world: np.ndarray, root_origin: np.ndarray, offset: np.ndarray, parent_or_self: np.ndarray,
                  ancestry: np.ndarray, joint_vector: np.ndarray, out: np.ndarray) -> None:
    """`origins` into ``out``, each joint vector (a segment's offset turned by its parent) left in ``joint_vector``."""
    segments = len(offset)
    for k in range(segments):
        _apply(world[parent_or_self[k]], offset[k], joint_vector[k])
    for c in range(segments):
        for i in range(3):
            total = 0.0
            for j in range(segments):
                if ancestry[c, j] != 0.0:
                    total += ancestry[c, j] * joint_vector[j, i]
            out[c, i] = root_origin[i] + total


@njit(cache=True)
def _add_block(lhs: np.ndarray, row: int, col: int, a: np.ndarray, b: np.ndarray) -> None:
    """lhs[row block, col block] += (-[a]x)^T (-[b]x) = (a.b) I - b a^T."""
    dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    for i in range(3):
        for j in range(3):
            lhs[row + i, col + j] += (dot if i == j else 0.0) - b[i] * a[j]


@njit(cache=True)
def refine(world: np.ndarray, root_origin: np.ndarray, seen_mm: np.ndarray, seen: np.ndarray, iterations: int,
           prior2: float, target: np.ndarray, pull: float, seg: np.ndarray, local: np.ndarray, offset: np.ndarray,
           parent_or_self: np.ndarray, chain_start: np.ndarray, chain_parent: np.ndarray, chain_child: np.ndarray,
           ancestry: np.ndarray, joint_difference: np.ndarray, gram: np.ndarray, root: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """`mocap.track.fit.refine_posture` (Gauss-Newton on every segment's world rotation and the root's position),
    with the normal equations summed block by block instead of through the whole Jacobian. ``pull`` > 0 pulls the
    joints towards ``target`` (else ``target`` is not read)."""
    segments, markers = len(offset), len(seg)
    width = 3 * segments + 3
    world = world.copy()
    root_origin = root_origin.copy()
    joint_vector = np.empty((segments, 3))
    own = np.empty(3)
    residual = np.empty(3)
    block = np.empty((3, 3))
    expected = np.empty((3, 3))
    error = np.empty(3 * segments)
    step_rotation = np.empty((3, 3))
    for _ in range(iterations):
        origin = np.empty((segments, 3))
        _origins_into(world, root_origin, offset, parent_or_self, ancestry, joint_vector, origin)
        lhs = np.zeros((width, width))
        rhs = np.zeros(width)
        t = width - 3
        for m in range(markers):
            if not seen[m]:
                continue
            k = seg[m]
            _apply(world[k], local[m], own)
            for i in range(3):
                residual[i] = origin[k, i] + own[i] - seen_mm[m, i]
            # Blocks of this marker's Jacobian row: -[v]x at its own segment (v: the marker's arm) and at every
            # ancestor joint's parent (v: that joint's vector), the identity at the root's translation.
            count = chain_start[m + 1] - chain_start[m] + 1
            cols = np.empty(count, dtype=np.int64)
            vecs = np.empty((count, 3))
            cols[0] = 3 * k
            vecs[0] = own
            for n in range(1, count):
                e = chain_start[m] + n - 1
                cols[n] = 3 * chain_parent[e]
                vecs[n] = joint_vector[chain_child[e]]
            for a in range(count):
                va = vecs[a]
                for b in range(count):
                    _add_block(lhs, cols[a], cols[b], va, vecs[b])
                # rotation-translation: (-[a]x)^T I = [a]x, and its transpose
                lhs[cols[a] + 0, t + 1] += -va[2]
                lhs[cols[a] + 0, t + 2] += va[1]
                lhs[cols[a] + 1, t + 0] += va[2]
                lhs[cols[a] + 1, t + 2] += -va[0]
                lhs[cols[a] + 2, t + 0] += -va[1]
                lhs[cols[a] + 2, t + 1] += va[0]
                lhs[t + 1, cols[a] + 0] += -va[2]
                lhs[t + 2, cols[a] + 0] += va[1]
                lhs[t + 0, cols[a] + 1] += va[2]
                lhs[t + 2, cols[a] + 1] += -va[0]
                lhs[t + 0, cols[a] + 2] += -va[1]
                lhs[t + 1, cols[a] + 2] += va[0]
                # rhs = -J^T r: -(-[a]x)^T r = -(a x r)
                rhs[cols[a] + 0] -= va[1] * residual[2] - va[2] * residual[1]
                rhs[cols[a] + 1] -= va[2] * residual[0] - va[0] * residual[2]
                rhs[cols[a] + 2] -= va[0] * residual[1] - va[1] * residual[0]
            for i in range(3):
                lhs[t + i, t + i] += 1.0
                rhs[t + i] -= residual[i]
        for i in range(width):
            lhs[i, i] += prior2
        if pull > 0:
            for k in range(segments):
                p = parent_or_self[k]
                if k == root:
                    expected[:, :] = target[k]
                else:
                    _mul_t(world[p], target[p], block)
                    _mul(block, target[k], expected)
                _mul_t(world[k], expected, block)
                _log(block, error[3 * k:3 * k + 3])
            rotations = 3 * segments
            for i in range(rotations):
                for j in range(rotations):
                    lhs[i, j] += pull * gram[i, j]
            for j in range(rotations):
                total = 0.0
                for i in range(rotations):
                    total += error[i] * joint_difference[i, j]
                rhs[j] -= pull * total
        step = np.linalg.solve(lhs, rhs)
        for k in range(segments):
            _rodrigues(step[3 * k:3 * k + 3], step_rotation)
            _mul(step_rotation, world[k].copy(), world[k])
        for i in range(3):
            root_origin[i] += step[t + i]
    return world, origins(world, root_origin, offset, parent_or_self, ancestry)


# --- the labelling pass's usual case ---------------------------------------------------------------------
@njit(cache=True)
def unambiguous(distance: np.ndarray, close_mm: float, rival_mm: float) -> np.ndarray:
    """`mocap.track.segment_fit.unambiguous`: per marker its point beyond doubt, else -1."""
    markers, points = distance.shape
    out = np.full(markers, -1, dtype=np.int64)
    if points < 2 or markers < 2:
        return out
    # Per point, the nearest and second-nearest marker distances.
    low = np.full(points, np.inf)
    low2 = np.full(points, np.inf)
    for m in range(markers):
        for j in range(points):
            d = distance[m, j]
            if d < low[j]:
                low2[j] = low[j]
                low[j] = d
            elif d < low2[j]:
                low2[j] = d
    for m in range(markers):
        nearest, first, second = 0, np.inf, np.inf
        for j in range(points):
            d = distance[m, j]
            if d < first:
                second = first
                first = d
                nearest = j
            elif d < second:
                second = d
        other = low[nearest] if low[nearest] < first else low2[nearest]
        if first < close_mm and second > first + rival_mm and other > first + rival_mm:
            out[m] = nearest
    return out


@njit(cache=True)
def easy_segments(distance: np.ndarray, easy: np.ndarray, pair: np.ndarray, gate_mm: float, pair_tol_mm: float,
                  skip_fit_mm: float, marker_segment: np.ndarray, pair_first: np.ndarray, pair_second: np.ndarray,
                  pair_table_mm: np.ndarray, has_children: np.ndarray, segments: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`mocap.track.labelling.LabellingPass._easy_segments`: (quick, partial, far) per segment."""
    markers = len(easy)
    quick = np.zeros(segments, dtype=np.bool_)
    partial = np.zeros(segments, dtype=np.bool_)
    far = np.zeros(segments, dtype=np.bool_)
    if distance.shape[1] < 2:
        return quick, partial, far
    seen_count = np.zeros(segments, dtype=np.int64)
    doubtful = np.zeros(segments, dtype=np.int64)
    hidden_count = np.zeros(segments, dtype=np.int64)
    for m in range(markers):
        k = marker_segment[m]
        if easy[m] >= 0:
            seen_count[k] += 1
            if distance[m, easy[m]] >= skip_fit_mm and has_children[k]:
                far[k] = True
        else:
            hidden = True
            for j in range(distance.shape[1]):
                if distance[m, j] < gate_mm:
                    hidden = False
                    break
            if hidden:
                hidden_count[k] += 1
            else:
                doubtful[k] += 1
    for k in range(segments):
        quick[k] = doubtful[k] == 0 and seen_count[k] > 0
    for n in range(len(pair_first)):
        a, b = easy[pair_first[n]], easy[pair_second[n]]
        if a >= 0 and b >= 0 and abs(pair[a, b] - pair_table_mm[n]) > pair_tol_mm:
            quick[marker_segment[pair_first[n]]] = False
    for k in range(segments):
        partial[k] = quick[k] and hidden_count[k] > 0
    return quick, partial, far


@njit(cache=True)
def _det(r: np.ndarray) -> float:
    return (r[0, 0] * (r[1, 1] * r[2, 2] - r[1, 2] * r[2, 1]) - r[0, 1] * (r[1, 0] * r[2, 2] - r[1, 2] * r[2, 0])
            + r[0, 2] * (r[1, 0] * r[2, 1] - r[1, 1] * r[2, 0]))


@njit(cache=True)
def _rotation_from_covariance(covariance: np.ndarray, out: np.ndarray) -> bool:
    """`mocap.track.fit._rotation_from_covariance`: the nearest rotation (Kabsch), and whether it is unique."""
    u, singular, vt = np.linalg.svd(covariance)
    _mul(u, vt, out)
    if _det(out) < 0:
        for i in range(3):
            u[i, 2] = -u[i, 2]
        _mul(u, vt, out)
    return singular[1] > DEGENERATE * singular[0]


@njit(cache=True)
def _minimal_rotation(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """`mocap.track.fit.minimal_rotation` (Rodrigues), as `minimal_rotations` computes it."""
    na = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    nb = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    ax, ay, az = a[0] / na, a[1] / na, a[2] / na
    bx, by, bz = b[0] / nb, b[1] / nb, b[2] / nb
    x, y, z = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    s = np.sqrt(x * x + y * y + z * z)
    c = ax * bx + ay * by + az * bz
    if s < 1e-9:
        for i in range(3):
            for j in range(3):
                out[i, j] = 1.0 if i == j else 0.0
        if c > 0:
            return
        # Opposite directions: half a turn about an axis across a.
        if abs(ax) < 0.9:
            hx, hy, hz = 1.0, 0.0, 0.0
        else:
            hx, hy, hz = 0.0, 1.0, 0.0
        x, y, z = ay * hz - az * hy, az * hx - ax * hz, ax * hy - ay * hx
        n = np.sqrt(x * x + y * y + z * z)
        v = (x / n, y / n, z / n)
        for i in range(3):
            for j in range(3):
                out[i, j] = 2 * v[i] * v[j] - (1.0 if i == j else 0.0)
        return
    x, y, z = x / s, y / s, z / s
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    kk = np.empty((3, 3))
    _mul(k, k, kk)
    for i in range(3):
        for j in range(3):
            out[i, j] = (1.0 if i == j else 0.0) + s * k[i, j] + (1 - c) * kk[i, j]


@njit(cache=True)
def fit_about(pivot: np.ndarray, local: np.ndarray, observed: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """`mocap.track.fit.fit_about`, as `fit_about_all` computes it for one segment."""
    count = len(local)
    covariance = np.zeros((3, 3))
    seen_sum = np.zeros(3)
    predicted_sum = np.zeros(3)
    seen = np.empty(3)
    for m in range(count):
        for i in range(3):
            seen[i] = observed[m, i] - pivot[i]
        for i in range(3):
            seen_sum[i] += seen[i]
            for j in range(3):
                covariance[i, j] += seen[i] * local[m, j]
    out = np.empty((3, 3))
    if count >= 2 and _rotation_from_covariance(covariance, out):
        return out
    arm = np.empty(3)
    for m in range(count):
        _apply(prior, local[m], arm)
        for i in range(3):
            predicted_sum[i] += arm[i]
    turn = np.empty((3, 3))
    _minimal_rotation(predicted_sum, seen_sum, turn)
    _mul(turn, prior, out)
    return out


@njit(cache=True)
def fit_free(local: np.ndarray, observed: np.ndarray, prior: np.ndarray, prior_origin: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """`mocap.track.fit.fit_free`: rotation and origin of a free segment (the root) from its seen markers."""
    count = len(local)
    rotation = np.empty((3, 3))
    origin = np.empty(3)
    if count == 0:
        return prior.copy(), prior_origin.copy()
    if count == 1:
        _apply(prior, local[0], origin)
        for i in range(3):
            origin[i] = observed[0, i] - origin[i]
        return prior.copy(), origin
    lc = np.zeros(3)
    oc = np.zeros(3)
    for m in range(count):
        for i in range(3):
            lc[i] += local[m, i]
            oc[i] += observed[m, i]
    for i in range(3):
        lc[i] /= count
        oc[i] /= count
    unique = False
    if count >= 3:
        covariance = np.zeros((3, 3))
        for m in range(count):
            for i in range(3):
                for j in range(3):
                    covariance[i, j] += (observed[m, i] - oc[i]) * (local[m, j] - lc[j])
        unique = _rotation_from_covariance(covariance, rotation)
    if not unique:
        a = np.empty(3)
        b = np.empty(3)
        d = np.empty(3)
        for i in range(3):
            d[i] = local[count - 1, i] - local[0, i]
            b[i] = observed[count - 1, i] - observed[0, i]
        _apply(prior, d, a)
        turn = np.empty((3, 3))
        _minimal_rotation(a, b, turn)
        _mul(turn, prior, rotation)
    _apply(rotation, lc, origin)
    for i in range(3):
        origin[i] = oc[i] - origin[i]
    return rotation, origin


@njit(cache=True)
def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """`mocap.track.posture.angle_deg`."""
    total = 0.0
    for i in range(3):
        for j in range(3):
            total += a[i, j] * b[i, j]
    cosine = min(1.0, max(-1.0, (total - 1) / 2))
    return np.degrees(np.arccos(cosine))


@njit(cache=True)
def level_step(todo: np.ndarray, quick: np.ndarray, partial: np.ndarray, far: np.ndarray, easy: np.ndarray,
               points: np.ndarray, predicted: np.ndarray, world: np.ndarray, origin: np.ndarray,
               status: np.ndarray, labels: np.ndarray, claimed: np.ndarray, parent: np.ndarray, offset: np.ndarray,
               segment_start: np.ndarray, segment_marker: np.ndarray, local: np.ndarray, prune_deg: float,
               measured: int) -> np.ndarray:
    """One tree level of `mocap.track.labelling.LabellingPass.run` before its hypothesis searches: the level's
    joints follow their parents as fitted now (``_follow_parents``), then the quick segments are labelled with
    their points beyond doubt, posed where needed, and pruned (``_take_easy``). Writes the working state in place;
    returns which of ``todo`` were taken."""
    count = len(todo)
    relative = np.empty((3, 3))
    arm = np.empty(3)
    for n in range(count):
        k = todo[n]
        p = parent[k]
        if p < 0:
            continue
        _t_mul(predicted[p], predicted[k], relative)
        _mul(world[p], relative, world[k])
        _apply(world[p], offset[k], arm)
        for i in range(3):
            origin[k, i] = origin[p, i] + arm[i]
    taken = np.zeros(count, dtype=np.bool_)
    for n in range(count):
        k = todo[n]
        if not quick[k]:
            continue
        # A segment fitted before this level (a search) may have taken one of its points beyond doubt.
        ok = True
        for e in range(segment_start[k], segment_start[k + 1]):
            m = segment_marker[e]
            if easy[m] >= 0 and claimed[easy[m]]:
                ok = False
        taken[n] = ok
    for n in range(count):
        k = todo[n]
        if not taken[n] or not (far[k] or partial[k]):
            continue
        seen_count = 0
        for e in range(segment_start[k], segment_start[k + 1]):
            if easy[segment_marker[e]] >= 0:
                seen_count += 1
        mine_local = np.empty((seen_count, 3))
        mine_points = np.empty((seen_count, 3))
        c = 0
        for e in range(segment_start[k], segment_start[k + 1]):
            m = segment_marker[e]
            if easy[m] >= 0:
                mine_local[c] = local[m]
                mine_points[c] = points[easy[m]]
                c += 1
        prior = world[k].copy()
        if parent[k] < 0:
            rotation, root_origin = fit_free(mine_local, mine_points, prior, origin[k])
        else:
            rotation = fit_about(origin[k], mine_local, mine_points, prior)
            root_origin = origin[k].copy()
        if partial[k] and angle_deg(rotation, prior) > prune_deg:
            taken[n] = False          # pruned against the prediction: the search tries it
            continue
        if far[k]:
            world[k] = rotation
            if parent[k] < 0:
                origin[k] = root_origin
    for n in range(count):
        if not taken[n]:
            continue
        k = todo[n]
        status[k] = measured
        for e in range(segment_start[k], segment_start[k + 1]):
            m = segment_marker[e]
            if easy[m] >= 0:
                labels[m] = easy[m]
                claimed[easy[m]] = True
    return taken


# --- quaternions ------------------------------------------------------------------------------------------
@njit(cache=True)
def quaternions_from_matrices(m: np.ndarray) -> np.ndarray:
    """`mocap.track.rotations.quaternions_from_matrices` (Shepperd's method)."""
    out = np.empty((len(m), 4))
    for s in range(len(m)):
        r = m[s]
        trace = r[0, 0] + r[1, 1] + r[2, 2]
        choice, best = 0, r[0, 0]
        for i in range(1, 3):
            if r[i, i] > best:
                choice, best = i, r[i, i]
        if trace > best:
            choice = 3
        q = out[s]
        if choice == 3:
            q[3] = 1 + trace
            q[0] = r[2, 1] - r[1, 2]
            q[1] = r[0, 2] - r[2, 0]
            q[2] = r[1, 0] - r[0, 1]
        else:
            i = choice
            j, k = (i + 1) % 3, (i + 2) % 3
            q[i] = 1 - trace + 2 * r[i, i]
            q[j] = r[j, i] + r[i, j]
            q[k] = r[k, i] + r[i, k]
            q[3] = r[k, j] - r[j, k]
        norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for i in range(4):
            q[i] /= norm
    return out


@njit(cache=True)
def matrices_from_quaternions(quaternions: np.ndarray) -> np.ndarray:
    """`mocap.track.rotations.matrices_from_quaternions`."""
    out = np.empty((len(quaternions), 3, 3))
    for s in range(len(quaternions)):
        q = quaternions[s]
        norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        x, y, z, w = q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
        r = out[s]
        r[0, 0] = 1 - 2 * (yy + zz)
        r[0, 1] = 2 * (xy - wz)
        r[0, 2] = 2 * (xz + wy)
        r[1, 0] = 2 * (xy + wz)
        r[1, 1] = 1 - 2 * (xx + zz)
        r[1, 2] = 2 * (yz - wx)
        r[2, 0] = 2 * (xz - wy)
        r[2, 1] = 2 * (yz + wx)
        r[2, 2] = 1 - 2 * (xx + yy)
    return out


# --- one segment's hypotheses ----------------------------------------------------------------------------
@njit(cache=True)
def pose(pivot: np.ndarray, has_pivot: bool, local: np.ndarray, seen: np.ndarray, prior: np.ndarray,
         prior_origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`mocap.track.segment_fit.SegmentFitter.pose`: about the pivot when there is one, else free."""
    if has_pivot:
        return fit_about(pivot, local, seen, prior), pivot.copy()
    return fit_free(local, seen, prior, prior_origin)


@njit(cache=True)
def best_fit(slots_in: np.ndarray, chosen_in: np.ndarray, lengths: np.ndarray, local: np.ndarray,
             points: np.ndarray, markers: np.ndarray, distance: np.ndarray, has_distance: bool, pivot: np.ndarray,
             has_pivot: bool, gated: bool, prior: np.ndarray, prior_origin: np.ndarray, least: int,
             max_turn_deg: float, residual_mm: float, prune_deg: float, single_gate_mm: float,
             angle_mm_per_deg: float) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`mocap.track.segment_fit.SegmentFitter._best_fit` on hypotheses given as rows (``slots_in``: marker slots
    in the segment's list, ``chosen_in``: point indices, ``lengths``: how many of each row are used). Returns the
    markers kept by the best (0: none), its rotation and origin, its slots and points."""
    best_count, best_score = 0, np.inf
    best_rotation = prior.copy()
    best_origin = prior_origin.copy()
    best_slots = np.zeros(0, dtype=np.int64)
    best_chosen = np.zeros(0, dtype=np.int64)
    seen_local = np.empty((slots_in.shape[1], 3))
    seen_points = np.empty((slots_in.shape[1], 3))
    arm = np.empty(3)
    for h in range(len(lengths)):
        count = lengths[h]
        if count < least or (best_count > 0 and count < best_count):
            break
        slots = slots_in[h, :count].copy()
        chosen = chosen_in[h, :count].copy()
        rotation = prior
        origin = prior_origin
        miss = np.zeros(0)
        while count >= least:
            for n in range(count):
                seen_local[n] = local[slots[n]]
                seen_points[n] = points[chosen[n]]
            rotation, origin = pose(pivot, has_pivot, seen_local[:count], seen_points[:count], prior, prior_origin)
            miss = np.empty(count)
            worst = 0
            for n in range(count):
                _apply(rotation, seen_local[n], arm)
                total = 0.0
                for i in range(3):
                    d = origin[i] + arm[i] - seen_points[n, i]
                    total += d * d
                miss[n] = np.sqrt(total)
                if miss[n] > miss[worst]:
                    worst = n
            if miss[worst] <= residual_mm:
                break
            for n in range(worst, count - 1):
                slots[n] = slots[n + 1]
                chosen[n] = chosen[n + 1]
            count -= 1
        if count < least or count == 0:
            continue
        turned = angle_deg(rotation, prior)
        if turned > max_turn_deg:
            continue          # a re-acquired segment must not flip: a symmetric pair fits half a turn round
        if gated and turned > prune_deg and count < len(markers):
            continue          # pruned against the prediction; a fully seen segment is believed instead
        if gated and count == 1 and has_distance and distance[markers[slots[0]], chosen[0]] > single_gate_mm:
            continue          # a lone marker has no distance table to vouch for it: it must be near
        total = 0.0
        for n in range(count):
            total += miss[n] ** 2
        score = np.sqrt(total / count) + angle_mm_per_deg * turned
        if best_count == 0 or count > best_count or score < best_score:
            best_count, best_score = count, score
            best_rotation, best_origin = rotation, origin
            best_slots, best_chosen = slots[:count].copy(), chosen[:count].copy()
    return best_count, best_rotation, best_origin, best_slots, best_chosen


@njit(cache=True)
def _joint_error(parent: np.ndarray, relative: np.ndarray, child: np.ndarray, axis: np.ndarray, twist: float,
                 swing: float, a: np.ndarray, b: np.ndarray, error: np.ndarray, w2: np.ndarray) -> None:
    """A joint's rotation error (the log of child^T parent relative) into ``error``, its weights into ``w2``;
    ``a`` and ``b`` are scratch."""
    _mul(parent, relative, a)
    _mul_t(child, a, b)
    _log(b, error)
    _weight_gram(child, axis, twist, swing, w2)


@njit(cache=True)
def _weight_gram(world: np.ndarray, axis: np.ndarray, twist: float, swing: float, out: np.ndarray) -> None:
    """W^T W of `mocap.track.fit.JointPrior.weight` (twist along the joint's axis, swing across it)."""
    u = np.empty(3)
    _apply(world, axis, u)
    w = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            along = u[i] * u[j]
            w[i, j] = twist * along + swing * ((1.0 if i == j else 0.0) - along)
    _t_mul(w, w, out)


@njit(cache=True)
def solve_two_segments(pivot: np.ndarray, parent: np.ndarray, inner_prior: np.ndarray, child_offset: np.ndarray,
                       outer_prior: np.ndarray, outer_local: np.ndarray, observed: np.ndarray,
                       inner_relative: np.ndarray, inner_axis: np.ndarray, inner_twist: float, inner_swing: float,
                       outer_relative: np.ndarray, outer_axis: np.ndarray, outer_twist: float, outer_swing: float,
                       iterations: int) -> tuple[np.ndarray, np.ndarray, float]:
    """`mocap.track.fit.solve_two_segments` (Gauss-Newton on both world rotations against the joint priors),
    the normal equations summed per marker."""
    inner, outer = inner_prior.copy(), outer_prior.copy()
    count = len(outer_local)
    arm = np.empty(3)
    reach = np.empty((count, 3))
    residual = np.empty((count, 3))
    a = np.empty((3, 3))
    b = np.empty((3, 3))
    w2 = np.empty((3, 3))
    error = np.empty(3)
    turn = np.empty((3, 3))
    for _ in range(iterations):
        _apply(inner, child_offset, arm)
        for n in range(count):
            _apply(outer, outer_local[n], reach[n])
            for i in range(3):
                residual[n, i] = pivot[i] + arm[i] + reach[n, i] - observed[n, i]
        lhs = np.zeros((6, 6))
        rhs = np.zeros(6)
        for n in range(count):
            _add_block(lhs, 0, 0, arm, arm)
            _add_block(lhs, 0, 3, arm, reach[n])
            _add_block(lhs, 3, 0, reach[n], arm)
            _add_block(lhs, 3, 3, reach[n], reach[n])
            r = residual[n]
            rhs[0] -= arm[1] * r[2] - arm[2] * r[1]
            rhs[1] -= arm[2] * r[0] - arm[0] * r[2]
            rhs[2] -= arm[0] * r[1] - arm[1] * r[0]
            v = reach[n]
            rhs[3] -= v[1] * r[2] - v[2] * r[1]
            rhs[4] -= v[2] * r[0] - v[0] * r[2]
            rhs[5] -= v[0] * r[1] - v[1] * r[0]
        # The inner joint: inner = exp(e) parent rel, so a step d moves its error to e + d.
        _joint_error(parent, inner_relative, inner, inner_axis, inner_twist, inner_swing, a, b, error, w2)
        for i in range(3):
            for j in range(3):
                lhs[i, j] += w2[i, j]
                rhs[i] -= w2[i, j] * error[j]
        # The outer joint: outer = exp(e) inner rel, so steps (d_inner, d_outer) move its error to
        # e + d_outer - d_inner.
        _joint_error(inner, outer_relative, outer, outer_axis, outer_twist, outer_swing, a, b, error, w2)
        for i in range(3):
            for j in range(3):
                lhs[i, j] += w2[i, j]
                lhs[3 + i, 3 + j] += w2[i, j]
                lhs[i, 3 + j] -= w2[i, j]
                lhs[3 + i, j] -= w2[i, j]
                rhs[i] += w2[i, j] * error[j]
                rhs[3 + i] -= w2[i, j] * error[j]
        step = np.linalg.solve(lhs, rhs)
        _rodrigues(step[:3], turn)
        _mul(turn, inner.copy(), inner)
        _rodrigues(step[3:], turn)
        _mul(turn, outer.copy(), outer)
        if np.abs(step).max() < 1e-6:
            break
    _apply(inner, child_offset, arm)
    total = 0.0
    for n in range(count):
        _apply(outer, outer_local[n], reach[n])
        for i in range(3):
            d = pivot[i] + arm[i] + reach[n, i] - observed[n, i]
            total += d * d
    return inner, outer, np.sqrt(total / count)


# --- prediction and what is learned after a frame ---------------------------------------------------------
@njit(cache=True)
def smooth(q1: np.ndarray, q2: np.ndarray, p1: np.ndarray, p2: np.ndarray, quats: np.ndarray,
           root_position: np.ndarray, alpha: float, hold: np.ndarray) -> None:
    """`mocap.track.predict.PosturePredictor.update` after its first frame, in place: both smoothings of every
    quaternion (the sign nearest the smoothed one) and of the root position; ``hold`` segments lose their trend."""
    for s in range(len(q1)):
        dot = quats[s, 0] * q1[s, 0] + quats[s, 1] * q1[s, 1] + quats[s, 2] * q1[s, 2] + quats[s, 3] * q1[s, 3]
        sign = -1.0 if dot < 0 else 1.0
        for i in range(4):
            q = sign * quats[s, i]
            q1[s, i] = alpha * q + (1 - alpha) * q1[s, i]
            q2[s, i] = alpha * q1[s, i] + (1 - alpha) * q2[s, i]
            if hold[s]:
                q1[s, i] = q
                q2[s, i] = q
    for i in range(3):
        p1[i] = alpha * root_position[i] + (1 - alpha) * p1[i]
        p2[i] = alpha * p1[i] + (1 - alpha) * p2[i]


@njit(cache=True)
def predict_pose(q1: np.ndarray, q2: np.ndarray, p1: np.ndarray, p2: np.ndarray, gain: float, order: np.ndarray,
                 parent: np.ndarray, offset: np.ndarray, root: int) -> tuple[np.ndarray, np.ndarray]:
    """The predicted posture: `PosturePredictor.predict` one frame ahead, as matrices
    (`matrices_from_quaternions`), posed down the tree (`TrackingModel.forward`, ``order`` parents first)."""
    segments = len(q1)
    q = np.empty((segments, 4))
    for s in range(segments):
        norm = 0.0
        for i in range(4):
            q[s, i] = (2 + gain) * q1[s, i] - (1 + gain) * q2[s, i]
            norm += q[s, i] * q[s, i]
        norm = np.sqrt(norm)
        for i in range(4):
            q[s, i] /= norm
    relative = matrices_from_quaternions(q)
    world = np.empty((segments, 3, 3))
    origin = np.empty((segments, 3))
    arm = np.empty(3)
    for n in range(segments):
        k = order[n]
        p = parent[k]
        if p < 0:
            world[k] = relative[root]
            for i in range(3):
                origin[k, i] = (2 + gain) * p1[i] - (1 + gain) * p2[i]
            continue
        _mul(world[p], relative[k], world[k])
        _apply(world[p], offset[k], arm)
        for i in range(3):
            origin[k, i] = origin[p, i] + arm[i]
    return world, origin


@njit(cache=True)
def joint_motion_step(before: np.ndarray, was_tracked: np.ndarray, relative: np.ndarray, tracked: np.ndarray,
                      axes: np.ndarray, mean_square: np.ndarray, learning: float, lag: int) -> None:
    """`mocap.track.joint_motion.JointMotion.update`'s arithmetic, in place on ``mean_square`` (S, 2): each joint
    tracked at both ends of the lag adds its change of twist and swing per frame."""
    change = np.empty((3, 3))
    vector = np.empty(3)
    for s in range(len(relative)):
        if not (tracked[s] and was_tracked[s]):
            continue
        _t_mul(before[s], relative[s], change)
        _log(change, vector)
        twist = vector[0] * axes[s, 0] + vector[1] * axes[s, 1] + vector[2] * axes[s, 2]
        swing = 0.0
        for i in range(3):
            d = vector[i] - twist * axes[s, i]
            swing += d * d
        square_twist = twist ** 2 / lag ** 2
        square_swing = np.sqrt(swing) ** 2 / lag ** 2
        mean_square[s, 0] += learning * (square_twist - mean_square[s, 0])
        mean_square[s, 1] += learning * (square_swing - mean_square[s, 1])


_WARM = [False]


def warm_up() -> float:
    """Compile (or load from the cache) every kernel, with the argument types the tracker passes, on a
    two-segment body; returns the CPU seconds it took (the first time on a machine: tens of seconds; then about a
    second to load; 0 once done in this process)."""
    if _WARM[0]:
        return 0.0
    _WARM[0] = True
    started = time.process_time()
    eye = np.tile(np.eye(3), (2, 1, 1))
    quaternions_from_matrices(eye)
    matrices_from_quaternions(np.array([[0.0, 0, 0, 1], [0, 0, 0, 1]]))
    seg = np.array([0, 0, 1, 1], dtype=np.int64)
    local = np.array([[100.0, 0, 0], [0, 100, 0], [0, 0, 100], [50, 0, 100]])
    offset = np.array([[0.0, 0, 0], [0, 0, 300]])
    parent = np.array([-1, 0], dtype=np.int64)
    parent_or_self = np.array([0, 0], dtype=np.int64)
    chain_start = np.array([0, 0, 0, 1, 2], dtype=np.int64)
    ancestry = np.array([[0.0, 0], [0, 1]])
    difference = np.eye(6)
    points = local + np.array([0.0, 0, 1000])
    refine(eye, np.zeros(3), points, np.ones(4, dtype=np.bool_), 2, 4.0, eye, 1.0, seg, local, offset,
           parent_or_self, chain_start, np.array([0, 0], dtype=np.int64), np.array([1, 1], dtype=np.int64),
           ancestry, difference, difference, 0)
    distance = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))
    easy = unambiguous(distance, 10.0, 20.0)
    both = np.array([True, True])
    quick, partial, far = easy_segments(distance, easy, distance, 50.0, 12.0, 3.0, seg, np.array([0, 2]),
                                        np.array([1, 3]), np.array([100.0, 50.0]), both, 2)
    level_step(np.array([1], dtype=np.int64), both, both, both, easy, points, eye, eye.copy(), np.zeros((2, 3)),
               np.zeros(2, dtype=np.int8), np.full(4, -1, dtype=np.int64), np.zeros(4, dtype=np.bool_), parent,
               offset, np.array([0, 2, 4], dtype=np.int64), np.arange(4, dtype=np.int64), local, 12.0, 1)
    fit_about(np.zeros(3), local[:2], points[:2], np.eye(3))
    fit_free(local, points, np.eye(3), np.zeros(3))
    angle_deg(np.eye(3), np.eye(3))
    slots = np.array([[0, 1, 2, 3]], dtype=np.int64)
    lengths = np.array([4], dtype=np.int64)
    for has_pivot in (True, False):
        pose(np.zeros(3), has_pivot, local, points, np.eye(3), np.zeros(3))
        best_fit(slots, slots, lengths, local, points, seg, distance, has_pivot, np.zeros(3), has_pivot, has_pivot,
                 np.eye(3), np.zeros(3), 1, np.inf, 15.0, 12.0, 30.0, 0.2)
    solve_two_segments(np.zeros(3), np.eye(3), np.eye(3), offset[1], np.eye(3), local[2:], points[2:], np.eye(3),
                       offset[1], 1.0, 1.0, np.eye(3), offset[1], 1.0, 1.0, 8)
    q = np.array([[0.0, 0, 0, 1], [0, 0, 0, 1]])
    smooth(q.copy(), q.copy(), np.zeros(3), np.zeros(3), q, np.zeros(3), 0.5, both)
    predict_pose(q, q, np.zeros(3), np.zeros(3), 1.0, np.array([0, 1], dtype=np.int64), parent, offset, 0)
    joint_motion_step(eye, both, eye, both, offset, np.ones((2, 2)), 0.02, 15)
    return time.process_time() - started
