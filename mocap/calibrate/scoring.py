"""Stage 11 of calibration: the skeleton judged, marker by marker, segment by segment and as a whole.

    info = score(trial, assembled, naming.names, markers, screening.visible_per_frame, options)
    info.problems                # a marker not rigid on its segment, a segment or skeleton fitting too poorly
    info.warnings                # what looks doubtful but does not refuse

A calibration below the quality threshold is refused with its reasons, never written.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.assembly import Assembled
from mocap.calibrate.joint_tree import Segment
from mocap.calibrate.joints import MAX_REACH_MM
from mocap.calibrate.marker_sides import across_joints, unplaced
from mocap.calibrate.naming import JOINT_OF, spoken
from mocap.calibrate.noise import Trial
from mocap.calibrate.outcome import CalibrationOptions
from mocap.skeleton import Skeleton

LARGE_SEGMENT_MM = 600.0     # no single body part carries markers farther apart than this
# A joint is called unmoved only from markers far enough from it that a turn of this much would have changed their
# distances by more than two markers of one segment may vary: a marker on the joint's axis keeps its distances
# however far the joint turns.
MIN_TURN_DEG = 10.0
# The opening of the skeleton-fit refusal: the calibration table reads such a refusal as a fit, not as its words.
POOR_FIT = "the skeleton fits the markers with an error of"
POOL_WARNING_FRACTION = 0.15  # of all captured marker-frames left unused: reflections or ghosts, say so


@dataclass
class ScoringInfo:
    pool: Counter[str]         # unused fragments, by why
    loose: int                 # markers that do not move rigidly with their segment
    poor: int                  # segments fitting their markers worse than a usable segment does
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    unmoved: list[str] = field(default_factory=list)   # joints (`mocap.poi.JOINT_POIS`) no motion supports


def score(trial: Trial, assembled: Assembled, names: list[str], markers: ms.MarkerGroups,
          visible_per_frame: np.ndarray, options: CalibrationOptions) -> ScoringInfo:
    """Problems against ``options``' limits and warnings, for the skeleton with bones ``names``; ``markers``'
    pool and the markers seen per frame say how much of the capture went unused."""
    skeleton, fit, order = assembled.skeleton, assembled.fit, assembled.order
    info = ScoringInfo(Counter(), 0, 0)
    loose = [(skeleton.segments[i].markers[m].name, skeleton.segments[i].name, float(d))
             for i, distances in enumerate(fit["marker_mm"]) for m, d in enumerate(distances)
             if np.isfinite(d) and d > options.max_marker_mm]
    info.loose = len(loose)
    if loose:
        listed = ", ".join(f"{marker} on {segment} ({d:.0f} mm)" for marker, segment, d in
                           sorted(loose, key=lambda x: -x[2])[:4])
        # The lead is the calibration table's line (`scenes.calibration.REASON_CHARS`): which parts, in words.
        parts = _spoken_parts([segment for _, segment, _ in sorted(loose, key=lambda x: -x[2])])
        info.problems.append(f"{len(loose)} marker(s) loose on {parts}; "
                             f"{len(loose)} marker(s) do not move rigidly with the segment they were put on: "
                             f"{listed}; either a marker of another body part was taken for one of this segment's, "
                             "or the marker is loose: check it is firmly attached and repeat the gym motion")
    # The mean over the body hides one bad segment: a joint misplaced beside one segment (two of its markers
    # swapped across a gap) leaves the skeleton's error low, but not that segment's own.
    poor = [(names[u], e) for u, e in zip(order, fit["per_segment"], strict=True)
            if np.isfinite(e) and e > options.max_segment_error_mm2]
    info.poor = len(poor)
    if poor and np.isfinite(fit["error"]) and fit["error"] <= options.max_error_mm2:
        listed = ", ".join(f"{name} ({e:.0f} mm²)" for name, e in sorted(poor, key=lambda x: -x[1])[:4])
        parts = _spoken_parts([name for name, _ in sorted(poor, key=lambda x: -x[1])])
        info.problems.append(f"{parts} fit{'s' if len(poor) == 1 else ''} {'its' if len(poor) == 1 else 'their'} "
                             "markers poorly; "
                             f"{len(poor)} segment(s) fit their markers worse than the "
                             f"{options.max_segment_error_mm2:g} mm² a usable segment needs: {listed}; a joint next "
                             "to them is misplaced, or two of their markers were confused while hidden: keep those "
                             "markers in view and repeat the gym motion moving those joints through their range")
    info.problems += _joints_out_of_reach(skeleton)
    info.problems += _misplaced_markers(skeleton, turn_reach_mm(trial.rigid_mm))
    joints_mm = [assembled.joint_centres_mm.get(name) for name in names]
    for child, parent, spread_mm in unmoved_joints(trial.frag_mm, assembled.segments, assembled.parent, joints_mm,
                                                   trial.rigid_mm, int(trial.rate_hz)):
        joint = JOINT_OF.get(names[child])
        if joint is not None:
            info.unmoved.append(joint)
        what = f"the {spoken(joint)}" if joint is not None else "a joint"
        info.problems.append(f"{what} barely moved: {_part(names[child])} could not be told from "
                             f"{_part(names[parent])} (the distances between their markers varied by "
                             f"{spread_mm:.1f} mm at most, as little as two markers of one part may; the "
                             f"calibration tells parts apart beyond {ms.PAIR_LIMIT * trial.rigid_mm:.1f} mm); move "
                             f"{what if joint is not None else 'that joint'} through its range in the gym motion and "
                             "calibrate again")
    info.pool = Counter(markers.pool.values())
    info.warnings = _warnings(trial.frag_mm, markers.pool, info.pool, len(skeleton.marker_names),
                              assembled.segments, names, visible_per_frame)
    info.warnings += _unplaced_markers(skeleton)
    if not np.isfinite(fit["error"]):
        # Formula 4.2 found no frame to score (`fit_error`): "an error of inf mm²" says nothing to act on.
        info.problems.append(f"the skeleton could not be fitted to any frame; no frame showed every joint placed and "
                             f"three markers of {_part(names[order[0]])}: repeat the gym motion with every marker in "
                             "view, moving each joint through its range")
    elif fit["error"] > options.max_error_mm2:
        worst = [f"{names[u]} ({e:.0f} mm²)" if np.isfinite(e) else names[u]
                 for u, e in sorted(zip(order, fit["per_segment"], strict=True),
                                    key=lambda x: -np.nan_to_num(x[1], nan=1e9))
                 if not np.isfinite(e) or e > options.max_error_mm2][:4]
        info.problems.append(f"{POOR_FIT} {fit['error']:.0f} mm² (formula "
                             f"4.2), above the {options.max_error_mm2:g} mm² a usable skeleton needs; worst: "
                             f"{', '.join(worst) or 'all segments alike'}; repeat the gym motion moving those "
                             "joints through their full range, and check their markers are firmly attached")
    return info


def unmoved_joints(frag_mm: np.ndarray, segments: list[Segment], parent: list[int],
                   joints_mm: list[np.ndarray | None], rigid_mm: float,
                   min_overlap: int) -> list[tuple[int, int, float]]:
    """The joints no motion supports: (child, parent, the largest SD of distance between their markers) for each
    segment whose markers kept their distances to its parent segment's (pairs seen together for ``min_overlap``
    frames) within what two markers of one segment may vary, `marker_sets.PAIR_LIMIT` times ``rigid_mm``. The two
    could then be one part split by the noise: a Plug-in Gait hand of the finger marker and the wrist bar beside a
    forearm of one marker, in a trial whose wrist hardly moved, varied by 3.3 mm at most against a threshold of 2.5
    and was accepted as two parts with the wrist's markers on the hand.

    Every pair is evidence of motion; but a marker on the joint's axis (an epicondyle, a malleolus) keeps its
    distances however far the joint turns, so when one side has no marker farther from the joint
    (``joints_mm[child]``, per frame; None or NaN: not known) than a turn of `MIN_TURN_DEG` needs to show beyond
    the pair limit, the joint gets no verdict.

    >>> t = np.linspace(0, 6, 300)
    >>> turn = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)
    >>> frag = np.stack([0 * turn + [-50, 0, 0], 0 * turn + [0, -50, 0], 100 * turn, 150 * turn], axis=1)
    >>> at_origin = np.zeros((300, 3))
    >>> unmoved_joints(frag, [[[0], [1]], [[2], [3]]], [-1, 0], [None, at_origin], 2.5, 10)     # the joint turned
    []
    >>> unmoved_joints(frag, [[[0], [1]], [[2]], [[3]]], [-1, 0, 1], [None, at_origin, at_origin], 2.5, 10)
    [(2, 1, 0.0)]
    >>> near_axis = np.stack([0 * turn + [6, 0, 0], 100 * turn], axis=1)   # one marker 6 mm from the joint
    >>> unmoved_joints(near_axis, [[[0]], [[1]]], [-1, 0], [None, at_origin], 2.5, 10)    # cannot tell: no verdict
    []
    """
    reach_mm = turn_reach_mm(rigid_mm)
    found = []
    for child, up in enumerate(parent):
        if up < 0:
            continue
        a_mm, b_mm = ms.combine(frag_mm, segments[child]), ms.combine(frag_mm, segments[up])
        stats = ms.cross_stats(a_mm, b_mm)
        seen = (stats.overlap >= min_overlap) & np.isfinite(stats.sd_mm)
        if not seen.any() or float(stats.sd_mm[seen].max()) > ms.PAIR_LIMIT * rigid_mm:
            continue        # some pair shows the joint turning: every pair is evidence of motion, none against it
        joint = joints_mm[child] if child < len(joints_mm) else None
        if joint is not None and np.isfinite(joint).any() and not all(
                _away_from(tracks, joint, reach_mm).any() for tracks in (a_mm, b_mm)):
            continue        # one side only has markers on the joint's axis: their stillness says nothing
        found.append((child, up, round(float(stats.sd_mm[seen].max()), 3)))
    return found


def turn_reach_mm(rigid_mm: float) -> float:
    """How far from a joint a marker must lie for a turn of `MIN_TURN_DEG` to change its distances by more than
    two markers of one segment may vary (`marker_sets.PAIR_LIMIT` times ``rigid_mm``): nearer, it sits on the
    joint's axis and cannot tell the two sides apart.

    >>> round(turn_reach_mm(2.5), 1)
    28.6
    """
    return float(ms.PAIR_LIMIT * rigid_mm / np.radians(MIN_TURN_DEG))


def _joints_out_of_reach(skeleton: Skeleton, reach_mm: float = MAX_REACH_MM) -> list[str]:
    """The problems of joints placed farther from a segment's nearest marker than a long bone reaches, the bound
    every joint estimated pair by pair obeys (`joints.within_reach`). A joint fitted with the whole skeleton
    (two-marker segments) has no such bound, and a joint that barely turned leaves its centre free to run off:
    `sparse_120hz` tuning seed 3107 was accepted with the left ankle 0.8 m from the foot.

    >>> from mocap.skeleton import Marker, Segment as Bone
    >>> shank = Bone("shank_l", None, None, [Marker("s1", np.array([0.0, 0, -100]))])
    >>> foot = Bone("foot_l", "shank_l", np.array([0.0, 0, -420]), [Marker("f1", np.array([0.0, 800, 0]))])
    >>> _joints_out_of_reach(Skeleton([shank, foot], [], {}, None, np.zeros(3)))[0].split(";")[0]
    "the left ankle was not found: 800 mm from the left foot's markers"
    >>> foot.joint_offset_mm = np.array([0.0, 0, -200]); foot.markers[0].position_mm = np.array([0.0, 80, 0])
    >>> _joints_out_of_reach(Skeleton([shank, foot], [], {}, None, np.zeros(3)))
    []
    """
    problems = []
    by_name = {segment.name: segment for segment in skeleton.segments}
    for segment in skeleton.segments:
        parent = by_name.get(segment.parent) if segment.parent is not None else None
        if parent is None or segment.joint_offset_mm is None:
            continue
        sides = [(segment, [m.position_mm for m in segment.markers if m.position_mm is not None]),
                 (parent, [m.position_mm - segment.joint_offset_mm for m in parent.markers
                           if m.position_mm is not None])]
        for side, positions in sides:
            if not positions:
                continue
            nearest_mm = float(min(np.linalg.norm(p) for p in positions))
            if nearest_mm > reach_mm:
                joint = JOINT_OF.get(segment.name)
                what = f"the {spoken(joint)}" if joint is not None else "a joint"
                problems.append(f"{what} was not found: {nearest_mm:.0f} mm from {_part(side.name)}'s markers; "
                                f"farther than a bone reaches ({reach_mm:g} mm), so it barely turned or its markers "
                                f"were hidden while it did: move {what} through its range with every marker in view "
                                "and calibrate again")
                break
    return problems


def _misplaced_markers(skeleton: Skeleton, reach_mm: float) -> list[str]:
    """The problems of markers lying past a joint of their segment (`marker_sides.across_joints`)."""
    problems = []
    for m in across_joints(skeleton, reach_mm):
        joint = JOINT_OF.get(m.joint_segment)
        what = f"the {spoken(joint)}" if joint is not None else "the joint"
        # Either the marker is the neighbour's or the joint is misplaced along the bone: the shape cannot say
        # which (thesis36_lab_60hz tuning seed 3131 is the second: a knee placed short, a bone 86 % off).
        # The calibration table shows the text to its first semicolon: the part and the joint, in words.
        problems.append(f"a marker of {_part(m.segment)} lies {m.past_mm:.0f} mm past {what}; {m.marker} lies "
                        f"where {_part(m.neighbour)} is: either it is a marker of {_part(m.neighbour)} that kept its "
                        f"distances to {_part(m.segment)}'s markers while {what} was still, or {what} was placed "
                        f"that far off; move {what} through its range while every marker is in view and calibrate "
                        "again")
    return problems


def _unplaced_markers(skeleton: Skeleton) -> list[str]:
    """Warnings for markers with no place on their segment (`marker_sides.unplaced`). Not a refusal: right
    calibrations have them too (benchmark seeds 1 and 5: a marker track seen only apart from its segment's)."""
    return [f"marker {marker} on {_part(segment)} has no place on it: it was never seen with enough of "
            f"{_part(segment)}'s markers at once to be placed, so only its distances put it there, it may belong "
            "to the next part, and its fit was never checked" for segment, marker in unplaced(skeleton)]


def _spoken_parts(segments: list[str], most: int = 2) -> str:
    """Up to ``most`` segments (each once, in the order given) in words, and how many more.

    >>> _spoken_parts(["foot_r", "thigh_r", "foot_r", "shank_r"]), _spoken_parts(["hand_l", "hand_r"])
    ('the right foot, the right thigh and 1 more', 'the left hand and the right hand')
    """
    unique = list(dict.fromkeys(segments))
    named = [_part(name) for name in unique[:most]]
    if len(unique) > most:
        return ", ".join(named) + f" and {len(unique) - most} more"
    return " and ".join(named)


def _part(name: str) -> str:
    """A segment in a sentence: ``the right hand``, or ``segment 2`` for one no bone was named for.

    >>> _part("hand_r"), _part("segment_2")
    ('the right hand', 'segment 2')
    """
    return spoken(name) if name.startswith("segment_") else f"the {spoken(name)}"


def _away_from(tracks_mm: np.ndarray, joint_mm: np.ndarray, reach_mm: float) -> np.ndarray:
    """Which of ``tracks_mm`` (frames, markers, 3) lie, by their median over the frames both are known, farther
    than ``reach_mm`` from the joint ``joint_mm`` (frames, 3); a track never seen with the joint counts as far."""
    distance = np.linalg.norm(tracks_mm - joint_mm[:, None, :], axis=2)
    known = np.isfinite(distance)
    median = np.array([np.median(distance[known[:, m], m]) if known[:, m].any() else np.inf
                       for m in range(tracks_mm.shape[1])])
    return np.asarray(median > reach_mm)


def _warnings(frag: np.ndarray, pool: dict[int, str], pool_counts: Counter[str], marker_count: int,
              segments: list[Segment], names: list[str], visible: np.ndarray) -> list[str]:
    """Unused data, markers that may be counted twice, segments that hold two body parts or a single marker."""
    found: list[str] = []
    present = np.isfinite(frag[:, :, 0])
    pooled = sum(int(present[:, f].sum()) for f in pool)
    if pooled > POOL_WARNING_FRACTION * present.sum():
        found.append(f"{pooled / present.sum():.0%} of the captured marker positions were not used "
                     f"({len(pool)} marker sets: {dict(pool_counts)}); reflections in the room or "
                     "on clothing, or ghost markers, are likely: cover shiny surfaces and recalibrate the "
                     "cameras")
    if marker_count > int(visible.max()):
        found.append(f"no frame shows all {marker_count} markers (at most {int(visible.max())}); "
                     "some tracks may be one marker counted twice")
    for u, seg in enumerate(segments):
        track = ms.combine(frag, seg)
        ref = np.nanmedian(track, axis=0)
        ref = ref[np.isfinite(ref[:, 0])]
        if len(ref) >= 2:
            span = float(np.max(np.linalg.norm(ref[:, None] - ref[None], axis=2)))
            if span > LARGE_SEGMENT_MM:
                found.append(f"segment {names[u]} holds markers {span:.0f} mm apart that moved as one: "
                             "the joints between them lacked motion; move them in the gym motion")
        if len(seg) == 1:
            found.append(f"segment {names[u]} has a single marker: its rotation about the joint is unknown")
    return found
