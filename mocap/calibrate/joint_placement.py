"""Stage 7 of calibration: the joints placed (reference 3.2.1.3), and the tree checked again by them.

    placed, info = place_joints(trial, body, options)
    placed.estimates[(a, b)].centres_mm      # the joint between segments a and b, per frame

Every joint is estimated best-supported first, and a joint found becomes a virtual marker of both its segments
(`estimate_all_joints`). Two-marker segments make formula 3.4 too free to rank joints: once the first joints are
known they are points of their segments too, the costs between segments near each other in the tree are measured
again, and a tree they rank differently replaces the first one where they prefer it by more than the first costs
did (`evidence_against`): the topology may have kept a dearer tree for a reason (a shoulder girdle set aside).
"""
from __future__ import annotations

import warnings
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse.csgraph import shortest_path

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.bone_naming import name_tree
from mocap.calibrate.joint_tree import Edge, Estimates, Segment, estimate_of
from mocap.calibrate.joints import JointEstimate, Pieces, estimate_joint, joint_cost, topology_cost
from mocap.calibrate.noise import Trial
from mocap.calibrate.outcome import CalibrationOptions
from mocap.calibrate.skeleton_fit import fit_skeleton
from mocap.calibrate.template_tree import canonical, cheapest_tree_shaped_like
from mocap.calibrate.topology import BODY_SHAPES, Topology, spanning_tree

TRUSTED_JOINT_MM2 = 15.0     # a joint fitted this well (formula 3.4 cost) may serve as a virtual marker
DOUBTFUL_JOINT_MM2 = 6.0     # a trusted joint fitted worse than this is estimated again once its neighbours are known


@dataclass
class Placed:
    edges: list[Edge]
    estimates: Estimates


@dataclass
class JointPlacementInfo:
    joints: int
    trusted: int               # joints fitted well enough to serve as points of their segments
    rebuilt: bool              # the tree was rebuilt by the costs measured with the first joints
    warnings: list[str] = field(default_factory=list)


def place_joints(trial: Trial, body: Topology, options: CalibrationOptions) -> tuple[Placed, JointPlacementInfo]:
    """Every joint of ``body``'s tree placed, and the tree rebuilt where the joints found first rank the segments'
    neighbours differently (``options``: the up and facing hints, to read either tree as a body)."""
    frag, segments, costs, edges = trial.frag_mm, body.segments, body.costs, body.edges
    reference = trial.reference_frame
    estimates = joints_of_tree(frag, segments, edges, reference)
    # Two-marker segments make formula 3.4 too free to rank joints: once the first joints are known they are
    # points of their segments too, and the costs between segments near each other in the tree are measured again.
    costs = costs_with_joints(frag, segments, edges, estimates, costs)
    cheapest = spanning_tree(costs)
    again = cheapest_tree_shaped_like(costs, cheapest, BODY_SHAPES)
    found: list[str] = []
    if again is None and canonical(edges, len(segments)) not in BODY_SHAPES and \
            set(map(frozenset, cheapest)) != set(map(frozenset, edges)):
        # Neither tree has a body's shape (a joint that never moved): the one read nearer a body is kept, for
        # the costs measured again can hang a limb on the wrong neighbour as easily as mend one.
        rebuilt = joints_of_tree(frag, segments, cheapest, reference, estimates)
        if name_tree(frag, segments, cheapest, rebuilt, reference, options).cost < \
                name_tree(frag, segments, edges, estimates, reference, options).cost:
            found.append("the joints found first ranked the segments' neighbours differently; the tree was "
                         "rebuilt with them")
            edges, estimates = cheapest, rebuilt
    elif again is not None and set(map(frozenset, again)) != set(map(frozenset, edges)) and \
            evidence_against(body.costs, costs, edges, again) > 0:
        found.append("the joints found first ranked the segments' neighbours differently; the tree was rebuilt "
                     "with them")
        edges = again
        estimates = joints_of_tree(frag, segments, edges, reference, estimates)
    info = JointPlacementInfo(len(estimates), sum(trusted(e) for e in estimates.values()), bool(found), found)
    return Placed(edges, estimates), info


def evidence_against(first: np.ndarray, again: np.ndarray, tree: list[Edge], other: list[Edge]) -> float:
    """What the costs measured again with the first joints say against ``tree`` (the topology's) and for
    ``other``, beyond what the first costs said: how much more the second costs prefer ``other`` than the first
    did (mm², summed over the joints where the trees differ), and nothing unless they prefer it at all.

    The topology chose its tree knowing the first costs, for a reason they cannot give (a body's shape, a shoulder
    girdle set aside). Measuring again adds the joints found as points of their segments, so a joint the tree
    wrongly holds (an arm hung on the lower torso, a head hub between two-marker segments) costs hundreds of mm²
    more; where the costs barely move the new measurement says nothing new, and the difference the topology
    overruled is no reason to undo it.

    >>> first = np.array([[np.inf, 1.0, 5.0], [1.0, np.inf, 2.0], [5.0, 2.0, np.inf]])
    >>> tree, other = [(0, 2), (1, 2)], [(0, 1), (1, 2)]         # the topology kept the dearer joint 0-2 ...
    >>> evidence_against(first, first, tree, other)               # ... and nothing measured since says otherwise
    0.0
    >>> again = first.copy(); again[0, 2] = again[2, 0] = 40.0    # 0-2 measured again with a third point: no joint
    >>> evidence_against(first, again, tree, other)
    35.0
    """
    def total(costs: np.ndarray, edges: list[Edge]) -> float:
        return float(sum(costs[a, b] for a, b in edges))
    preferred_now = total(again, tree) - total(again, other)
    preferred_before = total(first, tree) - total(first, other)
    return max(0.0, preferred_now - max(0.0, preferred_before))


