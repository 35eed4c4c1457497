"""The station's commands, applied on the game's frame loop (`game.station_link` drains them from the hub).

Each command is a dict from the station's server (``"id"`` and ``"by"``, the logged-in name, added there) and gets
exactly one ``hub.reply(id, ok, message)``: a sentence the therapist reads. Nothing is clamped: a value outside a
setting's range, or of the wrong type, is refused and nothing is kept. Every change goes into the profile's history
with who made it (``why="from the station by <name>"``), the profile is saved, and the session logs it.

    handler = CommandHandler(app, hub, on_settings_changed=builder.refresh_minigames)
    handler.apply({"id": "c1", "by": "Dr Berg", "type": "pause"})      # hub.reply("c1", True, "Paused Lantern Lift")

A malformed command (not a mapping, no type, an unknown type, a missing field) is refused and counted in
`refused`; an exception inside a command is caught, logged and counted in `errors`: the frame loop never sees it.
"""
from __future__ import annotations

import logging
import math
from collections import deque
from typing import Any

from game.flow import TRANSITIONS
from game.parameters import Parameter, resolve
from game.station_snapshot import is_minigame_scene
from profiles.profile import HAPTICS_MODES

log = logging.getLogger(__name__)


class Refused(Exception):
    """A command the game will not carry out; the message is the sentence the station shows."""


def _unit(parameter: Parameter) -> str:
    return f" {parameter.unit}" if parameter.unit else ""


def check_value(parameter: Parameter, value: Any) -> Any:
    """``value`` if it is a valid setting of ``parameter`` (an integral float for an int becomes an int), else
    `Refused` with the sentence: "Lanterns to light must lie between 2 and 20 lifts; 55 was not kept"."""
    label, kind = parameter.label, parameter.type
    if kind is bool:
        if not isinstance(value, bool):
            raise Refused(f"{label} must be true or false; {value!r} was not kept")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise Refused(f"{label} must be text; {value!r} was not kept")
        if parameter.choices and value not in parameter.choices:
            raise Refused(f"{label} must be one of {', '.join(parameter.choices)}; {value!r} was not kept")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise Refused(f"{label} must be a number; {value!r} was not kept")
    if kind is int:
        if float(value) != int(value):
            raise Refused(f"{label} must be a whole number; {value!r} was not kept")
        value = int(value)
    else:
        value = float(value)
    if parameter.range is not None:
        low, high = parameter.range
        if not low <= value <= high:
            raise Refused(f"{label} must lie between {low:g} and {high:g}{_unit(parameter)}; {value:g} was not kept")
    return value


def route_to_minigame(state: str) -> list[str] | None:
    """The shortest legal walk of `game.flow.TRANSITIONS` from ``state`` to the MiniGame state (without it), or None.

    >>> route_to_minigame("Ship"), route_to_minigame("Results"), route_to_minigame("Calibration")
    (['Island'], [], ['Configure', 'Ship', 'Island'])
    """
    paths: dict[str, list[str]] = {state: []}
    queue = deque([state])
    while queue:
        here = queue.popleft()
        for there in TRANSITIONS.get(here, []):
            if there == "MiniGame":
                return paths[here]
            if there not in paths:
                paths[there] = paths[here] + [there]
                queue.append(there)
    return None


