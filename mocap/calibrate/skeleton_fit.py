"""The joints of a tree placed by fitting one rigid skeleton to every frame: each joint a point of both segments.

    fitted = fit_skeleton(tracks, edges, initial_centres, root=0)
    fitted.centres_mm[(a, b)]        # the joint between segments a and b, per frame (NaN where not placed)
    fitted.marker_mm                 # per segment, each marker's RMS distance from the fitted skeleton

A joint estimated pair by pair (formula 3.4) has three free coordinates in every frame; between two segments of
two markers each, four distances are all that hold it, and the cost has valleys and mirror images tens of
millimetres wide (measured on `sparse_120hz` tuning seeds: 2-30 mm off the true centre when started *at* it,
50 mm median over a body when started from the markers). Yet two markers and a joint fix a segment, as the
thesis's skeleton fit assumes: the joint is a fixed point of the parent and of the child. Fitting all segments at
once with that constraint, each segment's rotation and the joints' offsets in their segments are what is solved:

    marker k of segment s in frame f  =  P_s,f + R_s,f m_s,k,      P_child,f = P_parent,f + R_parent,f o_child

(absolute rotations R, the root's origin P_root,f free, the markers' m and the joints' o the same in every
frame). Gauss-Newton with Levenberg's damping minimises the squared marker distances, with Huber's weights and
then Cauchy's so that a fragment linked to the wrong marker does not pull the skeleton; the normal equations
have one block per frame and one shared block, solved through the shared block's Schur complement (bundle
adjustment's structure), so the work grows linearly with frames. The shape is fitted on frames spread over the
trial and every frame is then posed with it.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> rng = np.random.default_rng(0)
>>> frames = 80
>>> turn = Rotation.from_rotvec(rng.normal(scale=0.5, size=(frames, 3))).as_matrix()
>>> bend = Rotation.from_rotvec(rng.normal(scale=0.7, size=(frames, 3))).as_matrix()
>>> joint = np.array([0.0, 0, -200])                        # in the parent's frame
>>> parent = np.einsum("fij,mj->fmi", turn, [[0.0, 60, 0], [0, -40, -100]])
>>> centre = np.einsum("fij,j->fi", turn, joint)
>>> child = centre[:, None] + np.einsum("fij,mj->fmi", bend, [[30.0, 0, -150], [-20, 10, -300]])
>>> start = centre + rng.normal(scale=30, size=3)            # a poor first guess, the same in every frame
>>> fitted = fit_skeleton([parent, child], [(0, 1)], {(0, 1): start}, root=0)
>>> bool(np.nanmax(np.linalg.norm(fitted.centres_mm[(0, 1)] - centre, axis=1)) < 0.5)
True
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.calibrate.rigid import poses, rigid_shape

HUBER_MM = 10.0          # a marker farther than this from the skeleton counts linearly, not squared
SAMPLE_FRAMES = 120      # frames the shape is fitted on, spread over the trial
ITERATIONS = 50          # Gauss-Newton steps for the shape; each pose step afterwards takes POSE_ITERATIONS
POSE_ITERATIONS = 8
REDESCENDING_ITERATIONS = 15   # then Cauchy's weights, from Huber's answer, so that gross errors count for nothing
TOLERANCE = 1e-6         # relative gain in the cost below which the fit has converged


@dataclass
class FittedSkeleton:
    centres_mm: dict[tuple[int, int], np.ndarray]   # per edge (as given): the joint per frame, NaN where not placed
    marker_mm: list[np.ndarray]                     # per segment: each marker's RMS distance from the skeleton
    rms_mm: float                                   # over every marker seen in the fitted frames
    iterations: int


@dataclass
class _Tree:
    order: list[int]                 # segments from the root outwards
    parent: list[int]                # -1: the root
    path: list[list[int]]            # per segment: the segments from the root down to it, both included
    first: list[int]                 # per segment: its first marker's column in the stacked markers
    count: list[int]                 # per segment: its markers

    @property
    def segments(self) -> int:
        return len(self.parent)

    @property
    def markers(self) -> int:
        return int(sum(self.count))


def fit_skeleton(tracks: list[np.ndarray], edges: list[tuple[int, int]],
                 initial_centres: dict[tuple[int, int], np.ndarray], root: int,
                 reference_frame: int | None = None, sample_frames: int = SAMPLE_FRAMES) -> FittedSkeleton:
    """The rigid skeleton of the tree ``edges`` fitted to every frame of ``tracks`` (per segment, (frames,
    markers, 3), NaN where unseen), started from ``initial_centres`` (per edge, (frames, 3)): the joints per frame
    as points of both segments. A joint is placed in the frames where its two segments show three markers
    together (as the pair-by-pair estimate is) and the fit posed both."""
    tree = _tree(tracks, edges, root)
    observed = np.concatenate(tracks, axis=1)                 # (frames, markers, 3)
    frames = observed.shape[0]
    seen = np.isfinite(observed[:, :, 0])
    shape, rotation, origin = _initial(tracks, tree, edges, initial_centres, reference_frame)
    markers_local, offsets = shape
    sample = _sample(seen, sample_frames)
    params = (markers_local, offsets)
    params, rot_s, org_s, iterations = _solve(tree, observed[sample], seen[sample], params, rotation[sample],
                                              origin[sample], ITERATIONS, shared=True)
    params, rot_s, org_s, more = _solve(tree, observed[sample], seen[sample], params, rot_s, org_s,
                                        REDESCENDING_ITERATIONS, shared=True, redescending=True)
    iterations += more
    # Every frame posed with the fitted shape, each started from the nearest frame posed already: first the
    # frames halfway between the fitted ones, then halfway again, down to every frame, so that no frame starts
    # from a pose more than a few frames away (a limb turns far in the tenth of a second between fitted frames,
    # and a two-marker segment started half a turn off can settle on its mirror image).
    rotation = np.empty_like(rotation)
    origin = np.empty_like(origin)
    rotation[sample], origin[sample] = rot_s, org_s
    posed = np.zeros(frames, dtype=bool)
    posed[sample] = True
    stride = max(1, int(np.ceil(frames / len(sample))))
    while not posed.all():
        stride = max(1, stride // 2)
        new = np.flatnonzero(~posed & (np.arange(frames) % stride == 0)) if stride > 1 else np.flatnonzero(~posed)
        if len(new) == 0:
            continue
        known = np.flatnonzero(posed)
        after = np.clip(np.searchsorted(known, new), 0, len(known) - 1)
        before = np.clip(after - 1, 0, len(known) - 1)
        nearest = np.where(np.abs(known[before] - new) < np.abs(known[after] - new), known[before], known[after])
        rotation[new], origin[new] = rotation[nearest], origin[nearest]
        for block in np.array_split(new, max(1, len(new) // 600)):
            _, rotation[block], origin[block], _ = _solve(tree, observed[block], seen[block], params,
                                                          rotation[block], origin[block], POSE_ITERATIONS,
                                                          shared=False, redescending=True)
        posed[new] = True
    positions, placed_origin = _forward(tree, params, rotation, origin)
    residual = np.linalg.norm(positions - observed, axis=2)
    marker_mm = []
    for s in range(tree.segments):
        columns = slice(tree.first[s], tree.first[s] + tree.count[s])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)      # a marker never seen: NaN, as meant
            marker_mm.append(np.sqrt(np.nanmean(residual[:, columns] ** 2, axis=0)))
    centres: dict[tuple[int, int], np.ndarray] = {}
    counts = [np.isfinite(t[:, :, 0]).sum(axis=1) for t in tracks]
    for a, b in edges:
        child = b if tree.parent[b] == a else a
        centre = placed_origin[:, child].copy()
        estimable = (counts[a] >= 1) & (counts[b] >= 1) & (counts[a] + counts[b] >= 3)
        centre[~estimable] = np.nan
        centres[(a, b)] = centre
    rms = float(np.sqrt(np.nanmean(residual ** 2))) if np.isfinite(residual).any() else np.inf
    return FittedSkeleton(centres, marker_mm, rms, iterations)


def _tree(tracks: list[np.ndarray], edges: list[tuple[int, int]], root: int) -> _Tree:
    n = len(tracks)
    parent = [-1] * n
    order = [root]
    seen = {root}
    for u in order:
        for a, b in edges:
            if u in (a, b):
                w = b if a == u else a
                if w not in seen:
                    seen.add(w)
                    parent[w] = u
                    order.append(w)
    if len(order) < n:
        raise ValueError(f"the tree reaches {len(order)} of {n} segments")
    path = []
    for s in range(n):
        chain = [s]
        while parent[chain[-1]] >= 0:
            chain.append(parent[chain[-1]])
        path.append(chain[::-1])
    count = [t.shape[1] for t in tracks]
    first = list(np.concatenate([[0], np.cumsum(count)[:-1]]).astype(int))
    return _Tree(order, parent, path, first, count)


def _sample(seen: np.ndarray, sample_frames: int) -> np.ndarray:
    """Frames spread over the trial, from those that show at least half the markers."""
    shown = seen.sum(axis=1)
    good = np.flatnonzero(shown >= max(3, 0.5 * shown.max()))
    if len(good) == 0:
        good = np.arange(seen.shape[0])
    return good[np.unique(np.linspace(0, len(good) - 1, min(sample_frames, len(good))).astype(int))]


def _initial(tracks: list[np.ndarray], tree: _Tree, edges: list[tuple[int, int]],
             centres: dict[tuple[int, int], np.ndarray], reference_frame: int | None
             ) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
    """Shape and poses from each segment alone, its joints' first estimates taken as its points (3.2.1.4)."""
    frames = tracks[0].shape[0]
    n = tree.segments
    markers_local = np.zeros((tree.markers, 3))
    offsets = np.zeros((n, 3))
    rotation = np.tile(np.eye(3), (frames, n, 1, 1))
    origin = np.zeros((frames, n, 3))
    joint_in: dict[tuple[int, int], np.ndarray] = {}
    for s in tree.order:
        joints = [(w, c) for (a, b), c in centres.items() for w in ((b,) if a == s else (a,) if b == s else ())]
        points = np.concatenate([tracks[s]] + [c[:, None] for _, c in joints], axis=1)
        shape = rigid_shape(points, reference_frame)
        r, t, valid = poses(points, shape)
        m = tracks[s].shape[1]
        own = {w: shape[m + k] for k, (w, _) in enumerate(joints)}
        for w, position in own.items():
            joint_in[(s, w)] = position
        if tree.parent[s] >= 0 and np.isfinite(own.get(tree.parent[s], np.full(3, np.nan))).all():
            pivot = own[tree.parent[s]]
        else:
            pivot = np.nanmean(shape[:m], axis=0) if np.isfinite(shape[:m]).any() else np.zeros(3)
        local = shape[:m] - pivot
        # A marker never placed in the segment's shape starts at its pivot; the fit moves it where it was seen.
        markers_local[tree.first[s]:tree.first[s] + m] = np.nan_to_num(local)
        frame_index = np.arange(frames)
        if valid.any():
            good = np.flatnonzero(valid)
            fill = good[np.clip(np.searchsorted(good, frame_index), 0, len(good) - 1)]
            r, t = r[fill], t[fill]
        rotation[:, s] = r
        origin[:, s] = np.einsum("fij,j->fi", r, pivot) + t
        joint_in[(s, -1)] = pivot
    for s in tree.order:
        p = tree.parent[s]
        if p >= 0:
            inside = joint_in.get((p, s))
            offsets[s] = (inside - joint_in[(p, -1)]) if inside is not None and np.isfinite(inside).all() else 0.0
    return (markers_local, offsets), rotation, origin[:, tree.order[0]]