def joints_of_tree(frag: np.ndarray, segments: list[Segment], edges: list[Edge], reference: int,
                   start: Estimates | None = None) -> Estimates:
    """Every joint of the tree: pair by pair (`estimate_all_joints`) where some segment has three markers, else
    by one rigid skeleton fitted to every frame (`skeleton_fit`).

    A joint is a point of both its segments, so two markers and the joint fix a segment; but pair by pair, between
    two segments of two markers each, nothing holds the joint except four distances, and formula 3.4's minimum
    wanders along their valleys (measured on `sparse_120hz` tuning seed 3101 with its true tree: joints 52 mm off
    the truth at the median, 255 mm at p95; after the skeleton fit 3.1 and 7.8 mm). Where some segment has three
    markers the pair-by-pair joints stay: placing their untrusted joints by the fit too lowered Plug-in Gait's
    errors (296-597 mm² to 63-302 on `plugin_gait_120hz`) but let a skeleton whose clusters were impure pass the
    scoring (`plugin_gait_100hz_steps`, a report seed): the poor joint was all that refused it. ``reference``: the
    T-pose frame, the shape's pose. ``start``: fitted joints of a tree fitted before (another tree, or these
    segments before some fragments moved): the joints the trees share start the fit from them."""
    if all(len(seg) < 3 for seg in segments):
        # No pose to place any joint in pair by pair, and formula 3.4's minimum is no better a start for the fit
        # than the point between the two segments' markers (measured on `sparse_120hz` 3101: joints 3.0 / 10.2 mm
        # median / p95 after the fit from formula 3.4, 3.3 / 12.5 from the midpoints, at a fifth of the time).
        first = {e: estimate_of(start, *e) if start is not None and (e in start or e[::-1] in start)
                 and estimate_of(start, *e).initialiser == SKELETON_FIT else between(frag, segments, *e)
                 for e in edges}
        return fitted_joints(frag, segments, edges, first, reference)
    return estimate_all_joints(frag, segments, edges)


