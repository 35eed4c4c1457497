"""What a feedback mode asks of a device: one pulse on one tactor.

A `TactorCommand` turns tactor ``tactor`` of the device named ``device`` on at ``intensity`` (0..1, clamped later
by that device's safety limits) for ``duration_ms``, starting at ``start_s`` on the monotonic clock (0: as soon as
`haptics.output.HapticOutput.submit` receives it). A newer command on the same tactor and mode cuts an older one
off where the newer starts, so a mode that refreshes its commands every frame (guidance) never piles pulses up;
``intensity=0`` therefore means "stop this mode's pulse on this tactor now".

>>> TactorCommand("sleeve", 3, 0.5, 40.0, "saltation", start_s=12.5)
TactorCommand(device='sleeve', tactor=3, intensity=0.5, duration_ms=40.0, mode='saltation', start_s=12.5)
>>> TactorCommand("sleeve", 3, 0.5, 40.0, "rumble")
Traceback (most recent call last):
...
ValueError: TactorCommand.mode 'rumble' is not a mode; use one of augmentation, cue, guidance, saltation, test
"""
from __future__ import annotations

import math
from dataclasses import dataclass

MODES = ("augmentation", "guidance", "saltation", "cue", "test")


@dataclass(frozen=True)
class TactorCommand:
    device: str               # the device's name in the rig (``outputs: - name:``)
    tactor: int               # index on that device, 0-based
    intensity: float          # 0..1 (clamped by the device's safety limits)
    duration_ms: float        # how long this pulse is on
    mode: str                 # "augmentation" | "guidance" | "saltation" | "cue" | "test"
    start_s: float = 0.0      # monotonic time it should start (0: now)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"TactorCommand.mode {self.mode!r} is not a mode; use one of {', '.join(sorted(MODES))}")
        if not isinstance(self.tactor, int) or self.tactor < 0:
            raise ValueError(f"TactorCommand.tactor {self.tactor!r} must be an index >= 0")
        if not math.isfinite(self.intensity) or not 0.0 <= self.intensity <= 1.0:
            raise ValueError(f"TactorCommand.intensity {self.intensity!r} must be within 0..1")
        if not math.isfinite(self.duration_ms) or self.duration_ms < 0:
            raise ValueError(f"TactorCommand.duration_ms {self.duration_ms!r} must be >= 0 (milliseconds)")
        if not math.isfinite(self.start_s) or self.start_s < 0:
            raise ValueError(f"TactorCommand.start_s {self.start_s!r} must be a monotonic time >= 0 (0: now)")


def clamp01(value: float) -> float:
    """``value`` within 0..1 (NaN counts as 0).

    >>> clamp01(1.7), clamp01(-0.2), clamp01(float("nan"))
    (1.0, 0.0, 0.0)
    """
    if not math.isfinite(value):
        return 1.0 if value > 0 else 0.0
    return min(1.0, max(0.0, value))
