"""The link between the running game and the therapist's station (`station.server`), on the game's frame loop.

The app calls ``link.frame(dt_s)`` once a frame. It applies the commands the station queued in the hub
(`game.station_commands`), and at most `UPDATE_HZ` times a second of game time hands the hub a fresh snapshot
(`game.station_snapshot`). The hub is the only thing shared with the server's thread and never blocks, so a slow
or vanished browser costs the frame nothing; ``close()`` stops the server when the game quits.

    link = StationLink(app, hub, server=server)     # built by the app when the host hands it a hub
    link.frame(dt_s)                                 # each frame: commands, and a snapshot on the 30 Hz ticks
    link.stats                                       # {"snapshots": ..., "commands_applied": ..., "build_ms_max": ...}
"""
from __future__ import annotations

import logging
import time
from typing import Any

from game.station_commands import CommandHandler
from game.station_snapshot import SnapshotBuilder

log = logging.getLogger(__name__)

UPDATE_HZ = 30.0


class StationLink:
    def __init__(self, app: Any, hub: Any, server: Any = None, update_hz: float = UPDATE_HZ) -> None:
        self.app, self.hub, self.server = app, hub, server
        self.period_s = 1.0 / update_hz
        self.builder = SnapshotBuilder(app)
        self.commands = CommandHandler(app, hub, on_settings_changed=self.builder.refresh_minigames)
        self._since_s = self.period_s        # the first frame publishes at once
        self.snapshots = 0
        self.snapshot_errors = 0
        self.build_ms_total = 0.0
        self.build_ms_max = 0.0
        self.closed = False

    def frame(self, dt_s: float) -> None:
        """One frame: the queued commands, then a snapshot if a 30 Hz tick is due. Never raises."""
        if self.closed:
            return
        try:
            commands = self.hub.drain()
        except Exception:                 # a broken hub must not stop the game
            log.exception("the station's hub failed to hand over its commands")
            commands = []
        for command in commands:
            self.commands.apply(command)
        self._since_s += dt_s
        # A hair under the period: a stepped clock's 1/30 s frames must not miss ticks to rounding.
        if self._since_s < self.period_s * 0.999 and not commands:
            return
        since = self._since_s
        # Keep the remainder, so ticks average 30 a second at any frame rate (resetting to 0 gave ~25 at 83 fps);
        # after a stall (two periods or more) start afresh rather than publish a burst.
        self._since_s = since - self.period_s if self.period_s <= since < 2 * self.period_s else 0.0
        started = time.perf_counter()
        try:
            snapshot = self.builder.build(since)
        except Exception:
            self.snapshot_errors += 1
            if self.snapshot_errors == 1 or self.snapshot_errors % 1000 == 0:
                log.exception("the station's snapshot failed (%d times)", self.snapshot_errors)
            return
        self.hub.publish(snapshot)
        took_ms = (time.perf_counter() - started) * 1000
        self.snapshots += 1
        self.build_ms_total += took_ms
        self.build_ms_max = max(self.build_ms_max, took_ms)

    @property
    def stats(self) -> dict[str, Any]:
        return {"snapshots": self.snapshots, "snapshot_errors": self.snapshot_errors,
                "build_ms_mean": round(self.build_ms_total / self.snapshots, 4) if self.snapshots else None,
                "build_ms_max": round(self.build_ms_max, 4), "commands_applied": self.commands.applied,
                "commands_refused": self.commands.refused, "command_errors": self.commands.errors}

    def close(self) -> None:
        """Stop the station's server (its thread and every connection); the game goes on quitting either way."""
        if self.closed:
            return
        self.closed = True
        if self.server is not None:
            try:
                self.server.stop()
            except Exception:
                log.exception("the station's server did not stop cleanly")
