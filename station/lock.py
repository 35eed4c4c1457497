"""The control lock: one browser steers at a time, the others watch (the thesis's object locking, 6.5.2.6). The
holder keeps it while its connection lives and sends heartbeats; a closed websocket or a silent one frees it.

>>> now = [0.0]
>>> lock = ControlLock(heartbeat_timeout_s=10, clock=lambda: now[0])
>>> lock.take("tab-1", "Dr. Lee")
(True, 'You have control.')
>>> lock.take("tab-2", "Sam")[0], lock.refusal("tab-2")
(False, 'Dr. Lee has control; you are watching. Ask them to release it.')
>>> now[0] = 11; lock.expire()       # tab-1 went silent
True
>>> lock.holder is None, lock.take("tab-2", "Sam")[0]
(True, True)
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Holder:
    client: str                 # the connection's id
    name: str                   # the logged-in name, shown to the watchers
    since_s: float


class ControlLock:
    """Who controls the game now. Used from the server's event loop only (one thread), so it needs no locking."""

    def __init__(self, heartbeat_timeout_s: float = 10.0, clock: Callable[[], float] = time.monotonic) -> None:
        if heartbeat_timeout_s <= 0:
            raise ValueError("control lock: heartbeat_timeout_s must be positive seconds")
        self.heartbeat_timeout_s, self.clock = heartbeat_timeout_s, clock
        self.holder: Holder | None = None
        self._heard_s = 0.0
        self.changes = 0            # how often the holder changed (the server tells the watchers when it does)

    def take(self, client: str, name: str) -> tuple[bool, str]:
        """Take control for ``client``; refused with a sentence while another live holder has it."""
        self.expire()
        if self.holder is not None and self.holder.client != client:
            return False, self._held_by()
        if self.holder is None:
            self.holder = Holder(client, name, self.clock())
            self.changes += 1
        self._heard_s = self.clock()
        return True, "You have control."

    def release(self, client: str) -> bool:
        """Give control back; False when ``client`` did not hold it."""
        if self.holder is None or self.holder.client != client:
            return False
        self.holder = None
        self.changes += 1
        return True

    def heartbeat(self, client: str) -> None:
        if self.holder is not None and self.holder.client == client:
            self._heard_s = self.clock()

    def disconnected(self, client: str) -> bool:
        """The connection closed: its control (if any) is released. True when it held it."""
        return self.release(client)

    def expire(self) -> bool:
        """Release a holder not heard from for ``heartbeat_timeout_s``; True when one was released."""
        if self.holder is not None and self.clock() - self._heard_s > self.heartbeat_timeout_s:
            self.holder = None
            self.changes += 1
            return True
        return False

    def holds(self, client: str) -> bool:
        self.expire()
        return self.holder is not None and self.holder.client == client

    def refusal(self, client: str) -> str | None:
        """None when ``client`` may send a control command, else the sentence saying why not."""
        if self.holds(client):
            return None
        if self.holder is None:
            return "Nobody has control: take control first."
        return self._held_by()

    def _held_by(self) -> str:
        assert self.holder is not None
        return f"{self.holder.name} has control; you are watching. Ask them to release it."
