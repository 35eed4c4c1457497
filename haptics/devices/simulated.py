"""The simulated haptic device: keeps every tactor's current intensity (what the HUD draws) and a bounded history
of what it was sent (what tests and the autoplay read). It stands for a board with a 250 Hz carrier: the levels are
the carrier's amplitude.

>>> sim = SimulatedHaptics("sleeve", 3)
>>> sim.open(); sim.send({0: 0.0, 1: 0.5, 2: 0.0}); sim.levels
[0.0, 0.5, 0.0]
>>> sim.all_off(); sim.levels, len(sim.history)
([0.0, 0.0, 0.0], 2)
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from haptics.devices.base import HapticDevice, Param
from haptics.safety import SafetyLimits

CARRIER_HZ = 250.0


class SimulatedHaptics(HapticDevice):
    type_name = "simulated_haptics"
    description = "a simulated sleeve or vest: current intensities for the HUD, a history for the records"
    default_tactors = 12
    params = {"history": Param(int, 10000, "how many sends to remember")}

    def __init__(self, name: str = "", tactor_count: int = 0, limits: SafetyLimits | None = None,
                 config: Mapping[str, Any] | None = None, twin: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name, tactor_count, limits, config, twin)
        if not 1 <= int(self.config["history"]) <= 10_000_000:
            raise ValueError(f"history {self.config['history']!r} must be within 1..10000000 (sends remembered)")
        self.clock = clock
        self.carrier_hz = CARRIER_HZ
        self.levels = [0.0] * self.tactor_count
        self.history: deque[tuple[float, tuple[float, ...]]] = deque(maxlen=int(self.config["history"]))
        self.fail_next_send = False       # tests: the next send raises, as an unplugged device

    def send(self, intensities: dict[int, float]) -> None:
        if self.fail_next_send:
            self.fail_next_send = False
            raise ConnectionError(f"{self.name}: simulated unplug")
        for tactor, level in intensities.items():
            if 0 <= tactor < self.tactor_count:
                self.levels[tactor] = float(level)
        self.history.append((self.clock(), tuple(self.levels)))
        self.frames += 1

    @classmethod
    def probe(cls) -> str:
        return "simulated"
