"""The mini-game API: everything a mini-game may use. A mini-game imports this module and nothing else
of the game, and never a device or a global: the host hands it its services.

A mini-game is a folder under ``minigames/`` whose ``__init__.py`` sets ``minigame = <class>``::

    from game.minigame_api import MiniGame, Parameter

    class Lanterns(MiniGame):
        name = "Lantern Lift"
        description = "Raise a hand above the line to light each lantern."
        rationale = "Repeated overhead reaching for shoulder mobility."
        signals = ("reach.left.height_m", "reach.right.height_m")
        parameters = {"lanterns": Parameter(int, 6, "Lanterns", range=(3, 20))}

        def start(self, services):
            self.services = services            # bus, hud, audio, avatar, rewards, log, params, world ...
        def update(self, dt_s):
            if self.services.bus.value("reach.left.height_m", 0) > 2.0:
                self.services.rewards.collect("shell")
                self.finish(success=True, summary=["Well reached!"])

    minigame = Lanterns

Measures a game computes from what it read off the bus are services too, never an import of the input
layer. ``services.emg`` holds the upper-trapezius EMG measures (reference 7.2.3) over RMS envelopes in uV,
e.g. the ``emg.trapezius_<side>.rms_uv`` values a game collected frame by frame::

    emg = self.services.emg
    emg.relative_rest_time([4.0, 20.0, 9.0, 30.0], threshold=10.0)   # 0.5: the time below 10 uV
    emg.cocontraction(active=[40.0, 60.0], other=[10.0, 15.0])         # 0.25: the idle side over the reaching one

The study's measures (reference 7.5.1.4) are re-exported from `mocap.parameters.study`, so each game's figures
are the study's: ``mean_over_time`` (walking speed over the game), ``reach_peaks`` (each reach's top where the
wrist's velocity crosses zero), ``SwingTracker`` and ``swing_arcs`` (head movements carried through neutral)::

    from game.minigame_api import mean_over_time
    mean_over_time([0.0, 2.0, 3.0], [3.0, 3.0, 6.0])     # 3.5 km/h: weighted by time, not by frame

Haptic feedback goes through ``services.haptics`` (a `HapticsApi`), never a device. It is safe to call always:
with no haptic device in the rig, or feedback switched off for this patient or this game, every call does
nothing. Calls made before the first ``update`` do nothing either (the host connects it once the game started)::

    haptics = self.services.haptics
    haptics.cue("success")                                        # a short pattern on the sleeve
    haptics.contact("forearm_r", point_m=(0.3, 1.0, 1.4), normal=(0, 0, -1), intensity=0.8)   # a touch
    haptics.guide("forearm_r", target_position_m=(0.2, 0.9, 2.0))  # every frame while guiding the limb there
    haptics.stop_guiding("forearm_r")
    haptics.saltation("up", speed_m_s=0.4)                        # a stroke along the arm, 0.4 m/s upwards

Positions are in the game's world (the ``world`` node's frame, metres), as the avatar stands in it; segments are
the avatar's (``upper_arm_l``, ``forearm_r``, ``hand_l``, ``torso``, ``head`` ...).

A rig may not deliver every measure: a markerless camera that sees no ears, eyes or nose cannot measure the neck's
rotation. ``services.unmeasured`` says which of the game's ``signals`` the running rig cannot measure now, and why
(``{"head.rotation_deg": "no ear, eye or nose seen by any cell"}``; empty on a marker rig); the host keeps it
current frame by frame. A game that can do without some of its signals lists them in ``optional_signals`` and
says so on its own screen instead of giving numbers (Three Wind Gods greys the pipe it cannot hear); for any other
signal the host stops the game's clock and shows the rig's reason, as it does for a lost sensor::

    missing = self.services.unmeasured.get("head.rotation_deg")
    if missing:
        self.turn_label.setText(f"Turn: not measured ({missing})")

See the README section "Add a mini-game".
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from game.parameters import Parameter
from mocap.parameters import emg as _emg
from mocap.parameters.study import (
    REACH_START_ABOVE_REST_M,
    Arc,
    ReachPeak,
    SwingTracker,
    crosses_neutral,
    mean_over_time,
    reach_peaks,
    swing_arcs,
    through_neutral,
)

__all__ = ["Commands", "EmgMeasures", "HapticsApi", "KeyReader", "MiniGame", "MiniGameResult", "MiniGameServices",
           "Parameter", "RewardCollector", "MovementLog",
           # the study's measures (mocap.parameters.study), so every game reports them the same way
           "Arc", "REACH_START_ABOVE_REST_M", "ReachPeak", "SwingTracker", "crosses_neutral", "mean_over_time",
           "reach_peaks", "swing_arcs", "through_neutral"]


@dataclass
class MiniGameResult:
    """What a finished (or aborted) game hands to the rewards and the session log."""

    success: bool
    aborted: bool = False
    summary: list[str] = field(default_factory=list)      # plain sentences for the end screen
    artifacts: dict[str, int] = field(default_factory=dict)
    effort_fraction: float = 0.0                           # 0..1: how much of the game the player was active
    measures: dict[str, Any] = field(default_factory=dict)  # numbers for the therapist (units in the key names)


class RewardCollector:
    """Artifacts collected during one game; granted to the inventory when the game ends."""

    def __init__(self, artifact_types: dict[str, Any], inventory_counts: dict[str, int],
                 set_size: int, on_collect: Callable[[str, int, str], None] | None = None) -> None:
        self.types = artifact_types
        self._inventory_counts = inventory_counts
        self.set_size = set_size
        self.counts: dict[str, int] = {}
        self._on_collect = on_collect

    def collect(self, kind: str, count: int = 1, reason: str = "") -> None:
        if kind not in self.types:
            raise ValueError(f"unknown artifact type {kind!r}; known types: {sorted(self.types)}")
        self.counts[kind] = self.counts.get(kind, 0) + count
        if self._on_collect:
            self._on_collect(kind, count, reason)

    def total(self, kind: str) -> int:
        """Pieces of ``kind`` owned, counting this game's."""
        return self._inventory_counts.get(kind, 0) + self.counts.get(kind, 0)

    def to_next_bonus(self, kind: str) -> int:
        return self.set_size - self.total(kind) % self.set_size

    def label(self, kind: str) -> str:
        return self.types[kind].label

    def colour(self, kind: str) -> tuple[float, float, float]:
        return self.types[kind].colour


