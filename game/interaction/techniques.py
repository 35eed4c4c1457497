"""The four interaction techniques of the reference's Interaction Module (6.5.2.5): what the body points at, and how
a grabbed object follows it.

- :class:`VirtualHand`: the virtual hand is the tracked hand (optionally scaled about the shoulder).
- :class:`GoGo` (Poupyrev, Billinghurst, Weghorst & Ichikawa, UIST 1996): non-linear arm extension,
  ``r_v = r_r`` if ``r_r < D`` else ``r_r + k (r_r - D)^2`` along the origin->hand direction, ``D`` = 2/3 of the arm.
- :class:`Aperture` (Forsberg, Herndon & Zeleznik, UIST 1996): a cone from the eye through the hand whose half-angle
  is ``atan(aperture_radius_m / |hand - eye|)``: bring the hand closer to the eye for a wider cone.
- :class:`Homer` (Bowman & Hodges, I3D 1997): ray-casting selection from the hand, hand-centred manipulation
  (the object's distance from the torso scales with the hand's by the ratio at grab time).

Every technique smooths the hand with a One-Euro filter (fed once per ``body.time_s``; ``smoothing=False`` turns it
off), hovers nothing when a position is NaN and never raises on bad tracking::

    >>> import numpy as np
    >>> from game.interaction.body import BodyFrame, Target
    >>> body = BodyFrame(head_m=[0, 0, 1.6], shoulder_m=[0.2, 0, 1.45], hand_m=[0.2, 0.65, 1.45], time_s=0)
    >>> far = Target("far", centre_m=np.array([0.2, 3.0, 1.45]), radius_m=0.1)   # full stretch reaches 3 m
    >>> make_technique("virtual_hand").hovered(body, [far]), make_technique("gogo").hovered(body, [far])
    (None, 'far')
    >>> make_technique("laser")
    Traceback (most recent call last):
    ...
    ValueError: unknown interaction technique 'laser'; known: aperture, gogo, homer, virtual_hand
"""
from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from game.interaction.body import BodyFrame, Target, torso_m
from game.interaction.filters import OneEuroFilter

_NAN3 = np.full(3, np.nan)
_MIN_LENGTH_M = 1e-6


def _unit(v: np.ndarray) -> np.ndarray | None:
    norm = float(np.linalg.norm(v))
    if not math.isfinite(norm) or norm < _MIN_LENGTH_M:
        return None
    return v / norm


class _Targets:
    """The usable targets (finite centre, finite radius >= 0) as arrays: one vectorised test per frame."""
    __slots__ = ("keys", "centres", "radii")

    def __init__(self, targets: Sequence[Target]) -> None:
        keep = [t for t in targets if math.isfinite(t.radius_m) and t.radius_m >= 0]
        centres = np.array([t.centre_m for t in keep], dtype=float).reshape(-1, 3)
        finite = np.isfinite(centres).all(axis=1)
        self.keys = [t.key for t, ok in zip(keep, finite, strict=True) if ok]
        self.centres = centres[finite]
        self.radii = np.array([t.radius_m for t, ok in zip(keep, finite, strict=True) if ok], dtype=float)

    def __len__(self) -> int:
        return len(self.keys)


def _parameter_names(cls: type) -> list[str]:
    names = [p for c in cls.__mro__ if c is not object
             for p in inspect.signature(c.__init__).parameters if p not in ("self", "common")]
    return list(dict.fromkeys(names))


def _positive(owner: str, name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner} {name} must be a positive number, got {value!r}")
    return float(value)