class CommandHandler:
    """Validates and applies station commands on the app (`game.app.MaguptaApp`); see the module docstring."""

    def __init__(self, app: Any, hub: Any, on_settings_changed: Any = None) -> None:
        self.app = app
        self.hub = hub
        self.on_settings_changed = on_settings_changed or (lambda: None)
        self.applied = 0
        self.refused = 0
        self.errors = 0
        self._handlers = {"pause": self._pause, "resume": self._resume, "end": self._end,
                          "start_minigame": self._start_minigame, "set_parameters": self._set_parameters,
                          "set_haptic_strength": self._set_haptic_strength}

    def apply(self, command: Any) -> None:
        """Carry out one command and reply to it; never raises."""
        command_id = command.get("id") if isinstance(command, dict) else None
        try:
            if not isinstance(command, dict):
                raise Refused(f"a command is a mapping with a type, not {type(command).__name__}")
            kind = command.get("type")
            handler = self._handlers.get(kind) if isinstance(kind, str) else None
            if handler is None:
                raise Refused(f"unknown command {kind!r}; known: {', '.join(self._handlers)}")
            by = command.get("by")
            message = handler(command, str(by) if by else "the station")
        except Refused as refusal:
            self.refused += 1
            self._reply(command_id, False, str(refusal))
            return
        except Exception as exc:        # a bug here must not stop the game: logged, counted, answered
            self.errors += 1
            log.exception("station command %r failed", command)
            self._reply(command_id, False, f"the game could not carry this out ({exc.__class__.__name__}: {exc})")
            return
        self.applied += 1
        self._reply(command_id, True, message)

    def _reply(self, command_id: Any, ok: bool, message: str) -> None:
        if command_id is None:
            log.warning("station command without an id (%s): %s", "done" if ok else "refused", message)
            return
        self.hub.reply(str(command_id), ok, message)

    # --- the running mini-game ----------------------------------------------------------------------------------
    def _running(self, verb: str) -> Any:
        scene = self.app.scene
        if not is_minigame_scene(scene):
            raise Refused(f"no mini-game is running (the game is on the {getattr(scene, 'name', 'start')} screen): "
                          f"nothing to {verb}")
        return scene

    def _pause(self, command: dict, by: str) -> str:
        scene = self._running("pause")
        name = scene.entry.cls.name
        if scene.paused:
            return f"{name} was already paused"
        scene.paused = True
        self.app.session.event("station", action="pause", game=scene.game_id, by=by)
        self.app.notices.post(f"Paused from the station by {by}")
        return f"Paused {name}"

    def _resume(self, command: dict, by: str) -> str:
        scene = self._running("resume")
        name = scene.entry.cls.name
        if not scene.paused:
            return f"{name} was not paused"
        scene.paused = False
        self.app.session.event("station", action="resume", game=scene.game_id, by=by)
        return f"Resumed {name}"

    def _end(self, command: dict, by: str) -> str:
        scene = self._running("end")
        name = scene.entry.cls.name
        self.app.session.event("station", action="end", game=scene.game_id, by=by)
        scene.end(aborted=True)
        return f"Ended {name}; what was collected is kept"

    def _game(self, command: dict) -> tuple[str, Any]:
        game = command.get("game")
        entry = self.app.minigames.get(game) if isinstance(game, str) else None
        if entry is None:
            raise Refused(f"there is no mini-game {game!r}; known: {', '.join(self.app.minigames)}")
        return game, entry

    def _start_minigame(self, command: dict, by: str) -> str:
        game, entry = self._game(command)
        scene = self.app.scene
        if is_minigame_scene(scene):
            raise Refused(f"{scene.entry.cls.name} is running: end it before starting another")
        flow = self.app.flow
        if flow.state == "Calibration":
            raise Refused("a calibration is being recorded at the game: finish it there first")
        route = route_to_minigame(flow.state or "Off")
        if route is None:
            raise Refused(f"no way from the {flow.state} screen to a mini-game")
        for state in route:
            if not flow.go(state):
                raise Refused(f"the game refused to leave for the {state} screen ({flow.refusals[-1]})")
        if not flow.go("MiniGame", game=game):
            raise Refused(f"the game refused to start {entry.cls.name} ({flow.refusals[-1]})")
        self.app.session.event("station", action="start_minigame", game=game, by=by)
        return f"Started {entry.cls.name}"

    # --- settings -----------------------------------------------------------------------------------------------
    def _set_parameters(self, command: dict, by: str) -> str:
        game, entry = self._game(command)
        values = command.get("values")
        if not isinstance(values, dict) or not values:
            raise Refused("set_parameters needs values: a mapping of setting keys to values, e.g. {\"lanterns\": 8}")
        parameters = entry.cls.parameters
        unknown = [k for k in values if k not in parameters]
        if unknown:
            raise Refused(f"{entry.cls.name} has no setting {', '.join(map(repr, unknown))}; "
                          f"its settings: {', '.join(parameters)}")
        checked = {key: check_value(parameters[key], value) for key, value in values.items()}  # all or nothing
        app = self.app
        old = dict(app.settings.get(game, {}))
        current, _ = resolve(parameters, old, app.profile.values())
        changed = {k: v for k, v in checked.items() if current.get(k) != v or k not in old}
        if not changed:
            return f"{entry.cls.name}: nothing changed"
        new = {**old, **changed}
        app.settings[game] = new
        app.profile.log(f"settings.{game}", old, dict(new), why=f"from the station by {by}")
        app.save_profile()
        app.session.event("configuration", game=game, old=old, new=new, by=by)
        app.notices.post(f"Settings of {entry.cls.name} changed from the station by {by}")
        self.on_settings_changed()
        said = ", ".join(f"{parameters[k].label} {parameters[k].format(v)}" for k, v in changed.items())
        message = f"Saved for {entry.cls.name}: {said}"
        scene = app.scene
        if is_minigame_scene(scene) and scene.game_id == game:
            message += "; the game running now keeps its settings, they take effect when it starts again"
        return message

    def _set_haptic_strength(self, command: dict, by: str) -> str:
        mode, value = command.get("mode"), command.get("value")
        if mode not in HAPTICS_MODES:
            raise Refused(f"there is no haptic mode {mode!r}; known: {', '.join(HAPTICS_MODES)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise Refused(f"the {mode} strength must be a number from 0 to 1; {value!r} was not kept")
        if not 0.0 <= value <= 1.0:
            raise Refused(f"the {mode} strength must lie between 0 and 1; {value:g} was not kept")
        app = self.app
        strength = app.profile.haptics.setdefault("strength", {})
        old = strength.get(mode)
        value = round(float(value), 3)
        if old == value:
            return f"The {mode} strength was already {value * 100:.0f} %"
        strength[mode] = value
        app.profile.log(f"haptics.strength.{mode}", old, value, why=f"from the station by {by}")
        app.save_profile()
        app.session.event("configuration", game="haptics", old={f"strength.{mode}": old},
                          new={f"strength.{mode}": value}, by=by)
        suffix = "" if app.haptics.available else " (no haptic device on this rig: it applies when one is there)"
        return f"The {mode} strength is now {value * 100:.0f} %{suffix}"
