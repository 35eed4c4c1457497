"""Keyboard and mouse as plain sources.

The game window owns the keys, so the game feeds a :class:`KeyState` every frame and these sources
read it; any node (the simulated patient, a recorder) can then take keys as input like any device.

Rig snippet::

    - type: simulated_patient
      inputs:
        - type: keyboard
"""
from __future__ import annotations

import threading

from input_plugins.node import Source
from input_plugins.sample import Sample


class KeyState:
    """Held and freshly pressed actions plus the mouse position, written by the game thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._held: frozenset[str] = frozenset()
        self._pressed: list[str] = []
        self.mouse: tuple[float, float] | None = None

    def update(self, held: set[str], pressed: set[str], mouse: tuple[float, float] | None = None) -> None:
        with self._lock:
            self._held = frozenset(held)
            self._pressed.extend(sorted(pressed))
            self.mouse = mouse

    def take(self) -> tuple[frozenset[str], list[str]]:
        with self._lock:
            pressed, self._pressed = self._pressed, []
            return self._held, pressed


class KeyboardSource(Source):
    type_name = "keyboard"
    description = "the game window's keys as actions (keyboard.held, keyboard.pressed)"

    @classmethod
    def probe(cls) -> str:
        return "usable (fed by the game window)"

    def poll(self, now_s: float) -> None:
        state = self.context.keyboard
        if state is None:
            return
        held, pressed = state.take()
        self.emit(Sample(now_s, "keyboard.held", tuple(sorted(held))))
        for action in pressed:
            self.emit(Sample(now_s, "keyboard.pressed", action))


class MouseSource(Source):
    type_name = "mouse"
    description = "the mouse position in the game window (mouse.pos, -1..1)"

    @classmethod
    def probe(cls) -> str:
        return "usable (fed by the game window)"

    def poll(self, now_s: float) -> None:
        state = self.context.keyboard
        if state is not None and state.mouse is not None:
            self.emit(Sample(now_s, "mouse.pos", state.mouse))