def between(frag: np.ndarray, segments: list[Segment], a: int, b: int) -> JointEstimate:
    """The fit's first guess at a joint of two segments with no pose: midway between their markers' centres."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # frames where a segment is unseen: NaN, as meant
        centre_a = np.nanmean(ms.combine(frag, segments[a]), axis=1)
        centre_b = np.nanmean(ms.combine(frag, segments[b]), axis=1)
    centres = 0.5 * (centre_a + centre_b)
    return JointEstimate(centres, np.inf, "midway between the segments", np.inf, np.inf,
                         "none (no segment has three markers)", np.zeros(0))


def fitted_joints(frag: np.ndarray, segments: list[Segment], edges: list[Edge], estimates: Estimates,
                  reference: int) -> Estimates:
    """The joints of the tree placed by the rigid skeleton fitted to every frame, started from ``estimates``;
    each keeps its first estimate's costs beside formula 3.4's cost at the fitted centres."""
    tracks = [ms.combine(frag, seg) for seg in segments]
    degree = Counter(u for e in edges for u in e)
    root = max(range(len(segments)), key=lambda u: (degree[u], tracks[u].shape[1]))
    fitted = fit_skeleton(tracks, edges, {e: estimate_of(estimates, *e).centres_mm for e in edges}, root,
                          reference)
    out: Estimates = {}
    for (a, b), first in ((e, estimate_of(estimates, *e)) for e in edges):
        centres = fitted.centres_mm[(a, b)]
        markers = np.concatenate([tracks[a], tracks[b]], axis=1)
        placed = np.isfinite(centres[:, 0])
        mask = np.isfinite(markers[placed][:, :, 0])
        cost, _, mean = joint_cost(centres[placed], np.nan_to_num(markers[placed]), mask)
        out[(a, b)] = JointEstimate(centres, cost, SKELETON_FIT, first.local_cost, first.closed_form_cost,
                                    first.closed_form, mean)
    return out


SKELETON_FIT = "rigid skeleton fit (every joint a point of both segments)"


def estimate_all_joints(frag: np.ndarray, segments: list[Segment], edges: list[Edge]) -> Estimates:
    """Every joint of the tree, best-supported first; a joint found becomes a virtual marker of both its segments.

    A segment with two markers gives formula 3.4 too little to hold on to (the joint can slide along a flat
    valley of the cost, or flip to its mirror image); once a neighbouring joint is known, it is a third point
    rigid with the segment, so the next joint gets a closed form (sphere fit or SCoRE). A joint whose fit is poor
    (`TRUSTED_JOINT_MM2`) is not passed on, and is estimated again once its neighbours are known; so is one that
    is passed on but fits worse than `DOUBTFUL_JOINT_MM2` (a knee placed off along its axis from a two-marker
    shank, before the hip was known, misplaces the hip through the thigh in turn). Each closed form also sees the
    fragments every track was linked from (`joints.Pieces`), so that two markers swapped across a gap do not pull
    a joint off.
    """
    real = [ms.combine(frag, seg) for seg in segments]
    virtual: dict[int, dict[tuple[int, int], np.ndarray]] = {u: {} for u in range(len(segments))}

    def points(u: int, skip: tuple[int, int]) -> np.ndarray:
        extra = [c[:, None] for e, c in virtual[u].items() if e != skip]
        return np.concatenate([real[u]] + extra, axis=1) if extra else real[u]

    def pieces(u: int, skip: tuple[int, int]) -> Pieces:
        """The fragments each track of ``u`` was linked from, then the joints found (one piece each)."""
        owner = [k for k, members in enumerate(segments[u]) for _ in members]
        extra = [c[:, None] for e, c in virtual[u].items() if e != skip]
        owner += list(range(len(segments[u]), len(segments[u]) + len(extra)))
        mm = frag[:, [f for members in segments[u] for f in members]]
        return Pieces(np.concatenate([mm] + extra, axis=1) if extra else mm, np.array(owner))
    estimates: Estimates = {}
    version: Counter[Edge] = Counter()        # how often each joint's estimate was replaced
    estimated_with: dict[Edge, tuple[Any, ...]] = {}

    def inputs(e: Edge) -> tuple[Any, ...]:
        """The virtual markers an estimate of ``e`` would see: the same ones give the same estimate."""
        return tuple(sorted((k, version[k]) for u in e for k in virtual[u] if k != e))

    for _ in range(3):
        remaining = [e for e in edges if e not in estimates or not trusted(estimates[e])
                     or estimates[e].cost > DOUBTFUL_JOINT_MM2]
        while remaining:
            a, b = max(remaining, key=lambda e: (min(points(e[0], e).shape[1], points(e[1], e).shape[1]),
                                                  points(e[0], e).shape[1] + points(e[1], e).shape[1]))
            remaining.remove((a, b))
            if estimated_with.get((a, b)) == inputs((a, b)):
                continue            # nothing new to place it by since the last pass
            estimated_with[(a, b)] = inputs((a, b))
            estimate = estimate_joint(points(a, (a, b)), points(b, (a, b)),
                                      pieces=(pieces(a, (a, b)), pieces(b, (a, b))))
            old = estimates.get((a, b))
            if old is None or (trusted(estimate), -estimate.cost) > (trusted(old), -old.cost):
                estimates[(a, b)] = estimate
                version[(a, b)] += 1
            if trusted(estimates[(a, b)]):
                for u in (a, b):
                    virtual[u][(a, b)] = estimates[(a, b)].centres_mm
    return estimates


def trusted(estimate: JointEstimate) -> bool:
    """May this joint serve as a point of its segments? Formula 3.4 alone can settle on the mirror image of the
    joint at a low cost: only a rigid closed form that fits well vouches for a joint enough to build on it."""
    return estimate.cost <= TRUSTED_JOINT_MM2 and "conjugate" not in estimate.initialiser


def costs_with_joints(frag: np.ndarray, segments: list[Segment], edges: list[Edge], estimates: Estimates,
                      costs: np.ndarray) -> np.ndarray:
    """Joint costs again for every pair of segments at most two joints apart in the tree, each segment given the
    trusted joints it has with third segments as further points (a joint of the pair itself would be rigid with
    both by construction). With three points a side the cost comes from the rigid closed form, where a joint that
    is not there costs hundreds of mm²."""
    real = [ms.combine(frag, seg) for seg in segments]
    trusted_joints = {e: est for e, est in estimates.items() if trusted(est)}

    def points(u: int, other: int) -> np.ndarray:
        extra = [est.centres_mm[:, None] for (a, b), est in trusted_joints.items()
                 if u in (a, b) and other not in (a, b)]
        return np.concatenate([real[u]] + extra, axis=1) if extra else real[u]
    n = len(segments)
    adjacency = np.zeros((n, n))
    for a, b in edges:
        adjacency[a, b] = adjacency[b, a] = 1
    hops = shortest_path(adjacency, unweighted=True, directed=False)
    updated = costs.copy()
    for a in range(n):
        for b in range(a + 1, n):
            if hops[a, b] > 2 or not np.isfinite(costs[a, b]):
                continue
            pa, pb = points(a, b), points(b, a)
            if pa.shape[1] == real[a].shape[1] and pb.shape[1] == real[b].shape[1]:
                continue                                  # nothing new to measure with
            updated[a, b] = updated[b, a] = topology_cost(pa, pb)[0]
    return updated