class Technique:
    """The base: a hand filter, the grab bookkeeping and the API the menus and the benchmark use.

    Subclasses implement :meth:`_cursor`, :meth:`_hovered`, :meth:`hand_for` and, if manipulation differs from
    "the object follows the cursor with its grab offset", :meth:`grab` and :meth:`manipulate`.
    """
    name = "base"
    label = "base"

    def __init__(self, *, tolerance_m: float = 0.02, smoothing: bool = True, min_cutoff_hz: float = 1.5,
                 beta_s_per_m: float = 5.0) -> None:
        if not (math.isfinite(tolerance_m) and tolerance_m >= 0):
            raise ValueError(f"{self.name} tolerance_m must be zero or more metres, got {tolerance_m!r}")
        self.tolerance_m = float(tolerance_m)
        self.smoothing = bool(smoothing)
        self.filter = OneEuroFilter(min_cutoff_hz=min_cutoff_hz, beta_s_per_m=beta_s_per_m)
        self._filtered: tuple[float, bytes, np.ndarray] | None = None     # (time, raw hand bytes, filtered hand)
        self._grab_offset_m: np.ndarray | None = None
        self._held_m: np.ndarray | None = None          # the grabbed object's last centre (kept when tracking drops)
        self._reference_m: float | None = None          # distance of the last hovered or nearest target (cursor)

    # --- the public API ------------------------------------------------------------------------------------------
    def parameters(self) -> dict[str, Any]:
        """The constructor's arguments as set (a per-patient setting stores these with :attr:`name`)."""
        names = _parameter_names(type(self))
        values = {"tolerance_m": self.tolerance_m, "smoothing": self.smoothing,
                  "min_cutoff_hz": self.filter.min_cutoff_hz, "beta_s_per_m": self.filter.beta_s_per_m}
        return {n: values.get(n, getattr(self, n, None)) for n in dict.fromkeys(names)}

    def hovered(self, body: BodyFrame, targets: Sequence[Target]) -> str | None:
        """The key of the target the body indicates now, or None (also when a position is NaN)."""
        body = self.filtered(body)
        if body is None:
            return None
        usable = _Targets(targets)
        if not len(usable):
            return None
        return self._hovered(body, usable)

    def cursor(self, body: BodyFrame) -> np.ndarray:
        """Where to draw the pointer (3,): the virtual hand, or the ray/cone's point at the distance of the hovered
        (else the nearest) target of the last :meth:`hovered` call. NaN when tracking is lost."""
        body = self.filtered(body)
        if body is None:
            return _NAN3.copy()
        return self._cursor(body, self._reference_m)

    def pointer(self, body: BodyFrame, distance_m: float | None = None) -> np.ndarray:
        """The technique's mapping alone, for this frame as given (no smoothing, no state): the virtual hand, or the
        ray/cone's point ``distance_m`` from its start (the technique's reference distance when None)."""
        if not body.valid:
            return _NAN3.copy()
        return self._cursor(body, self._reference_m if distance_m is None else distance_m)

    def grab(self, body: BodyFrame, target: Target) -> None:
        """Start moving ``target``: it keeps its offset from the cursor."""
        self._held_m = target.centre_m.copy()
        cursor = self.cursor(body)
        self._grab_offset_m = target.centre_m - cursor if np.isfinite(cursor).all() else np.zeros(3)

    def manipulate(self, body: BodyFrame) -> np.ndarray:
        """The grabbed object's new centre (3,); where it was when tracking is lost."""
        if self._held_m is None or self._grab_offset_m is None:
            raise RuntimeError(f"{self.name}.manipulate before grab: grab(body, target) first")
        cursor = self.cursor(body)
        if np.isfinite(cursor).all():
            self._held_m = cursor + self._grab_offset_m
        return self._held_m.copy()

    def release(self) -> None:
        self._grab_offset_m = self._held_m = None

    @property
    def holding(self) -> bool:
        return self._held_m is not None

    def hand_for(self, body: BodyFrame, point_m: np.ndarray, reach_m: float | None = None) -> np.ndarray:
        """Where the (raw) hand has to be for the cursor to fall on ``point_m``: the technique's inverse, for a
        simulated subject or a "put your hand here" hint. ``reach_m`` (the hand's distance from the shoulder) is
        the subject's choice for the ray techniques; the hand techniques ignore it. Not clamped to the arm."""
        raise NotImplementedError

    # --- shared helpers ------------------------------------------------------------------------------------------
    def filtered(self, body: BodyFrame) -> BodyFrame | None:
        """The frame with its hand smoothed (once per ``time_s``), None if a position is not finite."""
        if not body.valid:
            self.filter.reset()
            self._filtered = None
            return None
        if not self.smoothing:
            return body
        raw = body.hand_m.tobytes()
        if self._filtered is not None and self._filtered[0] == body.time_s:
            if self._filtered[1] == raw:
                return body.with_hand(self._filtered[2])
            self.filter.reset()          # another hand at the same instant: a new start, not a jump to smooth
        hand = self.filter(body.hand_m, body.time_s)
        self._filtered = (body.time_s, raw, hand)
        return body.with_hand(hand)

    def _remember_distance(self, distances_m: np.ndarray, chosen: int | None) -> None:
        self._reference_m = float(distances_m[chosen] if chosen is not None else distances_m.min())

    def _hovered(self, body: BodyFrame, targets: _Targets) -> str | None:
        raise NotImplementedError

    def _cursor(self, body: BodyFrame, distance_m: float | None) -> np.ndarray:
        raise NotImplementedError


