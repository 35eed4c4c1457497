"""The pulse scheduler: which tactor is on, how strongly, at any instant, and when that next changes.

Pure bookkeeping on whatever clock it is given (the output thread gives it the monotonic clock; tests step their
own). Pulses wait in a heap by start time; `advance` moves the due ones on and drops the ended ones, and
`next_change_s` tells the output thread how long it may sleep: pulse trains are timed here, to the pulse, never by
the game's frames. A newer pulse on the same tactor and mode cuts an older one off where it starts; one that
continues a running pulse at the same intensity just extends it.

>>> s = PulseScheduler()
>>> s.add(Pulse("sleeve", 0, 0.6, 1.00, 1.04, "saltation")), s.add(Pulse("sleeve", 1, 0.6, 1.05, 1.09, "saltation"))
(True, True)
>>> s.next_change_s(), [p.tactor for p in s.advance(1.0)], s.levels("sleeve", 2)
(1.0, [0], [0.6, 0.0])
>>> s.next_change_s(), [p.tactor for p in s.advance(1.05)], s.levels("sleeve", 2)
(1.04, [1], [0.0, 0.6])
"""
from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

EPS_S = 1e-6
CONTINUE_GAP_S = 0.002      # a same-intensity pulse starting within this of another's end continues it


@dataclass
class Pulse:
    device: str
    tactor: int
    intensity: float
    start_s: float
    end_s: float
    mode: str
    duration_ms: float = field(default=0.0)
    cut: bool = False           # an intensity-0 command: it only cuts

    def __post_init__(self) -> None:
        if not self.duration_ms:
            self.duration_ms = (self.end_s - self.start_s) * 1000.0


class PulseScheduler:
    def __init__(self) -> None:
        self._pending: list[tuple[float, int, Pulse]] = []
        self._waiting: dict[tuple[str, int], list[Pulse]] = {}      # the pending pulses by tactor
        self._active: dict[tuple[str, int], list[Pulse]] = {}
        self._seq = itertools.count()
        self.merged = 0            # pulses that continued a running one

    def __len__(self) -> int:
        return len(self._pending) + sum(len(v) for v in self._active.values())

    def add(self, pulse: Pulse) -> bool:
        """Schedule ``pulse``; False when it only extended a running pulse (nothing new to report)."""
        key = (pulse.device, pulse.tactor)
        for other in self._active.get(key, []):
            if other.mode != pulse.mode:
                continue
            if (not pulse.cut and abs(other.intensity - pulse.intensity) < 1e-9
                    and other.start_s - EPS_S <= pulse.start_s <= other.end_s + CONTINUE_GAP_S):
                other.end_s = max(other.end_s, pulse.end_s)
                self.merged += 1
                return False
            if other.start_s < pulse.start_s < other.end_s or (pulse.cut and other.start_s >= pulse.start_s):
                other.end_s = max(other.start_s, pulse.start_s)
        for other in self._waiting.get(key, []):
            if other.mode == pulse.mode:
                if other.start_s < pulse.start_s < other.end_s:
                    other.end_s = pulse.start_s
                elif pulse.cut and pulse.start_s <= other.start_s < pulse.end_s:
                    other.end_s = other.start_s      # a stop cuts what was due within it
        if not pulse.cut and pulse.end_s > pulse.start_s:
            heapq.heappush(self._pending, (pulse.start_s, next(self._seq), pulse))
            self._waiting.setdefault(key, []).append(pulse)
        return not pulse.cut

    def advance(self, now_s: float) -> list[Pulse]:
        """Start what is due by ``now_s`` (returned, in start order) and drop what has ended."""
        started = []
        while self._pending and self._pending[0][0] <= now_s + EPS_S:
            _, _, pulse = heapq.heappop(self._pending)
            key = (pulse.device, pulse.tactor)
            waiting = self._waiting.get(key, [])
            for i, other in enumerate(waiting):
                if other is pulse:
                    del waiting[i]
                    break
            if not waiting:
                self._waiting.pop(key, None)
            if pulse.end_s > now_s + EPS_S:
                self._active.setdefault((pulse.device, pulse.tactor), []).append(pulse)
                started.append(pulse)
        for key in list(self._active):
            alive = [p for p in self._active[key] if p.end_s > now_s + EPS_S]
            if alive:
                self._active[key] = alive
            else:
                del self._active[key]
        return started

    def levels(self, device: str, tactor_count: int) -> list[float]:
        """Each tactor's intensity now: the strongest of its active pulses."""
        out = [0.0] * tactor_count
        for (dev, tactor), pulses in self._active.items():
            if dev == device and 0 <= tactor < tactor_count:
                out[tactor] = max(p.intensity for p in pulses)
        return out

    def next_change_s(self) -> float:
        due = self._pending[0][0] if self._pending else float("inf")
        for pulses in self._active.values():
            for p in pulses:
                due = min(due, p.end_s)
        return due

    def clear(self, device: str | None = None) -> int:
        """Forget every pulse (of ``device``); how many were dropped."""
        if device is None:
            count = len(self)
            self._pending.clear()
            self._waiting.clear()
            self._active.clear()
            return count
        before = len(self)
        self._pending = [e for e in self._pending if e[2].device != device]
        heapq.heapify(self._pending)
        self._waiting = {k: v for k, v in self._waiting.items() if k[0] != device}
        self._active = {k: v for k, v in self._active.items() if k[0] != device}
        return before - len(self)
