"""The rigid transform between two cells from a person both saw: reference 5.4.1 without a calibration board.

Cell B's joints, interpolated to the times of cell A's frames (linearly, between B frames at most ``max_gap_s``
apart, both confidently seen), pair up with A's joints seen at those times. The transform taking B's frame to A's
(``p_A ≈ R p_B + t``) is then fitted robustly, because a depth sensor's "inferred" joints and its left/right
confusions are outliers, not noise:

1. RANSAC: rotations from many random triples of pairs at once (`mocap.horn.align` in one batch); the hypothesis
   with the most pairs within ``inlier_m`` wins;
2. IRLS: Kabsch refits with Cauchy weights on the residuals (scale from their median), from that consensus,
   times each joint's steadiness (`JOINT_WEIGHT`: a tracker's torso joints jitter least, its hands and feet most).
   Where the person walked over an area (a calibration walk: `mocap.markerless.simulate.scenarios.calibration_walk`
   describes the procedure), the rotation comes from how each joint *moved* (each joint's positions about its own
   mean), the shift from all of them: each cell's fit places a joint on this person with its own constant offset
   of a centimetre or two (and two trackers' joint definitions differ by as much), which, over a body 1.7 m tall,
   tilts a fit of where the joints sit relative to each other by a few tenths of a degree, and 0.5° is already
   3 cm at B's origin 3.5 m away. On the simulated Kinects (tuning seeds, 24 s per pair): 0.9 cm and 0.18° mean
   (max 1.7 cm, 0.3°), against 1.7 cm and 0.47° (max 4.2 cm) from the places; a straight walk past (5.4.4.2's
   half-second overlap) moves along a line only, so it gets the plain fit and 4-5 cm.

The result reports ``rms_m`` over the inliers (within ``inlier_m`` or 2.5 median residuals) and the rotation's
angle in degrees; `Extrinsics.to_json` is what ``python -m mocap.markerless align`` prints.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> rng = np.random.default_rng(0)
>>> times = np.arange(100) / 30
>>> walk_a = rng.normal(size=(100, 5, 3)) + np.linspace(0, 3, 100)[:, None, None] * [1, 0, 0]
>>> turn, shift = Rotation.from_euler("z", 20, degrees=True), np.array([1.0, -2.0, 0.1])
>>> walk_b = turn.inv().apply((walk_a - shift).reshape(-1, 3)).reshape(100, 5, 3)   # A's joints in B's frame
>>> walk_b[::7, 2] += 0.5                                                           # outliers
>>> fit = estimate_extrinsics(times, walk_a, np.ones((100, 5)), times, walk_b, np.ones((100, 5)))
>>> round(fit.angle_deg, 3), fit.translation_m.round(3).tolist(), fit.rms_m < 1e-9, fit.inliers < fit.pairs
(20.0, [1.0, -2.0, 0.1], True, True)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mocap.horn import align
from mocap.markerless.joints import INDEX, JOINTS

MIN_PAIRS = 3
# How steady a skeleton tracker's joints are (the inverse square of their typical jitter relative to the torso's:
# 5.3 and the Kinect literature: the torso steadiest, hands and feet the noisiest), for the canonical JOINTS.
_STEADY = {"pelvis": 1.0, "spine_mid": 1.0, "neck": 0.8, "head": 0.8, "nose": 0.6, "eye_l": 0.6, "eye_r": 0.6,
           "ear_l": 0.5, "ear_r": 0.5}
for _s in ("l", "r"):
    _STEADY.update({f"shoulder_{_s}": 0.6, f"elbow_{_s}": 0.4, f"wrist_{_s}": 0.25, f"hand_{_s}": 0.2,
                    f"hip_{_s}": 0.5, f"knee_{_s}": 0.3, f"ankle_{_s}": 0.15, f"heel_{_s}": 0.15, f"foot_{_s}": 0.12})
JOINT_WEIGHT = np.array([_STEADY[name] for name in JOINTS])


# The joints a standing foot puts at a fixed height above the floor (each its own height), and the upright's ends.
_FEET = tuple((INDEX[f"{name}_l"], INDEX[f"{name}_r"]) for name in ("ankle", "heel", "foot"))
_UPRIGHT = (INDEX["pelvis"], INDEX["neck"])
FLOOR_MIN_POINTS = 60            # stance-foot positions (two seconds of walking)
FLOOR_MIN_SPREAD_M = 0.25        # their standard deviation across the floor, both ways: a walk over an area


def floor_up(positions_m: ArrayLike, confidence: ArrayLike, min_confidence: float = 0.8) -> np.ndarray | None:
    """The floor's upward normal in a cell's own frame, from where a person walking put their feet; None when the
    recording does not tell (no feet, too few steps, or steps along a line only).

    Each frame's lower foot (ankle, heel and toe each on its own: they stand at different heights) is the standing
    one, at the same height above the floor at every step; a plane through those points over a walk covering an area
    is parallel to the floor. A sensor's error in where it puts a joint on *this* person (the fit's bias, constant
    in the sensor's frame) shifts the plane but does not tilt it, unlike the body's own upright, which such biases
    tilt by a degree or so (a depth sensor's SDK reports this plane as well: the Kinect v2's ``FloorClipPlane``)."""
    p = np.asarray(positions_m, dtype=float)
    c = np.nan_to_num(np.asarray(confidence, dtype=float))
    if p.ndim != 3 or p.shape[1] != len(JOINTS):
        return None
    good = (c >= min_confidence) & np.isfinite(p).all(axis=2)
    body = p[:, _UPRIGHT[1]] - p[:, _UPRIGHT[0]]
    upright = good[:, _UPRIGHT[0]] & good[:, _UPRIGHT[1]]
    if upright.sum() < 10:
        return None
    up = (body[upright] / np.linalg.norm(body[upright], axis=1, keepdims=True)).mean(axis=0)
    up /= np.linalg.norm(up)
    for _ in range(3):                                   # refine: the lower foot along the current normal
        groups = []
        for left, right in _FEET:
            both = good[:, left] & good[:, right]
            if both.sum() < 2:
                continue
            pl, pr = p[both, left], p[both, right]
            lower = np.where(((pl - pr) @ up < 0)[:, None], pl, pr)
            groups.append(lower - np.median(lower, axis=0))
        if not groups:
            return None
        points = np.vstack(groups)
        height = points @ up
        spread = np.median(np.abs(height - np.median(height)))
        keep = np.abs(height - np.median(height)) < 3.0 * max(1.4826 * spread, 0.005)   # a foot still in swing
        points = points[keep]
        if len(points) < FLOOR_MIN_POINTS:
            return None
        centred = points - points.mean(axis=0)
        _, sv, vt = np.linalg.svd(centred, full_matrices=False)
        if sv[1] / np.sqrt(len(points)) < FLOOR_MIN_SPREAD_M:
            return None
        normal = vt[2] if vt[2] @ up > 0 else -vt[2]
        up = normal / np.linalg.norm(normal)
    return np.asarray(up)


def _levelling(up: np.ndarray) -> np.ndarray:
    """The smallest rotation taking ``up`` onto +z."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    sin, cos = float(np.linalg.norm(axis)), float(up @ z)
    if sin < 1e-12:
        return np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / sin
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.asarray(np.eye(3) + sin * skew + (1 - cos) * skew @ skew)


