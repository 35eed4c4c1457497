"""The study's measures (reference 7.5.1.4), in one place: the mini-games, the baselines, the report and the progress
screen all compute them here, so a figure means the same wherever it is shown.

- Walking speed: the time-weighted mean over the whole Temple of Magupta game (:func:`mean_over_time`).
- Reach: per reach, the wrist's maximum height, found where its vertical velocity crosses zero between the reach's
  start and end (:func:`reach_peaks`); a session's figure is the mean of those maxima, per arm.
- Cervical range of motion: the arc of each movement carried from one side through neutral to the other
  (:func:`swing_arcs`); a session's figure is the mean arc ("the axial rotation from left to right").
- Per week: mean, SD and count (:func:`weekly_means`); clinically relevant progress: the first session at least
  :data:`CLINICAL_PROGRESS` (15 %) over the first one (:func:`first_clinical_progress`).

**Through neutral.** A swing runs from one extreme of the angle to the next: an extreme is confirmed once the angle
has come back from it by the hysteresis (:data:`HYSTERESIS_SHARE` of the required arc, at least
:data:`MIN_HYSTERESIS_DEG`), so noise makes no extremes. A swing counts as an arc of ``min_arc_deg`` when its two
extremes lie on opposite sides of neutral, each at least :data:`NEUTRAL_SHARE` (a quarter) of ``min_arc_deg`` from
it, and they are at least ``min_arc_deg`` apart. A one-sided turn, however far, is no arc; an asymmetric one
(40 deg left, 70 deg right) is.

>>> import numpy as np
>>> t = np.arange(0, 6, 1 / 60)
>>> no = 60 * np.sin(2 * np.pi * t / 6)                       # left 60, right 60, back: one arc of 120 deg
>>> [round(a.arc_deg) for a in swing_arcs(t, no, min_arc_deg=95)]
[120]
>>> swing_arcs(t, np.clip(no, 0, None), min_arc_deg=50)      # to one side and back: no arc at all
[]
>>> z = 0.8 + 1.1 * np.clip(np.sin(np.pi * t / 3), 0, None)  # one reach up to 1.9 m and down
>>> [(round(p.t_s, 2), round(p.height_m, 3)) for p in reach_peaks(t, np.r_[z[:-1], 0.8], start_above_m=1.05)]
[(1.5, 1.9)]
>>> mean_over_time([0, 1, 4], [2.0, 4.0, 4.0])                # 1 s from 2 to 4, then 3 s at 4
3.75
>>> first_clinical_progress([(1, 100.0), (2, 110.0), (3, 116.0)])
3
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import butter, filtfilt, find_peaks

from mocap.parameters.smoothness import log_dimensionless_jerk, sparc

CLINICAL_PROGRESS = 0.15      # 15 % over the first session counts as clinically relevant (reference 7.5.2)
NEUTRAL_SHARE = 0.25          # each extreme of an arc at least this share of the required arc beyond neutral
HYSTERESIS_SHARE = 0.10       # an extreme is confirmed when the angle comes back this share of the required arc ...
MIN_HYSTERESIS_DEG = 3.0      # ... but never less than this (measurement noise is about a degree)
REACH_START_ABOVE_REST_M = 0.25   # a reach starts when the wrist rises this far above its resting height
VELOCITY_CUTOFF_HZ = 4.0      # a swing's angle is low-passed here before its velocity is taken (head movements
                              # of the game last 0.5-3 s; their peak speed moves less than 2 % at this cut-off)


def _arrays(times_s: Sequence[float], values: Sequence[Any], what: str) -> tuple[np.ndarray, np.ndarray]:
    """Times and values as float arrays (None becomes NaN); the times must not decrease."""
    t = np.asarray(times_s, dtype=float)
    v = np.array([np.nan if x is None else float(x) for x in values], dtype=float)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError(f"{what}: {len(t)} times for {len(v)} values; give one time per value")
    if len(t) > 1 and np.any(np.diff(t[np.isfinite(t)]) < 0):
        raise ValueError(f"{what}: the times go backwards; give the samples in the order they were taken")
    return t, v


# --- walking speed ---------------------------------------------------------------------------------------------
def mean_over_time(times_s: Sequence[float], values: Sequence[float | None]) -> float | None:
    """The time-weighted mean of a sampled signal (trapezoids between neighbouring samples).

    NaN or None samples are gaps: no interval touching one counts. With no interval left (one sample, or all
    samples isolated by gaps) it is the plain mean of what there is; None when nothing is left at all.

    >>> mean_over_time([0, 1, 2, 10], [3.0, None, 3.0, 5.0])    # the gap is skipped, 8 s from 3 to 5 remain
    4.0
    >>> mean_over_time([0.0], [float("nan")]) is None
    True
    """
    t, v = _arrays(times_s, values, "mean_over_time")
    ok = np.isfinite(v) & np.isfinite(t)
    if not ok.any():
        return None
    both = ok[:-1] & ok[1:]
    dt = np.diff(t)[both]
    if len(dt) == 0 or dt.sum() <= 0:
        return float(np.mean(v[ok]))
    area = float(np.sum(0.5 * (v[:-1] + v[1:])[both] * dt))
    return area / float(dt.sum())


# --- reaches ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReachPeak:
    t_s: float             # when the wrist's vertical velocity crossed zero at the top
    height_m: float        # the wrist's height there (the unit of the heights given)
    start_s: float         # the last sample below the start height before the reach ...
    end_s: float           # ... and the first one below it after


def _vertex(t: np.ndarray, h: np.ndarray, k: int) -> tuple[float, float]:
    """Where the velocity is zero near sample ``k``: the vertex of the parabola through its neighbours (a flat top
    keeps its middle sample)."""
    if 0 < k < len(h) - 1 and h[k - 1] < h[k] > h[k + 1]:
        a, b, c = np.polyfit(t[k - 1:k + 2] - t[k], h[k - 1:k + 2], 2)
        if a < 0:
            shift = float(np.clip(-b / (2 * a), t[k - 1] - t[k], t[k + 1] - t[k]))
            return float(t[k] + shift), float(np.polyval((a, b, c), shift))
    return float(t[k]), float(h[k])


def reach_peaks(times_s: Sequence[float], heights_m: Sequence[float | None], start_above_m: float) -> list[ReachPeak]:
    """Each reach's maximum: a reach runs while the wrist is above ``start_above_m``; its maximum is the highest point
    where the vertical velocity crosses zero (a local maximum, the middle of a flat top), refined between samples.

    A reach cut off by the start or end of the samples has no start or end and is not counted. NaN heights (the
    wrist not seen) are left out.

    >>> t = [0, 1, 2, 3, 4, 5, 6]
    >>> [(p.t_s, p.height_m) for p in reach_peaks(t, [0.8, 1.5, 2.0, 2.0, 2.0, 1.5, 0.8], start_above_m=1.0)]
    [(3.0, 2.0)]
    >>> reach_peaks(t, [0.8, 1.5, 2.0, 2.1, 2.2, 2.3, 2.4], start_above_m=1.0)    # still going up: no end yet
    []
    """
    t, h = _arrays(times_s, heights_m, "reach_peaks")
    seen = np.isfinite(h) & np.isfinite(t)
    t, h = t[seen], h[seen]
    above = h > start_above_m
    edges = np.diff(above.astype(int))
    starts = np.flatnonzero(edges == 1)           # the last sample below before each reach
    ends = np.flatnonzero(edges == -1) + 1        # the first sample below after it
    peaks = []
    for first in starts:
        after = ends[ends > first]
        if len(after) == 0:
            break
        last = int(after[0])
        segment = h[first:last + 1]
        tops, _ = find_peaks(segment)             # local maxima: where the velocity goes from + to -
        if len(tops) == 0:                        # cannot happen for a run above its ends; kept for safety
            continue
        k = int(first + tops[np.argmax(segment[tops])])
        peak_s, peak_h = _vertex(t, h, k)
        peaks.append(ReachPeak(peak_s, peak_h, float(t[first]), float(t[last])))
    return peaks


# --- head movements --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Arc:
    """One swing of the head on one axis, from one extreme to the next."""

    start_s: float
    end_s: float
    from_deg: float
    to_deg: float
    arc_deg: float
    peak_dps: float
    smoothness: float       # log dimensionless jerk of the angular speed (closer to 0 is smoother; NaN if too short)
    sparc: float = float("nan")   # spectral arc length of the same speed: less sensitive to noise (closer to 0 ...)


def hysteresis_for(min_arc_deg: float) -> float:
    """How far the angle must come back before an extreme counts, for a required arc of ``min_arc_deg``."""
    return max(MIN_HYSTERESIS_DEG, HYSTERESIS_SHARE * float(min_arc_deg))


def crosses_neutral(from_deg: float, to_deg: float, arc_deg: float) -> bool:
    """Whether a swing goes from one side to the other, each extreme at least :data:`NEUTRAL_SHARE` of ``arc_deg``
    from neutral, however large the swing itself (a patient's honest 110 deg under a 130 deg pipe).

    >>> crosses_neutral(-40, 70, 130), crosses_neutral(-20, 70, 130)
    (True, False)
    """
    side = NEUTRAL_SHARE * float(arc_deg)
    return from_deg * to_deg < 0 and min(abs(from_deg), abs(to_deg)) >= side


def through_neutral(from_deg: float, to_deg: float, min_arc_deg: float) -> bool:
    """Whether a swing between these extremes is carried from one side through neutral to the other by the arc.

    >>> through_neutral(-40, 70, 95), through_neutral(-10, 90, 95), through_neutral(0, 100, 95)
    (True, False, False)
    """
    return crosses_neutral(from_deg, to_deg, min_arc_deg) and abs(to_deg - from_deg) >= float(min_arc_deg)


def _arc(times: list[float], angles: list[float]) -> Arc:
    """One swing's record. The angle is resampled evenly (the game's frames are not) and low-passed (zero-phase
    Butterworth, :data:`VELOCITY_CUTOFF_HZ`, as biomechanics filters kinematics before differentiating): a plain
    difference of two frames turns a degree of tracker noise at 60 Hz into 60 deg/s."""
    t, a = np.asarray(times), np.asarray(angles)
    peak_dps, smoothness, spectral = 0.0, float("nan"), float("nan")
    if len(t) > 1 and t[-1] > t[0]:
        rate_hz = (len(t) - 1) / (t[-1] - t[0])
        even = np.interp(np.linspace(t[0], t[-1], len(t)), t, a)
        if len(t) > 9 and rate_hz > 2 * VELOCITY_CUTOFF_HZ:
            b, a_ = butter(2, VELOCITY_CUTOFF_HZ / (rate_hz / 2))
            even = filtfilt(b, a_, even, padtype="odd")
        velocity = np.gradient(even, 1.0 / rate_hz) if len(t) > 2 else np.full(2, (a[1] - a[0]) * rate_hz)
        peak_dps = float(np.max(np.abs(velocity)))
        smoothness = log_dimensionless_jerk(np.abs(velocity), rate_hz)
        spectral = sparc(np.abs(velocity), rate_hz)
    return Arc(float(t[0]), float(t[-1]), float(a[0]), float(a[-1]), float(abs(a[-1] - a[0])), peak_dps, smoothness,
               spectral)


class SwingTracker:
    """Swings of one angle, sample by sample: the game sounds a pipe on the frame a swing qualifies.

    ``update`` returns (whether the current swing has just qualified as an arc of ``min_arc_deg`` through neutral,
    a swing that was just confirmed complete); ``finish`` closes the last one.

    >>> tracker = SwingTracker(min_arc_deg=60)
    >>> events = [tracker.update(k / 10, 40 * math.sin(k / 10)) for k in range(63)]   # left 40, right 40
    >>> [k / 10 for k, (qualified, _) in enumerate(events) if qualified]     # 60 deg from the left extreme
    [3.7]
    >>> [(round(s.from_deg), round(s.to_deg)) for _, s in events if s], round(tracker.finish().to_deg)
    ([(0, 40), (40, -40)], -3)
    """

    def __init__(self, min_arc_deg: float, hysteresis_deg: float | None = None) -> None:
        if not min_arc_deg > 0:
            raise ValueError(f"min_arc_deg must be above 0, not {min_arc_deg}")
        self.min_arc_deg = float(min_arc_deg)
        self.hysteresis_deg = hysteresis_for(min_arc_deg) if hysteresis_deg is None else float(hysteresis_deg)
        self._times: list[float] = []          # samples from the last extreme (index 0) on
        self._angles: list[float] = []
        self._direction = 0                    # +1 rising towards a maximum, -1 falling, 0 not yet known
        self._extreme = 0                      # index of the running extreme (a candidate, not yet confirmed)
        self._low = self._high = 0             # while the direction is unknown: the lowest and highest sample
        self.qualified = False                 # the current swing has qualified

    @property
    def swing(self) -> tuple[float, float] | None:
        """(from_deg, farthest so far) of the swing under way, or None before the first extreme."""
        if self._direction == 0 or not self._angles:
            return None
        return self._angles[0], self._angles[self._extreme]

    def update(self, time_s: float, angle_deg: float | None) -> tuple[bool, Arc | None]:
        if angle_deg is None or not math.isfinite(angle_deg) or (self._times and time_s <= self._times[-1]):
            return False, None
        self._times.append(float(time_s))
        self._angles.append(float(angle_deg))
        k, angle = len(self._angles) - 1, float(angle_deg)
        done = None
        if self._direction == 0:
            if angle < self._angles[self._low]:
                self._low = k
            if angle > self._angles[self._high]:
                self._high = k
            if angle - self._angles[self._low] >= self.hysteresis_deg:
                self._start(self._low, +1)
            elif self._angles[self._high] - angle >= self.hysteresis_deg:
                self._start(self._high, -1)
        elif (angle - self._angles[self._extreme]) * self._direction > 0:
            self._extreme = k
        elif (self._angles[self._extreme] - angle) * self._direction >= self.hysteresis_deg:
            done = _arc(self._times[:self._extreme + 1], self._angles[:self._extreme + 1])
            self._start(self._extreme, -self._direction)
        qualified = False
        swing = self.swing
        if swing is not None and not self.qualified and through_neutral(*swing, self.min_arc_deg):
            self.qualified = qualified = True
        return qualified, done

    def _start(self, extreme: int, direction: int) -> None:
        """A confirmed extreme: the next swing starts there and runs in ``direction``."""
        self._times, self._angles = self._times[extreme:], self._angles[extreme:]
        self._direction = direction
        self._extreme = len(self._angles) - 1       # the farthest since that extreme (see update) is the latest
        self.qualified = False

    def finish(self) -> Arc | None:
        """The swing under way, ended at its farthest point (the samples stop there); None if there is none."""
        if self._direction == 0 or self._extreme == 0:
            return None
        arc = _arc(self._times[:self._extreme + 1], self._angles[:self._extreme + 1])
        self._times, self._angles, self._direction = [], [], 0
        self._low = self._high = self._extreme = 0
        self.qualified = False
        return arc


def swings(times_s: Sequence[float], angles_deg: Sequence[float | None], min_arc_deg: float,
           hysteresis_deg: float | None = None) -> list[Arc]:
    """Every swing from one extreme to the next (through neutral or not), the hysteresis set by ``min_arc_deg``."""
    t, a = _arrays(times_s, angles_deg, "swings")
    tracker = SwingTracker(min_arc_deg, hysteresis_deg)
    out = [done for time_s, angle in zip(t, a, strict=True) if (done := tracker.update(time_s, angle)[1])]
    last = tracker.finish()
    return out + ([last] if last is not None else [])


def swing_arcs(times_s: Sequence[float], angles_deg: Sequence[float | None], min_arc_deg: float) -> list[Arc]:
    """The swings carried from one side through neutral to the other by at least ``min_arc_deg`` (see the module).

    >>> t = np.arange(0, 8, 0.05)
    >>> lopsided = np.interp(t, [0, 2, 4, 6, 8], [0, 40, -70, 40, 0])       # 40 left, 70 right: arcs of 110
    >>> [(round(a.from_deg), round(a.to_deg), round(a.arc_deg)) for a in swing_arcs(t, lopsided, 95)]
    [(40, -70, 110), (-70, 40, 110)]
    """
    return [s for s in swings(times_s, angles_deg, min_arc_deg) if through_neutral(s.from_deg, s.to_deg, min_arc_deg)]


# --- sessions and weeks ----------------------------------------------------------------------------------------
def weekly_means(points: Iterable[tuple[str, float | None]]) -> list[tuple[str, float, float, int]]:
    """(week, mean, SD, n) per week label, in the order the weeks first appear; the SD is the sample SD (n - 1;
    NaN for a week of one). None and NaN values are left out, and a week with none at all too.

    >>> weekly_means([("2026-W03", 3.0), ("2026-W03", 5.0), ("2026-W04", 4.0), ("2026-W04", None)])
    [('2026-W03', 4.0, 1.4142135623730951, 2), ('2026-W04', 4.0, nan, 1)]
    """
    groups: dict[str, list[float]] = {}
    for week, value in points:
        groups.setdefault(week, [])
        if value is not None and math.isfinite(float(value)):
            groups[week].append(float(value))
    return [(week, float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else float("nan"), len(v))
            for week, v in groups.items() if v]


def first_clinical_progress(points: Sequence[tuple[int, float]]) -> int | None:
    """The first session whose value is at least :data:`CLINICAL_PROGRESS` above the first one's (None if none is,
    or if the first value is not above 0)."""
    if not points or points[0][1] <= 0:
        return None
    first = points[0][1]
    return next((n for n, v in points[1:] if v >= first * (1 + CLINICAL_PROGRESS)), None)
