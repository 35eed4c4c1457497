"""Stage 8 of calibration: fragments linked to the wrong marker across a gap mended by the joints, and the joints
placed again without them.

    mended, info = mend_fragments(trial, body.segments, placed)
    mended.segments, mended.estimates        # the tracks moved where the joints say, the joints placed again

The joints tell the markers of a segment apart where nothing else could (`reassign`). A joint that still cannot
be placed refuses the trial.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.calibrate import joint_placement
from mocap.calibrate.joint_placement import DOUBTFUL_JOINT_MM2, Placed
from mocap.calibrate.joint_tree import Mended, Segment, estimate_of, joint_at_frames, neighbours
from mocap.calibrate.noise import Trial
from mocap.calibrate.reassign import reassign
from mocap.calibrate.refusal import Refused

WELL_FITTED_WRONG_MM = 8.0   # against joints fitted better than that alone, a fragment this far out is misplaced


@dataclass
class MendingInfo:
    moved: int                 # fragments moved to another track of their segment


def mend_fragments(trial: Trial, segments: list[Segment], placed: Placed) -> tuple[Mended, MendingInfo]:
    """Each segment's fragments moved to the tracks its joints say they belong to; refused when a joint of the
    tree was never placed."""
    frag, edges, estimates = trial.frag_mm, placed.edges, placed.estimates
    segments = list(segments)
    moved = 0
    for u in range(len(segments)):
        joints_of_u = [joint_at_frames(estimates, u, w, frag.shape[0]) for w in neighbours(edges, u)]
        segments[u], count = reassign(frag, segments[u], joints_of_u)
        if not count:
            # Then by the well-fitted joints alone (`DOUBTFUL_JOINT_MM2`): a joint misplaced by swapped markers
            # must not judge them, for against it no fragment agrees with any track; and against joints that
            # fit well, a smaller disagreement (`WELL_FITTED_WRONG_MM`) already tells a fragment of a second
            # marker linked on across a gap.
            well_fitted = [joint_at_frames(estimates, u, w, frag.shape[0]) for w in neighbours(edges, u)
                           if estimate_of(estimates, u, w).cost <= DOUBTFUL_JOINT_MM2]
            if 0 < len(well_fitted) < len(joints_of_u):
                segments[u], count = reassign(frag, segments[u], well_fitted, wrong_mm=WELL_FITTED_WRONG_MM)
        moved += count
    if moved:
        # Looked up on the module, so that a test may stand in for the estimate.
        estimates = joint_placement.joints_of_tree(frag, segments, edges, trial.reference_frame, estimates)

    unplaced = [e for e in edges if not np.isfinite(estimate_of(estimates, *e).centres_mm[:, 0]).any()]
    if unplaced:
        raise Refused(f"{len(unplaced)} joint(s) could not be placed: the segments either side were never seen "
                      "together with three of their markers in view (often one part seen in two pieces at "
                      "different times); keep every marker in view and repeat the gym motion")
    return Mended(segments, estimates), MendingInfo(moved)
