"""A simulated standing subject pointing with one arm, for the tests and the benchmark (no tracker, no window).

The subject stands at the origin facing +y (game axes, metres) with anthropometric proportions of ``height_m``
(Winter's segment lengths: eye at 0.936 H, shoulder at 0.818 H and 0.129 H to the side, shoulder to wrist 0.332 H).
At rest the pointing arm's elbow is bent: the hand is in front of the hip, below the shoulder.

A reach is a **minimum-jerk** movement (Flash & Hogan 1985: ``x(τ) = x0 + (x1 - x0)(10τ³ - 15τ⁴ + 6τ⁵)``) whose
duration follows **Fitts' law** in the hand's own space, ``MT = a + b log2(D / W + 1)``: ``D`` is the hand's path
and ``W`` the width of the hand region that puts the technique's cursor on the target (the target's diameter over
the technique's largest local gain, so Go-Go's stretched arm makes a far target small for the hand). The primary
movement ends off the aim point by an overshoot along the path (mean and spread as fractions of ``D``) plus
isotropic noise whose standard deviation is a fraction of ``D`` (noise that scales with distance). The subject sees
what the technique highlights and, ``reaction_s`` after a movement ends on the wrong thing (or nothing), makes a
corrective submovement of its own Fitts duration and noise. Physiological tremor (8-12 Hz, ``tremor_mm`` RMS per
axis) and a slow postural sway of the whole body are added throughout. A hand never goes beyond the arm's length.

    >>> import numpy as np
    >>> from game.interaction import DwellSelector, Target, make_technique
    >>> technique, dwell = make_technique("virtual_hand"), DwellSelector(dwell_s=1.0)
    >>> subject = StandingSubject()
    >>> target = Target("button", subject.shoulder_m + [0.0, 0.45, 0.05], 0.06)
    >>> trial = PointingTrial(SimulatedArm(np.random.default_rng(1), subject), technique, target, [target])
    >>> selected = None
    >>> while selected is None and trial.time_s < 6.0:
    ...     body = trial.frame()
    ...     hovered = technique.hovered(body, [target])
    ...     selected = dwell.update(hovered, trial.dt_s)
    ...     trial.see(hovered)
    >>> selected, 1.0 < trial.time_s < 3.5
    ('button', True)

:meth:`SimulatedArm.pass_over` is the other movement: one smooth sweep from the rest pose through a point (over a
target) to a goal, without stopping on the way.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from game.interaction.body import BodyFrame, Target
from game.interaction.techniques import Technique


def minimum_jerk(tau: np.ndarray | float) -> np.ndarray:
    """The minimum-jerk position profile s(τ), 0..1 for τ in 0..1."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return t ** 3 * (10.0 - 15.0 * t + 6.0 * t * t)


@dataclass(frozen=True)
class StandingSubject:
    """Where the head, the pointing shoulder and the resting hand of a standing person are."""
    height_m: float = 1.75
    side: str = "right"

    @property
    def _sign(self) -> float:
        return 1.0 if self.side == "right" else -1.0

    @property
    def head_m(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.936 * self.height_m])

    @property
    def shoulder_m(self) -> np.ndarray:
        return np.array([self._sign * 0.129 * self.height_m, 0.0, 0.818 * self.height_m])

    @property
    def arm_length_m(self) -> float:
        return 0.332 * self.height_m

    @property
    def rest_hand_m(self) -> np.ndarray:
        """Upper arm hanging, forearm raised forward and a little up: the hand before the hip."""
        upper, fore = 0.186 * self.height_m, 0.146 * self.height_m
        return self.shoulder_m + np.array([0.0, fore * 0.9, -upper + fore * 0.3])


