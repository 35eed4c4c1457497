"""The rules of Lantern Lift without any rendering, so they are tested with scripted signals.

>>> counter = LiftCounter(target_m=1.8, hold_s=0.2)
>>> [counter.update(0.1, {"left": h, "right": 0.8}) for h in (1.5, 1.85, 1.9)]
[None, None, ('left', 1.9)]
>>> counter.update(0.1, {"left": 1.95, "right": 0.8}) is None   # still up: no second lantern
True
"""
from __future__ import annotations

#: A hand must drop this far below the line before its next lift counts (one full repetition).
RELEASE_BELOW_M = 0.25


class LiftCounter:
    """Counts lifts above ``target_m`` held for ``hold_s``, per hand, each needing a release in between."""

    def __init__(self, target_m: float, hold_s: float = 0.3) -> None:
        self.target_m = target_m
        self.hold_s = hold_s
        self._above_s = {"left": 0.0, "right": 0.0}
        self._armed = {"left": True, "right": True}
        self._peak = {"left": 0.0, "right": 0.0}

    def update(self, dt_s: float, heights_m: dict[str, float]) -> tuple[str, float] | None:
        """Advance by ``dt_s``; returns (side, peak height) on the frame a lift counts."""
        counted = None
        for side, height in heights_m.items():
            if height is None:
                continue
            self._peak[side] = max(self._peak[side], height)
            if not self._armed[side]:
                if height < self.target_m - RELEASE_BELOW_M:
                    self._armed[side], self._peak[side] = True, height
                continue
            if height >= self.target_m:
                self._above_s[side] += dt_s
                if self._above_s[side] + 1e-9 >= self.hold_s and counted is None:
                    counted = (side, round(self._peak[side], 3))
                    self._armed[side], self._above_s[side] = False, 0.0
            else:
                self._above_s[side] = 0.0
        return counted

    def progress(self, height_m: float) -> float:
        """How close a hand is to the line, 0..1 (for the HUD bars)."""
        return max(0.0, min(1.0, height_m / self.target_m))
