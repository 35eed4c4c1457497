"""Stage 9 of calibration: the bones named, by reading the tree against the templates (`naming`).

    naming, info = name_bones(trial, mended, placed.edges, options)
    naming.names                 # per segment: "thigh_l", ... or "segment_3" when no template fits
    info.problems                # why no bone could be named, and what to record instead

The tree is read in the T-pose: each joint, and each end segment's markers, where they were in that frame. A full
body's shape names every bone but for the mirror, and its left and right are then taken from the knees over the
whole trial (`sided_by_knees`), so a trial that never stood in a T-pose (kneeling, lying) is named too.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from mocap.calibrate.body_sides import SideEvidence, sides_from_knees
from mocap.calibrate.joint_tree import (
    Edge,
    Estimates,
    Mended,
    Segment,
    estimate_of,
    joint_at_frames,
    neighbours,
    segment_track,
)
from mocap.calibrate.marker_sets import robust_sd_mm
from mocap.calibrate.naming import TPOSE_BONE_DEG, Naming, name_segments, spoken
from mocap.calibrate.noise import Trial
from mocap.calibrate.outcome import CalibrationOptions
from mocap.horn import align


@dataclass
class NamingInfo:
    template: str | None
    lacked_motion: list[str] = field(default_factory=list)   # joints the nearest reading says never moved
    warnings: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def name_bones(trial: Trial, mended: Mended, edges: list[Edge],
               options: CalibrationOptions) -> tuple[Naming, NamingInfo]:
    """Bone names for the ``mended`` segments, read by the joints placed again after mending; when no template
    fits, numbered bones and, unless ``options.allow_unnamed``, a problem saying what the nearest reading found."""
    segments = mended.segments
    naming = name_tree(trial.frag_mm, segments, edges, mended.estimates, trial.reference_frame, options)
    info = NamingInfo(naming.template)
    if naming.template == "full_body":
        naming = sided_by_knees(naming, edges, mended.estimates, trial.frag_mm.shape[0], trial.rate_hz, info)
    crossed = legs_cross_arms(naming.names, edges, mended.estimates, trial.frag_mm.shape[0])
    if crossed is not None:
        info.problems.append(f"the legs' left and right disagree with the arms': the hip named left lay on the side "
                             f"of the shoulder named right in {crossed:.0%} of the frames where both hips and both "
                             "shoulders were placed, so the sides cannot be told; start the trial in a T-pose with "
                             "every marker in view")
    if naming.template not in (None, "full_body") and not naming.stands_in_tpose():
        info.problems.append(off_tpose_problem(naming))
    if naming.template is None:
        unnamed = (f"the {len(segments)} segments found do not form a body the game knows (full body 15, upper "
                   "body 8 or 9, one arm 4), so no bone can be named")
        reading = naming.describe(joined_spread_mm(trial, segments, naming), trial.rigid_mm)
        info.lacked_motion = naming.lacking()
        if options.allow_unnamed:
            info.warnings.append(f"{unnamed}; bones are numbered" + (f"; {reading}" if reading else ""))
        elif reading:
            # The specific parts first, for the therapist who has to act on them; a body read with parts joined
            # or missing stays refused, for the game drives its avatar and its reach and gait measures from
            # every joint centre of a template (`mocap.poi.JOINT_POIS`: the wrist is the hand's own joint).
            what = (f"move {_spoken_list([spoken(j) for j in info.lacked_motion])} through "
                    f"{'its' if len(info.lacked_motion) == 1 else 'their'} range on "
                    f"{'its' if len(info.lacked_motion) == 1 else 'their'} own, with every marker in view, and "
                    "calibrate again") if info.lacked_motion else \
                "keep every marker in view and repeat the gym motion"
            info.problems.append(f"{reading}; {what} ({unnamed})")
        elif naming.nearest is not None and not naming.stands_in_tpose():
            info.problems.append(f"did not start in a T-pose (arms out to the sides); {unnamed}, nor can the nearest "
                                 f"reading say which joints lacked motion: {tpose_reading(naming)}; start the trial "
                                 "in a T-pose, arms out to the sides, with every marker in view, then move each "
                                 "joint on its own")
        else:
            info.problems.append(no_body_problem(len(segments), unnamed))
    return naming, info


def no_body_problem(segments: int, unnamed: str) -> str:
    """The refusal of segments that form no body and tell nothing more. The calibration table shows its first
    clause only (`scenes.calibration.REASON_CHARS`), so that clause says what and why in a line.

    >>> no_body_problem(16, "...").split(";")[0]
    'no body the game knows in the 16 segments found (a part split, or two joined)'
    """
    return (f"no body the game knows in the {segments} segments found (a part split, or two joined); {unnamed}: a "
            "part split in two by an occlusion, or two parts that moved as one, is the usual cause; keep every "
            "marker in view and repeat the gym motion moving each joint on its own")


def sided_by_knees(naming: Naming, edges: list[Edge], estimates: Estimates, frames: int, rate_hz: float,
                   info: NamingInfo) -> Naming:
    """An exact full-body reading with its left and right taken from the knees over the whole trial
    (`body_sides.sides_from_knees`), not from one frame read as the T-pose. The tree's shape alone names every
    bone but for the mirror, which the knees tell in any posture; a reading of the T-pose, where the trial starts in
    one, must agree with them. Problems go to ``info``: the knees and the T-pose disagree (refused: one of two
    readings that each claim evidence is wrong, and a side named wrong is worse than a refusal), or neither tells
    (no T-pose, and the knees never bent: those knees are the joints that lacked motion). A T-pose reading the knees
    cannot check is kept, with a warning."""
    sides = sides_from_knees(naming.names, edges, estimates, frames, rate_hz)
    in_tpose = naming.stands_in_tpose()
    if sides.told:
        names = sides.swap(naming.names)
        if in_tpose and names != naming.names:
            turned = [what for what, swapped in (("legs", sides.legs_swapped), ("arms", sides.arms_swapped))
                      if swapped]
            # The calibration table shows the text up to its first semicolon: the conflict and the way out.
            info.problems.append(
                "the T-pose and the knees disagree on left and right (bend both knees once); read in "
                f"the T-pose the {' and the '.join(turned)} are the other way round from what the bent knees say "
                f"({_shares(sides)}); start the trial in a T-pose facing one way, with every marker in view, and "
                "bend both knees once")
            return naming
        held = {u: tuple(sides.swap(list(bones))) for u, bones in naming.held.items()}
        angles = {sides.swap([bone])[0]: a for bone, a in naming.tpose_angles_deg.items()}
        return dataclasses.replace(naming, names=names, held=held, tpose_angles_deg=angles, sides_from="knees")
    if in_tpose:
        info.warnings.append(f"left and right were read from the T-pose alone: {sides.missing}")
        return naming
    # The calibration table shows the text up to its first semicolon: both ways out are named there.
    info.problems.append(f"left could not be told from right (start in a T-pose, or bend both knees once); "
                         f"{off_tpose_problem(naming)}; nor could the knees tell the sides: {sides.missing}")
    info.lacked_motion = list(sides.unbent)
    return naming


def _shares(sides: SideEvidence) -> str:
    """The knees' votes, for a message: ``the hip named left lay left in 3% and 2% of the knees' bent frames``."""
    knees = [f"{sides.share_left[k]:.0%}" for k in ("knee_l", "knee_r") if k in sides.share_left]
    return (f"the hip the T-pose named left lay left in {' and '.join(knees)} of the knees' bent frames, the "
            f"shoulder in {sides.share_left.get('shoulders', float('nan')):.0%}")


def off_tpose_problem(naming: Naming) -> str:
    """Why an exact reading whose bones mostly point away from the T-pose is refused: what to do first (the
    calibration table shows the text up to its first semicolon), then the bones farthest off.

    >>> off_tpose_problem(Naming("one_arm", [], 0, 0.0, "none", tpose_angles_deg={"upper_arm_l": 88.0,
    ...                   "forearm_l": 91.0, "hand_l": 30.0}))[:100]
    'did not start in a T-pose (arms out to the sides); the bones were read as one arm, but only 1 of 3 p'
    """
    return (f"did not start in a T-pose (arms out to the sides); the bones were read as "
            f"{spoken(naming.template or '')}, but {tpose_reading(naming)}, so their names would be a guess; start "
            "the trial in a T-pose, arms out to the sides, with every marker in view")


def tpose_reading(naming: Naming) -> str:
    """How far a reading's bones stood from a T-pose, farthest first, for a refusal.

    >>> tpose_reading(Naming("one_arm", [], 0, 0.0, "none", tpose_angles_deg={"upper_arm_l": 88.0}))[:60]
    'only 0 of 1 point within 45° of their T-pose direction in th'
    """
    angles = naming.tpose_angles_deg
    within = sum(1 for a in angles.values() if a <= TPOSE_BONE_DEG)
    farthest = ", ".join(f"{spoken(bone)} {a:.0f}°" for bone, a in sorted(angles.items(), key=lambda x: -x[1])[:4])
    return (f"only {within} of {len(angles)} point within {TPOSE_BONE_DEG:.0f}° of their T-pose direction in the "
            f"frame read as the T-pose (the fullest of the first second; farthest off: {farthest})")


def joined_spread_mm(trial: Trial, segments: list[Segment], naming: Naming) -> dict[int, float]:
    """For each segment the nearest reading says holds several bones: how much its markers' distances to each
    other varied over the trial (the largest robust spread, `marker_sets.robust_sd_mm`, of the pairs seen together
    for a second or more), the motion the calibration measured across the joints inside it."""
    out = {}
    for u, bones in naming.held.items():
        if len(bones) < 2:
            continue
        track = segment_track(trial.frag_mm, segments[u])
        shared, spread = robust_sd_mm(track, track)
        together = (shared >= max(1, int(trial.rate_hz))) & np.isfinite(spread) & ~np.eye(len(spread), dtype=bool)
        if together.any():
            out[u] = float(np.max(spread[together]))
    return out


def _spoken_list(words: list[str]) -> str:
    """``["the waist", "the left wrist"]`` -> ``the waist and the left wrist``.

    >>> _spoken_list(["waist", "left wrist", "right wrist"])
    'the waist, the left wrist and the right wrist'
    """
    said = [f"the {w}" for w in words]
    return said[0] if len(said) == 1 else ", ".join(said[:-1]) + " and " + said[-1]


# The legs point the same way in the T-pose and are told apart only by where their joints lie: they are checked
# against the arms (told apart by their own directions) in the body's own frame, at the same instants.
CROSSED_SHARE = 0.5     # more frames with the hips crossed against the shoulders than not: the names contradict


def legs_cross_arms(names: list[str], edges: list[Edge], estimates: Estimates, frames: int) -> float | None:
    """The share of frames in which the hip named left lies right of the one named right, as seen along the line
    from the right shoulder to the left, when that is most frames (None otherwise, or without both arms and legs).
    Each frame compares joints placed in that frame, so no pose is mixed with another.

    >>> from mocap.calibrate.joints import JointEstimate
    >>> def at(x, y): return JointEstimate(np.array([[x, y, 0.0]]), 0.0, "", 0.0, 0.0, "", np.zeros(0))
    >>> names = ["upper_torso", "upper_arm_l", "upper_arm_r", "lower_torso", "thigh_l", "thigh_r"]
    >>> joints = {(0, 1): at(0, 200), (0, 2): at(0, -200), (0, 3): at(0, 0), (3, 4): at(0, -100), (3, 5): at(0, 100)}
    >>> legs_cross_arms(names, list(joints), joints, 1)
    1.0
    >>> joints[(3, 4)], joints[(3, 5)] = at(0, 100), at(0, -100)
    >>> legs_cross_arms(names, list(joints), joints, 1) is None
    True
    """
    index = {name: u for u, name in enumerate(names)}
    pairs = [("upper_arm_l", "upper_torso"), ("upper_arm_r", "upper_torso"), ("thigh_l", "lower_torso"),
             ("thigh_r", "lower_torso")]
    if not all(a in index and b in index and ((index[a], index[b]) in edges or (index[b], index[a]) in edges)
               for a, b in pairs):
        return None
    shoulder_l, shoulder_r, hip_l, hip_r = (joint_at_frames(estimates, index[a], index[b], frames) for a, b in pairs)
    together = np.isfinite(shoulder_l[:, 0]) & np.isfinite(shoulder_r[:, 0]) & np.isfinite(hip_l[:, 0]) \
        & np.isfinite(hip_r[:, 0])
    if not together.any():
        return None
    along = np.einsum("ij,ij->i", (hip_l - hip_r)[together], (shoulder_l - shoulder_r)[together])
    share = float(np.mean(along < 0))
    return share if share > CROSSED_SHARE else None


def name_tree(frag: np.ndarray, segments: list[Segment], edges: list[Edge], estimates: Estimates, reference: int,
              options: CalibrationOptions) -> Naming:
    """Bone names (`name_segments`) from the joints and markers in the T-pose; a tree with a joint never placed
    gets the infinite cost of no reading."""
    if any(not np.isfinite(joint_at_frames(estimates, a, b, frag.shape[0])[:, 0]).any() for a, b in edges):
        return Naming(None, [f"segment_{u + 1}" for u in range(len(segments))], 0, np.inf, "none")

    tpose = joints_in_tpose(frag, segments, edges, estimates, reference)

    def joint_at(a: int, b: int) -> np.ndarray:
        return tpose[(a, b)] if (a, b) in tpose else tpose[(b, a)]

    def end_markers(u: int) -> np.ndarray:
        """Segment u's markers in the frame nearest the T-pose that shows any of them."""
        track = segment_track(frag, segments[u])
        seen = np.isfinite(track[:, :, 0])
        valid = np.flatnonzero(seen.any(axis=1))
        frame = valid[np.argmin(np.abs(valid - reference))]
        return track[frame][seen[frame]]

    def distal_point(u: int) -> np.ndarray:
        return end_markers(u).mean(axis=0)

    return name_segments(edges, len(segments), joint_at, distal_point, np.array(options.up, float),
                         np.array(options.facing, float), end_markers)


