"""The tracker's gates and tolerances (reference 4.3), in one place: the labelling pass, the segment fit, inverse
kinematics and the whole-cloud search all judge points by them.

>>> from mocap.track.tolerances import GATE_MM, PRUNE_DEG
>>> GATE_MM, PRUNE_DEG
(50.0, 12.0)
"""
from __future__ import annotations

GATE_MM = 50.0              # a marker moves at most this far from its prediction (the thesis's jump threshold)
IK_GATE_MM = 150.0          # the end effector of an occluded inner segment may drift this far from its prediction
PAIR_TOL_MM = 12.0          # inter-marker distance table tolerance: noise, soft tissue, calibration error
SHELL_TOL_MM = 40.0         # distance from the joint the segment turns about, with a prediction to go by (the
                            # joint comes from the parent's own fit, which a parent with two markers may twist)
SEARCH_SHELL_TOL_MM = 12.0  # ... and without one
PRUNE_DEG = 12.0            # a hypothesis turned farther than this from the prediction is pruned (reference 4.3)
RESIDUAL_MM = 15.0          # after the fit, a marker farther than this from its model position is not its marker
SEARCH_TOL_MM = 8.0         # clique search without a prediction: a tighter distance-table tolerance
LOST_FRACTION = 0.3         # below this share of markers labelled, the body counts as lost
LOST_FRAMES = 3             # ... for this many frames in a row: search the whole cloud again
SEARCH_EVERY_FRAMES = 6     # while nothing is found, search every 6th frame (10 Hz at 60 Hz): the frame budget holds
MAX_CANDIDATES = 6          # per marker, nearest first; more only slows the combination search
MAX_CLIQUES = 30            # anchor hypotheses tried per re-initialisation
ANGLE_MM_PER_DEG = 0.2      # ranking hypotheses: a degree away from the prediction weighs like 0.2 mm of misfit
CLOSE_MM = 10.0             # a candidate this near its prediction passes without the joint-distance check
SKIP_FIT_MM = 3.0           # every marker this near its prediction: the prediction places the children well
SINGLE_GATE_MM = 30.0       # a segment seen by one marker only: that point must be this near its prediction
SMOOTHING_MM_PER_RAD = 25.0  # the final fit's pull of every joint towards its prediction: damps what few markers
                             # see (a twist)
RIVAL_MM = 20.0             # a candidate this much farther from the prediction than the nearest is dropped
REACQUIRE_MAX_TURN_DEG = 60.0   # ... and must lie within this of where the prediction put it
IK_MAX_TURN_DEG = 30.0      # inverse kinematics may turn the hidden segment this far from its prediction per frame
IK_CHILD_MAX_TURN_DEG = 10.0  # ... and its child this far from the last frame: two markers leave the child's roll
                              # about their line to the priors, and a jump is the other solution the wrist circles to
REACQUIRE_FRAMES = 3        # a segment unseen this long is looked for around its joint without the gate