@dataclass
class _Submovement:
    start_s: float
    duration_s: float
    start_m: np.ndarray
    end_m: np.ndarray
    via_m: np.ndarray | None = None      # a pass-over's control point (a quadratic path instead of a line)

    def at(self, t_s: float) -> np.ndarray:
        s = float(minimum_jerk((t_s - self.start_s) / self.duration_s))
        if self.via_m is None:
            return self.start_m + (self.end_m - self.start_m) * s
        return (1 - s) ** 2 * self.start_m + 2 * s * (1 - s) * self.via_m + s ** 2 * self.end_m

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass
class SimulatedArm:
    """The motor side of the subject: Fitts timing, endpoint noise, tremor and sway, sampled at ``rate_hz``.

    Parameters (the defaults are typical of 3D reaching; they are the simulator's, not tuned on the benchmark's
    report seeds): ``fitts_a_s``, ``fitts_b_s`` (s/bit), ``endpoint_sd_fraction`` (sd per axis / distance),
    ``overshoot_fraction`` and ``overshoot_sd_fraction`` (along the path, / distance), ``tremor_mm`` (RMS per axis),
    ``tremor_hz`` (band), ``sway_mm`` (postural sway amplitude, ~0.2 Hz), ``reaction_s`` (visual feedback delay
    before a correction), ``reach_fraction`` (how far the arm is stretched for a ray technique).
    """
    rng: np.random.Generator
    subject: StandingSubject = field(default_factory=StandingSubject)
    fitts_a_s: float = 0.20
    fitts_b_s: float = 0.16
    endpoint_sd_fraction: float = 0.035
    overshoot_fraction: float = 0.02
    overshoot_sd_fraction: float = 0.04
    tremor_mm: float = 1.0
    tremor_hz: tuple[float, float] = (8.0, 12.0)
    sway_mm: float = 3.0
    reaction_s: float = 0.22
    reach_fraction: float = 0.9
    rate_hz: float = 60.0

    def __post_init__(self) -> None:
        # tremor: three sinusoids per axis in the band, random phases, scaled to the RMS wanted
        self._tremor_f = self.rng.uniform(*self.tremor_hz, size=(3, 3))
        self._tremor_phase = self.rng.uniform(0, 2 * math.pi, size=(3, 3))
        self._sway_f = self.rng.uniform(0.1, 0.3, size=3)
        self._sway_phase = self.rng.uniform(0, 2 * math.pi, size=3)

    def fitts_s(self, distance_m: float, width_m: float) -> float:
        return self.fitts_a_s + self.fitts_b_s * math.log2(distance_m / max(width_m, 1e-4) + 1.0)

    def tremor_m(self, t_s: float) -> np.ndarray:
        # sum of 3 unit sinusoids has RMS sqrt(3/2); scale to tremor_mm RMS per axis
        waves = np.sin(2 * math.pi * self._tremor_f * t_s + self._tremor_phase).sum(axis=1)
        return waves * (self.tremor_mm / 1000.0) / math.sqrt(1.5)

    def sway_m(self, t_s: float) -> np.ndarray:
        sway = np.sin(2 * math.pi * self._sway_f * t_s + self._sway_phase) * (self.sway_mm / 1000.0)
        sway[2] *= 0.2                   # a standing body sways forward/back and sideways, hardly up and down
        return sway

    def clamp(self, hand_m: np.ndarray) -> np.ndarray:
        """No hand beyond the arm's length from the shoulder."""
        arm = hand_m - self.subject.shoulder_m
        length = float(np.linalg.norm(arm))
        limit = self.subject.arm_length_m
        return hand_m if length <= limit else self.subject.shoulder_m + arm * (limit / length)

    def reach_for(self, point_m: np.ndarray) -> float:
        """How far the subject stretches the arm to point at ``point_m`` with a ray: ``reach_fraction`` of the arm,
        but short of a near target (a ray starts at the hand, so the hand must stay in front of the target)."""
        to_point_m = float(np.linalg.norm(np.asarray(point_m, float) - self.subject.shoulder_m))
        arm = self.subject.arm_length_m
        return min(self.reach_fraction * arm, max(0.25 * arm, 0.7 * to_point_m))

    def noisy_end(self, start_m: np.ndarray, aim_m: np.ndarray) -> np.ndarray:
        """Where a movement aimed at ``aim_m`` ends: overshoot along the path plus isotropic noise ~ distance."""
        path = aim_m - start_m
        distance = float(np.linalg.norm(path))
        if distance < 1e-6:
            return aim_m.copy()
        along = self.rng.normal(self.overshoot_fraction, self.overshoot_sd_fraction)
        noise = self.rng.normal(0.0, self.endpoint_sd_fraction * distance, size=3)
        return self.clamp(aim_m + path * along + noise)

    def frame(self, hand_m: np.ndarray, t_s: float) -> BodyFrame:
        """The whole body at ``t_s`` with the planned hand position (tremor and sway added)."""
        sway = self.sway_m(t_s)
        return BodyFrame(head_m=self.subject.head_m + sway, shoulder_m=self.subject.shoulder_m + sway,
                         hand_m=hand_m + sway + self.tremor_m(t_s), time_s=t_s)

    def rest_body(self, t_s: float = 0.0) -> BodyFrame:
        return BodyFrame(self.subject.head_m, self.subject.shoulder_m, self.subject.rest_hand_m, t_s)

    def pass_over(self, via_m: np.ndarray, goal_m: np.ndarray, duration_s: float | None = None,
                  start_m: np.ndarray | None = None) -> list[BodyFrame]:
        """One smooth sweep from ``start_m`` (the rest hand) through ``via_m`` to ``goal_m`` and a hold there of 1.5 s
        (a quadratic path through the via point at half way, a minimum-jerk time profile: full speed over it)."""
        start = self.subject.rest_hand_m if start_m is None else np.asarray(start_m, float)
        via, goal = self.clamp(np.asarray(via_m, float)), self.clamp(np.asarray(goal_m, float))
        control = 2.0 * via - 0.5 * (start + goal)
        length = float(np.linalg.norm(via - start) + np.linalg.norm(goal - via))
        duration = duration_s or self.fitts_s(length, 0.05)
        move = _Submovement(0.0, duration, start, goal, via_m=control)
        n = int(math.ceil((duration + 1.5) * self.rate_hz))
        return [self.frame(move.at(i / self.rate_hz), i / self.rate_hz) for i in range(n + 1)]


