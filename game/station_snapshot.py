"""What the therapist's station shows, as one JSON-able dict built from the running game (`game.station_link`).

``SnapshotBuilder(app).build()`` returns a fresh dict in the shape of the station contract (`station.hub`): the
patient, the scene, the running mini-game and its timer, every plottable bus signal with its unit, age and lost
state, the avatar's joints as a stick figure, the mini-games with their typed parameters and current values, the
haptic strengths, the devices that are lost. The station's server encodes it in its own thread, so nothing here is
ever mutated after it is handed over: what does not change (the parameter descriptions) is rebuilt, not edited.

    builder = SnapshotBuilder(app)
    snapshot = builder.build()          # ~0.1 ms on the default rig; the link calls it at most 30 times a second
    snapshot["signals"]["gait.speed_kmh"]  # {"value": 3.1, "unit": "km/h", "age_s": 0.02, "lost": False}
"""
from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from game.parameters import Parameter, resolve
from input_plugins.bus import SENSOR_LOST_AFTER_S
from profiles.profile import HAPTICS_MODES

#: Signals published about once a second (heart rate, electrode quality) count as lost after this, as the
#: mini-game's body line says (`game.body_status`); every other one after the bus's own rule.
SLOW_SIGNAL_LOST_AFTER_S = 3.0
MAX_LIST = 16          # a list longer than this (an image row, a point cloud) is not a plot: left out
MAX_TEXT = 64          # a longer string is not a state to show: left out
DEFAULT_STRENGTH = 0.7  # a mode missing from the profile plays at this (as `HapticsService.strength`)
DEVICE_CHECK_S = 0.5   # the graph's lost devices are read this often (as `MaguptaApp._report_devices` does)


def _number(value: Any) -> float | int | bool | None:
    """A plain JSON number (NaN and infinities become None: JSON has no spelling for them)."""
    if isinstance(value, (bool, int)):
        return value if not isinstance(value, np.integer) else int(value)
    number = float(value)
    return number if math.isfinite(number) else None


def plottable(value: Any) -> Any:
    """``value`` as the station may show it (a number, a short list of numbers, a short string), or ``...``
    (Ellipsis) when it is none of those (a pose, a skeleton document, an image). Not rounded: rounding every value
    30 times a second would cost the frame more than the longer JSON costs the server.

    >>> plottable(1.5), plottable(float("nan")), plottable(np.array([1.0, 2.0])), plottable("left"), plottable({})
    (1.5, None, [1.0, 2.0], 'left', Ellipsis)
    """
    kind = type(value)
    # The common cases first, by exact type: this runs for every signal 30 times a second.
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is int or kind is bool:
        return value
    if kind is np.ndarray:
        if value.ndim != 1 or value.size > MAX_LIST or value.dtype.kind not in "fiub":
            return ...
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            return [v if math.isfinite(v) else None for v in value.tolist()]
        return value.tolist()
    if kind is str:
        return value if len(value) <= MAX_TEXT else ...
    if kind is tuple or kind is list:
        if len(value) > MAX_LIST:
            return ...
        try:
            return [_number(v) for v in value]
        except (TypeError, ValueError):
            return ...
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return _number(value.item())
    return ...


#: The unit of an uncatalogued signal (a plugin's extra) read from its name's suffix, as the catalogue names them.
UNIT_SUFFIXES = (("_m_s", "m/s"), ("_kmh", "km/h"), ("_mm", "mm"), ("_m", "m"), ("_deg", "deg"), ("_dps", "deg/s"),
                 ("_bpm", "bpm"), ("_uv", "uV"), ("_hz", "Hz"), ("_ms", "ms"), ("_s", "s"), ("_n", "N"),
                 ("_pct", "%"))


@functools.lru_cache(maxsize=1024)
def _unit_from_name(name: str) -> str:
    """'hand.left.speed_m_s' -> 'm/s'; '' when the name says nothing."""
    return next((unit for suffix, unit in UNIT_SUFFIXES if name.endswith(suffix)), "")


@functools.lru_cache(maxsize=1024)
def _lost_after_s(name: str) -> float:
    return SLOW_SIGNAL_LOST_AFTER_S if name.startswith("heart.") or name.endswith(".quality") else \
        SENSOR_LOST_AFTER_S


def parameter_description(key: str, parameter: Parameter, value: Any) -> dict[str, Any]:
    """One setting as the station's form builds its control from it (the same facts as the Configure screen)."""
    return {"key": key, "label": parameter.label, "type": parameter.type.__name__, "unit": parameter.unit,
            "range": list(parameter.range) if parameter.range else None, "step": parameter.step,
            "choices": list(parameter.choices), "value": value, "description": parameter.description}