class ExtrinsicsError(ValueError):
    """Not enough common data for a fit; the text says what to record instead."""


@dataclass
class Extrinsics:
    rotation: np.ndarray          # (3, 3): B's axes to A's
    translation_m: np.ndarray     # (3,)
    rms_m: float                  # over the inliers
    angle_deg: float              # of the rotation
    pairs: int                    # joint positions both saw at one time
    inliers: int
    levelled: bool = False        # both floors found: the tilt from them, only the turn about the vertical fitted

    def apply(self, points_b_m: ArrayLike) -> np.ndarray:
        """Points (..., 3) in B's frame -> A's frame."""
        return np.asarray(np.asarray(points_b_m, dtype=float) @ self.rotation.T + self.translation_m)

    def to_json(self) -> dict[str, Any]:
        return {"rotation": self.rotation.round(9).tolist(), "translation_m": self.translation_m.round(6).tolist(),
                "rms_m": round(self.rms_m, 6), "rms_mm": round(self.rms_m * 1000, 2),
                "angle_deg": round(self.angle_deg, 4), "pairs": self.pairs, "inliers": self.inliers,
                "levelled": self.levelled}


def paired_points(times_a: ArrayLike, positions_a: ArrayLike, confidence_a: ArrayLike,
                  times_b: ArrayLike, positions_b: ArrayLike, confidence_b: ArrayLike,
                  min_confidence: float = 0.8, max_gap_s: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points_b (N, 3), points_a (N, 3), joint (N,) index): every joint A saw confidently at one of its frame
    times, with B's position of that joint interpolated to that time. Frames (T, J, 3), confidences (T, J);
    times sorted."""
    ta, tb = np.asarray(times_a, dtype=float), np.asarray(times_b, dtype=float)
    pa, pb = np.asarray(positions_a, dtype=float), np.asarray(positions_b, dtype=float)
    ca, cb = np.nan_to_num(np.asarray(confidence_a, dtype=float)), np.nan_to_num(np.asarray(confidence_b, float))
    if len(ta) == 0 or len(tb) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int)
    i = np.clip(np.searchsorted(tb, ta, side="right") - 1, 0, len(tb) - 2)
    lo, hi = tb[i], tb[i + 1]
    inside = (ta >= tb[0]) & (ta <= tb[-1]) & (hi - lo <= max_gap_s + 1e-9) & (hi > lo)
    frac = np.where(inside, (ta - lo) / np.where(hi > lo, hi - lo, 1.0), 0.0)[:, None, None]
    b_at = pb[i] * (1 - frac) + pb[i + 1] * frac                          # (Ta, J, 3)
    good = (inside[:, None] & (ca >= min_confidence) & (cb[i] >= min_confidence) & (cb[i + 1] >= min_confidence)
            & np.isfinite(pa).all(axis=2) & np.isfinite(b_at).all(axis=2))
    return b_at[good], pa[good], np.nonzero(good)[1]


def estimate_extrinsics(times_a: ArrayLike, positions_a: ArrayLike, confidence_a: ArrayLike,
                        times_b: ArrayLike, positions_b: ArrayLike, confidence_b: ArrayLike,
                        min_confidence: float = 0.8, max_gap_s: float = 0.1, joint_weights: ArrayLike | None = None,
                        level: bool | None = False, distance_weight: bool = False, joint_offsets: bool = True,
                        **fit: Any) -> Extrinsics:
    """B's frame -> A's from the two cells' recordings of one person (see the module docstring);
    ``joint_weights`` (J,) replaces `JOINT_WEIGHT` (e.g. all ones for a source whose joints are equally good).
    ``level``: take each cell's tilt from the floor its recording shows (`floor_up`) and fit only the turn about
    the vertical and the shift; None: when both floors are found, False (default): never, True: or fail.
    ``distance_weight``: each pair counts by the inverse of its squared distances from the two sensors (a depth
    sensor's error grows with distance; the recordings must be in the cells' own frames, as calibration needs).
    ``joint_offsets`` (default): where the joints moved over an area (a calibration walk, `_moved_over_an_area`),
    the rotation comes from how each joint moved, not from where the joints sit relative to each other: each
    cell's fit places a joint on this person with its own constant offset (and two trackers' joint definitions
    differ by centimetres), which over a body 1.7 m tall tilts a fit of the joints' places by a degree or so."""
    points_b, points_a, joint = paired_points(times_a, positions_a, confidence_a, times_b, positions_b,
                                              confidence_b, min_confidence, max_gap_s)
    table = JOINT_WEIGHT if joint_weights is None else np.asarray(joint_weights, dtype=float)
    prior = table[joint] if np.asarray(positions_a).shape[1:2] == (len(table),) else None
    if distance_weight and len(joint):
        d2 = np.einsum("nk,nk->n", points_a, points_a) + np.einsum("nk,nk->n", points_b, points_b)
        far = d2 / np.median(d2)
        prior = (np.ones(len(joint)) if prior is None else prior) / np.maximum(far, 1e-6)
    if joint_offsets and len(joint) >= MIN_PAIRS and "groups" not in fit and _moved_over_an_area(points_b, joint):
        fit["groups"] = joint
    if level is False:
        return fit_rigid(points_b, points_a, prior_weights=prior, **fit)
    up_a = floor_up(positions_a, confidence_a, min_confidence)
    up_b = floor_up(positions_b, confidence_b, min_confidence)
    if up_a is None or up_b is None:
        if level:
            raise ExtrinsicsError(f"the floor could not be found in cell {'A' if up_a is None else 'B'}'s recording; "
                                  f"fix: record the person walking over an area (loops, figure-eights) with the "
                                  f"feet in view, or align with level=False")
        return fit_rigid(points_b, points_a, prior_weights=prior, **fit)
    # Both levelled: A's points and B's differ by a turn about the vertical and a shift (4 degrees of freedom).
    la, lb = _levelling(up_a), _levelling(up_b)
    inner = fit_rigid(points_b @ lb.T, points_a @ la.T, prior_weights=prior, yaw_only=True, **fit)
    rotation = la.T @ inner.rotation @ lb
    angle = float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))
    return Extrinsics(rotation, la.T @ inner.translation_m, inner.rms_m, angle, inner.pairs, inner.inliers, True)