def hand_width_m(technique: Technique, body: BodyFrame, target: Target) -> float:
    """The diameter of the hand region that keeps the cursor on ``target``: 2 r over the technique's largest local
    gain (cursor metres per hand metre, from a central-difference Jacobian of its mapping at ``body``)."""
    distance = float(np.linalg.norm(target.centre_m - body.hand_m))
    step = 1e-3
    jacobian = np.empty((3, 3))
    for axis in range(3):
        delta = np.zeros(3)
        delta[axis] = step
        plus = technique.pointer(body.with_hand(body.hand_m + delta), distance)
        minus = technique.pointer(body.with_hand(body.hand_m - delta), distance)
        jacobian[:, axis] = (plus - minus) / (2 * step)
    if not np.isfinite(jacobian).all():
        return 2.0 * target.radius_m
    gain = float(np.linalg.svd(jacobian, compute_uv=False)[0])
    return 2.0 * target.radius_m / max(gain, 1e-6)


class PointingTrial:
    """One closed-loop pointing movement at ``target`` among ``targets``: call :meth:`frame`, give the technique's
    verdict to :meth:`see`, repeat (``dt_s`` apart). The subject knows the technique's mapping (``hand_for``)."""

    def __init__(self, arm: SimulatedArm, technique: Technique, target: Target, targets: Sequence[Target],
                 start_hand_m: np.ndarray | None = None) -> None:
        self.arm, self.technique, self.target = arm, technique, target
        self.targets = list(targets)
        self.dt_s = 1.0 / arm.rate_hz
        self.time_s = 0.0
        self.start_hand_m = arm.subject.rest_hand_m if start_hand_m is None else np.asarray(start_hand_m, float)
        self.submovements: list[_Submovement] = []
        self._wrong_since_s: float | None = None
        self._plan(self.start_hand_m, 0.0)

    @property
    def corrections(self) -> int:
        return len(self.submovements) - 1

    def _aim(self, hand_m: np.ndarray) -> np.ndarray:
        rest = self.arm.rest_body().with_hand(hand_m)
        reach = self.arm.reach_for(self.target.centre_m)
        return self.arm.clamp(self.technique.hand_for(rest, self.target.centre_m, reach_m=reach))

    def _plan(self, hand_m: np.ndarray, t_s: float) -> None:
        aim = self._aim(hand_m)
        distance = float(np.linalg.norm(aim - hand_m))
        if distance < 2e-4 and self.submovements:     # nothing left to correct (e.g. the arm is at full length)
            self._wrong_since_s = None
            return
        width = hand_width_m(self.technique, self.arm.rest_body().with_hand(aim), self.target)
        end = self.arm.noisy_end(hand_m, aim)
        self.submovements.append(_Submovement(t_s, self.arm.fitts_s(distance, width), hand_m.copy(), end))
        self._wrong_since_s = None

    def planned_hand_m(self, t_s: float) -> np.ndarray:
        move = self.submovements[-1]
        return move.at(t_s) if t_s >= move.start_s else self.submovements[-2].end_m

    def frame(self) -> BodyFrame:
        return self.arm.frame(self.planned_hand_m(self.time_s), self.time_s)

    def see(self, hovered: str | None) -> None:
        """The subject's eyes: after a movement, the wrong highlight (or none) for ``reaction_s`` starts a
        correction. Advances the clock by one frame."""
        t = self.time_s
        if t >= self.submovements[-1].end_s:
            if hovered == self.target.key:
                self._wrong_since_s = None
            elif self._wrong_since_s is None:
                self._wrong_since_s = t
            elif t - self._wrong_since_s >= self.arm.reaction_s:
                self._plan(self.submovements[-1].end_m, t)
        self.time_s = round(t + self.dt_s, 9)
