"""The signal bus: named, unit-tagged, time-stamped values that the game reads.

Sources and filters publish; scenes and mini-games read. A reader can ask how old a value is, which is
how a mini-game notices a lost sensor (older than :data:`SENSOR_LOST_AFTER_S`).

>>> bus = SignalBus(clock=lambda: 2.0)
>>> bus.publish("reach.left.height_m", 1.71, time_s=1.5)
>>> bus.get("reach.left.height_m").unit
'm'
>>> bus.age_s("reach.left.height_m")
0.5
>>> bus.fresh("reach.left.height_m")
True
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from input_plugins.catalogue import unit_of
from input_plugins.clock import Clock, monotonic

#: A signal older than this counts as lost (the mini-game pauses and says so).
SENSOR_LOST_AFTER_S = 0.5


@dataclass(frozen=True)
class Signal:
    name: str
    value: Any
    unit: str
    time_s: float


class SignalBus:
    """Latest value per signal name.

    Publishing replaces one dictionary entry with an immutable :class:`Signal`, which is atomic in
    CPython, so a source thread may publish while the game thread reads without a lock.
    """

    def __init__(self, clock: Clock = monotonic) -> None:
        self.clock = clock
        self._signals: dict[str, Signal] = {}
        #: how many times each name was published (for the therapist panel and benchmarks)
        self.counts: dict[str, int] = {}

    def publish(self, name: str, value: Any, unit: str | None = None, time_s: float | None = None) -> None:
        stamp = self.clock() if time_s is None else time_s
        self._signals[name] = Signal(name, value, unit_of(name) if unit is None else unit, stamp)
        self.counts[name] = self.counts.get(name, 0) + 1

    def get(self, name: str) -> Signal | None:
        return self._signals.get(name)

    def value(self, name: str, default: Any = None) -> Any:
        signal = self._signals.get(name)
        return default if signal is None else signal.value

    def age_s(self, name: str) -> float:
        """Seconds since the signal was last published; infinity if it never was."""
        signal = self._signals.get(name)
        return math.inf if signal is None else self.clock() - signal.time_s

    def fresh(self, name: str, max_age_s: float = SENSOR_LOST_AFTER_S) -> bool:
        return self.age_s(name) <= max_age_s

    def lost(self, names: Iterable[str], max_age_s: float = SENSOR_LOST_AFTER_S) -> list[str]:
        """The names among ``names`` whose value is missing or older than ``max_age_s``."""
        return [n for n in names if not self.fresh(n, max_age_s)]

    def names(self) -> list[str]:
        return sorted(self._signals)

    def snapshot(self) -> dict[str, Signal]:
        return dict(self._signals)


class BusReader:
    """A read-only view of a bus: what a mini-game is handed, so it cannot publish fake sensor data."""

    def __init__(self, bus: SignalBus) -> None:
        self._bus = bus

    def get(self, name: str) -> Signal | None:
        return self._bus.get(name)

    def value(self, name: str, default: Any = None) -> Any:
        return self._bus.value(name, default)

    def age_s(self, name: str) -> float:
        return self._bus.age_s(name)

    def fresh(self, name: str, max_age_s: float = SENSOR_LOST_AFTER_S) -> bool:
        return self._bus.fresh(name, max_age_s)

    def now_s(self) -> float:
        return self._bus.clock()