AREA_SPREAD_M = 0.2          # joints moving this much (sd) both ways across their mean: the walk covered an area


def _moved_over_an_area(points: np.ndarray, joint: np.ndarray) -> bool:
    """Each joint's positions about its own mean spread over a plane (not along a line only): then the motion alone
    fixes the rotation."""
    count = int(joint.max()) + 1
    n = np.maximum(np.bincount(joint, minlength=count), 1)
    mean = np.stack([np.bincount(joint, points[:, k], count) for k in range(3)], axis=1) / n[:, None]
    spread = np.linalg.svd(points - mean[joint], compute_uv=False) / np.sqrt(len(points))
    return bool(spread[1] >= AREA_SPREAD_M)


def _grouped_align(b: np.ndarray, a: np.ndarray, weights: np.ndarray, groups: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted ``a ≈ R b + t + offset(group)``: the rotation from each group's (joint's) motion about its own
    mean, the shift from all pairs' mean difference."""
    count = int(groups.max()) + 1
    total = np.maximum(np.bincount(groups, weights, count), 1e-12)
    mean_b = np.stack([np.bincount(groups, weights * b[:, k], count) for k in range(3)], axis=1) / total[:, None]
    mean_a = np.stack([np.bincount(groups, weights * a[:, k], count) for k in range(3)], axis=1) / total[:, None]
    r = align((b - mean_b[groups])[None], (a - mean_a[groups])[None], weights[None])[0][0]
    w = weights / max(float(weights.sum()), 1e-12)
    return r, w @ a - r @ (w @ b)