class _HandTechnique(Technique):
    """A virtual hand point somewhere; a target is hovered when the point is inside its sphere (+ tolerance)."""

    def _hovered(self, body: BodyFrame, targets: _Targets) -> str | None:
        point = self._cursor(body, None)
        if not np.isfinite(point).all():
            return None
        outside_m = np.sqrt(((targets.centres - point) ** 2).sum(axis=1)) - targets.radii    # < 0 inside
        best = int(np.argmin(outside_m))                  # the deepest; the first of equals
        return targets.keys[best] if outside_m[best] <= self.tolerance_m else None


class VirtualHand(_HandTechnique):
    """The virtual hand is the tracked hand, ``shoulder + scale (hand - shoulder)``.

    ``scale`` (default 1: the hand itself) > 1 lengthens the arm linearly; ``tolerance_m`` is added to every
    target's radius.
    """
    name = "virtual_hand"
    label = "Virtual hand"

    def __init__(self, scale: float = 1.0, **common: Any) -> None:
        super().__init__(**common)
        self.scale = _positive(self.name, "scale", scale)

    def _cursor(self, body: BodyFrame, distance_m: float | None) -> np.ndarray:
        return body.shoulder_m + self.scale * (body.hand_m - body.shoulder_m)

    def hand_for(self, body: BodyFrame, point_m: np.ndarray, reach_m: float | None = None) -> np.ndarray:
        return body.shoulder_m + (np.asarray(point_m, float) - body.shoulder_m) / self.scale