class MovementLog:
    """Per-movement records of one game (a reach, a head movement, a walking segment)."""

    def __init__(self, sink: Callable[..., None] | None = None) -> None:
        self.records: list[dict[str, Any]] = []
        self._sink = sink

    def record(self, kind: str, **fields: Any) -> None:
        entry = {"movement": kind, **fields}
        self.records.append(entry)
        if self._sink:
            self._sink("movement", **entry)


class EmgMeasures:
    """The upper-trapezius EMG measures (reference 7.2.3) over RMS envelopes (``services.emg``).

    Envelopes are sequences of RMS values, e.g. the ``emg.trapezius_<side>.rms_uv`` values read each frame.
    """

    def relative_rest_time(self, envelope: Sequence[float], threshold: float) -> float:
        """Fraction of the samples below ``threshold`` (the relaxed level, same unit); 0.0 for none."""
        return _emg.relative_rest_time(envelope, threshold)

    def cocontraction(self, active: Sequence[float], other: Sequence[float]) -> float:
        """During a one-arm movement: the other side's mean activity over the active side's (0.0 if it is idle)."""
        return _emg.cocontraction(active, other)


class HapticsApi:
    """Haptic feedback for a mini-game (``services.haptics``), no-op safe: without a device, with feedback off for
    this patient or this game, or before the host connected it, every call does nothing and ``enabled`` is False.

    >>> haptics = HapticsApi()                 # what a game gets on a rig with no haptic device
    >>> haptics.enabled
    False
    >>> haptics.cue("range_reached"); haptics.saltation("up", speed_m_s=0.3)   # nothing happens, nothing fails

    The host's `game.haptics_service` is behind it (``bind``); it turns the requests and the tracked body into
    the feedback modes' tactor commands, scaled by the therapist's strengths.
    """

    #: the cues a game may ask for (`cue`); an unknown name is refused, so a typo shows at once
    CUES = ("range_reached", "relax", "success", "miss", "warning")

    def __init__(self, backend: Any = None) -> None:
        self._backend = backend

    def bind(self, backend: Any) -> None:
        """The host connects the real feedback (a `game.haptics_service.GameHaptics`)."""
        self._backend = backend

    @property
    def bound(self) -> bool:
        """Whether the host has connected it (it does so before the game's ``start``)."""
        return self._backend is not None

    @property
    def enabled(self) -> bool:
        return self._backend is not None and bool(self._backend.enabled)

    @property
    def directions(self) -> tuple[str, ...]:
        """The saltation directions on the arm (reference Fig. 6.11), e.g. ``"up"``; () without a device."""
        return tuple(self._backend.directions) if self._backend is not None else ()

    def contact(self, segment: str, point_m: Sequence[float], normal: Sequence[float], intensity: float) -> None:
        """A touch between the avatar's ``segment`` and an object at ``point_m``, pressing along ``normal``
        (towards the body); ``intensity`` 0..1. The tactors nearest it buzz once."""
        if self.enabled:
            self._backend.contact(segment, point_m, normal, intensity)

    def touchable(self, node: Any, intensity: float = 1.0, name: str = "") -> None:
        """Mark a game object (a NodePath in the game's world) as something the body feels: when the avatar's
        body touches it (Panda3D collision; its own collision solids, else a box around its bounds, moving with
        it), the tactors nearest the contact buzz from the object's side, ``intensity`` 0..1, renewed while the
        touch lasts. Call once, at ``start``; removing the node removes the touch."""
        if self._backend is not None and hasattr(self._backend, "touchable"):
            self._backend.touchable(node, intensity, name)

    def guide(self, segment: str, target_position_m: Sequence[float] | None = None,
              target_rotation: Any = None) -> None:
        """Guide ``segment`` towards a position (world, m) and/or a rotation (3x3, world); call every frame."""
        if self.enabled:
            self._backend.guide(segment, target_position_m, target_rotation)

    def stop_guiding(self, segment: str | None = None) -> None:
        """Stop guiding ``segment`` (None: every segment)."""
        if self._backend is not None:
            self._backend.stop_guiding(segment)

    def saltation(self, direction: str, speed_m_s: float) -> None:
        """A stroke along the arm in ``direction`` (one of `directions`) at ``speed_m_s``, by sensory saltation."""
        if self.enabled:
            self._backend.saltation(direction, speed_m_s)

    def cue(self, name: str) -> None:
        """A short pattern that means ``name`` (one of `CUES`)."""
        if name not in self.CUES:
            raise ValueError(f"unknown haptic cue {name!r}; known cues: {', '.join(self.CUES)}")
        if self.enabled:
            self._backend.cue(name)