def joints_in_tpose(frag: np.ndarray, segments: list[Segment], edges: list[Edge], estimates: Estimates,
                    reference: int) -> dict[Edge, np.ndarray]:
    """Each joint (every edge placed in some frame) where it was in the T-pose frame ``reference``: carried back
    to it when it was placed only in other frames, else (nothing to carry it on) where it was nearest the T-pose.

    >>> from mocap.calibrate.joints import JointEstimate
    >>> frag = np.array([[[0, 0, 0], [100, 0, 0], [0, 100, 0]], [[500, 0, 0], [500, 100, 0], [400, 0, 0]]], float)
    >>> centres = np.array([[np.nan] * 3, [500.0, 50.0, 0.0]])          # placed only after a quarter turn
    >>> joint = JointEstimate(centres, 0.0, "", 0.0, 0.0, "", np.zeros(0))
    >>> (joints_in_tpose(frag, [[[0], [1], [2]], [[0]]], [(0, 1)], {(0, 1): joint}, 0)[(0, 1)].round(6) + 0.0).tolist()
    [50.0, 0.0, 0.0]
    """
    frames = frag.shape[0]
    tracks = [segment_track(frag, segment) for segment in segments]

    def nearest_placed(a: int, b: int) -> int:
        centres = estimate_of(estimates, a, b).centres_mm
        valid = np.flatnonzero(np.isfinite(centres[:, 0]))
        return int(valid[np.argmin(np.abs(valid - reference))])

    def carried(a: int, b: int, known: dict[Edge, np.ndarray] | None) -> np.ndarray | None:
        """The joint a-b carried back to the T-pose on a or b. Without ``known``, from the frame nearest the T-pose
        it was placed in, on the points seen in both; with it, from the nearest frame that has three points in
        common with the T-pose, where the joints already in ``known`` count as seen (at those positions)."""
        centres = estimate_of(estimates, a, b).centres_mm
        nearest = nearest_placed(a, b)
        if nearest == reference:
            return centres[reference]
        for u, other in ((a, b), (b, a)):
            others = [w for w in neighbours(edges, u) if w != other]
            then = np.concatenate([tracks[u]] + [joint_at_frames(estimates, u, w, frames)[:, None] for w in others],
                                  axis=1)
            there = then[reference].copy()
            frame = nearest
            if known is not None:
                for i, w in enumerate(others, start=tracks[u].shape[1]):
                    there[i] = known.get((u, w), known.get((w, u), there[i]))
                common = (np.isfinite(then[:, :, 0]) & np.isfinite(there[:, 0])).sum(axis=1)
                usable = np.flatnonzero((common >= 3) & np.isfinite(centres[:, 0]))
                if not len(usable):
                    continue
                frame = int(usable[np.argmin(np.abs(usable - reference))])
            point = _carried(np.stack([then[frame], there]), 0, 1, centres[frame])
            if point is not None:
                return point
        return None

    # A joint placed only after the T-pose is carried back to it on a segment seen in both frames, so that a
    # bone's two ends are in one pose (an ankle taken mid-squat points the shank forwards; legs placed only after
    # the subject stepped a metre away are on no side of the body). The segment's other joints are its points
    # too: a two-marker shank is carried on its knee. A segment seen in the T-pose by fewer than three points is
    # carried on the joints already carried to it, passing the T-pose down the tree (a pelvis of two markers seen
    # there, whose waist and hips were placed only later, is carried on the waist carried on the chest).
    tpose: dict[Edge, np.ndarray] = {}
    for passes in range(len(edges) + 1):
        known = dict(tpose)     # the first pass carries on the T-pose frame's own points alone
        for a, b in edges:
            if (a, b) not in tpose:
                point = carried(a, b, known if passes else None)
                if point is not None:
                    tpose[(a, b)] = point
        if passes and len(tpose) == len(known):
            break

    for a, b in edges:
        if (a, b) not in tpose:
            tpose[(a, b)] = estimate_of(estimates, a, b).centres_mm[nearest_placed(a, b)]
    return tpose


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