def _yaw_align(b: np.ndarray, a: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted ``a ≈ Rz(θ) b + t`` (closed form: the turn about z that best matches the horizontal parts)."""
    w = weights / max(float(weights.sum()), 1e-12)
    cb, ca = w @ b, w @ a
    db, da = b - cb, a - ca
    theta = np.arctan2(w @ (db[:, 0] * da[:, 1] - db[:, 1] * da[:, 0]), w @ (db[:, 0] * da[:, 0] + db[:, 1] * da[:, 1]))
    cos, sin = float(np.cos(theta)), float(np.sin(theta))
    r = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    return r, ca - r @ cb


def fit_rigid(points_b: ArrayLike, points_a: ArrayLike, inlier_m: float = 0.1, hypotheses: int = 256,
              irls_steps: int = 10, seed: int = 0, prior_weights: ArrayLike | None = None,
              yaw_only: bool = False, groups: ArrayLike | None = None) -> Extrinsics:
    """Robust ``points_a ≈ R points_b + t`` (RANSAC over triples, then Cauchy-weighted IRLS Kabsch);
    ``prior_weights`` (N,): how much each pair counts before the residuals say anything (default all 1);
    ``yaw_only``: R turns about z only (both point sets levelled); ``groups`` (N,) int: the rotation from each
    group's motion about its own mean (each joint's constant offset between the two cells left out; the shift
    from the mean over all pairs)."""
    b, a = np.asarray(points_b, dtype=float), np.asarray(points_a, dtype=float)
    n = len(b)
    prior = np.ones(n) if prior_weights is None else np.asarray(prior_weights, dtype=float).reshape(n)
    if n < MIN_PAIRS:
        raise ExtrinsicsError(f"only {n} joint positions were seen confidently by both cells at the same time "
                              f"(need {MIN_PAIRS}); fix: record a person walking through the overlap of both views, "
                              f"facing each sensor in turn, for some seconds")
    spread = np.linalg.svd(b - b.mean(axis=0), compute_uv=False)
    if spread[1] < 1e-3 * max(spread[0], 1e-12):
        raise ExtrinsicsError("the common joint positions lie on a line: the rotation about it is unknown; fix: "
                              "record the whole body (head, shoulders, hips, feet), not one joint")
    rng = np.random.default_rng(seed)
    picks = np.stack([rng.choice(n, size=3, replace=False) for _ in range(hypotheses)]) if n > 3 \
        else np.arange(3)[None]
    rot, trans = align(b[picks], a[picks])                               # (H, 3, 3), (H, 3)
    residual = np.linalg.norm(np.einsum("hij,nj->hni", rot, b) + trans[:, None] - a[None], axis=2)   # (H, N)
    best = int((residual < inlier_m).sum(axis=1).argmax())
    weights = (residual[best] < inlier_m).astype(float)
    if weights.sum() < MIN_PAIRS:
        weights = np.ones(n)
    r, t = rot[best], trans[best]
    for _ in range(irls_steps):
        if yaw_only:
            r, t = _yaw_align(b, a, weights * prior)
        elif groups is not None:
            r, t = _grouped_align(b, a, weights * prior, np.asarray(groups, dtype=int).reshape(n))
        else:
            r, t = (m[0] for m in align(b[None], a[None], (weights * prior)[None]))
        res = np.linalg.norm(b @ r.T + t - a, axis=1)
        scale = max(float(np.median(res[weights > 0])) * 2.0, 1e-6)
        weights = np.where(res < 3 * max(inlier_m, scale), 1.0 / (1.0 + (res / scale) ** 2), 0.0)
        if weights.sum() <= 0:
            break
    res = np.linalg.norm(b @ r.T + t - a, axis=1)
    # inliers: within the fixed gate or 2.5 median residuals (two sensors' noise at 4 m exceeds 10 cm per joint)
    inliers = res < max(inlier_m, 2.5 * float(np.median(res)))
    rms = float(np.sqrt(np.mean(res[inliers] ** 2))) if inliers.any() else float(np.sqrt(np.mean(res ** 2)))
    angle = float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0))))
    return Extrinsics(r, t, rms, angle, n, int(inliers.sum()))