class GoGo(_HandTechnique):
    """Go-Go's non-linear arm extension (Poupyrev et al. 1996), measured from ``origin`` ("shoulder" or "torso").

    ``r_r = |hand - origin|``; ``r_v = r_r`` when ``r_r < D``, else ``r_r + k (r_r - D)^2``; the virtual hand is at
    ``r_v`` along origin->hand. ``D = threshold_fraction * arm_length_m`` (2/3 in the paper: within two thirds of
    the arm the hand is a plain virtual hand). ``k_per_m`` is the paper's coefficient; when None it is chosen so the
    stretched arm reaches ``full_reach_m`` at full extension: ``k = (full_reach_m - L) / (L - D)^2``.
    """
    name = "gogo"
    label = "Go-Go"

    def __init__(self, arm_length_m: float = 0.65, threshold_fraction: float = 2 / 3, k_per_m: float | None = None,
                 full_reach_m: float = 3.0, origin: str = "shoulder", **common: Any) -> None:
        super().__init__(**common)
        self.arm_length_m = _positive(self.name, "arm_length_m", arm_length_m)
        if not (isinstance(threshold_fraction, (int, float)) and 0 < threshold_fraction < 1):
            raise ValueError(f"gogo threshold_fraction must be between 0 and 1 (2/3 in the paper), "
                             f"got {threshold_fraction!r}")
        self.threshold_fraction = float(threshold_fraction)
        if origin not in ("shoulder", "torso"):
            raise ValueError(f"gogo origin must be 'shoulder' or 'torso', got {origin!r}")
        self.origin = origin
        self.full_reach_m = _positive(self.name, "full_reach_m", full_reach_m)
        if k_per_m is None:
            if self.full_reach_m <= self.arm_length_m:
                raise ValueError(f"gogo full_reach_m ({full_reach_m}) must exceed arm_length_m ({arm_length_m})")
            self.k_per_m = (self.full_reach_m - self.arm_length_m) / (self.arm_length_m - self.threshold_m) ** 2
        else:
            self.k_per_m = _positive(self.name, "k_per_m", k_per_m)

    @property
    def threshold_m(self) -> float:
        return self.threshold_fraction * self.arm_length_m

    def virtual_distance_m(self, real_m: float) -> float:
        """The paper's mapping r_r -> r_v."""
        d = self.threshold_m
        return real_m if real_m < d else real_m + self.k_per_m * (real_m - d) ** 2

    def real_distance_m(self, virtual_m: float) -> float:
        """Its inverse, r_v -> r_r (the root of k x^2 + x + D - r_v = 0 with x = r_r - D >= 0)."""
        d = self.threshold_m
        if virtual_m < d:
            return virtual_m
        return d + (-1.0 + math.sqrt(1.0 + 4.0 * self.k_per_m * (virtual_m - d))) / (2.0 * self.k_per_m)

    def _origin(self, body: BodyFrame) -> np.ndarray:
        return body.shoulder_m if self.origin == "shoulder" else torso_m(body)

    def _cursor(self, body: BodyFrame, distance_m: float | None) -> np.ndarray:
        origin = self._origin(body)
        arm = body.hand_m - origin
        real_m = float(np.linalg.norm(arm))
        if real_m < _MIN_LENGTH_M:
            return body.hand_m.copy()
        return origin + arm * (self.virtual_distance_m(real_m) / real_m)

    def hand_for(self, body: BodyFrame, point_m: np.ndarray, reach_m: float | None = None) -> np.ndarray:
        origin = self._origin(body)
        to_point = np.asarray(point_m, float) - origin
        virtual_m = float(np.linalg.norm(to_point))
        if virtual_m < _MIN_LENGTH_M:
            return origin.copy()
        return origin + to_point * (self.real_distance_m(virtual_m) / virtual_m)


def _ray_length_for_reach(eye: np.ndarray, u: np.ndarray, shoulder: np.ndarray, reach_m: float) -> float:
    """s >= 0 with |eye + s u - shoulder| = reach_m (the far root), or the closest point when the ray stays beyond."""
    b = float(u @ (eye - shoulder))
    c = float((eye - shoulder) @ (eye - shoulder)) - reach_m ** 2
    disc = b * b - c
    return max(0.0, -b + math.sqrt(disc)) if disc >= 0 else max(0.0, -b)