def _seconds_left(value: Any) -> float | None:
    """A game's ``time_left_s`` for the snapshot: rounded, never below 0; None without a time limit (or garbage).

    >>> _seconds_left(12.3456), _seconds_left(-0.5), _seconds_left(None), _seconds_left(float("nan"))
    (12.35, 0.0, None, None)
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
        return None
    return round(max(0.0, float(value)), 2)


def is_minigame_scene(scene: Any) -> bool:
    """The scene hosts a mini-game that has not ended (the game cannot import `scenes`: recognised by its shape)."""
    return getattr(scene, "name", None) == "minigame" and hasattr(scene, "game_id") and \
        not getattr(scene, "ended", True)


class SnapshotBuilder:
    """Builds the station's snapshot from the app (`game.app.MaguptaApp`); see the module docstring."""

    def __init__(self, app: Any) -> None:
        self.app = app
        self._minigames_key: Any = None
        self._minigames: list[dict[str, Any]] = []
        self._bones_key: Any = None
        self._bones: list[list[str]] = []
        self._lost_devices: dict[str, str] = {}
        self._device_check_s = math.inf

    # --- the whole snapshot -----------------------------------------------------------------------------------
    def build(self, dt_s: float = 0.0) -> dict[str, Any]:
        """A fresh snapshot; ``dt_s`` (game seconds since the last one) paces the lost-device check."""
        app = self.app
        scene = app.scene
        profile = app.profile
        return {
            "time_s": round(float(app.clock()), 3),
            "patient": {"id": profile.patient, "alias": profile.alias},
            "scene": getattr(scene, "name", None) or "none",
            "minigame": self.minigame(scene),
            "signals": self.signals(),
            "skeleton": self.skeleton(scene),
            "minigames": self.minigames(),
            "haptics": self.haptics(),
            "lost_devices": self.lost_devices(dt_s),
        }

    # --- parts ------------------------------------------------------------------------------------------------
    def minigame(self, scene: Any) -> dict[str, Any] | None:
        if not is_minigame_scene(scene):
            return None
        game = scene.game
        remaining = game.time_left_s        # the MiniGame API's property: None when the game has no time limit
        return {"id": scene.game_id, "name": scene.entry.cls.name, "elapsed_s": round(float(scene.active_s), 2),
                "remaining_s": _seconds_left(remaining),
                "paused": bool(scene.paused), "sensor_lost": list(self.app.bus.lost(game.signals))}

    def signals(self) -> dict[str, dict[str, Any]]:
        bus = self.app.bus
        now = bus.clock()
        out = {}
        for name, signal in bus.snapshot().items():
            if name == "pose":
                continue
            value = plottable(signal.value)
            if value is ...:
                continue
            age = now - signal.time_s
            out[name] = {"value": value, "unit": signal.unit or _unit_from_name(name), "age_s": age,
                         "lost": age > _lost_after_s(name)}
        return out

    def skeleton(self, scene: Any) -> dict[str, Any] | None:
        """The avatar's joints in its own frame (metres, x right, y forward, z up, feet at the origin): the stick
        figure faces the therapist whatever way the avatar walks on the island."""
        avatar = getattr(scene, "avatar", None)
        if avatar is None or not hasattr(avatar, "joint"):
            return None
        root = avatar.root
        if root.isEmpty():
            return None
        names = avatar.names()
        scale = root.getSx()
        joints = {}
        for name in names:
            position = avatar.joint(name).getPos(root) * scale
            joints[name] = [position.x, position.y, position.z]
        key = (id(avatar), tuple(names))
        if key != self._bones_key:
            self._bones = self._bones_of(avatar, names)
            self._bones_key = key
        return {"joints": joints, "bones": self._bones}

    @staticmethod
    def _bones_of(avatar: Any, names: list[str]) -> list[list[str]]:
        """Parent-child pairs, from the joints' own scene graph (a calibrated skeleton rebuilds it, names and all)."""
        bones = []
        for name in names:
            parent = avatar.joint(name).getParent()
            parent_name = parent.getName() if not parent.isEmpty() else ""
            if parent_name.startswith("joint-"):
                bones.append([parent_name[len("joint-"):], name])
        return bones

    def minigames(self) -> list[dict[str, Any]]:
        """The mini-games and their settings; rebuilt only when the profile changed (every change is logged in its
        history, so its length is the change counter) or the settings were replaced."""
        app = self.app
        settings = app.settings
        key = (len(app.profile.history), id(settings), tuple((g, id(s)) for g, s in settings.items()))
        if key != self._minigames_key:
            self._minigames = self._describe_minigames()
            self._minigames_key = key
        return self._minigames

    def refresh_minigames(self) -> None:
        """Rebuild the mini-games' descriptions on the next snapshot (after a change of settings)."""
        self._minigames_key = None

    def _describe_minigames(self) -> list[dict[str, Any]]:
        app = self.app
        patient_values = app.profile.values()
        out = []
        for game_id, entry in app.minigames.items():
            parameters = entry.cls.parameters
            values, _notices = resolve(parameters, app.settings.get(game_id), patient_values)
            out.append({"id": game_id, "name": entry.cls.name,
                        "parameters": [parameter_description(k, p, values[k]) for k, p in parameters.items()]})
        return out

    def haptics(self) -> dict[str, Any]:
        service = self.app.haptics
        strength = service.settings.get("strength", {})     # what `HapticsService.strength` reads, all at once
        return {"available": service.output is not None,
                "strength": {mode: float(strength.get(mode, DEFAULT_STRENGTH)) for mode in HAPTICS_MODES}}

    def lost_devices(self, dt_s: float) -> dict[str, str]:
        """The input devices the graph has lost, with their last error (read twice a second)."""
        self._device_check_s += dt_s
        if self._device_check_s >= DEVICE_CHECK_S:
            self._device_check_s = 0.0
            self._lost_devices = {node.type_name: str(node.last_error or "lost")
                                  for node in self.app.graph.nodes if node.lost}
        return dict(self._lost_devices)
