"""The body as a mouse: a raised arm points at a menu's buttons, holding still on one chooses it (issue 25).

Each frame `BodyPointer.update` reads ``hand.<side>.pos_m``, ``shoulder.<side>.pos_m`` and ``head.pos_m`` from the
bus, runs the patient's interaction technique (`game.interaction`: VirtualHand, GoGo, Aperture, HOMER) against the
visible menu's buttons and a `game.interaction.DwellSelector`, and says where the cursor is, what is hovered, how far
the dwell has come (the ring) and what was chosen on this frame. It never raises on bad tracking: a signal that is
missing, stale or not three numbers makes the pointer inactive (the menu still takes keys and the mouse).

**The menu plane.** The screen is mapped onto a virtual plane in front of the patient, centred on the body's midline
(between the shoulders, as they are on this frame: the plane moves with the body's bobbing on the treadmill, so a
still arm holds the cursor still), :data:`PLANE_REACH_M` ahead of the shoulders and :data:`PLANE_BELOW_SHOULDER_M`
below their height. One unit of the 2D layer (``aspect2d``: the screen is 2 units high) is :data:`METRES_PER_UNIT_X`
across and :data:`METRES_PER_UNIT_Z` up, so a 16:9 screen is a plane 0.71 m wide and 0.5 m tall: a comfortable reach
with a straight-ish arm, the left arm straight ahead pointing at the left of the screen and the right at the right,
the top of the screen a little above the shoulder, the bottom well above the pointing zone's lower edge. The hand
techniques (VirtualHand, GoGo) read the virtual hand's place on this plane (its depth does not matter: nobody sees
depth on a projector). The ray techniques (Aperture from the eye, HOMER along the arm) cast at the same buttons
pushed out to :data:`RAY_PLANE_M` along the line from the ray's origin, so the same arm posture lands on the same
button whichever technique the therapist picks.

**Pointing zone.** The pointer listens only to a hand raised in front of the body: at least :data:`ENGAGE_FORWARD_M`
ahead of its shoulder and no lower than :data:`ENGAGE_BELOW_SHOULDER_M` under it. Arms hanging or swinging at the
sides while walking, or raised overhead or sideways in a reaching exercise, are outside it, so they never choose
anything, whatever the cursor would be over.

    >>> from input_plugins.bus import SignalBus
    >>> bus = SignalBus(clock=lambda: 0.0)
    >>> pointer = BodyPointer(bus, technique="virtual_hand", hand="right", dwell_s=1.0, aspect=16 / 9)
    >>> play = ButtonRect("retry", x=0.9, y=-0.85, half_width=0.41, half_height=0.06)
    >>> for name, value in standing(hand_m=pointer.plane_point(0.9, -0.85, "right") + [0, 0.05, 0]).items():
    ...     bus.publish(name, value)
    >>> [pointer.update([play], 0.25).selected for _ in range(6)]     # seen, then held for 1 s
    [None, None, None, None, 'retry', None]
    >>> bus.publish("hand.right.pos_m", (0.2, 0.05, 0.85))          # the arm down at the side: not pointing
    >>> pointer.update([play], 0.25).active, pointer.state.reason
    (False, 'arm lowered')
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from game.interaction import BodyFrame, DwellSelector, Target, make_technique

# --- the menu plane (see the module's docstring) -------------------------------------------------------------------
PLANE_REACH_M = 0.45              # ahead of the shoulders: a comfortable, not a full, reach
PLANE_BELOW_SHOULDER_M = 0.05     # the screen's centre, under the shoulders' height
METRES_PER_UNIT_X = 0.20          # across: a 16:9 screen is +-0.36 m, the arms straight ahead at about +-1 unit
METRES_PER_UNIT_Z = 0.25          # up: the screen is +-0.25 m (a row of buttons is 3.5 cm of hand, not 2.5)
RAY_PLANE_M = 2.0                 # where the ray techniques' buttons are (about a projector's distance)
NOMINAL_HALF_SHOULDERS_M = 0.2    # the midline from one shoulder, when the other is not tracked
# --- engagement ----------------------------------------------------------------------------------------------------
ENGAGE_FORWARD_M = 0.25           # the wrist at least this far in front of its shoulder ...
ENGAGE_BELOW_SHOULDER_M = 0.35    # ... and at most this far below it (the plane's bottom is 0.30 m below)
# --- hovering ------------------------------------------------------------------------------------------------------
HOVER_MARGIN = 0.04               # aspect2d units: the hovered button is kept until the cursor is this far out
GRACE_S = 0.25                    # a gap in hovering this short is forgiven (DwellSelector's grace)
SIDES = ("left", "right")
TECHNIQUE_NAMES = ("virtual_hand", "gogo", "aperture", "homer")
HAND_TECHNIQUES = ("virtual_hand", "gogo")
TECHNIQUE_LABELS = {"off": "Off (keys and mouse only)", "virtual_hand": "Virtual hand", "gogo": "Go-Go",
                    "aperture": "Aperture", "homer": "HOMER"}


class ButtonRect(NamedTuple):
    """A button on the 2D layer: its centre and half-sizes in ``aspect2d`` units."""
    key: str
    x: float
    y: float
    half_width: float
    half_height: float

    def contains(self, point: tuple[float, float], margin: float = 0.0) -> bool:
        return (abs(point[0] - self.x) <= self.half_width + margin
                and abs(point[1] - self.y) <= self.half_height + margin)


@dataclass
class PointerState:
    """What the pointer does on this frame (what the menu paints)."""
    active: bool = False                       # a tracked hand is raised in the pointing zone
    reason: str = "off"                        # why not: "no signal", "arm lowered"; "pointing" when active
    side: str | None = None                    # the pointing arm
    cursor: tuple[float, float] | None = None  # aspect2d x, y of where the body points (None: nowhere on the plane)
    hovered: str | None = None                 # the button under the cursor
    progress: float = 0.0                      # 0..1 of the dwell on it (the ring)
    selected: str | None = None                # chosen on this frame


def standing(hand_m: Any = (0.2, 0.05, 0.85), side: str = "right", shoulder_height_m: float = 1.45,
             half_width_m: float = 0.2) -> dict[str, Any]:
    """Bus values of a person standing at the origin facing +y, one hand at ``hand_m`` and the other at rest (for
    the examples and the tests)."""
    values: dict[str, Any] = {"head.pos_m": (0.0, 0.0, shoulder_height_m + 0.2)}
    for s, sign in (("left", -1.0), ("right", 1.0)):
        values[f"shoulder.{s}.pos_m"] = (sign * half_width_m, 0.0, shoulder_height_m)
        values[f"hand.{s}.pos_m"] = (sign * half_width_m, 0.05, shoulder_height_m - 0.6)
    values[f"hand.{side}.pos_m"] = tuple(float(v) for v in hand_m)
    return values


def _vector(value: Any) -> np.ndarray | None:
    """Three finite numbers as an array, else None (a bus value may be anything a broken source sent)."""
    try:
        point = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
    return point if point.shape == (3,) and np.isfinite(point).all() else None


class BodyPointer:
    """One menu's worth of body pointing: build one per scene (`for_profile`), call `update` every frame."""

    def __init__(self, bus: Any, technique: str = "virtual_hand", hand: str = "either", dwell_s: float = 1.2,
                 aspect: float = 16 / 9) -> None:
        if technique not in TECHNIQUE_NAMES:
            raise ValueError(f"body pointer technique {technique!r}: use one of {', '.join(TECHNIQUE_NAMES)}")
        if hand not in ("left", "right", "either"):
            raise ValueError(f"body pointer hand {hand!r}: use left, right or either")
        self.bus = bus
        self.technique_name, self.hand, self.aspect = technique, hand, float(aspect)
        self.sides = SIDES if hand == "either" else (hand,)
        self.techniques = {side: make_technique(technique) for side in self.sides}   # each its own filter
        self.dwell = DwellSelector(dwell_s=dwell_s, grace_s=min(GRACE_S, dwell_s / 2))
        self.state = PointerState()
        self.time_s = 0.0
        self.side: str | None = None
        self._anchor: np.ndarray | None = None     # the plane's centre on the shoulders' line (x, y, z)
        self._hovered: str | None = None

    @classmethod
    def for_profile(cls, bus: Any, profile: Any, aspect: float) -> BodyPointer | None:
        """The patient's pointer (the profile's ``interaction`` block), or None when it is off or unreadable."""
        settings = getattr(profile, "interaction", None)
        if not isinstance(settings, dict) or settings.get("technique", "off") not in TECHNIQUE_NAMES:
            return None
        try:
            return cls(bus, settings["technique"], settings.get("hand", "either"),
                       float(settings.get("dwell_s", 1.2)), aspect)
        except (ValueError, TypeError):
            return None

    def reset(self) -> None:
        """A new menu: nothing hovered, no dwell carried over."""
        self.dwell.reset()
        self._hovered = None
        self.state = PointerState(reason=self.state.reason)

    # --- the mapping -----------------------------------------------------------------------------------------------
    def _centre(self) -> np.ndarray:
        if self._anchor is None:
            return np.array([0.0, 0.0, 1.45])
        return self._anchor

    def plane_point(self, x: float, y: float, side: str | None = None) -> np.ndarray:
        """The point of the (hand techniques') menu plane that shows at ``aspect2d`` (x, y), metres, game axes.
        ``side`` is unused by the mapping (one plane for both arms); it is there for symmetry with `hand_for`."""
        centre = self._centre()
        return centre + np.array([x * METRES_PER_UNIT_X, PLANE_REACH_M, y * METRES_PER_UNIT_Z - PLANE_BELOW_SHOULDER_M])

    def screen_point(self, point_m: np.ndarray) -> tuple[float, float]:
        """aspect2d (x, y) of a point on (or in front of or behind) the menu plane: its depth is dropped."""
        centre = self._centre()
        return (float((point_m[0] - centre[0]) / METRES_PER_UNIT_X),
                float((point_m[2] - centre[2] + PLANE_BELOW_SHOULDER_M) / METRES_PER_UNIT_Z))

    def _ray_origin(self, body: BodyFrame) -> np.ndarray | None:
        if self.technique_name == "aperture":
            return body.head_m
        if self.technique_name == "homer":
            return body.shoulder_m if getattr(self.techniques[self.sides[0]], "origin", "shoulder") == "shoulder" \
                else body.head_m
        return None

    def _target(self, button: ButtonRect, origin: np.ndarray | None) -> Target:
        near = self.plane_point(button.x, button.y)
        radius = button.half_height * METRES_PER_UNIT_Z
        if origin is None:
            return Target(button.key, near, radius)
        along = near - origin
        scale = max(1.0, (RAY_PLANE_M - (origin[1] - self._centre()[1])) / max(along[1], 1e-3))
        return Target(button.key, origin + along * scale, radius * scale)

    def _cursor_on_plane(self, cursor_m: np.ndarray, origin: np.ndarray | None) -> tuple[float, float] | None:
        if not np.isfinite(cursor_m).all():
            return None
        if origin is not None:                  # back along the ray to the near plane
            along = cursor_m - origin
            depth = self._centre()[1] + PLANE_REACH_M - origin[1]
            if along[1] <= 1e-6:
                return None                     # pointing backwards: nowhere on the menu
            cursor_m = origin + along * (depth / along[1])
        x, y = self.screen_point(cursor_m)
        return (x, y) if math.isfinite(x) and math.isfinite(y) else None

    def hand_for(self, key_point: tuple[float, float], side: str) -> np.ndarray | None:
        """Where ``side``'s wrist should be for the cursor to fall on aspect2d ``key_point`` (the technique's
        inverse, for the scripted patient), or None without a tracked body."""
        body = self._body(side)
        if body is None:
            return None
        origin = self._ray_origin(body)
        target = self._target(ButtonRect("aim", key_point[0], key_point[1], 0.0, 0.0), origin)
        reach = PLANE_REACH_M + 0.1 if origin is not None else None
        return np.asarray(self.techniques[side].hand_for(body, target.centre_m, reach), dtype=float)

    # --- reading the body ------------------------------------------------------------------------------------------
    def _read(self, name: str) -> np.ndarray | None:
        try:
            if not self.bus.fresh(name):
                return None
            return _vector(self.bus.value(name))
        except Exception:       # noqa: BLE001 - a broken reader must not take the menu with it
            return None

    def _body(self, side: str) -> BodyFrame | None:
        hand, shoulder, head = (self._read(f"hand.{side}.pos_m"), self._read(f"shoulder.{side}.pos_m"),
                                self._read("head.pos_m"))
        if hand is None or shoulder is None or head is None:
            return None
        return BodyFrame(head_m=head, shoulder_m=shoulder, hand_m=hand, time_s=self.time_s)

    @staticmethod
    def engaged(body: BodyFrame) -> bool:
        """The wrist is raised in front of the body (the pointing zone), not resting at the side or overhead."""
        ahead_m = body.hand_m[1] - body.shoulder_m[1]
        below_m = body.shoulder_m[2] - body.hand_m[2]
        return bool(ahead_m >= ENGAGE_FORWARD_M and below_m <= ENGAGE_BELOW_SHOULDER_M)

    def _follow_body(self, bodies: dict[str, BodyFrame]) -> None:
        """Put the plane in front of the shoulders as they are now: on a treadmill the whole body bobs with every
        step, the raised hand with it, so a plane that followed slowly would shake under a still arm."""
        shoulders = {side: self._read(f"shoulder.{side}.pos_m") for side in SIDES}
        if shoulders["left"] is not None and shoulders["right"] is not None:
            self._anchor = (shoulders["left"] + shoulders["right"]) / 2
            return
        side, body = next(iter(bodies.items()))
        towards_middle = NOMINAL_HALF_SHOULDERS_M if side == "left" else -NOMINAL_HALF_SHOULDERS_M
        self._anchor = body.shoulder_m + np.array([towards_middle, 0.0, 0.0])

    def _choose_side(self, bodies: dict[str, BodyFrame]) -> str | None:
        raised = [s for s, b in bodies.items() if self.engaged(b)]
        if not raised:
            return None
        if self.side in raised:
            return self.side                    # keep the arm that was pointing while it still points
        return max(raised, key=lambda s: bodies[s].hand_m[1] - bodies[s].shoulder_m[1])

    # --- the frame -------------------------------------------------------------------------------------------------
    def update(self, buttons: Sequence[ButtonRect], dt_s: float) -> PointerState:
        """One frame: where the body points among ``buttons`` and what it chose (see `PointerState`)."""
        dt_s = float(dt_s) if isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0 else 0.0
        self.time_s += dt_s
        bodies = {side: body for side in self.sides if (body := self._body(side)) is not None}
        if not bodies:
            return self._inactive("no signal", dt_s)
        self._follow_body(bodies)
        side = self._choose_side(bodies)
        if side != self.side and self.side is not None:
            self.dwell.reset()                  # another arm took over: its own start
            self._hovered = None
        self.side = side
        if side is None:
            return self._inactive("arm lowered", dt_s)
        body, technique = bodies[side], self.techniques[side]
        origin = self._ray_origin(body)
        targets = [self._target(b, origin) for b in buttons]
        by_technique = technique.hovered(body, targets)
        cursor = self._cursor_on_plane(technique.cursor(body), origin)
        hovered = self._hover(buttons, cursor, by_technique)
        selected = self.dwell.update(hovered, dt_s)
        self.state = PointerState(True, "pointing", side, cursor, hovered, self.dwell.progress, selected)
        return self.state

    def _hover(self, buttons: Sequence[ButtonRect], cursor: tuple[float, float] | None,
               by_technique: str | None) -> str | None:
        """The button under the cursor (the one hovered last frame kept within a margin, so a hand on an edge does
        not flicker), else what the technique itself indicates (Aperture's cone, HOMER's ray)."""
        if cursor is not None:
            current = next((b for b in buttons if b.key == self._hovered), None)
            if current is not None and current.contains(cursor, HOVER_MARGIN):
                return current.key
            under = next((b.key for b in buttons if b.contains(cursor)), None)
            if under is not None:
                self._hovered = under
                return under
        self._hovered = by_technique
        return by_technique

    def _inactive(self, reason: str, dt_s: float) -> PointerState:
        self.dwell.update(None, dt_s)           # a gap: forgiven if short, else the dwell starts over
        self._hovered = None
        self.state = PointerState(False, reason)
        return self.state
