"""station.commands: only the contract's shapes go to the game."""
from __future__ import annotations

import doctest
import json

import pytest

import station.commands
from station.commands import CommandError, parse


def test_doctests() -> None:
    assert doctest.testmod(station.commands).failed == 0


@pytest.mark.parametrize("message", [
    {"type": "pause"}, {"type": "resume"}, {"type": "end"}, {"type": "start_minigame", "game": "lantern_lift"},
    {"type": "set_parameters", "game": "lantern_lift", "values": {"reaches": 12, "mirror": True, "hand": "left"}},
    {"type": "set_haptic_strength", "mode": "augmentation", "value": 0.5},
])
def test_the_contracts_commands_pass(message: dict) -> None:
    assert parse(json.dumps(message)) == (message, None)


@pytest.mark.parametrize("text", [
    "[]", "3", '{"type": 3}', '{"type": "pause", "id": "forged"}', '{"type": "pause", "by": "someone else"}',
    '{"type": "start_minigame"}', '{"type": "start_minigame", "game": ""}', '{"type": "start_minigame", "game": 7}',
    '{"type": "set_parameters", "game": "g", "values": {}}', '{"type": "set_parameters", "game": "g", "values": []}',
    '{"type": "set_parameters", "game": "g", "values": {"a": [1]}}',
    '{"type": "set_parameters", "game": "g", "values": {"a": NaN}}',
    '{"type": "set_haptic_strength", "mode": "cue", "value": true}',
    '{"type": "set_haptic_strength", "mode": "cue", "value": Infinity}', '{"type": "pause", "ref": 5}',
    "[" * 100_000,
])
def test_anything_else_is_refused_with_a_sentence(text: str) -> None:
    with pytest.raises(CommandError) as refused:
        parse(text)
    assert str(refused.value)
