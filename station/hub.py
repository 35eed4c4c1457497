"""The one object the game loop and the station's web server share: the latest snapshot one way, commands and their
replies the other. Thread-safe, and the game side never blocks: `publish` is one tuple assignment, `drain` and
`reply` touch deques.

>>> hub = StationHub(max_commands=2)
>>> hub.latest()
(0, None)
>>> hub.publish({"time_s": 1.0})
>>> hub.latest()
(1, {'time_s': 1.0})
>>> hub.submit({"type": "pause", "id": "a1"}), hub.submit({"type": "resume", "id": "a2"})
(True, True)
>>> hub.submit({"type": "end", "id": "a3"})           # the queue is full: refused and counted, never grown
False
>>> [c["id"] for c in hub.drain()], hub.drain()
(['a1', 'a2'], [])
>>> hub.reply("a1", True, "paused")
>>> hub.replies()
[{'id': 'a1', 'ok': True, 'message': 'paused'}]
>>> hub.stats["dropped_commands"], hub.stats["published"], hub.stats["commands"]
(1, 1, 2)
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Any

Snapshot = dict[str, Any]
Command = dict[str, Any]


class StationHub:
    """The only thing the game loop and the web server share. Thread-safe, never blocks the game.

    The game thread calls `publish` (at most ~30 times a second), `drain` and `reply`; the server thread calls
    `latest`, `submit` and `replies`. The game hands `publish` a fresh dict each time and never mutates it
    afterwards, so the hub keeps a reference, not a copy."""

    def __init__(self, max_commands: int = 64, max_replies: int = 256) -> None:
        if max_commands < 1 or max_replies < 1:
            raise ValueError("StationHub: max_commands and max_replies must be at least 1")
        self.max_commands = max_commands
        # (sequence, snapshot) replaced as one object: a reader never sees a sequence paired with another snapshot.
        self._latest: tuple[int, Snapshot | None] = (0, None)
        self._commands: deque[Command] = deque()
        # A reply nobody collects (the server stopped) must not grow without bound: the oldest goes first.
        self._replies: deque[dict[str, Any]] = deque(maxlen=max_replies)
        # Only `submit` takes the lock (check-then-append); the game's `drain` pops without it.
        self._submit_lock = threading.Lock()
        self._published = 0
        self._commands_accepted = 0
        self._dropped_commands = 0
        self._drained = 0
        self._replied = 0
        self._dropped_replies = 0

    # -- game thread ---------------------------------------------------------------------------------------------
    def publish(self, snapshot: Snapshot) -> None:
        """Make ``snapshot`` the latest. O(1): no copy, no lock, no encoding (the server encodes, in its thread)."""
        self._published += 1
        self._latest = (self._published, snapshot)

    def drain(self) -> list[Command]:
        """Take every pending command, oldest first, without waiting."""
        taken: list[Command] = []
        while True:
            try:
                taken.append(self._commands.popleft())
            except IndexError:
                break
        self._drained += len(taken)
        return taken

    def reply(self, command_id: str, ok: bool, message: str) -> None:
        """The result of one command (``command_id`` is the command's "id"), for the station that sent it."""
        if len(self._replies) == self._replies.maxlen:
            self._dropped_replies += 1
        self._replies.append({"id": str(command_id), "ok": bool(ok), "message": str(message)})
        self._replied += 1

    # -- server thread -------------------------------------------------------------------------------------------
    def latest(self) -> tuple[int, Snapshot | None]:
        """(sequence number, latest snapshot); the sequence grows by one per `publish`, 0 before the first."""
        return self._latest

    def submit(self, command: Command) -> bool:
        """Queue ``command`` for the game. False (and counted) when `max_commands` are already waiting."""
        with self._submit_lock:
            if len(self._commands) >= self.max_commands:
                self._dropped_commands += 1
                return False
            self._commands.append(command)
            self._commands_accepted += 1
            return True

    def replies(self) -> list[dict[str, Any]]:
        """Take the pending replies ``[{"id", "ok", "message"}]``, oldest first."""
        taken: list[dict[str, Any]] = []
        while True:
            try:
                taken.append(self._replies.popleft())
            except IndexError:
                return taken

    @property
    def stats(self) -> dict[str, int]:
        """Counters: published snapshots, accepted/dropped/drained/pending commands, replies and dropped replies."""
        return {"published": self._published, "commands": self._commands_accepted,
                "dropped_commands": self._dropped_commands, "drained": self._drained,
                "pending_commands": len(self._commands), "replies": self._replied,
                "dropped_replies": self._dropped_replies}
