"""Keyboard and mouse as named actions. Scenes read actions here, never Panda3D events.

The input-layer issue replaces the key source with its keyboard/mouse plugins; the action names stay.
Autoplay and tests drive the game through :meth:`Controls.inject` and :meth:`Controls.hold`, exactly the
path a key press takes.

>>> controls = Controls()
>>> controls.inject("select")
>>> controls.begin_frame(); controls.pressed("select")
True
>>> controls.begin_frame(); controls.pressed("select")
False
"""
from __future__ import annotations

from collections.abc import Iterable

#: action -> Panda3D key names. Menus: arrows + Enter; roaming: WASD or arrows + mouse; Esc goes back.
KEYMAP: dict[str, tuple[str, ...]] = {
    "up": ("arrow_up", "w"), "down": ("arrow_down", "s"),
    "left": ("arrow_left", "a"), "right": ("arrow_right", "d"),
    "select": ("enter", "space"), "back": ("escape",),
    "map": ("m",), "pause": ("p",), "help": ("f1", "h"), "panel": ("tab",),
    "screenshot": ("f12",), "drag": ("mouse1",), "repeat": ("r",), "goal": ("g",),
    # The simulated patient (see input_plugins.simulated_patient): hold to move, tap to speak.
    "reach_left": ("q",), "reach_right": ("e",),
    "speed_up": ("]",), "speed_down": ("[",),
    "head_flex": ("k",), "head_ext": ("i",),
    "head_rot_left": ("j",), "head_rot_right": ("l",),
    "head_lat_left": ("u",), "head_lat_right": ("o",),
    "say_left": ("z",), "say_right": ("x",), "say_go": ("c",), "say_stop": ("v",),
    "sim_unplug": ("f8",),   # unplug / replug the simulated sensors, to see "sensor lost"
    # The therapist's: every haptic motor off at once, anywhere (pressed again: feedback on again).
    "haptics_off": ("f9",),
    # Configure > Haptic feedback: buzz the chosen tactor, turn it to the next direction.
    "test_tactor": ("t",), "next_axis": ("n",),
}

#: The simulated patient's actions, which the app forwards to it each frame.
PATIENT_ACTIONS = frozenset(a for a in KEYMAP if a.startswith(("reach_", "speed_", "head_", "say_")))


class Controls:
    def __init__(self) -> None:
        self._down_keys: set[str] = set()
        self._held_injected: set[str] = set()
        self._queued: list[str] = []
        self._pressed_now: set[str] = set()
        self._key_to_actions: dict[str, list[str]] = {}
        for action, keys in KEYMAP.items():
            for key in keys:
                self._key_to_actions.setdefault(key, []).append(action)
        self._mouse_watcher = None
        self._last_mouse_x: float | None = None
        #: horizontal mouse movement while the left button is held, this frame (window widths)
        self.mouse_drag_x = 0.0

    def bind(self, base) -> None:
        """Listen to the window's keys (no-op without a window: headless runs use inject/hold)."""
        from panda3d.core import ModifierButtons
        for thrower in getattr(base, "buttonThrowers", None) or []:
            thrower.node().setModifierButtons(ModifierButtons())   # 'shift-w' would otherwise hide 'w'
        if getattr(base, "mouseWatcherNode", None) is not None:
            base.mouseWatcherNode.setModifierButtons(ModifierButtons())
            self._mouse_watcher = base.mouseWatcherNode
        for key in self._key_to_actions:
            base.accept(key, self._key_down, [key])
            base.accept(f"{key}-up", self._key_up, [key])

    def _key_down(self, key: str) -> None:
        self._down_keys.add(key)
        self._queued.extend(self._key_to_actions.get(key, ()))

    def _key_up(self, key: str) -> None:
        self._down_keys.discard(key)

    # --- scripted input --------------------------------------------------------------------------
    def inject(self, action: str) -> None:
        if action not in KEYMAP:
            raise KeyError(f"unknown action {action!r}; known: {sorted(KEYMAP)}")
        self._queued.append(action)

    def hold(self, action: str, down: bool = True) -> None:
        (self._held_injected.add if down else self._held_injected.discard)(action)

    def release_all(self) -> None:
        self._held_injected.clear()

    # --- reading ---------------------------------------------------------------------------------
    def begin_frame(self) -> None:
        """Turn this frame's queued presses into the pressed set; called once per frame by the app."""
        self._pressed_now = set(self._queued)
        self._queued.clear()
        self.mouse_drag_x = 0.0
        watcher = self._mouse_watcher
        if watcher is not None and watcher.hasMouse():
            x = watcher.getMouseX()
            if self.held("drag") and self._last_mouse_x is not None:
                self.mouse_drag_x = (x - self._last_mouse_x) / 2.0
            self._last_mouse_x = x
        else:
            self._last_mouse_x = None

    def pressed(self, action: str) -> bool:
        return action in self._pressed_now

    def consume(self, action: str) -> bool:
        """True once for a press: a press handled by one widget is not seen again by another."""
        if action in self._pressed_now:
            self._pressed_now.discard(action)
            return True
        return False

    def held(self, action: str) -> bool:
        if action in self._held_injected:
            return True
        return any(key in self._down_keys for key in KEYMAP.get(action, ()))

    def held_set(self, actions: Iterable[str]) -> set[str]:
        return {a for a in actions if self.held(a)}

    def pressed_set(self, actions: Iterable[str]) -> set[str]:
        return {a for a in actions if a in self._pressed_now}
