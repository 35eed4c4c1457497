"""A scripted patient for ``--autoplay``: walks, reaches and moves the head on a repeating schedule.

It exercises every signal a mini-game may need without knowing any mini-game: brisk walking above a
typical baseline, alternating full overhead reaches with rests between (so relaxation can be seen),
and one head movement per axis in turn. Spoken commands follow the reaches ("left" before a left reach).

>>> from input_plugins.bus import SignalBus
>>> from input_plugins.clock import SteppedClock
>>> from input_plugins.simulated_patient import SimulatedPatient
>>> pilot = Autopilot(SimulatedPatient(SignalBus(SteppedClock())))
>>> for _ in range(30): pilot.update(0.1)
"""
from __future__ import annotations

from input_plugins.simulated_patient import SimulatedPatient

REACH_PERIOD_S = 5.0       # one reach, then rest (long enough to relax), per period; the arm alternates
REACH_UP_S = 1.8           # time spent raising and holding the arm up within a period
HEAD_PERIOD_S = 3.0        # one head movement axis per period
HEAD_AMPLITUDE_DEG = {"flexion": 45.0, "rotation": 60.0, "lateral": 35.0}
WALK_SPEED_KMH = 4.2


class Autopilot:
    def __init__(self, patient: SimulatedPatient) -> None:
        self.patient = patient
        self.time_s = 0.0
        self._last_period = -1
        #: a head movement asked for by whoever watches the screen (autoplay): used for the next period
        self.head_request: str | None = None
        self._head_period = -1
        self._head_axis = "flexion"

    def update(self, dt_s: float) -> None:
        self.time_s += dt_s
        period = int(self.time_s // REACH_PERIOD_S)
        side = "left" if period % 2 == 0 else "right"
        if period != self._last_period:
            self.patient.say(side)
            self._last_period = period
        up = (self.time_s % REACH_PERIOD_S) < REACH_UP_S
        elevation = {side: 170.0 if up else 0.0, ("right" if side == "left" else "left"): 0.0}
        axes = list(HEAD_AMPLITUDE_DEG)
        head_period = int(self.time_s // HEAD_PERIOD_S)
        if head_period != self._head_period:      # choose the axis once per movement, never mid-way
            self._head_period = head_period
            self._head_axis = self.head_request or axes[head_period % len(axes)]
        axis = self._head_axis
        head_phase = (self.time_s % HEAD_PERIOD_S) / HEAD_PERIOD_S
        head = {a: 0.0 for a in axes}
        if head_phase < 0.6:
            head[axis] = HEAD_AMPLITUDE_DEG[axis]
        self.patient.set_targets(dt_s, speed_kmh=WALK_SPEED_KMH, elevation_deg=elevation, head_deg=head)
