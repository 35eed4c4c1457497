"""What the interaction techniques read: one frame of the pointing body, and the things it can point at.

Game axes, metres: x right, y forward, z up. Positions are coerced to float arrays of shape (3,); a position that
is NaN (a lost marker) is allowed and simply makes every technique hover nothing::

    >>> body = BodyFrame(head_m=[0, 0, 1.6], shoulder_m=[0.2, 0, 1.45], hand_m=[0.2, 0.5, 1.4], time_s=1.0)
    >>> body.valid, body.hand_m.dtype
    (True, dtype('float64'))
    >>> body_from_signals({"head.pos_m": (0, 0, 1.6)}, side="right", time_s=0.0) is None   # no hand, no frame
    True
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: below the head and level with the shoulders: where the torso is when only head and shoulder are tracked
TORSO_BELOW_HEAD_M = 0.25


def _point(value: Any, field: str, owner: str) -> np.ndarray:
    try:
        point = np.array(value, dtype=float).reshape(-1)      # a copy: the caller may reuse theirs
    except (TypeError, ValueError) as error:
        raise ValueError(f"{owner}.{field} must be three numbers (x, y, z in metres), got {value!r}") from error
    if point.shape != (3,):
        raise ValueError(f"{owner}.{field} must be three numbers (x, y, z in metres), got {point.size}")
    point.flags.writeable = False      # frozen means frozen: nobody moves a frame's hand behind its back
    return point


@dataclass(frozen=True)
class BodyFrame:
    """The pointing arm and the head at one instant (game axes, metres)."""
    head_m: np.ndarray        # (3,) eye/head centre
    shoulder_m: np.ndarray    # (3,) the pointing arm's shoulder
    hand_m: np.ndarray        # (3,) its wrist/hand
    time_s: float

    def __post_init__(self) -> None:
        for field in ("head_m", "shoulder_m", "hand_m"):
            object.__setattr__(self, field, _point(getattr(self, field), field, "BodyFrame"))
        object.__setattr__(self, "time_s", float(self.time_s))
        object.__setattr__(self, "_valid", self._finite())

    def _finite(self) -> bool:
        return bool(math.isfinite(self.time_s) and np.isfinite(self.head_m).all()
                    and np.isfinite(self.shoulder_m).all() and np.isfinite(self.hand_m).all())

    @property
    def valid(self) -> bool:
        """Every position finite (a lost joint arrives as NaN)."""
        return self._valid           # type: ignore[attr-defined]

    def with_hand(self, hand_m: np.ndarray) -> BodyFrame:
        """The same frame with another hand position (the filtered one); head and shoulder are shared, not copied."""
        frame = object.__new__(BodyFrame)
        for name, value in (("head_m", self.head_m), ("shoulder_m", self.shoulder_m), ("time_s", self.time_s),
                            ("hand_m", _point(hand_m, "hand_m", "BodyFrame"))):
            object.__setattr__(frame, name, value)
        object.__setattr__(frame, "_valid", frame._finite())
        return frame


@dataclass(frozen=True)
class Target:
    """A selectable thing: a sphere (a menu button is a disc: give its half-height)."""
    key: str
    centre_m: np.ndarray      # (3,)
    radius_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre_m", _point(self.centre_m, "centre_m", f"Target {self.key!r}"))
        object.__setattr__(self, "radius_m", float(self.radius_m))


def torso_m(body: BodyFrame) -> np.ndarray:
    """The chest: under the head at shoulder height (GoGo's and HOMER's origin when asked for the torso)."""
    return np.array([body.head_m[0], body.head_m[1], min(body.shoulder_m[2], body.head_m[2] - TORSO_BELOW_HEAD_M)])


def body_from_signals(values: Mapping[str, Any], side: str = "right", time_s: float = 0.0) -> BodyFrame | None:
    """A frame from the bus's ``head.pos_m``, ``shoulder.<side>.pos_m``, ``hand.<side>.pos_m``; None if one is missing
    or is not three numbers (the caller shows "sensor lost" and the menu falls back to the mouse)."""
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    try:
        return BodyFrame(head_m=values["head.pos_m"], shoulder_m=values[f"shoulder.{side}.pos_m"],
                         hand_m=values[f"hand.{side}.pos_m"], time_s=time_s)
    except (KeyError, ValueError, TypeError):
        return None
