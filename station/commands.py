"""What a browser may send over the websocket, checked for shape before anything reaches the game.

The game link checks the meaning (a parameter's range, a known game); this module only makes sure that what is
forwarded has the contract's shape, so the game never sees junk.

>>> parse('{"type": "set_parameters", "game": "lantern_lift", "values": {"reaches": 12}, "ref": "f1"}')
({'type': 'set_parameters', 'game': 'lantern_lift', 'values': {'reaches': 12}}, 'f1')
>>> parse('{"type": "launch_rockets"}')  # doctest: +ELLIPSIS
Traceback (most recent call last):
station.commands.CommandError: unknown message type 'launch_rockets'; known: end, heartbeat, ...
>>> parse('{"type": "set_haptic_strength", "mode": "cue", "value": "loud"}')
Traceback (most recent call last):
station.commands.CommandError: set_haptic_strength: 'value' must be a number, not str
"""
from __future__ import annotations

import json
import math
from typing import Any

#: Commands the game carries out; they need the control lock.
CONTROL: dict[str, dict[str, str]] = {
    "pause": {},
    "resume": {},
    "end": {},
    "start_minigame": {"game": "name"},
    "set_parameters": {"game": "name", "values": "values"},
    "set_haptic_strength": {"mode": "name", "value": "number"},
}
#: Messages the server answers itself.
SESSION: dict[str, dict[str, str]] = {"heartbeat": {}, "take_control": {}, "release_control": {}}
KNOWN = {**CONTROL, **SESSION}
MAX_VALUES = 64
MAX_TEXT = 200


class CommandError(ValueError):
    """A message that is not a valid command; the text goes back to the browser that sent it."""


def _check(kind: str, key: str, value: Any, spec: str) -> Any:
    if spec == "name":
        if not isinstance(value, str) or not 0 < len(value) <= 64:
            raise CommandError(f"{kind}: {key!r} must be a name of 1 to 64 characters")
        return value
    if spec == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise CommandError(f"{kind}: {key!r} must be a number, not {type(value).__name__}")
        return value
    # "values": parameter key -> a number, a boolean or a short text (the game checks each against its parameter)
    if not isinstance(value, dict) or not 0 < len(value) <= MAX_VALUES:
        raise CommandError(f"{kind}: {key!r} must map 1 to {MAX_VALUES} parameter names to values")
    for name, item in value.items():
        if not isinstance(name, str) or not 0 < len(name) <= 64:
            raise CommandError(f"{kind}: parameter names must be 1 to 64 characters")
        if isinstance(item, float) and not math.isfinite(item):
            raise CommandError(f"{kind}: {name!r} must be a finite number")
        if not isinstance(item, (bool, int, float, str)) or (isinstance(item, str) and len(item) > MAX_TEXT):
            raise CommandError(f"{kind}: {name!r} must be a number, true/false or a short text")
    return dict(value)


def parse(text: str) -> tuple[dict[str, Any], str | None]:
    """(command without extras, the browser's "ref" to echo) from one websocket text message."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CommandError(f"not JSON ({exc.msg})") from exc
    except RecursionError as exc:
        raise CommandError("not a command: nested too deeply") from exc
    if not isinstance(data, dict):
        raise CommandError("a message must be a JSON object with a \"type\"")
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in KNOWN:
        raise CommandError(f"unknown message type {kind!r}; known: {', '.join(sorted(KNOWN))}")
    ref = data.get("ref")
    if ref is not None and (not isinstance(ref, str) or len(ref) > 64):
        raise CommandError("'ref' must be a text of at most 64 characters")
    fields = KNOWN[kind]
    extra = sorted(set(data) - set(fields) - {"type", "ref"})
    if extra:
        raise CommandError(f"{kind}: unknown field(s) {', '.join(extra)}; it takes {sorted(fields) or 'none'}")
    command: dict[str, Any] = {"type": kind}
    for key, spec in fields.items():
        if key not in data:
            raise CommandError(f"{kind}: {key!r} is missing")
        command[key] = _check(kind, key, data[key], spec)
    return command, ref
