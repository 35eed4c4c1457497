"""One clock for the whole process.

Every sample and every signal is stamped with seconds from the same monotonic clock, so ages and
latencies compare. In ``--autoplay`` the game uses a :class:`SteppedClock` instead, which advances by
a fixed step per frame: the scripted run is then deterministic whatever the machine's speed.

>>> clock = SteppedClock(start_s=0.0)
>>> clock.advance(0.5)
>>> clock()
0.5
"""
from __future__ import annotations

import time
from collections.abc import Callable

Clock = Callable[[], float]

#: The process clock: monotonic seconds, never jumps backwards.
monotonic: Clock = time.monotonic


class SteppedClock:
    """A clock that only moves when told to (autoplay, tests)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)

    def __call__(self) -> float:
        return self._now_s

    def advance(self, dt_s: float) -> None:
        if dt_s < 0:
            raise ValueError(f"a clock cannot go backwards (dt_s={dt_s})")
        self._now_s += dt_s