def _forward(tree: _Tree, params: tuple[np.ndarray, np.ndarray], rotation: np.ndarray,
             root_origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Marker positions (frames, markers, 3) and every segment's origin (frames, segments, 3) of the skeleton."""
    markers_local, offsets = params
    frames = rotation.shape[0]
    origin = np.zeros((frames, tree.segments, 3))
    positions = np.zeros((frames, tree.markers, 3))
    for s in tree.order:
        p = tree.parent[s]
        origin[:, s] = root_origin if p < 0 else origin[:, p] + rotation[:, p] @ offsets[s]
        columns = slice(tree.first[s], tree.first[s] + tree.count[s])
        positions[:, columns] = origin[:, s, None] + np.einsum("fij,mj->fmi", rotation[:, s], markers_local[columns])
    return positions, origin


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) → (..., 3, 3) with skew(v) @ x = v × x."""
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _normal_equations(tree: _Tree, params: tuple[np.ndarray, np.ndarray], rotation: np.ndarray,
                      weight: np.ndarray, residual: np.ndarray, shared: bool
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """Gauss-Newton's normal equations, weighted by ``weight`` (frames, markers): per frame, the block of its own
    parameters (the root's origin, then a small turn of each segment in world axes) U (frames, o, o) and its
    gradient g (frames, o); with ``shared``, the coupling C (frames, o, p) to the shape (the markers in their
    segments, then each segment's joint in its parent), the shape's block V (p, p) and its gradient (p,).

    A marker moves with its segment's turn and the turns of the segments above it, and with its own position and
    the joints on its chain: built segment by segment, each from the few blocks its markers touch."""
    markers_local, offsets = params
    frames, n, m = rotation.shape[0], tree.segments, tree.markers
    size_own, size_shape = 3 + 3 * n, 3 * m + 3 * n
    u = np.zeros((frames, size_own, size_own))
    g = np.zeros((frames, size_own))
    c = np.zeros((frames, size_own, size_shape)) if shared else None
    v = np.zeros((size_shape, size_shape)) if shared else None
    g_shape = np.zeros(size_shape) if shared else None
    for s in range(n):
        count = tree.count[s]
        if count == 0:
            continue
        first = tree.first[s]
        chain = tree.path[s]
        links = list(zip(chain[:-1], chain[1:], strict=True))
        # own blocks: the root's origin, then each chain segment's turn (the chain's arms are the joints' offsets
        # turned by the segment above, common to the segment's markers; the last is each marker's own arm)
        own = np.zeros((frames, count, 3, 3 * (len(chain) + 1)))
        own[:, :, :, :3] = np.eye(3)
        for j, (upper, lower) in enumerate(links):
            own[:, :, :, 3 + 3 * j:6 + 3 * j] = -_skew(rotation[:, upper] @ offsets[lower])[:, None]
        arms = np.einsum("fij,kj->fki", rotation[:, s], markers_local[first:first + count])
        own[:, :, :, -3:] = -_skew(arms)
        own_columns = np.concatenate([np.arange(3)] + [3 + 3 * x + np.arange(3) for x in chain])
        w = np.repeat(weight[:, first:first + count], 3, axis=1)[:, :, None]        # (frames, 3·count, 1)
        r = residual[:, first:first + count].reshape(frames, 3 * count, 1)
        flat_own = own.reshape(frames, 3 * count, -1)
        weighted_t = (flat_own * w).transpose(0, 2, 1)
        u[:, own_columns[:, None], own_columns[None, :]] += weighted_t @ flat_own
        g[:, own_columns] += (weighted_t @ r)[:, :, 0]
        if c is None or v is None or g_shape is None:
            continue
        # shape blocks: the joints on the chain (each turned by the segment above it), then each marker's own
        shape = np.zeros((frames, count, 3, 3 * (len(links) + count)))
        for j, (upper, _) in enumerate(links):
            shape[:, :, :, 3 * j:3 * j + 3] = rotation[:, upper, None]
        for k in range(count):
            shape[:, k, :, 3 * (len(links) + k):3 * (len(links) + k) + 3] = rotation[:, s]
        shape_columns = np.concatenate([3 * m + 3 * lower + np.arange(3) for _, lower in links] +
                                       [3 * (first + k) + np.arange(3) for k in range(count)]).astype(int)
        flat_shape = shape.reshape(frames, 3 * count, -1)
        c[:, own_columns[:, None], shape_columns[None, :]] += weighted_t @ flat_shape
        stacked = flat_shape.reshape(-1, flat_shape.shape[2])
        stacked_w = stacked * w.reshape(-1, 1)
        v[shape_columns[:, None], shape_columns[None, :]] += stacked_w.T @ stacked
        g_shape[shape_columns] += stacked_w.T @ r.reshape(-1)
    return u, g, c, v, g_shape


def _cost(residual: np.ndarray, seen: np.ndarray, redescending: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The robust cost of the marker distances per frame, and the weight of each marker (frames, markers):
    Huber's (convex: safe from a poor start), or with ``redescending`` Cauchy's, whose weight falls to nothing
    for a marker centimetres off (a fragment of another marker still pulls Huber's fit by its linear part)."""
    distance = np.where(seen, np.linalg.norm(np.nan_to_num(residual), axis=2), 0.0)
    if redescending:
        ratio = (distance / HUBER_MM) ** 2
        weight = np.where(seen, 1.0 / (1.0 + ratio), 0.0)
        rho = HUBER_MM ** 2 * np.log1p(ratio)
    else:
        weight = np.where(seen, np.minimum(1.0, HUBER_MM / np.maximum(distance, 1e-12)), 0.0)
        rho = np.where(distance <= HUBER_MM, distance ** 2, 2 * HUBER_MM * distance - HUBER_MM ** 2)
    return np.where(seen, rho, 0.0).sum(axis=1), weight


def _solve(tree: _Tree, observed: np.ndarray, seen: np.ndarray, params: tuple[np.ndarray, np.ndarray],
           rotation: np.ndarray, origin: np.ndarray, iterations: int, shared: bool, redescending: bool = False
           ) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray, int]:
    """Levenberg-Marquardt on the frames' poses and (with ``shared``) the shape, by iteratively reweighted
    least squares; the shared block is solved through its Schur complement."""
    n, m = tree.segments, tree.markers
    target = np.nan_to_num(observed)
    positions, _ = _forward(tree, params, rotation, origin)
    cost, weight = _cost(positions - target, seen, redescending)
    # One damping for the shared fit; without a shared shape the frames are independent problems, each with
    # its own damping, accepting its own steps.
    damping = np.full(len(target), 1e-3)
    done = 0
    while done < iterations:
        done += 1
        residual = np.where(seen[:, :, None], positions - target, 0.0)
        u, g, c, v, g_shape = _normal_equations(tree, params, rotation, weight, residual, shared)
        diag_u = np.einsum("fii->fi", u)
        u_damped = u + (damping[:, None] * diag_u + 1e-6)[:, :, None] * np.eye(u.shape[1])
        if c is not None and v is not None and g_shape is not None:
            v_damped = v + np.diag(damping[0] * np.diag(v) + 1e-6)
            solved = np.linalg.solve(u_damped, np.concatenate([c, g[:, :, None]], axis=2))
            u_inv_c, u_inv_g = solved[:, :, :-1], solved[:, :, -1]
            flat_c = c.reshape(-1, c.shape[2])
            schur = v_damped - flat_c.T @ u_inv_c.reshape(-1, c.shape[2])
            rhs = -g_shape + flat_c.T @ u_inv_g.reshape(-1)
            step_shape = np.linalg.lstsq(schur, rhs, rcond=None)[0]
            step_own = -u_inv_g - u_inv_c @ step_shape
            new_params = (params[0] + step_shape[:3 * m].reshape(m, 3), params[1] + step_shape[3 * m:].reshape(n, 3))
        else:
            step_own = -np.linalg.solve(u_damped, g[:, :, None])[:, :, 0]
            new_params = params
        new_origin = origin + step_own[:, :3]
        turn = Rotation.from_rotvec(step_own[:, 3:].reshape(-1, 3)).as_matrix().reshape(len(target), n, 3, 3)
        new_rotation = turn @ rotation
        new_positions, _ = _forward(tree, new_params, new_rotation, new_origin)
        new_cost, new_weight = _cost(new_positions - target, seen, redescending)
        if shared:
            better = np.full(len(target), new_cost.sum() < cost.sum())
        else:
            better = new_cost < cost
        gain = (cost[better].sum() - new_cost[better].sum()) / max(cost.sum(), 1e-12)
        if better.all():
            params = new_params
        origin[better], rotation[better], positions[better] = new_origin[better], new_rotation[better], \
            new_positions[better]
        cost[better], weight[better] = new_cost[better], new_weight[better]
        damping = np.where(better, np.maximum(damping * 0.3, 1e-7), damping * 10.0)
        if (better.any() and gain < TOLERANCE) or (damping > 1e6).all():
            break
    return params, rotation, origin, done
