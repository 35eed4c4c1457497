"""Skeleton calibration from unlabelled markers, end to end (reference 3.2.1 and 4.2), and the choice among trials.

    from mocap.io import read_points
    result = calibrate(read_points("gym.c3d"))
    if result.ok:
        result.skeleton.save("patient.skeleton.yaml")
    else:
        print(result.problems)          # why it refused, and what to record instead

Steps: fragments, cut where one took over a neighbouring marker (`correspondence`), marker sets and segments
(`marker_sets`), topology from joint costs as a minimum spanning tree (measured again once the first joints are
known), joints (`joints`), bone names (`naming`), rigid segments (`rigid`) and the error of formula 4.2
(`fit_error`). A calibration below the quality threshold is refused with its reasons, never written.
"""
from __future__ import annotations

import time
import warnings
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from itertools import combinations, permutations
from typing import Callable

import numpy as np
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree, shortest_path

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.correspondence import Fragments, split_handovers, track_fragments
from mocap.calibrate.fit_error import fit_error
from mocap.calibrate.template_tree import canonical, cheapest_tree_shaped_like, template_shapes
from mocap.calibrate.joints import JointEstimate, Pieces, estimate_joint, topology_cost
from mocap.calibrate.naming import MATCHABLE, TEMPLATES, Naming, name_segments
from mocap.calibrate.reassign import reassign
from mocap.calibrate.rigid import rigid_shape
from mocap.calibrate.smoothing import smooth_tracks
from mocap.horn import align
from mocap.io import PointData
from mocap.poi import JOINT_POIS, standard_pois
from mocap.skeleton import Marker, Segment, Skeleton

MAX_ERROR_MM2 = 250.0        # formula 4.2 above this: refuse (the thesis saw < 100 on real data)
MAX_MARKER_MM = 20.0         # a marker whose median distance from its fitted segment exceeds this is not on it
MAX_SEGMENT_ERROR_MM2 = 100.0  # one segment's own formula 4.2 error above this: a joint beside it is misplaced
BODY_SHAPES = template_shapes(MATCHABLE)   # the tree shapes a body can have: full body, upper body, one arm
SIBLING_MM = 20.0            # two never-coexisting children placing their joint this close in the parent are one
JOIN_MM = 5.0                # two pieces' tracks are one marker when their distances to the others agree so well
JOIN_MAX_TRACKS = 7          # pieces with more tracks than this are not paired marker by marker (too many pairings)
DUPLICATE_MM = 10.0          # two never-coexisting marker tracks this close on one rigid segment are one marker
NEIGHBOUR_MM = 650.0         # marker centroids of two segments that share a joint are closer than this
LARGE_SEGMENT_MM = 600.0     # no single body part carries markers farther apart than this
TRUSTED_JOINT_MM2 = 15.0     # a joint fitted this well (formula 3.4 cost) may serve as a virtual marker
DOUBTFUL_JOINT_MM2 = 6.0     # a trusted joint fitted worse than this is estimated again once its neighbours are known
WELL_FITTED_WRONG_MM = 8.0   # against joints fitted better than that alone, a fragment this far out is misplaced
MIN_SECONDS = 2.0
RIGID_MIN_MM = 2.5           # the least SD of distance that still counts as one rigid segment
LONG_TRACK_S = 5.0           # a marker seen this long (or this fraction of the trial) has seen its joints move
LONG_TRACK_FRACTION = 0.4
MERGE_FRAMES = 300           # frames a joint is estimated on to compare two pieces of a segment by it
STRICT_NOISE_FACTOR = 2.5    # a brief track joins a segment only this rigidly (times the noise floor)
MIN_MARKERS_PER_FRAME = 4
POOL_WARNING_FRACTION = 0.15  # of all captured marker-frames left unused: reflections or ghosts, say so

# Joint names for the points of interest of a named full-body skeleton: (POI, segment whose proximal joint it is).

@dataclass
class CalibrationOptions:
    rigid_mm: float | None = None          # SD of distance that still counts as one rigid segment; None: from noise
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    facing: tuple[float, float, float] = (1.0, 0.0, 0.0)
    max_error_mm2: float = MAX_ERROR_MM2
    progress: Callable[[str, float], None] | None = None
    use_labels: bool = False               # trust the file's labels as marker identities (a labelled trial)
    allow_unnamed: bool = False            # keep a skeleton that matches no template (bones numbered), for research
    max_marker_mm: float = MAX_MARKER_MM
    max_segment_error_mm2: float = MAX_SEGMENT_ERROR_MM2


@dataclass
class Calibration:
    """The outcome: a skeleton (when ``ok``), the numbers behind it, and what went wrong or looks doubtful."""
    source: str
    skeleton: Skeleton | None
    error_mm2: float
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    pool: Counter = field(default_factory=Counter)
    joints: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    rigid_mm: float = 0.0
    # For labelled output and evaluation: the fragments and which skeleton marker each one became (-1: unused).
    fragments: Fragments | None = None
    fragment_marker: np.ndarray | None = None
    marker_names: list[str] = field(default_factory=list)
    joint_centres_mm: dict[str, np.ndarray] = field(default_factory=dict)
    rate_hz: float = 0.0
    lacked_motion: list[str] = field(default_factory=list)   # joints (`mocap.poi.JOINT_POIS`) found never to move

    @property
    def ok(self) -> bool:
        return self.skeleton is not None and not self.problems

    def summary(self) -> dict:
        return {"trial": self.source, "ok": self.ok, "error_mm2": _round(self.error_mm2),
                "segments": len(self.skeleton.segments) if self.skeleton else 0,
                "markers": len(self.marker_names), "unused_marker_sets": int(sum(self.pool.values())),
                "unused_reasons": dict(self.pool), "template": self.skeleton.template if self.skeleton else None,
                "lacked_motion": self.lacked_motion,
                "problems": self.problems, "warnings": self.warnings, "seconds": round(self.seconds, 2)}

    def labelled_points(self) -> tuple[list[str], np.ndarray]:
        """Every skeleton marker under its name and ``JOINT:<segment>`` per frame (frames, points, 3)."""
        assert self.fragments is not None and self.fragment_marker is not None
        frames = self.fragments.positions_mm.shape[0]
        markers = np.full((frames, len(self.marker_names), 3), np.nan)
        for f, m in enumerate(self.fragment_marker):
            if m >= 0:
                here = np.isfinite(self.fragments.positions_mm[:, f, 0])
                markers[here, m] = self.fragments.positions_mm[here, f]
        names = list(self.marker_names) + [f"JOINT:{s}" for s in self.joint_centres_mm]
        joints = [self.joint_centres_mm[s][:, None] for s in self.joint_centres_mm]
        return names, np.concatenate([markers] + joints, axis=1) if joints else markers


