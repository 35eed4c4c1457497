"""The `linking` stage's tracker: anonymous points linked frame to frame into fragments (the thesis's marker sets).

Each open fragment predicts its next position with double exponential smoothing (LaViola 2003; reference 3.1.6);
the frame's points are assigned to predictions by minimum total distance (`scipy.optimize.linear_sum_assignment`).
A point farther than the jump threshold (50 mm) from every prediction starts a new fragment, and the first and last
1/20 s of a fragment that starts or ends mid-trial are dropped: reconstruction "jumps" there (reference 4.2.1).

>>> import numpy as np
>>> t = np.arange(120) / 60.0
>>> a = np.stack([1000 * t, 0 * t, 0 * t], axis=1)
>>> b = a + [0, 300, 0]
>>> cloud = np.stack([a, b], axis=1)
>>> cloud[::2] = cloud[::2, ::-1]                     # the tracker's channel order changes every frame
>>> fragments = track_fragments(cloud, 60.0)
>>> fragments.count, bool(np.allclose(np.nanstd(fragments.positions_mm[:, :, 1], axis=0), 0))
(2, True)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

JUMP_MM = 50.0          # a marker may not move farther than this from its prediction between two frames
JUMP_HOLD_S = 1 / 20    # the uncertain stretch at each end of an interrupted trajectory
DESP_ALPHA = 0.5        # smoothing weight; 0.5 follows limb accelerations at 60 Hz without lag
# Within the 50 mm a marker that vanishes can hand its trajectory to a neighbour that appears in the same frame;
# a step much larger than the trajectory's own recent prediction error is refused as well.
GATE_FLOOR_MM = 15.0
GATE_ERROR_FACTOR = 6.0
# A handover the gate let through moves the point by STEP_MM or more beyond what the velocities over the
# STEP_CONTEXT frames either side explain.
STEP_MM = 15.0
STEP_CONTEXT = 3


@dataclass
class Fragments:
    """Trajectory pieces: ``positions_mm`` (frames, fragments, 3), NaN outside each piece."""
    positions_mm: np.ndarray
    source_channel: np.ndarray    # (frames, fragments): which input channel each point came from, -1 if none

    @property
    def count(self) -> int:
        return self.positions_mm.shape[1]

    def present(self) -> np.ndarray:
        return np.isfinite(self.positions_mm[:, :, 0])


def track_fragments(points_mm: np.ndarray, rate_hz: float, jump_mm: float = JUMP_MM,
                    hold_s: float = JUMP_HOLD_S, alpha: float = DESP_ALPHA) -> Fragments:
    """Link a point cloud (frames, channels, 3; NaN in empty channels) into fragments."""
    frames = points_mm.shape[0]
    hold = int(np.ceil(hold_s * rate_hz - 1e-9))
    gain = alpha / (1 - alpha)
    open_ids: list[int] = []
    s1: list[np.ndarray] = []
    s2: list[np.ndarray] = []
    errors: list[float] = []
    starts: list[int] = []
    tracks: list[list[np.ndarray]] = []
    channels: list[list[int]] = []
    ends: list[int] = []
    for f in range(frames):
        valid = np.flatnonzero(np.isfinite(points_mm[f]).all(axis=1))
        observed = points_mm[f, valid]
        matched_obs = np.zeros(len(valid), dtype=bool)
        still_open: list[int] = []
        if open_ids and len(valid):
            prediction = np.array([(2 + gain) * s1[k] - (1 + gain) * s2[k] for k in range(len(open_ids))])
            cost = np.linalg.norm(prediction[:, None, :] - observed[None, :, :], axis=2)
            gate = np.minimum(jump_mm, np.maximum(GATE_FLOOR_MM, GATE_ERROR_FACTOR * np.array(errors)))
            allowed = cost < gate[:, None]
            rows, cols = linear_sum_assignment(np.where(allowed, cost, 1e9))
            keep = allowed[rows, cols]
            assigned = dict(zip(rows[keep], cols[keep], strict=True))
        else:
            assigned = {}
        next_s1, next_s2, next_errors = [], [], []
        for k, track_id in enumerate(open_ids):
            if k in assigned:
                c = assigned[k]
                p = observed[c]
                matched_obs[c] = True
                tracks[track_id].append(p)
                channels[track_id].append(int(valid[c]))
                a1 = alpha * p + (1 - alpha) * s1[k]
                next_s1.append(a1)
                next_s2.append(alpha * a1 + (1 - alpha) * s2[k])
                next_errors.append(0.8 * errors[k] + 0.2 * float(np.linalg.norm(p - prediction[k])))
                still_open.append(track_id)
            else:
                ends[track_id] = f
        for c in np.flatnonzero(~matched_obs):
            p = observed[c]
            track_id = len(tracks)
            tracks.append([p])
            channels.append([int(valid[c])])
            starts.append(f)
            ends.append(frames)
            still_open.append(track_id)
            next_s1.append(p.copy())
            next_s2.append(p.copy())
            next_errors.append(jump_mm / GATE_ERROR_FACTOR)     # a new trajectory has no history yet
        open_ids, s1, s2, errors = still_open, next_s1, next_s2, next_errors
    positions = np.full((frames, len(tracks), 3), np.nan)
    source = np.full((frames, len(tracks)), -1, dtype=int)
    for k, (start, end, track) in enumerate(zip(starts, ends, tracks, strict=True)):
        positions[start:end, k] = np.array(track)
        source[start:end, k] = channels[k]
        # Positions near an interruption are unreliable: drop them rather than corrupt later steps.
        if start > 0:
            positions[start:start + hold, k] = np.nan
            source[start:start + hold, k] = -1
        if end < frames:
            positions[max(start, end - hold):end, k] = np.nan
            source[max(start, end - hold):end, k] = -1
    keep = np.isfinite(positions[:, :, 0]).any(axis=0)
    return Fragments(positions[:, keep], source[:, keep])


def split_handovers(fragments: Fragments, rate_hz: float) -> Fragments:
    """Cut fragments where they took over a neighbouring marker's trajectory.

    Two markers a few centimetres apart, one vanishing as the other reappears, can pass the gate: the fragment then
    carries two markers in turn, and everything after (marker sets, segments) would mix them. A handover moves
    the point by the distance between the two markers in one frame, on top of the motion the frames either side
    show; a joint that stops or turns sharply changes the velocity instead, by at most the velocities themselves.
    So a step counts when what the velocities before and after do not explain exceeds `STEP_MM`. Cuts drop the
    frames next to them, where the exact frame of the step is uncertain.

    >>> import numpy as np
    >>> t = np.arange(240) / 60.0
    >>> a = np.stack([100 * np.sin(t), 0 * t, 0 * t], axis=1) + np.random.default_rng(0).normal(size=(240, 3))
    >>> cloud = np.stack([a, a + [40, 0, 0]], axis=1)
    >>> cloud[120:, 0] = cloud[120:, 1]; cloud[120:, 1] = np.nan       # 0 takes over 1's trajectory
    >>> split_handovers(Fragments(cloud, np.zeros(cloud.shape[:2], int)), 60.0).count
    3
    """
    positions = fragments.positions_mm
    present = np.isfinite(positions[:, :, 0])
    k = STEP_CONTEXT
    hold = max(1, int(np.ceil(JUMP_HOLD_S * rate_hz - 1e-9)))
    cuts: dict[int, list[int]] = {}
    for f in range(positions.shape[1]):
        frames = np.flatnonzero(present[:, f])
        if len(frames) < 2 * k + 2:
            continue
        step = np.diff(positions[frames, f], axis=0)                 # step[j]: from sample j to j + 1
        j = np.arange(k, len(step) - k)
        contiguous = (frames[j + k + 1] - frames[j - k]) == 2 * k + 1
        before = np.mean([step[j - m] for m in range(1, k + 1)], axis=0)
        after = np.mean([step[j + m] for m in range(1, k + 1)], axis=0)
        unexplained = np.linalg.norm(step[j] - (before + after) / 2, axis=1)
        turn = np.linalg.norm(before - after, axis=1) / 2
        flagged = np.flatnonzero(contiguous & (unexplained - turn > STEP_MM))
        # A step disturbs the velocities next to it too: of each run of flagged frames, cut at the largest.
        for run in np.split(flagged, np.flatnonzero(np.diff(flagged) > k) + 1) if len(flagged) else []:
            cuts.setdefault(f, []).append(int(frames[j[run[np.argmax(unexplained[run])]] + 1]))
    if not cuts:
        return fragments
    pieces_pos, pieces_src = [], []
    for f in range(positions.shape[1]):
        bounds = [0] + cuts.get(f, []) + [len(positions)]
        for start, end in zip(bounds[:-1], bounds[1:], strict=True):
            lo, hi = (start + hold if start > 0 else 0), (end - hold if end < len(positions) else end)
            if hi <= lo or not present[lo:hi, f].any():
                continue
            pos = np.full((len(positions), 3), np.nan)
            src = np.full(len(positions), -1)
            pos[lo:hi] = positions[lo:hi, f]
            src[lo:hi] = fragments.source_channel[lo:hi, f]
            pieces_pos.append(pos)
            pieces_src.append(src)
    return Fragments(np.stack(pieces_pos, axis=1), np.stack(pieces_src, axis=1))
