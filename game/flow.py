"""The game flow (reference Fig. 7.3) as a ``direct.fsm.FSM`` with an explicit transition whitelist.

Ship <-> Island <-> MiniGame, Ship <-> Configure <-> Calibration, Ship <-> Inventory, Ship <-> Progress; a finished
or aborted mini-game goes to Results, from where the player retries, returns to the island or sails back to the ship.
An illegal request is refused with a logged reason, never a crash.

The flow knows nothing about rendering: it calls ``stage.show(scene, **kwargs)`` and ``stage.hide()``,
so tests drive it with a stand-in stage.

>>> class Stage:
...     def show(self, scene, **kw): print("show", scene)
...     def hide(self): pass
>>> flow = GameFlow(Stage())
>>> flow.go("Ship")
show ship
True
>>> flow.go("Results")
False
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from direct.fsm.FSM import FSM, FSMException

log = logging.getLogger(__name__)

TRANSITIONS: dict[str, list[str]] = {
    "Off": ["Ship"],
    "Ship": ["Island", "Configure", "Inventory", "Progress"],
    "Island": ["Ship", "MiniGame"],
    "MiniGame": ["Results"],
    "Results": ["MiniGame", "Island", "Ship"],
    "Configure": ["Ship", "Calibration"],
    "Calibration": ["Configure"],
    "Inventory": ["Ship"],
    "Progress": ["Ship"],
}


class GameFlow(FSM):
    defaultTransitions = TRANSITIONS

    def __init__(self, stage: Any, on_change: Callable[[str, str, dict], None] | None = None) -> None:
        FSM.__init__(self, "GameFlow")
        self.stage = stage
        self.on_change = on_change
        self.refusals: list[str] = []

    def go(self, state: str, **kwargs: Any) -> bool:
        """Request ``state``; True if the flow moved there, False (and a logged reason) if refused."""
        previous = self.state
        try:
            self.request(state, kwargs)
        except FSMException as exc:   # RequestDenied or AlreadyInTransition
            allowed = TRANSITIONS.get(previous or "Off", [])
            reason = f"refused {previous} -> {state}: allowed from {previous} are {allowed} ({exc.__class__.__name__})"
            log.warning(reason)
            self.refusals.append(reason)
            return False
        if self.on_change:
            self.on_change(previous, state, kwargs)
        return True

    # Every state shows its scene; the scene object does the work.
    def _show(self, scene: str, kwargs: dict) -> None:
        self.stage.show(scene, **kwargs)

    def enterShip(self, kwargs):
        self._show("ship", kwargs)

    def exitShip(self):
        self.stage.hide()

    def enterIsland(self, kwargs):
        self._show("island", kwargs)

    def exitIsland(self):
        self.stage.hide()

    def enterMiniGame(self, kwargs):
        self._show("minigame", kwargs)

    def exitMiniGame(self):
        self.stage.hide()

    def enterResults(self, kwargs):
        self._show("results", kwargs)

    def exitResults(self):
        self.stage.hide()

    def enterConfigure(self, kwargs):
        self._show("configure", kwargs)

    def exitConfigure(self):
        self.stage.hide()

    def enterInventory(self, kwargs):
        self._show("inventory", kwargs)

    def exitInventory(self):
        self.stage.hide()

    def enterCalibration(self, kwargs):
        self._show("calibration", kwargs)

    def exitCalibration(self):
        self.stage.hide()

    def enterProgress(self, kwargs):
        self._show("progress", kwargs)

    def exitProgress(self):
        self.stage.hide()
