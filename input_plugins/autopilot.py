"""A scripted patient for ``--autoplay``: walks, reaches and moves the head on a repeating schedule.

It exercises every signal a mini-game may need without knowing any mini-game: brisk walking above a
typical baseline, alternating full overhead reaches with rests between (so relaxation can be seen),
and one head movement per axis in turn, each carried from one side through neutral to the other (as
the Three Wind Gods ask: left, all the way right, back to the middle, then a short rest). Spoken
commands follow the reaches ("left" before a left reach).

>>> from input_plugins.bus import SignalBus
>>> from input_plugins.clock import SteppedClock
>>> from input_plugins.simulated_patient import SimulatedPatient
>>> bus = SignalBus(SteppedClock())
>>> pilot = Autopilot(SimulatedPatient(bus))
>>> nod = []
>>> for _ in range(200):
...     pilot.update(0.05)
...     nod.append(bus.value("head.flexion_deg"))
>>> round(max(nod)), round(min(nod))                    # the first movement: a nod from one side to the other
(55, -55)

Asked to point (`point_at`: a menu's button, in metres from the shoulder), it stops reaching and holds that arm
there, the other one down, walking on, until `stop_pointing`:

>>> pilot.point_at("right", (0.2, 0.45, -0.1))
>>> for _ in range(100):
...     pilot.update(0.05)
>>> hand, shoulder = bus.value("hand.right.pos_m"), bus.value("shoulder.right.pos_m")
>>> [round(h - s, 2) for h, s in zip(hand, shoulder)]
[0.2, 0.61, -0.1]
"""
from __future__ import annotations

from input_plugins.simulated_patient import SimulatedPatient

REACH_PERIOD_S = 5.0       # one reach, then rest (long enough to relax), per period; the arm alternates
REACH_UP_S = 1.8           # time spent raising and holding the arm up within a period
#: each side's angle: the arcs (110, 150, 70 deg) are above the default goals' share the Wind Gods ask for
HEAD_AMPLITUDE_DEG = {"flexion": 55.0, "rotation": 75.0, "lateral": 35.0}
HEAD_REST_S = 1.0          # at neutral between two head movements (the game sees the movement end)
REACHED_DEG = 0.5          # a waypoint is reached this close
WALK_SPEED_KMH = 4.2


class Autopilot:
    def __init__(self, patient: SimulatedPatient) -> None:
        self.patient = patient
        self.time_s = 0.0
        self._last_period = -1
        #: a head movement asked for by whoever watches the screen (autoplay): used for the next movement
        self.head_request: str | None = None
        self._movements = 0
        self._head_axis = "flexion"
        self._waypoints: list[float] = []      # the head's targets still to come on that axis
        self._rest_s = 0.0
        #: the arm that points and where its wrist goes, from its shoulder (x right, y forward, z up, metres)
        self.pointing: tuple[str, tuple[float, float, float]] | None = None

    def point_at(self, side: str, offset_m: tuple[float, float, float]) -> None:
        """Hold ``side``'s wrist at ``offset_m`` from its shoulder, across and up (the depth is what the straight arm
        leaves: see `SimulatedPatient.arm_angles_for`), until `stop_pointing`; asked again, it moves there."""
        if side not in ("left", "right"):
            raise ValueError(f"point_at: side must be 'left' or 'right', not {side!r}")
        self.pointing = (side, (float(offset_m[0]), float(offset_m[1]), float(offset_m[2])))

    def stop_pointing(self) -> None:
        """Lower the arm and go back to the schedule."""
        self.pointing = None

    def _next_head_target(self, dt_s: float) -> dict[str, float]:
        """One movement: to one side, through neutral to the other, back to neutral; then a rest; then the next."""
        axes = list(HEAD_AMPLITUDE_DEG)
        if not self._waypoints:
            self._rest_s += dt_s
            if self._rest_s >= HEAD_REST_S:      # choose the axis once per movement, never mid-way
                self._rest_s = 0.0
                self._head_axis = self.head_request or axes[self._movements % len(axes)]
                self._movements += 1
                amplitude = HEAD_AMPLITUDE_DEG[self._head_axis]
                self._waypoints = [amplitude, -amplitude, 0.0]
        axis = self._head_axis
        if self._waypoints and abs(self.patient.head_deg[axis] - self._waypoints[0]) <= REACHED_DEG:
            self._waypoints.pop(0)
        head = {a: 0.0 for a in axes}
        head[axis] = self._waypoints[0] if self._waypoints else 0.0
        return head

    def update(self, dt_s: float) -> None:
        self.time_s += dt_s
        if self.pointing is not None:
            side, offset = self.pointing
            raise_deg, swing_deg = self.patient.arm_angles_for(side, offset)
            other = "right" if side == "left" else "left"
            self.patient.set_targets(dt_s, speed_kmh=WALK_SPEED_KMH, elevation_deg={side: raise_deg, other: 0.0},
                                     azimuth_deg={side: swing_deg}, head_deg=self._next_head_target(dt_s))
            return
        period = int(self.time_s // REACH_PERIOD_S)
        side = "left" if period % 2 == 0 else "right"
        if period != self._last_period:
            self.patient.say(side)
            self._last_period = period
        up = (self.time_s % REACH_PERIOD_S) < REACH_UP_S
        elevation = {side: 170.0 if up else 0.0, ("right" if side == "left" else "left"): 0.0}
        self.patient.set_targets(dt_s, speed_kmh=WALK_SPEED_KMH, elevation_deg=elevation,
                                 head_deg=self._next_head_target(dt_s))