class Aperture(Technique):
    """Aperture selection (Forsberg et al. 1996): a cone from the eye (``head_m``) through the hand.

    The half-angle is ``atan(aperture_radius_m / |hand - eye|)``, clipped to ``[min_half_angle_deg,
    max_half_angle_deg]``: the aperture is a circle of fixed size held in the hand, so bringing it closer to the eye
    widens the cone. A target is inside when the cone meets its sphere (angle to its centre minus its angular radius
    ``asin(r/d)`` within the half-angle); of those the one with the smallest angular distance relative to its
    angular size (angle / angular radius) wins, ties to the nearest. ``default_distance_m`` places the cursor
    before any target has been seen. Manipulation: the object follows the cone's point at its grab distance.
    """
    name = "aperture"
    label = "Aperture"

    def __init__(self, aperture_radius_m: float = 0.05, min_half_angle_deg: float = 1.0,
                 max_half_angle_deg: float = 20.0, default_distance_m: float = 2.0, **common: Any) -> None:
        super().__init__(**common)
        self.aperture_radius_m = _positive(self.name, "aperture_radius_m", aperture_radius_m)
        self.min_half_angle_deg = _positive(self.name, "min_half_angle_deg", min_half_angle_deg)
        self.max_half_angle_deg = _positive(self.name, "max_half_angle_deg", max_half_angle_deg)
        if not self.min_half_angle_deg <= self.max_half_angle_deg < 90:
            raise ValueError(f"aperture needs min_half_angle_deg <= max_half_angle_deg < 90, got "
                             f"{min_half_angle_deg!r} and {max_half_angle_deg!r}")
        self.default_distance_m = _positive(self.name, "default_distance_m", default_distance_m)

    def half_angle_rad(self, body: BodyFrame) -> float:
        distance_m = float(np.linalg.norm(body.hand_m - body.head_m))
        angle = math.degrees(math.atan2(self.aperture_radius_m, distance_m))
        return math.radians(min(self.max_half_angle_deg, max(self.min_half_angle_deg, angle)))

    def _hovered(self, body: BodyFrame, targets: _Targets) -> str | None:
        axis = _unit(body.hand_m - body.head_m)
        if axis is None:
            return None
        half = self.half_angle_rad(body)
        to_centre = targets.centres - body.head_m
        d = np.sqrt((to_centre ** 2).sum(axis=1))
        radius = targets.radii + self.tolerance_m
        inside = d <= radius                              # the eye is inside it: it fills the view
        safe_d = np.where(inside, 1.0, d)
        angle = np.where(inside, 0.0, np.arccos(np.clip(to_centre @ axis / safe_d, -1.0, 1.0)))
        angular_radius = np.where(inside, math.pi / 2, np.arcsin(np.clip(radius / safe_d, 0.0, 1.0)))
        score = np.where(angle - angular_radius <= half, angle / np.maximum(angular_radius, 1e-9), np.inf)
        self._remember_distance(d, None)
        if not np.isfinite(score).any():
            return None
        ties = np.flatnonzero(score <= score.min() + 1e-9)
        chosen = int(ties[np.argmin(d[ties])])            # equal scores: the nearest
        self._remember_distance(d, chosen)
        return targets.keys[chosen]

    def _cursor(self, body: BodyFrame, distance_m: float | None) -> np.ndarray:
        axis = _unit(body.hand_m - body.head_m)
        if axis is None:
            return _NAN3.copy()
        return body.head_m + axis * (distance_m or self.default_distance_m)

    def grab(self, body: BodyFrame, target: Target) -> None:
        self._reference_m = float(np.linalg.norm(target.centre_m - body.head_m))
        super().grab(body, target)

    def hand_for(self, body: BodyFrame, point_m: np.ndarray, reach_m: float | None = None) -> np.ndarray:
        u = _unit(np.asarray(point_m, float) - body.head_m)
        if u is None:
            return body.hand_m.copy()
        reach = float(np.linalg.norm(body.hand_m - body.shoulder_m)) if reach_m is None else reach_m
        return body.head_m + u * _ray_length_for_reach(body.head_m, u, body.shoulder_m, reach)