@dataclass
class MiniGameServices:
    """What the host hands a mini-game at ``start``."""

    bus: Any            # input_plugins.bus.BusReader: value(name), age_s(name), fresh(name), now_s()
    hud: Any            # game.hud.Hud bound to this game's 2D layer
    audio: Any          # game.audio.Audio: play(name), play_at(name, node), tone(...)
    avatar: Any         # game.avatar.Avatar already placed in ``world``
    rewards: RewardCollector
    log: MovementLog
    params: dict[str, Any]
    world: Any          # NodePath: the root of this game's 3D world (removed when the game ends)
    camera: Any         # NodePath: the camera, for the game to place
    shapes: Any         # assets.shapes: procedural geometry builders
    notify: Callable[[str], None] = print   # a short visible notice
    keys: Any = None    # KeyReader: pressed(action) / held(action) for key fallbacks ("left", "right", ...)
    previous: dict[str, Any] = field(default_factory=dict)   # this game's measures from last time
    emg: EmgMeasures = field(default_factory=EmgMeasures)   # EMG measures over collected envelopes
    haptics: HapticsApi = field(default_factory=HapticsApi)   # haptic feedback; no-op without a device
    #: which of the game's ``signals`` the rig cannot measure now -> why (kept current by the host; empty: all)
    unmeasured: dict[str, str] = field(default_factory=dict)