def _round(x: float) -> float | None:
    return None if not np.isfinite(x) else round(float(x), 3)


def _refuse(result: Calibration, problem: str, started: float) -> Calibration:
    result.problems.append(problem)
    result.seconds = time.perf_counter() - started
    return result


def calibrate(data: PointData, options: CalibrationOptions | None = None) -> Calibration:
    """Calibrate a skeleton from one trial's unlabelled points."""
    options = options or CalibrationOptions()
    started = time.perf_counter()
    say = options.progress or (lambda stage, fraction: None)
    result = Calibration(str(data.path), None, np.inf, rate_hz=data.rate_hz)
    points, rate = data.points_mm, data.rate_hz
    if data.not_markers:
        result.warnings.append(f"{len(data.not_markers)} channels the file declares to be model outputs (angles, "
                               f"forces, moments, powers or modelled points, e.g. {data.not_markers[0]}) were not "
                               "taken for markers")
    visible = np.isfinite(points[:, :, 0]).sum(axis=1)
    if data.frames < MIN_SECONDS * rate:
        return _refuse(result, f"the trial is {data.frames / rate:.1f} s long; record at least {MIN_SECONDS:g} s "
                               "of gym motion (10-20 s is best), starting in the T-pose", started)
    if np.median(visible) < MIN_MARKERS_PER_FRAME:
        return _refuse(result, f"only {np.median(visible):.0f} markers are visible in a typical frame; a skeleton "
                               "needs at least two markers on every segment to calibrate", started)

    say("linking frames", 0.05)
    if options.use_labels and data.labels:
        # A labelled trial: each channel is one marker already; linking frames would only lose that.
        present = np.isfinite(points[:, :, 0])
        fragments = Fragments(points.copy(), np.where(present, np.arange(points.shape[1])[None, :], -1))
    else:
        fragments = split_handovers(track_fragments(points, rate), rate)
    result.fragments = fragments
    # Geometry from low-passed trajectories (the noise would bias every joint); the labelled output keeps the
    # tracker's own positions.
    frag = smooth_tracks(fragments.positions_mm, rate)
    usable, pool = ms.screen_fragments(frag, rate)
    if len(usable) < MIN_MARKERS_PER_FRAME:
        if sum(1 for why in pool.values() if why.startswith("stationary")) >= MIN_MARKERS_PER_FRAME:
            return _refuse_still(result, data, fragments, [], started)
        return _refuse(result, f"only {len(usable)} markers could be followed for more than "
                               f"{ms.MIN_FRAGMENT_S:g} s; check that the cameras see the suit and record again",
                       started)
    stats = ms.pair_stats(frag[:, usable])
    floor = ms.noise_floor_mm(stats)
    rigid_mm = options.rigid_mm or max(RIGID_MIN_MM, 3.0 * floor)
    result.rigid_mm = rigid_mm

    say("merging marker sets", 0.2)
    if options.use_labels and data.labels:
        groups = [[f] for f in usable]
    else:
        groups = ms.bridge_gaps(frag, [[f] for f in usable], rate)
        groups = ms.merge_fragments(frag, usable, rigid_mm, groups=groups)
        groups = ms.split_inconsistent(frag, groups, rigid_mm)
    tracks = ms.combine(frag, groups)
    seen = np.isfinite(tracks[:, :, 0]).sum(axis=0)
    long_frames = int(min(LONG_TRACK_S * rate, LONG_TRACK_FRACTION * data.frames))
    labels = ms.cluster_with_evidence(ms.pair_stats(tracks), seen, rigid_mm, min_overlap=int(rate),
                                      long_frames=long_frames,
                                      strict_mm=min(rigid_mm, STRICT_NOISE_FACTOR * floor))
    for g in np.flatnonzero(labels < 0):
        for f in groups[g]:
            pool[f] = "moved with two segments while the joint between them was still"
    groups = [members for g, members in enumerate(groups) if labels[g] >= 0]
    marker_groups = ms.improve(frag, ms.MarkerGroups(groups, labels[labels >= 0], pool), rigid_mm)

    say("clustering segments", 0.35)
    segments = [[marker_groups.groups[g] for g in seg] for seg in marker_groups.segments()]
    segments, dropped = _drop_sparse(segments, frag)
    for members in dropped:
        for f in members:
            marker_groups.pool[f] = "segment seen too seldom"
    if len(segments) < 2:
        return _refuse_still(result, data, fragments, segments, started)

    say("finding the topology", 0.45)
    joint_cache: dict = {}       # joint costs and distances by segment contents, shared by every merge below
    segments, costs = _topology_with_sibling_merge(frag, segments, joint_cache)
    segments, costs, apart = _one_body(frag, segments, costs, marker_groups.pool)
    if segments is None:
        return _refuse(result, apart, started)
    segments, costs = _merge_to_template(frag, segments, costs, rigid_mm, joint_cache)
    # Merging recomputes the joint costs: check again that one body remains, never dropping a part silently.
    segments, costs, apart = _one_body(frag, segments, costs, marker_groups.pool)
    if segments is None:
        return _refuse(result, apart, started)
    if len(segments) < 2:
        return _refuse_still(result, data, fragments, segments, started)
    segments = [ms.join_two_marker_tracks(frag, seg) for seg in segments]
    tree = minimum_spanning_tree(np.where(np.isfinite(costs), costs + 1e-6, 0.0))
    edges = [tuple(int(v) for v in e) for e in np.transpose(tree.nonzero())]
    shaped = cheapest_tree_shaped_like(costs, edges, BODY_SHAPES)
    if shaped is not None and set(map(frozenset, shaped)) != set(map(frozenset, edges)):
        swapped = len(set(map(frozenset, shaped)) - set(map(frozenset, edges)))
        result.warnings.append(f"the cheapest joints did not form a body; {swapped} joint(s) were exchanged for "
                               "the next cheapest that do")
        edges = shaped

    segments, unconfirmed = _drop_unconfirmed(frag, segments, edges, int(rate), long_frames, rigid_mm)
    for f in unconfirmed:
        marker_groups.pool[f] = "seen only while a neighbouring part was hidden, so it could be on either"

    say("placing the joints", 0.55)
    estimates = _estimate_joints(frag, segments, edges)
    # Two-marker segments make formula 3.4 too free to rank joints: once the first joints are known they are
    # points of their segments too, and the costs between segments near each other in the tree are measured again.
    costs = _costs_with_joints(frag, segments, edges, estimates, costs)
    tree = minimum_spanning_tree(np.where(np.isfinite(costs), costs + 1e-6, 0.0))
    cheapest = [tuple(int(v) for v in e) for e in np.transpose(tree.nonzero())]
    again = cheapest_tree_shaped_like(costs, cheapest, BODY_SHAPES)
    reference = _reference_frame(frag, rate)
    if again is None and canonical(edges, len(segments)) not in BODY_SHAPES and \
            set(map(frozenset, cheapest)) != set(map(frozenset, edges)):
        # Neither tree has a body's shape (a joint that never moved): the one read nearer a body is kept. The
        # costs measured again hung seed 1's right thigh (left knee still) on the pelvis, not the upper torso;
        # on a real trial with shoulder blades of their own, they hung one arm on the other.
        rebuilt = _estimate_joints(frag, segments, cheapest)
        if _name_tree(frag, segments, cheapest, rebuilt, reference, options).cost < \
                _name_tree(frag, segments, edges, estimates, reference, options).cost:
            result.warnings.append("the joints found first ranked the segments' neighbours differently; the tree "
                                   "was rebuilt with them")
            edges, estimates = cheapest, rebuilt
    elif again is not None and set(map(frozenset, again)) != set(map(frozenset, edges)):
        result.warnings.append("the joints found first ranked the segments' neighbours differently; the tree was "
                               "rebuilt with them")
        edges = again
        estimates = _estimate_joints(frag, segments, edges)

    # The joints tell the markers of a segment apart where nothing else could: mend fragments linked to the
    # wrong marker across a gap, and place the joints again without them.
    moved = 0
    for u in range(len(segments)):
        joints_of_u = [joint_at_frames(estimates, u, w, frag.shape[0]) for w in _neighbours(edges, u)]
        segments[u], count = reassign(frag, segments[u], joints_of_u)
        if not count:
            # Then by the well-fitted joints alone (`DOUBTFUL_JOINT_MM2`): a pelvis whose two markers swapped
            # across a gap put a hip 13 cm off, and against that hip no fragment agreed with any track (seed 47).
            # Against those joints a smaller disagreement tells: a shank marker 12 mm nearer the knee than its
            # track's other piece was a second marker linked on across a gap, and it put the ankle 3 cm off
            # (seed 50).
            well_fitted = [joint_at_frames(estimates, u, w, frag.shape[0]) for w in _neighbours(edges, u)
                           if (estimates.get((u, w)) or estimates[(w, u)]).cost <= DOUBTFUL_JOINT_MM2]
            if 0 < len(well_fitted) < len(joints_of_u):
                segments[u], count = reassign(frag, segments[u], well_fitted, wrong_mm=WELL_FITTED_WRONG_MM)
        moved += count
    if moved:
        estimates = _estimate_joints(frag, segments, edges)

    unplaced = [e for e in edges if not np.isfinite((estimates.get(e) or estimates[e[::-1]]).centres_mm[:, 0]).any()]
    if unplaced:
        return _refuse(result, f"{len(unplaced)} joint(s) could not be placed: the segments either side were never "
                               "seen together with three of their markers in view (often one part seen in two "
                               "pieces at different times); keep every marker in view and repeat the gym motion",
                       started)

    say("naming the bones", 0.8)
    naming = _name_tree(frag, segments, edges, estimates, reference, options)
    if naming.template is None:
        unnamed = (f"the {len(segments)} segments found do not form a body the game knows (full body 15, upper "
                   "body 8 or 9, one arm 4), so no bone can be named")
        reading = naming.describe()
        result.lacked_motion = naming.lacking()
        if options.allow_unnamed:
            result.warnings.append(f"{unnamed}; bones are numbered" + (f"; {reading}" if reading else ""))
        elif reading:
            what = ("repeat the gym motion moving each of those joints through its range on its own, with every "
                    "marker in view") if result.lacked_motion else "keep every marker in view and repeat the gym motion"
            result.problems.append(f"{unnamed}; {reading}; {what}")
        else:
            result.problems.append(f"{unnamed}: a part split in two by an occlusion, or two parts that moved as one, "
                                   "is the usual cause; keep every marker in view and repeat the gym motion moving "
                                   "each joint on its own")
    order, parent = _rooted(edges, len(segments), naming.root)
    if len(order) < len(segments):      # the tree must reach every segment, or a body part would vanish
        return _refuse(result, f"{len(segments) - len(order)} segments could not be joined to the body; make "
                               "sure the whole suit is in view and repeat the gym motion", started)

    say("fitting rigid segments", 0.85)
    segments = [_merge_duplicates(frag, segments[u], [joint_at_frames(estimates, u, w, frag.shape[0])
                                                      for w in _neighbours(edges, u)], reference)
                for u in range(len(segments))]
    label_of = {f: data.labels[f] for f in range(frag.shape[1]) if f < len(data.labels)} \
        if options.use_labels else {}
    skeleton, fit = _assemble(frag, segments, order, parent, estimates, naming.names, reference, naming.template,
                              label_of)
    result.skeleton = skeleton
    result.error_mm2 = fit["error"]
    result.joints = [{"segment": naming.names[c], "parent": naming.names[parent[c]],
                      "initialiser": est.initialiser, "local_cost": _round(est.local_cost),
                      "closed_form": est.closed_form, "closed_form_cost": _round(est.closed_form_cost),
                      "cost": _round(est.cost)}
                     for c in order if parent[c] >= 0
                     for est in [estimates.get((parent[c], c)) or estimates[(c, parent[c])]]]
    result.marker_names = skeleton.marker_names
    result.fragment_marker = np.full(frag.shape[1], -1)
    index = 0
    for u in order:
        for members in sorted(segments[u], key=lambda m: fit["marker_order"][u].index(id(m))):
            result.fragment_marker[members] = index
            index += 1
    for c in order:
        if parent[c] >= 0:
            result.joint_centres_mm[naming.names[c]] = joint_at_frames(estimates, parent[c], c, frag.shape[0])
    skeleton.calibration.update({"error_mm2": _round(fit["error"]), "trial": str(data.path),
                                 "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                                 "frames": int(data.frames), "rate_hz": float(rate),
                                 "reference_frame": int(reference), "rigid_mm": round(rigid_mm, 2),
                                 "segment_errors_mm2": {naming.names[u]: _round(e) for u, e in
                                                        zip(order, fit["per_segment"])}})

    loose = [(skeleton.segments[i].markers[m].name, skeleton.segments[i].name, float(d))
             for i, distances in enumerate(fit["marker_mm"]) for m, d in enumerate(distances)
             if np.isfinite(d) and d > options.max_marker_mm]
    if loose:
        listed = ", ".join(f"{marker} on {segment} ({d:.0f} mm)" for marker, segment, d in
                           sorted(loose, key=lambda x: -x[2])[:4])
        result.problems.append(f"{len(loose)} marker(s) do not move rigidly with the segment they were put on: "
                               f"{listed}; either a marker of another body part was taken for one of this segment's, "
                               "or the marker is loose: check it is firmly attached and repeat the gym motion")
    # The mean over the body hides one bad segment: a hand whose two markers swapped tracks across a gap fits
    # with a joint 8 cm off at 130 mm², in a skeleton whose error is 18 mm². Good segments stay under 75 mm².
    poor = [(naming.names[u], e) for u, e in zip(order, fit["per_segment"])
            if np.isfinite(e) and e > options.max_segment_error_mm2]
    if poor and np.isfinite(fit["error"]) and fit["error"] <= options.max_error_mm2:
        listed = ", ".join(f"{name} ({e:.0f} mm²)" for name, e in sorted(poor, key=lambda x: -x[1])[:4])
        result.problems.append(f"{len(poor)} segment(s) fit their markers worse than the "
                               f"{options.max_segment_error_mm2:g} mm² a usable segment needs: {listed}; a joint next "
                               "to them is misplaced, or two of their markers were confused while hidden: keep those "
                               "markers in view and repeat the gym motion moving those joints through their range")
    result.pool = Counter(marker_groups.pool.values())
    _add_warnings(result, data, frag, marker_groups, segments, naming.names, visible)
    if not np.isfinite(fit["error"]) or fit["error"] > options.max_error_mm2:
        worst = [f"{naming.names[u]} ({e:.0f} mm²)" if np.isfinite(e) else naming.names[u]
                 for u, e in sorted(zip(order, fit["per_segment"]), key=lambda x: -np.nan_to_num(x[1], nan=1e9))
                 if not np.isfinite(e) or e > options.max_error_mm2][:4]
        result.problems.append(f"the skeleton fits the markers with an error of {fit['error']:.0f} mm² (formula "
                               f"4.2), above the {options.max_error_mm2:g} mm² a usable skeleton needs; worst: "
                               f"{', '.join(worst) or 'all segments alike'}; repeat the gym motion moving those "
                               "joints through their full range, and check their markers are firmly attached")
    result.seconds = time.perf_counter() - started
    say("done", 1.0)
    return result