class Homer(Technique):
    """HOMER (Bowman & Hodges 1997): select by ray casting, manipulate with the hand.

    The ray starts at the hand and points along ``origin``->hand (``origin`` "shoulder": the straight arm, or
    "head": the eye-hand line; the trackers give no hand orientation). The first target the ray enters (radius +
    ``tolerance_m``) is hovered. Once grabbed, the object's distance from the torso is the hand's distance from the
    torso times the ratio of the two at grab time, along the torso->hand direction (plus the grab-time offset, so
    the object does not jump).
    """
    name = "homer"
    label = "HOMER"

    def __init__(self, origin: str = "shoulder", default_distance_m: float = 2.0, **common: Any) -> None:
        super().__init__(**common)
        if origin not in ("shoulder", "head"):
            raise ValueError(f"homer origin must be 'shoulder' or 'head', got {origin!r}")
        self.origin = origin
        self.default_distance_m = _positive(self.name, "default_distance_m", default_distance_m)
        self._ratio: float | None = None

    def _ray(self, body: BodyFrame) -> tuple[np.ndarray, np.ndarray] | None:
        origin = body.shoulder_m if self.origin == "shoulder" else body.head_m
        u = _unit(body.hand_m - origin)
        return None if u is None else (body.hand_m, u)

    def _hovered(self, body: BodyFrame, targets: _Targets) -> str | None:
        ray = self._ray(body)
        if ray is None:
            return None
        start, u = ray
        to_centre = targets.centres - start
        along_m = to_centre @ u
        distance_sq = (to_centre ** 2).sum(axis=1)
        miss_sq = distance_sq - along_m ** 2
        radius = targets.radii + self.tolerance_m
        hit = (miss_sq <= radius ** 2) & (along_m + radius >= 0)      # on the ray, not wholly behind the hand
        entry_m = np.where(hit, along_m - np.sqrt(np.maximum(0.0, radius ** 2 - miss_sq)), np.inf)
        distances = np.sqrt(distance_sq)
        if not hit.any():
            self._remember_distance(distances, None)
            return None
        chosen = int(np.argmin(entry_m))                  # the first the ray enters
        self._remember_distance(distances, chosen)
        return targets.keys[chosen]

    def _cursor(self, body: BodyFrame, distance_m: float | None) -> np.ndarray:
        ray = self._ray(body)
        if ray is None:
            return _NAN3.copy()
        start, u = ray
        return start + u * (distance_m or self.default_distance_m)

    def grab(self, body: BodyFrame, target: Target) -> None:
        self._held_m = target.centre_m.copy()
        self._ratio, self._grab_offset_m = None, np.zeros(3)
        frame = self.filtered(body)
        if frame is None:
            return
        torso = torso_m(frame)
        hand_m = float(np.linalg.norm(frame.hand_m - torso))
        u = _unit(frame.hand_m - torso)
        if u is None:
            return
        object_m = float(np.linalg.norm(target.centre_m - torso))
        self._ratio = object_m / hand_m
        self._grab_offset_m = target.centre_m - (torso + u * object_m)

    def manipulate(self, body: BodyFrame) -> np.ndarray:
        if self._held_m is None:
            raise RuntimeError("homer.manipulate before grab: grab(body, target) first")
        frame = self.filtered(body)
        if frame is not None and self._ratio is not None and self._grab_offset_m is not None:
            torso = torso_m(frame)
            to_hand = frame.hand_m - torso
            u = _unit(to_hand)
            if u is not None:
                self._held_m = torso + u * (float(np.linalg.norm(to_hand)) * self._ratio) + self._grab_offset_m
        return self._held_m.copy()

    def release(self) -> None:
        super().release()
        self._ratio = None

    def hand_for(self, body: BodyFrame, point_m: np.ndarray, reach_m: float | None = None) -> np.ndarray:
        reach = float(np.linalg.norm(body.hand_m - body.shoulder_m)) if reach_m is None else reach_m
        if self.origin == "shoulder":
            u = _unit(np.asarray(point_m, float) - body.shoulder_m)
            return body.hand_m.copy() if u is None else body.shoulder_m + u * reach
        u = _unit(np.asarray(point_m, float) - body.head_m)
        if u is None:
            return body.hand_m.copy()
        return body.head_m + u * _ray_length_for_reach(body.head_m, u, body.shoulder_m, reach)


TECHNIQUES: dict[str, type[Technique]] = {cls.name: cls for cls in (VirtualHand, GoGo, Aperture, Homer)}


def make_technique(name: str, **params: Any) -> Technique:
    """The technique called ``name`` (a key of :data:`TECHNIQUES`) with its parameters (see each class)."""
    if name not in TECHNIQUES:
        raise ValueError(f"unknown interaction technique {name!r}; known: {', '.join(sorted(TECHNIQUES))}")
    cls = TECHNIQUES[name]
    try:
        return cls(**params)
    except TypeError as error:
        raise ValueError(f"{name}: {error}; its parameters are {', '.join(_parameter_names(cls))}") from error
