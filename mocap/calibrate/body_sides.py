"""Left and right from the body's own anatomy over the whole trial, in no posture and in no lab frame.

The tree's shape names every bone of a full body but for the mirror: which arm and which leg are the left ones.
That needs a body frame, and a knee gives one: it bends only one way, so whenever it is bent its centre lies in
front of the line from the hip to the ankle. With "up" from the hips to the shoulders, left is up × forward, and
the hip (and the shoulder) on that side is the left one. Every bent frame of either knee casts a vote; nothing
depends on how the subject stands, kneels or lies, nor on which way the lab's axes point.

    evidence = sides_from_knees(naming.names, edges, estimates, frames, rate_hz)
    evidence.legs_swapped, evidence.arms_swapped     # True, False, or None when the trial cannot tell
    evidence.missing                                 # why not, in words, when it cannot

>>> import numpy as np
>>> from mocap.calibrate.joints import JointEstimate
>>> def at(points): return JointEstimate(np.asarray(points, float), 0.0, "", 0.0, 0.0, "", np.zeros(0))
>>> bend = np.radians(np.linspace(0, 90, 40))       # standing, x forward, y left, z up; knees bend to 90 degrees
>>> def leg(y): return {"hip": [[0, y, 900]] * 40, "knee": np.c_[450 * np.sin(bend / 2), [y] * 40,
...     900 - 450 * np.cos(bend / 2)], "ankle": [[0, y, 0]] * 40}
>>> l, r = leg(100), leg(-100)
>>> names = ["upper_torso", "lower_torso", "thigh_l", "shank_l", "foot_l", "thigh_r", "shank_r", "foot_r",
...          "upper_arm_l", "upper_arm_r"]
>>> joints = {(0, 1): at([[0, 0, 1100]] * 40), (1, 2): at(l["hip"]), (2, 3): at(l["knee"]), (3, 4): at(l["ankle"]),
...           (1, 5): at(r["hip"]), (5, 6): at(r["knee"]), (6, 7): at(r["ankle"]),
...           (0, 8): at([[0, 200, 1450]] * 40), (0, 9): at([[0, -200, 1450]] * 40)}
>>> found = sides_from_knees(names, list(joints), joints, 40, 40.0)
>>> found.legs_swapped, found.arms_swapped, found.missing
(False, False, '')
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.calibrate.joint_tree import Edge, Estimates, joint_at_frames

BENT_KNEE_DEG = 20.0      # a knee bent this far puts its centre clearly in front of the hip-ankle line (~7 cm)
MIN_BENT_S = 0.25         # each knee must be bent this long (in frames where the whole leg and trunk were placed) ...
MIN_BENT_FRAMES = 10      # ... and in at least this many frames
CLEAR_SHARE = 0.8         # the share of votes one side must win, for each leg and for the arms
MIN_COSINE = 0.1            # a frame votes only if its knee's offset is not along the hips' line or the trunk


@dataclass
class SideEvidence:
    """What the bent knees say about the names' sides. ``legs_swapped`` / ``arms_swapped``: whether the legs (the
    arms) named left lie on the body's right (None: not told). ``share_left`` per voter (``knee_l``, ``knee_r``:
    the share of that knee's bent frames in which the hip named left lay left; ``shoulders``: the same for the
    shoulder named left, over every voting frame), ``bent_frames`` per knee, and ``missing``: why the trial
    could not tell (empty when it could), with ``unbent``, the knees that never bent enough."""
    legs_swapped: bool | None
    arms_swapped: bool | None
    share_left: dict[str, float] = field(default_factory=dict)
    bent_frames: dict[str, int] = field(default_factory=dict)
    missing: str = ""
    unbent: list[str] = field(default_factory=list)

    @property
    def told(self) -> bool:
        """Whether the legs' and the arms' sides are both known."""
        return self.legs_swapped is not None and self.arms_swapped is not None

    def swap(self, names: list[str]) -> list[str]:
        """``names`` with the legs' and arms' sides exchanged where the knees say they are the wrong way round.

        >>> SideEvidence(True, False).swap(["thigh_l", "shank_r", "upper_arm_l", "head"])
        ['thigh_r', 'shank_l', 'upper_arm_l', 'head']
        """
        legs = ("thigh", "shank", "foot")
        arms = ("upper_arm", "forearm", "hand")
        out = []
        for name in names:
            base, side = name[:-2], name[-2:]
            flip = side in ("_l", "_r") and ((base in legs and self.legs_swapped)
                                               or (base in arms and self.arms_swapped))
            out.append(base + {"_l": "_r", "_r": "_l"}[side] if flip else name)
        return out


def sides_from_knees(names: list[str], edges: list[Edge], estimates: Estimates, frames: int,
                     rate_hz: float) -> SideEvidence:
    """The sides of the legs and arms of a tree named as a full body (``names`` per segment), from every frame
    in which a knee was bent (`BENT_KNEE_DEG`) and its hip, ankle, the other hip and the shoulders were placed.
    A side is told only when both knees were bent long enough (`MIN_BENT_S`, `MIN_BENT_FRAMES`) and each knee's
    votes, and the shoulders' over all of them, agree by `CLEAR_SHARE`."""
    index = {name: u for u, name in enumerate(names)}
    placed = {(a, b) for a, b in edges} | {(b, a) for a, b in edges}

    def has(a: str, b: str) -> bool:
        return a in index and b in index and (index[a], index[b]) in placed

    def joint(a: str, b: str) -> np.ndarray:
        """The joint between the segments named a and b per frame; NaN throughout when the tree has none."""
        return joint_at_frames(estimates, index[a], index[b], frames) if has(a, b) else np.full((frames, 3), np.nan)

    lacking = [what for what, (a, b) in (("hips", ("lower_torso", "thigh")), ("knees", ("thigh", "shank")),
                                         ("ankles", ("shank", "foot")), ("shoulders", ("upper_torso", "upper_arm")))
               if not all(has(a if a.endswith("torso") else f"{a}_{s}", f"{b}_{s}") for s in "lr")]
    hips = {s: joint("lower_torso", f"thigh_{s}") for s in "lr"}
    knees = {s: joint(f"thigh_{s}", f"shank_{s}") for s in "lr"}
    ankles = {s: joint(f"shank_{s}", f"foot_{s}") for s in "lr"}
    shoulders = {s: joint("upper_torso", f"upper_arm_{s}") for s in "lr"}
    if lacking:
        return SideEvidence(None, None, missing=f"the tree has no {' or '.join(lacking)} to read the body's sides by")
    elbows = {s: joint(f"upper_arm_{s}", f"forearm_{s}") for s in "lr"}
    wrists = {s: joint(f"forearm_{s}", f"hand_{s}") for s in "lr"}
    legs_mm = [_length_mm(hips[s], knees[s], ankles[s]) for s in "lr"]
    arms_mm = [_length_mm(shoulders[s], elbows[s], wrists[s]) for s in "lr"]
    if np.isfinite(legs_mm).any() and np.isfinite(arms_mm).any() and np.nanmax(legs_mm) <= np.nanmin(arms_mm):
        # Only a tree hung together wrongly (arms read as legs) votes consistently with limbs the wrong way round.
        return SideEvidence(None, None, missing=f"the limbs read as legs ({' and '.join(f'{x:.0f}' for x in legs_mm)}"
                            f" mm hip to ankle) are no longer than those read as arms ("
                            f"{' and '.join(f'{x:.0f}' for x in arms_mm)} mm shoulder to wrist), so the body's "
                            "frame cannot be read from them")
    hip_l, hip_r, shoulder_l, shoulder_r = hips["l"], hips["r"], shoulders["l"], shoulders["r"]
    up = (shoulder_l + shoulder_r) / 2 - (hip_l + hip_r) / 2          # NaN where any of the four was not placed
    across_hips, across_shoulders = hip_l - hip_r, shoulder_l - shoulder_r
    need = max(MIN_BENT_FRAMES, int(np.ceil(MIN_BENT_S * rate_hz)))
    out = SideEvidence(None, None)
    hip_votes: dict[str, np.ndarray] = {}
    shoulder_votes: list[np.ndarray] = []
    for side in "lr":
        hip, knee, ankle = hips[side], knees[side], ankles[side]
        thigh, shank = knee - hip, ankle - knee
        with np.errstate(invalid="ignore", divide="ignore"):
            lengths = np.linalg.norm(thigh, axis=1) * np.linalg.norm(shank, axis=1)
            cosine = np.einsum("ij,ij->i", thigh, shank) / lengths
            bent = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))) > BENT_KNEE_DEG
            line = ankle - hip
            along = np.einsum("ij,ij->i", knee - hip, line) / np.einsum("ij,ij->i", line, line)
            ahead = knee - (hip + along[:, None] * line)       # forward, whatever the posture
            frame_ok = bent & np.isfinite(up[:, 0]) & np.isfinite(across_hips[:, 0]) & np.isfinite(ahead[:, 0])
            left = np.cross(up, ahead)                          # the body's left, scaled
            hip_cos = _cosine(left, across_hips)
            shoulder_cos = _cosine(left, across_shoulders)
        voting = frame_ok & (np.abs(hip_cos) > MIN_COSINE)
        out.bent_frames[f"knee_{side}"] = int(voting.sum())
        if voting.sum() < need:
            out.unbent.append(f"knee_{side}")
            continue
        hip_votes[side] = hip_cos[voting] > 0
        out.share_left[f"knee_{side}"] = round(float(np.mean(hip_votes[side])), 3)
        firm = voting & (np.abs(shoulder_cos) > MIN_COSINE)
        shoulder_votes.append(shoulder_cos[firm] > 0)
    if out.unbent:
        which = " and ".join(("the left knee", "the right knee")["lr".index(k[-1])] for k in out.unbent)
        out.missing = (f"{which} never bent past {BENT_KNEE_DEG:.0f}° for {MIN_BENT_S:g} s with the hips, ankles "
                       f"and shoulders placed ({', '.join(f'{k} {n} frames' for k, n in out.bent_frames.items())}; "
                       f"{need} needed), so left could not be told from right; bend both knees once in the trial")
        return out
    shares = [out.share_left[f"knee_{s}"] for s in "lr"]
    verdicts = {_verdict(share) for share in shares}
    if len(verdicts) != 1 or None in verdicts:
        out.missing = (f"the knees disagree on which hip is the left one (the hip named left lay left in "
                       f"{shares[0]:.0%} of the left knee's bent frames and {shares[1]:.0%} of the right's; "
                       f"{CLEAR_SHARE:.0%} needed), so left could not be told from right")
        return out
    out.legs_swapped = not verdicts.pop()
    votes = np.concatenate(shoulder_votes)
    share = float(np.mean(votes)) if len(votes) else 0.5
    out.share_left["shoulders"] = round(share, 3)
    if len(votes) < need or _verdict(share) is None:
        out.missing = (f"the shoulder named left lay left in {share:.0%} of {len(votes)} frames with a knee bent "
                       f"({CLEAR_SHARE:.0%} of {need} needed), so the arms' sides could not be told")
        return out
    out.arms_swapped = share < CLEAR_SHARE
    return out


def _length_mm(*chain: np.ndarray) -> float:
    """The median over frames of a chain of joints' length (hip, knee, ankle); NaN when it was never placed.

    >>> _length_mm(np.zeros((2, 3)), np.array([[0, 0, 400.0]] * 2), np.array([[0, 300, 400.0]] * 2))
    700.0
    """
    steps = [np.linalg.norm(b - a, axis=1) for a, b in zip(chain, chain[1:], strict=False)]
    total = np.sum(steps, axis=0)
    return float(np.nanmedian(total)) if np.isfinite(total).any() else float("nan")


def _verdict(share: float) -> bool | None:
    """True when the joints named left clearly lie left, False when clearly right, None when unclear."""
    return True if share >= CLEAR_SHARE else False if share <= 1 - CLEAR_SHARE else None


def _cosine(left: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Per frame, the cosine of the angle between the body's left and the line ``across`` (from the joint named
    right to the one named left): positive when the joint named left lies on the left."""
    return np.einsum("ij,ij->i", left, across) / (np.linalg.norm(left, axis=1) * np.linalg.norm(across, axis=1))
