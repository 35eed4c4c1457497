"""Joint centres (`joint_placement`): the centre of the joint between two segments, per frame.

* `joint_cost` is formula 3.4 (Kirk et al.): the mean variance of the distance from the joint to every marker of
  both segments, plus α times the mean distance so the joint cannot run off to infinity. Its gradient is exact, and
  it is minimised with nonlinear conjugate gradients (`scipy.optimize.minimize(method="CG")`), as in the thesis.
* `local_initialise` is formula 4.1: for every frame alone, the point whose distances to the markers best match
  the mean distances found while estimating the topology. 3 unknowns per frame, solved for all frames at once by
  damped Gauss-Newton (a per-frame scipy call would cost 1000 times more for the same answer).
* `closed_forms` are the rigid alternatives: SCoRE (Ehrig et al. 2006) when both segments have three points to
  give them a pose; a geometric sphere fit in the frame of whichever segment has a pose otherwise.

A track is the fragments one marker was seen in, linked across gaps, and a link can be wrong: two markers of a
segment hidden together may come back swapped. Given the fragments (`Pieces`), a closed form is fitted and costed
with a track whose pieces lie at another track's distance from it taken as those pieces (`split_disagreeing`).

`estimate_joint` computes both and reports both costs. It keeps the best closed form where one exists, because
with few markers formula 3.4's minimum drifts off the true centre (measured: 7-25 mm at 1 mm noise, against
1-3 mm for the closed form); elsewhere it minimises formula 3.4 from formula 4.1's start.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> rng = np.random.default_rng(0)
>>> turns = Rotation.from_rotvec(rng.normal(scale=0.6, size=(200, 3)))
>>> parent = np.tile([[0, 0, 100.0], [50, 0, 150], [0, 60, 120]], (200, 1, 1))
>>> child = np.stack([turns.apply(p) for p in [[0, 0, -120.0], [40, 0, -200], [0, -30, -160]]], axis=1)
>>> result = estimate_joint(parent, child)
>>> bool(np.nanmax(np.linalg.norm(result.centres_mm, axis=1)) < 1.0)
True
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares, minimize

from mocap.calibrate.rigid import poses, rigid_shape

ALPHA = 0.01               # weight of the mean-distance penalty of formula 3.4, in mm² per mm
MAX_REACH_MM = 400.0       # a joint is at most a long bone's length from the nearest marker of either segment
POOR_CLOSED_FORM_MM2 = 10.0  # a closed form costing more than this (and twice formula 4.1's start) fits no joint
MIN_MARKERS = 3            # a joint is placed in a frame only where both segments show this many markers together
PIECE_SPREAD_MM = 5.0      # a piece this far off its track's distance from a joint, this near another's, is that
PIECE_GAIN = 0.5           # other marker, when taking the track as pieces lowers the joint's cost below this part


@dataclass
class JointEstimate:
    """Joint centres per frame (NaN where not estimable) with the cost of formula 3.4 and how they were found."""
    centres_mm: np.ndarray
    cost: float
    initialiser: str
    local_cost: float
    closed_form_cost: float
    closed_form: str
    mean_distance_mm: np.ndarray     # formula 3.2 for every marker of both segments


class Pieces(NamedTuple):
    """The stretches one side's tracks were linked from across gaps: their points (frames, pieces, 3) and, for
    each piece, the column of the track it belongs to. A link across a gap can be wrong (two markers of a segment
    hidden together and swapped); a joint placed as if it were right is pulled off by centimetres."""
    mm: np.ndarray
    owner: np.ndarray


def split_disagreeing(centres: np.ndarray, tracks: np.ndarray, pieces: np.ndarray, owner: np.ndarray,
                      spread_mm: float = PIECE_SPREAD_MM) -> np.ndarray:
    """The tracks (frames, n, 3), with every one holding a piece of another marker replaced by its pieces
    (frames, P, 3; ``owner``: each piece's track). One marker keeps one distance from a joint: a piece whose mean
    distance from ``centres`` (frames, 3) is ``spread_mm`` off its track's and within ``spread_mm`` of a piece of
    another track is that other marker, linked to the wrong track across a gap. (Pieces off their track and near no
    other are more likely a poor pose over their stretch, which pieces would hide rather than mend.)

    >>> centres = np.zeros((6, 3))
    >>> pieces = np.full((6, 3, 3), np.nan)
    >>> pieces[:4, 0] = [100.0, 0, 0]
    >>> pieces[4:, 1] = [0, 130.0, 0]          # the track's second piece is 30 mm farther out ...
    >>> pieces[:, 2] = [0, 0, 130.0]           # ... where the other track's marker is
    >>> tracks = np.stack([np.nanmax(pieces[:, :2], axis=1), pieces[:, 2]], axis=1)
    >>> split_disagreeing(centres, tracks, pieces, np.array([0, 0, 1])).shape
    (6, 3, 3)
    >>> split_disagreeing(centres, tracks, pieces, np.array([0, 0, 0])).shape   # near no other track
    (6, 2, 3)
    """
    if len(owner) == tracks.shape[1]:
        return tracks                   # every track is one piece: no link to doubt
    distance = np.linalg.norm(pieces - centres[:, None], axis=2)
    seen = np.isfinite(distance)
    frames = seen.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(seen, distance, 0.0).sum(axis=0) / frames
    typical = np.full(tracks.shape[1], np.nan)      # each track's distance, as most of its frames keep it
    for c in range(tracks.shape[1]):
        mine = np.flatnonzero((owner == c) & (frames > 0))
        if len(mine):
            order = mine[np.argsort(mean[mine])]
            typical[c] = mean[order[np.searchsorted(np.cumsum(frames[order]), frames[order].sum() / 2)]]
    columns: list[np.ndarray] = []
    for c in range(tracks.shape[1]):
        mine = np.flatnonzero(owner == c)
        others = mean[(owner != c) & (frames > 0)]
        foreign = [k for k in mine if frames[k] and abs(mean[k] - typical[c]) > spread_mm
                   and np.min(np.abs(others - mean[k]), initial=np.inf) <= spread_mm]
        if foreign:
            columns.extend(pieces[:, k] for k in mine)
        else:
            columns.append(tracks[:, c])
    return np.stack(columns, axis=1)


def usable_frames(a_mm: np.ndarray, b_mm: np.ndarray) -> np.ndarray:
    """Frames with at least one marker on each side and three in all."""
    na = np.isfinite(a_mm[:, :, 0]).sum(axis=1)
    nb = np.isfinite(b_mm[:, :, 0]).sum(axis=1)
    return np.flatnonzero((na >= 1) & (nb >= 1) & (na + nb >= MIN_MARKERS))


def joint_cost(centres: np.ndarray, markers: np.ndarray, mask: np.ndarray,
               alpha: float = ALPHA) -> tuple[float, np.ndarray, np.ndarray]:
    """Formula 3.4 and its gradient: centres (S, 3), markers (S, n, 3), mask (S, n) → (cost, gradient, d̄)."""
    diff = centres[:, None, :] - markers
    d = np.sqrt((np.where(mask[:, :, None], diff, 0.0) ** 2).sum(axis=2)) + 1e-9
    count = mask.sum(axis=0)
    seen = count > 0
    n = max(1, int(seen.sum()))
    safe = np.maximum(count, 1)
    mean = np.where(mask, d, 0.0).sum(axis=0) / safe
    dev = np.where(mask, d - mean, 0.0)
    variance = (dev ** 2).sum(axis=0) / safe
    cost = float((variance[seen] + alpha * mean[seen]).sum() / n)
    coefficient = np.where(mask, (2.0 * dev + alpha) / safe / d, 0.0) / n
    gradient = (coefficient[:, :, None] * np.where(mask[:, :, None], diff, 0.0)).sum(axis=1)
    return cost, gradient, mean


def optimise(markers: np.ndarray, mask: np.ndarray, start: np.ndarray, max_iterations: int = 60,
             alpha: float = ALPHA, sweeps: int = 40) -> tuple[np.ndarray, float]:
    """Minimise formula 3.4 over every frame's joint position.

    The variance of formula 3.3 is the least mean squared deviation from *some* constant distance, so the cost is
    minimised jointly over the per-frame joints and one distance per marker. Alternating the two (the distances in
    closed form, the joints by formula 4.1's per-frame Gauss-Newton, all frames at once) takes the cost most of the
    way in a few milliseconds; nonlinear conjugate gradients on the exact cost, as the thesis used, then finish.
    """
    shape = start.shape
    centres = start.copy()
    for _ in range(sweeps):
        _, _, mean = joint_cost(centres, markers, mask, alpha)
        centres = local_initialise(markers, mask, mean, centres, iterations=2)

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        cost, gradient, _ = joint_cost(x.reshape(shape), markers, mask, alpha)
        return cost, gradient.ravel()
    result = minimize(fun, centres.ravel(), jac=True, method="CG",
                      options={"maxiter": max_iterations, "gtol": 1e-6})
    return result.x.reshape(shape), float(result.fun)


def local_initialise(markers: np.ndarray, mask: np.ndarray, mean_distance: np.ndarray,
                     start: np.ndarray, iterations: int = 15) -> np.ndarray:
    """Formula 4.1 for every frame: distances to the markers as close as possible to ``mean_distance``."""
    c = start.copy()
    damping = np.full(len(c), 1e-3)
    w = mask.astype(float)

    def residuals(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        diff = points[:, None, :] - np.nan_to_num(markers)
        d = np.linalg.norm(diff, axis=2) + 1e-9
        return (d - mean_distance) * w, diff / d[:, :, None] * w[:, :, None]

    r, jac = residuals(c)
    error = (r ** 2).sum(axis=1)
    for _ in range(iterations):
        jtj = np.einsum("sni,snj->sij", jac, jac) + damping[:, None, None] * np.eye(3)
        jtr = np.einsum("sni,sn->si", jac, r)
        step = -np.linalg.solve(jtj, jtr[:, :, None])[:, :, 0]
        trial = c + step
        r_new, jac_new = residuals(trial)
        new_error = (r_new ** 2).sum(axis=1)
        better = new_error < error
        c[better], r[better], jac[better], error[better] = trial[better], r_new[better], jac_new[better], \
            new_error[better]
        damping = np.where(better, damping * 0.3, damping * 10.0)
    return c


def closed_forms(a_mm: np.ndarray, b_mm: np.ndarray, frames: np.ndarray,
                 pieces: tuple[Pieces, Pieces] | None = None) -> list[tuple[np.ndarray, str]]:
    """Every closed-form estimate of the joint for ``frames`` the markers allow: SCoRE when both segments have a
    pose (three points), a sphere fit in the frame of each segment that has one. NaN where a pose is missing.
    With the ``pieces`` the tracks were linked from, a moving track holding a piece at another track's distance
    from the sphere's centre is fitted again as its pieces, as a second candidate (`split_disagreeing`)."""
    pose: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = []
    for points in (a_mm, b_mm):
        if points.shape[1] >= 3:
            pose.append(segment_poses(points))
        else:
            pose.append(None)
    out = []
    pose_a, pose_b = pose
    if pose_a is not None and pose_b is not None:
        (ra, ta, va), (rb, tb, vb) = pose_a, pose_b
        both = frames[va[frames] & vb[frames]]
        if len(both) >= 10:
            # R_a c_a + t_a = R_b c_b + t_b for every frame: one linear least-squares problem in (c_a, c_b).
            lhs = np.concatenate([ra[both], -rb[both]], axis=2).reshape(-1, 6)
            rhs = (tb[both] - ta[both]).reshape(-1)
            solution = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
            from_a = np.einsum("fij,j->fi", ra[frames], solution[:3]) + ta[frames]
            from_b = np.einsum("fij,j->fi", rb[frames], solution[3:]) + tb[frames]
            centres = np.where(va[frames, None] & vb[frames, None], 0.5 * (from_a + from_b),
                               np.where(va[frames, None], from_a, np.where(vb[frames, None], from_b, np.nan)))
            out.append((centres, "SCoRE"))
    for own, other in ((0, 1), (1, 0)):
        own_pose = pose[own]
        if own_pose is None:
            continue
        rotation, translation, valid = own_pose
        moving = (a_mm, b_mm)[other]
        good = frames[valid[frames]]
        if len(good) < 10:
            continue
        local = _to_local(rotation, translation, good, moving)
        centre = _sphere_centre(local)
        if centre is None:
            continue
        fits: list[tuple[np.ndarray | None, str]] = [(centre, "sphere fit")]
        if pieces is not None:
            split = split_disagreeing(np.broadcast_to(centre, (len(good), 3)), local,
                                      _to_local(rotation, translation, good, pieces[other].mm), pieces[other].owner)
            if split.shape[1] > local.shape[1]:
                fits.append((_sphere_centre(split), "sphere fit on pieces"))
        for centre, name in fits:
            if centre is None:
                continue
            centres = np.einsum("fij,j->fi", rotation[frames], centre) + translation[frames]
            centres[~valid[frames]] = np.nan          # no pose in that frame: no joint rather than a guess
            out.append((centres, name))
    return out


_POSES: OrderedDict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()
POSE_CACHE = 64            # segments' poses kept: the topology search asks for each segment's with every neighbour


def segment_poses(points_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`rigid.poses` of a segment's points (frames, points, 3) in its own average shape. The topology search and
    the joint placement fit the same segment against each of its neighbours, so the answer is kept by the points'
    contents (a digest: the same points give the same poses, whoever asks)."""
    key = hashlib.blake2b(np.ascontiguousarray(points_mm).tobytes(), digest_size=16).digest() + \
        bytes(str(points_mm.shape), "ascii")
    if key in _POSES:
        _POSES.move_to_end(key)
        return _POSES[key]
    found = poses(points_mm, rigid_shape(points_mm))
    for array in found:
        array.setflags(write=False)         # shared between callers: none may change it
    _POSES[key] = found
    if len(_POSES) > POSE_CACHE:
        _POSES.popitem(last=False)
    return found


def within_reach(mean_distance_mm: np.ndarray, own_markers: int, reach_mm: float = MAX_REACH_MM) -> bool:
    """Does a joint lie within a bone's reach of both segments? ``mean_distance_mm`` holds each marker's mean
    distance from it, the first segment's ``own_markers`` first; the nearest marker of each must be this near."""
    first, second = mean_distance_mm[:own_markers], mean_distance_mm[own_markers:]
    first, second = first[first > 0], second[second > 0]      # 0: a marker never seen with the other segment
    return bool(len(first) and len(second) and first.min() <= reach_mm and second.min() <= reach_mm)


def _to_local(rotation: np.ndarray, translation: np.ndarray, good: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` (frames, points, 3) in the frame of a segment whose pose is (``rotation``, ``translation``),
    for the ``good`` frames only."""
    return np.einsum("fji,fpj->fpi", rotation[good], points[good] - translation[good][:, None])


def _sphere_centre(local: np.ndarray) -> np.ndarray | None:
    """Common centre of the spheres the markers (frames, markers, 3) trace: |p|² = 2 p·c + k_m, linear in c, k."""
    rows, rhs = [], []
    markers = local.shape[1]
    for m in range(markers):
        p = local[:, m]
        ok = np.isfinite(p[:, 0])
        if ok.sum() < 10:
            continue
        one_hot = np.zeros((ok.sum(), markers))
        one_hot[:, m] = 1.0
        rows.append(np.hstack([2 * p[ok], one_hot]))
        rhs.append((p[ok] ** 2).sum(axis=1))
    if not rows:
        return None
    solution, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    centre = solution[:3]
    # The algebraic fit above weighs far points more and is biased when the markers sweep a small cap of their
    # sphere (an ankle); a geometric fit of the distances, started from it, is not.
    seen = [local[np.isfinite(local[:, m, 0]), m] for m in range(markers)]
    seen = [p for p in seen if len(p) >= 10]

    def residuals(c: np.ndarray) -> np.ndarray:
        out = []
        for p in seen:
            d = np.linalg.norm(p - c, axis=1)
            out.append(d - d.mean())
        return np.concatenate(out)
    return least_squares(residuals, centre, method="lm").x


def topology_cost(a_mm: np.ndarray, b_mm: np.ndarray, sample: int = 100,
                  min_frames: int = 10) -> tuple[float, np.ndarray]:
    """Joint cost for the topology search (reference 4.2.3), on ~100 frames spread over the trial.

    Where a segment has three markers, the joint is placed by the rigid closed forms and formula 3.4 is evaluated
    there (the cheapest of them): a joint that is not there cannot be rigid in that segment's frame, and its cost
    explodes (hundreds of mm² against a few). Otherwise formula 3.4 is minimised from the centroids as the thesis
    does; with two markers a side that is all there is. Returns (cost, mean marker distances), or (inf, empty)
    when the segments are seldom seen together.
    """
    frames = usable_frames(a_mm, b_mm)
    if len(frames) < min_frames:
        return np.inf, np.zeros(0)
    frames = frames[np.linspace(0, len(frames) - 1, min(sample, len(frames))).astype(int)]
    markers = np.concatenate([a_mm[frames], b_mm[frames]], axis=1)
    mask = np.isfinite(markers[:, :, 0])
    markers = np.nan_to_num(markers)
    if max(a_mm.shape[1], b_mm.shape[1]) >= 3:
        # Every closed form, the cheapest kept: SCoRE alone goes astray where one pose is poorly fixed.
        best = None
        for closed, _ in closed_forms(a_mm, b_mm, frames):
            placed = np.isfinite(closed[:, 0])
            if placed.sum() >= min_frames:
                cost, _, mean = joint_cost(closed[placed], markers[placed], mask[placed])
                if best is None or cost < best[0]:
                    best = (cost, mean)
        if best is not None:
            return best
    start = (markers * mask[:, :, None]).sum(axis=1) / mask.sum(axis=1)[:, None]
    centres, cost = optimise(markers, mask, start, max_iterations=50, sweeps=100)
    _, _, mean = joint_cost(centres, markers, mask)
    return cost, mean


def estimate_joint(a_mm: np.ndarray, b_mm: np.ndarray, max_frames: int = 1200,
                   pieces: tuple[Pieces, Pieces] | None = None,
                   topology: tuple[float, np.ndarray] | None = None) -> JointEstimate:
    """The joint between two segments in every frame where it is estimable (NaN elsewhere).

    ``pieces`` are what each side's tracks were linked from (`Pieces`): with them, a closed form is fitted and
    costed as if a track whose pieces disagree about it were those pieces, so one wrong link cannot pull it off.
    ``topology`` is ``topology_cost(a_mm, b_mm)`` where the caller has it already (formula 4.1 starts from its
    distances): the same inputs give the same answer, so it is not computed again."""
    frames_all = a_mm.shape[0]
    frames = usable_frames(a_mm, b_mm)
    centres = np.full((frames_all, 3), np.nan)
    if len(frames) < 10:
        return JointEstimate(centres, np.inf, "none", np.inf, np.inf, "none", np.zeros(0))
    if len(frames) > max_frames:
        frames = frames[np.linspace(0, len(frames) - 1, max_frames).astype(int)]
    markers = np.concatenate([a_mm[frames], b_mm[frames]], axis=1)
    mask = np.isfinite(markers[:, :, 0])
    markers = np.nan_to_num(markers)
    _, mean_old = topology if topology is not None else topology_cost(a_mm, b_mm)
    centroid = (markers * mask[:, :, None]).sum(axis=1) / mask.sum(axis=1)[:, None]
    local = local_initialise(markers, mask, mean_old, centroid)
    local_cost = joint_cost(local, markers, mask)[0]
    closed, closed_name, closed_cost = None, "none (no segment has three markers)", np.inf
    own_markers = a_mm.shape[1]
    for candidate, candidate_name in closed_forms(a_mm, b_mm, frames, pieces):
        placed = np.isfinite(candidate[:, 0])
        if placed.sum() < 10:
            continue
        cost, _, mean = joint_cost(candidate[placed], markers[placed], mask[placed])
        if pieces is not None:
            at = frames[placed]
            split = np.concatenate([split_disagreeing(candidate[placed], side[at], own.mm[at], own.owner)
                                    for side, own in zip((a_mm, b_mm), pieces, strict=True)], axis=1)
            if split.shape[1] > markers.shape[1]:
                # Pieces are freer than tracks, so they lower any cost a little; a wrong link's, by far.
                split_cost = joint_cost(candidate[placed], np.nan_to_num(split), np.isfinite(split[:, :, 0]))[0]
                if split_cost < PIECE_GAIN * cost:
                    cost = split_cost
        if not within_reach(mean, own_markers):
            continue        # a sphere fitted to a small arc can put its centre a metre away: no joint is there
        if cost < closed_cost:
            closed, closed_name, closed_cost = candidate, candidate_name, cost
    # Formula 3.4 lets every frame's joint absorb noise, so with few markers its minimum lies off the true centre
    # (below the cost at the truth), or on its mirror image; a rigid closed form does not drift. So a closed form,
    # where the markers allow one, is the answer; formula 3.4 (from formula 4.1's start) is for the other joints.
    # But a closed form is only as good as the pose it is taken in: a segment whose points lie nearly in line
    # (two markers along a forearm, and the elbow) leaves its roll to noise, and the sphere it fits is no sphere.
    # Its cost then shows it, and formula 3.4, which needs no pose, does better.
    if closed is not None and closed_cost > POOR_CLOSED_FORM_MM2 and closed_cost > 2 * local_cost:
        closed = None
    if closed is not None:
        centres[frames] = closed
        mean = joint_cost(np.nan_to_num(closed), markers, mask & np.isfinite(closed[:, :1]))[2]
        return JointEstimate(centres, closed_cost, closed_name, local_cost, closed_cost, closed_name, mean)
    solution, cost = optimise(markers, mask, local)
    name = "local (formula 4.1) + conjugate gradients (3.4)"
    _, _, mean = joint_cost(solution, markers, mask)
    if not within_reach(mean, own_markers):
        # Little relative motion makes formula 3.4 nearly flat out to a far centre. Start again from the markers'
        # centroid with a pull towards the markers a hundred times formula 3.4's, which a real joint survives.
        held, _ = optimise(markers, mask, centroid, alpha=100 * ALPHA)
        held_cost, _, held_mean = joint_cost(held, markers, mask)
        if within_reach(held_mean, own_markers):
            solution, cost, mean = held, held_cost, held_mean
            name = "conjugate gradients (3.4) held near the markers"
    centres[frames] = solution
    return JointEstimate(centres, cost, name, local_cost, closed_cost, closed_name, mean)