def _estimate_joints(frag: np.ndarray, segments: list, edges: list[tuple[int, int]]) -> dict:
    """Every joint of the tree, best-supported first; a joint found becomes a virtual marker of both its segments.

    A segment with two markers gives formula 3.4 too little to hold on to (the joint can slide along a flat
    valley of the cost, or flip to its mirror image); once a neighbouring joint is known, it is a third point
    rigid with the segment, so the next joint gets a closed form (sphere fit or SCoRE). A joint whose fit is poor
    (`TRUSTED_JOINT_MM2`) is not passed on, and is estimated again once its neighbours are known; so is one that
    is passed on but fits worse than `DOUBTFUL_JOINT_MM2` (a knee placed 25 mm off, along its axis, from a shank
    before the hip was known, then misplaced the hip through its thigh: seed 11 once its ankle was right). Each
    closed form also sees the fragments every track was linked from (`joints.Pieces`), so that two markers swapped
    across a gap do not pull a joint off (seed 46).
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
    estimates: dict[tuple[int, int], JointEstimate] = {}
    version: Counter = Counter()        # how often each joint's estimate was replaced
    estimated_with: dict[tuple[int, int], tuple] = {}

    def inputs(e: tuple[int, int]) -> tuple:
        """The virtual markers an estimate of ``e`` would see: the same ones give the same estimate."""
        return tuple(sorted((k, version[k]) for u in e for k in virtual[u] if k != e))

    for _ in range(3):
        remaining = [e for e in edges if e not in estimates or not _trusted(estimates[e])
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
            if old is None or (_trusted(estimate), -estimate.cost) > (_trusted(old), -old.cost):
                estimates[(a, b)] = estimate
                version[(a, b)] += 1
            if _trusted(estimates[(a, b)]):
                for u in (a, b):
                    virtual[u][(a, b)] = estimates[(a, b)].centres_mm
    return estimates


def _drop_unconfirmed(frag: np.ndarray, segments: list, edges: list[tuple[int, int]],
                      min_overlap: int, long_frames: int | None = None,
                      rigid_mm: float | None = None) -> tuple[list, list[int]]:
    """Marker tracks of a segment never seen with a neighbouring segment, taken off it.

    A track joins the segment it is rigid with (`marker_sets.cluster_with_evidence`), but rigidity can only be
    measured against what was seen at the time: a hand marker seen in the T-pose while the rest of the hand was
    hidden, or a single hand marker seen alone for seconds, is rigid with the forearm and cannot be told from a
    forearm marker. On the wrong segment it pulls the joint next to it off by centimetres. So a track stays only
    if it shares ``min_overlap`` frames with each neighbour in the tree and, when ``long_frames`` and ``rigid_mm``
    are given, if a track seen for less than ``long_frames`` is not as rigid with a neighbour as with its own
    segment (`_rigid_with_a_neighbour`); and only on a segment that keeps two tracks (otherwise all stay).
    Returns the segments and the fragments taken off."""
    dropped: list[int] = []
    tracks = [ms.combine(frag, seg) for seg in segments]
    seen = [np.isfinite(t[:, :, 0]) for t in tracks]
    kept = []
    for u, seg in enumerate(segments):
        neighbours_seen = [seen[w].any(axis=1) for w in _neighbours(edges, u)]
        keep = [g for k, g in enumerate(seg)
                if all((seen[u][:, k] & other).sum() >= min_overlap for other in neighbours_seen)
                and not _rigid_with_a_neighbour(tracks, edges, u, k, long_frames, rigid_mm)]
        if len(keep) < 2:
            keep = seg
        dropped += [f for g in seg if g not in keep for f in g]
        kept.append(keep)
    return kept, dropped


def _rigid_with_a_neighbour(tracks: list[np.ndarray], edges: list[tuple[int, int]], u: int, k: int,
                            long_frames: int | None, rigid_mm: float | None) -> bool:
    """Is the brief track k of segment u (``tracks``: each segment's marker tracks) as rigid with a neighbouring
    segment as with its own? Then the joint between was still while it was seen, and it could be on either
    (seed 56: a head marker seen only in the T-pose, put on the upper torso)."""
    if long_frames is None or rigid_mm is None:
        return False
    track = tracks[u][:, k]
    if np.isfinite(track[:, 0]).sum() >= long_frames:
        return False
    for w in _neighbours(edges, u):
        others = tracks[w]
        spreads = []
        for m in range(others.shape[1]):
            d = np.linalg.norm(others[:, m] - track, axis=1)
            d = d[np.isfinite(d)]
            if len(d) >= 10:
                spreads.append(float(np.std(d)))
        if len(spreads) >= 2 and np.median(spreads) <= rigid_mm:
            return True
    return False


def _trusted(estimate: JointEstimate) -> bool:
    """May this joint serve as a point of its segments? Formula 3.4 alone can settle on the mirror image of the
    joint at a low cost: only a rigid closed form that fits well vouches for a joint enough to build on it."""
    return estimate.cost <= TRUSTED_JOINT_MM2 and "conjugate" not in estimate.initialiser


def _costs_with_joints(frag: np.ndarray, segments: list, edges: list[tuple[int, int]], estimates: dict,
                       costs: np.ndarray) -> np.ndarray:
    """Joint costs again for every pair of segments at most two joints apart in the tree, each segment given the
    trusted joints it has with third segments as further points (a joint of the pair itself would be rigid with
    both by construction). With three points a side the cost comes from the rigid closed form, where a joint that
    is not there costs hundreds of mm²."""
    real = [ms.combine(frag, seg) for seg in segments]
    trusted = {e: est for e, est in estimates.items() if _trusted(est)}

    def points(u: int, other: int) -> np.ndarray:
        extra = [est.centres_mm[:, None] for (a, b), est in trusted.items() if u in (a, b) and other not in (a, b)]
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


def _segment_track(frag: np.ndarray, members: list[list[int]]) -> np.ndarray:
    return ms.combine(frag, members)


def joint_at_frames(estimates: dict, a: int, b: int, frames: int) -> np.ndarray:
    est = estimates.get((a, b)) or estimates.get((b, a))
    return est.centres_mm if est is not None else np.full((frames, 3), np.nan)


def _neighbours(edges: list[tuple[int, int]], u: int) -> list[int]:
    return [b if a == u else a for a, b in edges if u in (a, b)]


def _drop_sparse(segments: list[list[list[int]]], frag: np.ndarray) -> tuple[list, list]:
    """Segments seen in fewer than a tenth of the frames cannot be placed; their fragments go to the pool."""
    keep, dropped = [], []
    for seg in segments:
        track = ms.combine(frag, seg)
        coverage = np.isfinite(track[:, :, 0]).any(axis=1).mean()
        (keep if coverage >= 0.1 else dropped).append(seg)
    return keep, [f for seg in dropped for f in seg]


def _topology_with_sibling_merge(frag: np.ndarray, segments: list, cache: dict | None = None
                                 ) -> tuple[list, np.ndarray]:
    """Joint costs for pairs of segments (formula 3.4 on ~100 frames); segments that never coexist but meet their
    common neighbour at the same joint are one segment split by an occlusion of all its markers: merge them.

    ``cache`` keeps every pair's cost and joint distances by the pair's markers (their fragments, in order), so
    a caller that merges segments one pair at a time measures only the pairs a merge made new."""
    cache = {} if cache is None else cache
    for _ in range(8):
        n = len(segments)
        tracks = [ms.combine(frag, seg) for seg in segments]
        keys = [tuple(tuple(g) for g in seg) for seg in segments]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # frames where a segment is unseen give NaN
            centroids = [np.nanmean(t, axis=1) for t in tracks]
        costs = np.full((n, n), np.inf)
        for a in range(n):
            for b in range(a + 1, n):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    gap = np.nanmedian(np.linalg.norm(centroids[a] - centroids[b], axis=1))
                if not np.isfinite(gap) or gap > NEIGHBOUR_MM:
                    continue          # farther apart than any two neighbouring body parts: no joint between them
                key = ("cost", keys[a], keys[b])
                if key not in cache:
                    cache[key] = topology_cost(tracks[a], tracks[b])
                costs[a, b] = costs[b, a] = cache[key][0]
        merged = _merge_siblings(segments, tracks, costs, cache)
        if merged is None:
            return segments, costs
        segments = merged
    return segments, costs


def _one_body(frag, segments, costs, pool):
    """The body's connected part; strays go to the pool. (None, None, why) when no one part is the body."""
    segments, costs, stray = _largest_connected(frag, segments, costs)
    for members in stray:
        for f in members:
            pool[f] = "never seen moving with the body"
    if segments is None:
        return None, None, (f"the markers fall into {len(stray)} groups never seen moving together; make sure the "
                            "whole suit is in view and repeat the gym motion")
    return segments, costs, ""


def _largest_connected(frag: np.ndarray, segments: list, costs: np.ndarray) -> tuple:
    """Keep the body: the connected part of the joint-cost graph holding most marker-frames. Parts with under a
    fifth of the data (a piece of a segment seen briefly, a cluster of reflections) go to the pool; a larger
    second part means the body itself fell apart, and (None, None, parts) is returned."""
    graph = np.where(np.isfinite(costs), costs + 1e-6, 0.0)
    count, labels = connected_components(graph, directed=False)
    if count == 1:
        return segments, costs, []
    weight = np.array([np.isfinite(ms.combine(frag, seg)[:, :, 0]).sum() for seg in segments])
    totals = np.array([weight[labels == c].sum() for c in range(count)])
    body = int(np.argmax(totals))
    if np.sort(totals)[-2] > 0.2 * totals.sum():
        return None, None, [[] for _ in range(count)]
    keep = np.flatnonzero(labels == body)
    stray = [[f for g in segments[k] for f in g] for k in np.flatnonzero(labels != body)]
    return [segments[k] for k in keep], costs[np.ix_(keep, keep)], stray


def _merge_to_template(frag: np.ndarray, segments: list, costs: np.ndarray, rigid_mm: float,
                       cache: dict | None = None) -> tuple[list, np.ndarray]:
    """More segments than the largest template: merge, one pair at a time, the never-coexisting siblings that
    agree best on their shared joint (no threshold: two parts of one segment split by an occlusion of all its
    markers are exactly that, and two real segments always coexist), or two coexisting segments that move
    rigidly together."""
    largest = max(len(t) for t in TEMPLATES.values())
    cache = {} if cache is None else cache      # merging two segments leaves every other pair's joint as it was
    while len(segments) > largest:
        tracks = [ms.combine(frag, seg) for seg in segments]
        present = [np.isfinite(t[:, :, 0]).any(axis=1) for t in tracks]
        tree = minimum_spanning_tree(np.where(np.isfinite(costs), costs + 1e-6, 0.0))
        adjacency = (tree + tree.T).toarray() > 0
        best = None
        for x in range(len(segments)):
            for y in range(x + 1, len(segments)):
                if (present[x] & present[y]).sum() >= 10:
                    # Seen together: one segment only if they move rigidly with each other (a marker set the
                    # clustering left apart because of one bad fragment; the rigid model settles duplicates).
                    # The spread ignores a fifth of the shared frames: a track that ran onto a reflection at its
                    # end must not keep two halves of a segment apart.
                    weight, sd = ms.robust_sd_mm(tracks[x], tracks[y])
                    ok = np.isfinite(sd) & (weight >= 10)     # a head seen by halves meets itself briefly
                    if ok.any():
                        score = float(np.median(sd[ok]))     # the median: one bad fragment must not decide
                        if score < rigid_mm and (best is None or score < best[0]):
                            best = (score, x, y, -1)
                    continue
                near = np.flatnonzero(adjacency[x] | adjacency[y])
                shared = np.flatnonzero(np.isfinite(costs[x]) & np.isfinite(costs[y]))
                for p in near if len(near) else shared:
                    if p in (x, y) or not (np.isfinite(costs[p, x]) and np.isfinite(costs[p, y])):
                        continue
                    ex = _joint_sides(cache, segments, tracks, p, x)[0]
                    ey = _joint_sides(cache, segments, tracks, p, y)[0]
                    seen = (ex > 0) & (ey > 0)
                    if len(ex) and len(ey) and seen.any():
                        score = float(np.median(np.abs(ex - ey)[seen]))
                        if best is None or score < best[0]:
                            best = (score, x, y, p)
        if best is None:
            break
        _, x, y, p = best
        if p < 0:
            joined = segments[x] + segments[y]
        else:       # pieces seen at different times: the same markers under two tracks, joined where they agree
            joined = _join_pieces(segments[x], segments[y], _joint_sides(cache, segments, tracks, p, x)[1],
                                  _joint_sides(cache, segments, tracks, p, y)[1],
                                  ms.pair_stats(tracks[x]).mean_mm, ms.pair_stats(tracks[y]).mean_mm)
        merged = [seg for k, seg in enumerate(segments) if k not in (x, y)] + [joined]
        segments, costs = _topology_with_sibling_merge(frag, merged, cache)
    return segments, costs


def _joint_sides(cache: dict, segments: list, tracks: list, p: int, u: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean distances from the joint p-u to p's markers and to u's markers, from the full estimate (the
    topology's 20 frames place a joint only to a few centimetres); 0 for a marker not seen with the other side.
    Kept in ``cache`` by the two segments' contents, so merging elsewhere never measures it again."""
    key = ("joint", tuple(tuple(g) for g in segments[p]), tuple(tuple(g) for g in segments[u]))
    if key not in cache:
        # The topology measured this pair already, in this order when p came first: its start is reused.
        known = cache.get(("cost",) + key[1:])
        cache[key] = estimate_joint(tracks[p], tracks[u], MERGE_FRAMES, topology=known).mean_distance_mm
    size_p = tracks[p].shape[1]
    return cache[key][:size_p], cache[key][size_p:]


def _join_pieces(x: list, y: list, x_to_joint_mm: np.ndarray, y_to_joint_mm: np.ndarray,
                 x_apart_mm: np.ndarray, y_apart_mm: np.ndarray) -> list:
    """One segment from two pieces seen at different times: the same markers under two sets of tracks.

    A track of ``x`` joins the track of ``y`` it is the same marker as: the pairing that keeps every distance
    between two markers (``*_apart_mm``, each piece's mean distances between its own tracks) within `JOIN_MM`
    and the distances to the shared joint (``*_to_joint_mm``, 0 where unseen) within `SIBLING_MM` of one common
    shift. The shift is allowed because a joint fitted on two markers a side slides along the limb by centimetres
    from one piece's frames to the other's; the distances between markers do not. Tracks left unpaired stay
    tracks of their own (a rigid model merges them later, `_merge_duplicates`)."""
    small, large, flipped = (x, y, False) if len(x) <= len(y) else (y, x, True)
    if len(large) > JOIN_MAX_TRACKS:
        return [list(g) for g in x] + [list(g) for g in y]
    to_joint = (y_to_joint_mm, x_to_joint_mm) if flipped else (x_to_joint_mm, y_to_joint_mm)
    apart = (y_apart_mm, x_apart_mm) if flipped else (x_apart_mm, y_apart_mm)
    best, best_key = None, (0, 0.0)
    for chosen in permutations(range(len(large)), len(small)):
        # Only tracks both seen with the joint can be paired: a distance of 0 says nothing.
        pairs = [(r, c) for r, c in enumerate(chosen) if to_joint[0][r] > 0 and to_joint[1][c] > 0]
        if not pairs:
            continue
        shifts = [to_joint[0][r] - to_joint[1][c] for r, c in pairs]
        gaps = {(a, b): abs(apart[0][a[0], b[0]] - apart[1][a[1], b[1]]) for a, b in combinations(pairs, 2)
                if np.isfinite(apart[0][a[0], b[0]]) and np.isfinite(apart[1][a[1], b[1]])}
        if len(pairs) == 1:         # a single marker: nothing to check a shift by, so it must be small
            ok = abs(shifts[0]) < SIBLING_MM
        else:                       # every pair checked against another by the distance between them
            checked = {pair for both in gaps for pair in both}
            ok = max(shifts) - min(shifts) < SIBLING_MM and len(checked) == len(pairs) \
                and max(gaps.values()) < JOIN_MM
        key = (len(pairs), -(max(shifts) - min(shifts) + max(gaps.values(), default=0.0)))
        if ok and (best is None or key > best_key):
            best, best_key = pairs, key
    joined = [list(g) for g in small]
    taken = set()
    for r, c in best or []:
        joined[r] = sorted(joined[r] + large[c])
        taken.add(c)
    return joined + [list(large[c]) for c in range(len(large)) if c not in taken]


def _merge_siblings(segments: list, tracks: list, costs: np.ndarray, cache: dict) -> list | None:
    """All pairs of split segments found in one pass, merged; None when there are none."""
    n = len(segments)
    present = [np.isfinite(t[:, :, 0]).any(axis=1) for t in tracks]
    finite = np.where(np.isfinite(costs), costs, np.inf)
    best_neighbour = [int(np.argmin(finite[u])) if np.isfinite(finite[u]).any() else -1 for u in range(n)]

    used: set[int] = set()
    new_segments: list = []
    for x in range(n):
        for y in range(x + 1, n):
            if x in used or y in used or (present[x] & present[y]).sum() >= 10:
                continue
            for p in {best_neighbour[x], best_neighbour[y]} - {-1, x, y}:
                if not (np.isfinite(costs[p, x]) and np.isfinite(costs[p, y])):
                    continue
                (dx, cx), (dy, cy) = (_joint_sides(cache, segments, tracks, p, u) for u in (x, y))
                seen = (dx > 0) & (dy > 0)
                if len(dx) == 0 or len(cx) == 0 or len(cy) == 0 or not seen.any() \
                        or np.median(np.abs(dx - dy)[seen]) > SIBLING_MM:
                    continue
                new_segments.append(_join_pieces(segments[x], segments[y], cx, cy,       # the same segment
                                                 ms.pair_stats(tracks[x]).mean_mm, ms.pair_stats(tracks[y]).mean_mm))
                used.update((x, y))
                break
    if not used:
        return None
    return [seg for k, seg in enumerate(segments) if k not in used] + new_segments


def _name_tree(frag: np.ndarray, segments: list, edges: list[tuple[int, int]], estimates: dict, reference: int,
               options: CalibrationOptions) -> Naming:
    """Bone names (`name_segments`) from the joints and markers in the T-pose; a tree with a joint never placed
    gets the infinite cost of no reading."""
    if any(not np.isfinite(joint_at_frames(estimates, a, b, frag.shape[0])[:, 0]).any() for a, b in edges):
        return Naming(None, [f"segment_{u + 1}" for u in range(len(segments))], 0, np.inf, "none")

    def joint_at(a: int, b: int) -> np.ndarray:
        centres = (estimates.get((a, b)) or estimates[(b, a)]).centres_mm
        valid = np.flatnonzero(np.isfinite(centres[:, 0]))
        nearest = int(valid[np.argmin(np.abs(valid - reference))])
        # A joint placed only after the T-pose is carried back to it on a segment seen in both frames, so that
        # a bone's two ends are in one pose (an ankle taken mid-squat points the shank forwards). The segment's
        # other joints are its points too: a two-marker shank is carried on its knee.
        for u, other in ((a, b), (b, a)):
            points = [_segment_track(frag, segments[u])] + [
                joint_at_frames(estimates, u, w, frag.shape[0])[:, None] for w in _neighbours(edges, u) if w != other]
            carried = _carried(np.concatenate(points, axis=1), nearest, reference, centres[nearest])
            if carried is not None:
                return carried
        return centres[nearest]

    def distal_point(u: int) -> np.ndarray:
        track = _segment_track(frag, segments[u])
        valid = np.flatnonzero(np.isfinite(track[:, :, 0]).any(axis=1))
        return np.nanmean(track[valid[np.argmin(np.abs(valid - reference))]], axis=0)

    return name_segments(edges, len(segments), joint_at, distal_point, np.array(options.up, float),
                         np.array(options.facing, float))


def _carried(track: np.ndarray, frame: int, reference: int, point: np.ndarray) -> np.ndarray | None:
    """``point`` (seen at ``frame``) where the rigid motion of the points in ``track`` (a segment's markers and
    joints) takes it by ``reference``; None unless three of them are seen in both frames.

    >>> track = np.array([[[0, 0, 0], [100, 0, 0], [0, 100, 0]], [[0, 0, 0], [0, 100, 0], [-100, 0, 0]]], float)
    >>> (_carried(track, 1, 0, np.array([0.0, 50.0, 0.0])).round(6) + 0.0).tolist()   # turned back 90°; no -0.0
    [50.0, 0.0, 0.0]
    """
    if frame == reference:
        return point
    both = np.isfinite(track[frame, :, 0]) & np.isfinite(track[reference, :, 0])
    if both.sum() < 3:
        return None
    rotation, translation = align(track[frame, both][None], track[reference, both][None])
    return rotation[0] @ point + translation[0]


def _reference_frame(frag: np.ndarray, rate: float) -> int:
    """The T-pose frame: the one with the most markers in the trial's first second."""
    first = max(1, int(rate))
    return int(np.argmax(np.isfinite(frag[:first, :, 0]).sum(axis=1)))


def _rooted(edges: list[tuple[int, int]], count: int, root: int) -> tuple[list[int], list[int]]:
    parent = [-1] * count
    order = [root]
    seen = {root}
    for u in order:
        for w in _neighbours(edges, u):
            if w not in seen:
                seen.add(w)
                parent[w] = u
                order.append(w)
    return order, parent


def _merge_duplicates(frag: np.ndarray, members: list[list[int]], joints: list[np.ndarray],
                      reference: int) -> list[list[int]]:
    """Marker tracks of one segment that never coexist and sit at the same place on the rigid segment (its joints
    included) are one physical marker seen before and after an occlusion."""
    members = [list(m) for m in members]
    while True:
        track = ms.combine(frag, members)
        present = np.isfinite(track[:, :, 0])
        points = np.concatenate([track] + [j[:, None] for j in joints], axis=1)
        shape = rigid_shape(points, reference)
        best = None
        for a in range(len(members)):
            for b in range(a + 1, len(members)):
                if (present[:, a] & present[:, b]).any():
                    continue
                d = np.linalg.norm(shape[a] - shape[b])
                if np.isfinite(d) and d < DUPLICATE_MM and (best is None or d < best[0]):
                    best = (d, a, b)
        if best is None:
            return members
        _, a, b = best
        members[a] = sorted(members[a] + members[b])
        del members[b]


def _assemble(frag: np.ndarray, segments: list, order: list[int], parent: list[int], estimates: dict,
              names: list[str], reference: int, template: str | None,
              label_of: dict[int, str] | None = None) -> tuple[Skeleton, dict]:
    """Rigid segments (3.2.1.4) assembled into the skeleton, and the error of formula 4.2."""
    frames = frag.shape[0]
    shapes, pivots_own, pivots_parent, observed, extra_shape, extra_observed = [], [], [], [], [], []
    joint_in: dict[tuple[int, int], np.ndarray] = {}
    marker_order: dict[int, list[int]] = {}
    built: dict[int, tuple] = {}
    for u in order:
        track = ms.combine(frag, segments[u])
        joints = [(w, joint_at_frames(estimates, u, w, frames)) for w in _neighbours([(parent[x], x) for x in order
                                                                                      if parent[x] >= 0], u)]
        points = np.concatenate([track] + [j[:, None] for _, j in joints], axis=1)
        shape = rigid_shape(points, reference)
        m = track.shape[1]
        marker_shape = shape[:m]
        joint_shape = {w: shape[m + k] for k, (w, _) in enumerate(joints)}
        for w, position in joint_shape.items():
            joint_in[(u, w)] = position
        origin = joint_shape[parent[u]] if parent[u] >= 0 else np.nanmean(marker_shape, axis=0)
        # Name markers from the proximal joint outwards, so a layout reads the same from one patient to the next.
        ranking = np.argsort(np.linalg.norm(marker_shape - origin, axis=1))
        marker_order[u] = [id(segments[u][k]) for k in ranking]
        labels = [{(label_of or {}).get(f) for f in segments[u][k]} for k in ranking]
        built[u] = (track[:, ranking], marker_shape[ranking], origin, joints, joint_shape,
                    [next(iter(ls)) if len(ls) == 1 and None not in ls else None for ls in labels])
    segs = []
    index = {u: i for i, u in enumerate(order)}
    for u in order:
        track, marker_shape, origin, joints, joint_shape, labels = built[u]
        children = [w for w, _ in joints if w != parent[u]]
        if children:
            distal = np.mean([joint_shape[w] for w in children], axis=0)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)     # a segment whose markers never took shape
                distal = np.nanmean(marker_shape, axis=0)
        markers = [Marker(labels[k] or f"{names[u]}_{k + 1}", marker_shape[k] - origin)
                   for k in range(len(marker_shape))]
        offset = None
        if parent[u] >= 0:
            p = parent[u]
            offset = joint_in[(p, u)] - built[p][2]
        segs.append(Segment(names[u], names[parent[u]] if parent[u] >= 0 else None, offset, markers,
                            float(np.linalg.norm(distal - origin))))
        shapes.append(marker_shape)
        pivots_own.append(origin if parent[u] >= 0 else None)
        pivots_parent.append(joint_in[(parent[u], u)] if parent[u] >= 0 else None)
        observed.append(track)
        extra_shape.append(np.array([joint_shape[w] for w, _ in joints]).reshape(-1, 3))
        extra_observed.append(np.stack([j for _, j in joints], axis=1) if joints else np.zeros((frames, 0, 3)))
    parent_index = [index[parent[u]] if parent[u] >= 0 else -1 for u in order]
    error, per_segment, used, marker_mm = fit_error(parent_index, shapes, pivots_own, pivots_parent, observed,
                                                    extra_shape, extra_observed)
    root = order[0]
    skeleton = Skeleton(segs, [], {}, template, built[root][2])
    skeleton.points_of_interest.extend(standard_pois(skeleton))
    return skeleton, {"error": error, "per_segment": per_segment, "frames": used, "marker_order": marker_order,
                      "marker_mm": marker_mm}


def _refuse_still(result: Calibration, data: PointData, fragments: Fragments, segments: list,
                  started: float) -> Calibration:
    """Refuse a trial in which no joint moved: every joint lacked motion."""
    result.lacked_motion = list(JOINT_POIS)
    return _refuse(result, _no_motion_message(data, fragments, segments), started)


def _no_motion_message(data: PointData, fragments: Fragments, segments: list) -> str:
    labels = [label for label in data.labels if label and not label.startswith("*")]
    named = f" (the file's labels: {', '.join(labels[:12])}{' …' if len(labels) > 12 else ''})" if labels else ""
    return ("all markers moved as one rigid body: no joint moved in this trial, so no joint can be found"
            f"{named}; record a gym motion instead: start in the T-pose, then move every joint (neck, shoulders, "
            "elbows, wrists, spine, hips, knees, ankles) through its range for 10-20 s")


def _add_warnings(result: Calibration, data: PointData, frag: np.ndarray, groups: ms.MarkerGroups,
                  segments: list, names: list[str], visible: np.ndarray) -> None:
    present = np.isfinite(frag[:, :, 0])
    pooled = sum(int(present[:, f].sum()) for f in groups.pool)
    if pooled > POOL_WARNING_FRACTION * present.sum():
        result.warnings.append(f"{pooled / present.sum():.0%} of the captured marker positions were not used "
                               f"({len(groups.pool)} marker sets: {dict(result.pool)}); reflections in the room or "
                               "on clothing, or ghost markers, are likely: cover shiny surfaces and recalibrate the "
                               "cameras")
    if len(result.marker_names) > int(visible.max()):
        result.warnings.append(f"no frame shows all {len(result.marker_names)} markers (at most {int(visible.max())}); "
                               "some tracks may be one marker counted twice")
    for u, seg in enumerate(segments):
        track = ms.combine(frag, seg)
        ref = np.nanmedian(track, axis=0)
        ref = ref[np.isfinite(ref[:, 0])]
        if len(ref) >= 2:
            span = float(np.max(np.linalg.norm(ref[:, None] - ref[None], axis=2)))
            if span > LARGE_SEGMENT_MM:
                result.warnings.append(f"segment {names[u]} holds markers {span:.0f} mm apart that moved as one: "
                                       "the joints between them lacked motion; move them in the gym motion")
        if len(seg) == 1:
            result.warnings.append(f"segment {names[u]} has a single marker: its rotation about the joint is unknown")