class KeyReader:
    """Read-only key actions for a mini-game's fallbacks (the host's Controls behind it)."""

    def __init__(self, controls: Any) -> None:
        self._controls = controls

    def pressed(self, action: str) -> bool:
        return self._controls.consume(action)

    def held(self, action: str) -> bool:
        return self._controls.held(action)


class Commands:
    """New spoken commands since the last call, with the arrow keys as fallback.

    ``Commands(services).poll()`` returns e.g. ``["left"]`` once per "left" said (or Left pressed).
    """

    def __init__(self, services: MiniGameServices, words: tuple[str, ...] = ("left", "right")) -> None:
        self.services, self.words = services, words
        signal = services.bus.get("speech.command")
        self._last_s = signal.time_s if signal is not None else float("-inf")   # what was said before is old

    def poll(self) -> list[str]:
        commands = []
        signal = self.services.bus.get("speech.command")
        if signal is not None and signal.time_s > self._last_s:
            self._last_s = signal.time_s
            if signal.value in self.words:
                commands.append(signal.value)
        keys = self.services.keys
        commands += [w for w in self.words if keys is not None and keys.pressed(w)]
        return commands


class MiniGame:
    """Base class of every mini-game. Override ``start`` and ``update``; call ``finish`` when done."""

    name: str = ""
    description: str = ""
    rationale: str = ""
    signals: tuple[str, ...] = ()
    #: the signals among ``signals`` the game can play without when the rig cannot measure them (it reads
    #: ``services.unmeasured`` and says so itself); without any of the others the host pauses it with the reason
    optional_signals: tuple[str, ...] = ()
    parameters: dict[str, Parameter] = {}
    #: where on the island its symbol stands: "temple", "cliff", "beach", "lagoon" or "" for any free spot
    site: str = ""
    #: which of its measures may raise which baseline of the patient's profile, e.g.
    #: ``{"mean_speed_kmh": "walking_speed_kmh"}`` (only by more than the parameter's minimum difference)
    baseline_measures: dict[str, str] = {}
    #: where the haptic tactors' figure is drawn when a haptic device is in the rig (its centre, in the HUD's
    #: coordinates: x from -aspect to +aspect, y from -1 to +1); None: the right edge, halfway up
    haptics_hud_pos: tuple[float, float] | None = None

    def __init__(self) -> None:
        self.finished = False
        self.success = False
        self.summary: list[str] = []
        self.services: MiniGameServices | None = None

    def start(self, services: MiniGameServices) -> None:
        self.services = services

    @property
    def time_left_s(self) -> float | None:
        """Seconds of play left before the game's time limit ends it; None: the game has no time limit (or has not
        started). The therapist's station shows it as the remaining time. A game with a time limit either assigns
        it and counts it down (``self.time_left_s = p["time_limit_s"]`` in ``start``, ``-= dt_s`` in ``update``, as
        Lantern Lift does) or overrides this property (the Temple reads its run's clock)."""
        return getattr(self, "_time_left_s", None)

    @time_left_s.setter
    def time_left_s(self, seconds: float | None) -> None:
        self._time_left_s = seconds

    def update(self, dt_s: float) -> None:
        raise NotImplementedError

    def finish(self, success: bool, summary: list[str] | None = None) -> None:
        self.finished, self.success = True, success
        self.summary = list(summary or [])

    def effort_fraction(self) -> float:
        """How much effort the player put in, 0..1. Override with the game's own measure."""
        return 1.0 if self.finished else 0.0

    def measures(self) -> dict[str, Any]:
        return {}

    def stop(self, aborted: bool = False) -> MiniGameResult:
        """Called once when the game ends, finished or aborted. Remove nothing: the host clears ``world``."""
        counts = dict(self.services.rewards.counts) if self.services else {}
        return MiniGameResult(success=self.success and not aborted, aborted=aborted, summary=self.summary,
                              artifacts=counts, effort_fraction=self.effort_fraction(), measures=self.measures())
