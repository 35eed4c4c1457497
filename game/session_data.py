"""What a session writes besides its events: the signals' time series, movement tables, the raw input
recording (replayable with ``python -m input_plugins replay``) and the wrists as C3D.

Files in the session folder: ``signals.csv``, ``movements_<kind>.csv``, ``haptics.csv``, ``input.mgrec`` and
``pois.c3d``. Every
table reaches the disk within a second of each row (`durable.Appender`), so a killed game keeps its session up
to its last second; ``pois.c3d`` is built from ``signals.csv`` when the session closes, and for a session a crash
cut off when the patient's next session opens (`profiles.session_log.recover_session`). The raw input recording
is started by ``record_input(path)``, which the host hands in (it taps the input graph; the game never sees the
recorder's format)::

    data = SessionData(session.folder, bus, clock(), record_input)
    data.frame(clock())                                   # every frame
    data.movement("reach", {"game": "lantern_lift", "arm": "left", "max_height_m": 1.9})
    data.haptic(12.5, "sleeve", 3, 0.6, 80.0, "guidance")     # from any thread (the haptic output's)
    data.close()

``haptics.csv`` has one row per tactor command the haptic output actually sent (`game.haptics_service`):
``time_s`` (seconds since the session started), ``device``, ``tactor``, ``intensity`` (0..1, after the device's
safety limits), ``duration_ms`` and ``mode`` (``augmentation``, ``guidance``, ``saltation``, ``cue`` or ``test``).
Every "all motors off" goes to the event log (``haptics_off`` with its reason), not here.

``signals.csv`` has one row per frame: ``time_s`` (seconds since the session started), then the columns of
:data:`LOGGED`, units in the headers. A cell is empty when its signal is missing or stale. Two columns are not
plain samples:

- ``heart.rate_bpm`` is published once a second (by the ECG chain), so each row holds the last rate for
  :data:`HELD_S` seconds; an ECG that stops shows as empty cells after that.
- ``gait.heel_strike`` is an event: the side of the heel (``left`` or ``right``) on the one row of the frame
  the strike arrived on the bus, empty on every other row. (Two strikes between two frames, which a walking
  patient cannot make at game frame rates, would show as the later one.)
"""
from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from durable import Appender
from input_plugins.catalogue import unit_of
from profiles.c3d_export import POIS, write_pois_c3d
from profiles.tables import MovementTables, SeriesWriter

log = logging.getLogger(__name__)

#: the body signals every session logs (vectors get three columns)
LOGGED = [("gait.speed_kmh", 1), ("reach.left.height_m", 1), ("reach.right.height_m", 1), ("hand.left.pos_m", 3),
          ("hand.right.pos_m", 3), ("head.flexion_deg", 1), ("head.rotation_deg", 1), ("head.lateral_deg", 1),
          ("head.flexion_dps", 1), ("head.rotation_dps", 1), ("head.lateral_dps", 1),
          ("emg.trapezius_left.rms_uv", 1), ("emg.trapezius_right.rms_uv", 1), ("heart.rate_bpm", 1),
          ("gait.heel_strike", 1)]
#: signals logged only on the frame a new value arrives (events), not held while fresh
EVENTS = {"gait.heel_strike"}
#: signals published less often than every frame, held this long (s) instead of the bus's freshness limit
HELD_S = {"heart.rate_bpm": 2.5}
#: the columns of haptics.csv, one row per tactor command sent
HAPTICS_COLUMNS = ("time_s", "device", "tactor", "intensity", "duration_ms", "mode")
__all__ = ["EVENTS", "HAPTICS_COLUMNS", "HELD_S", "LOGGED", "POIS", "SessionData"]


class SessionData:
    def __init__(self, folder: Path, bus, start_s: float, record_input: Callable[[Path], Any]) -> None:
        self.folder, self.bus, self.start_s = Path(folder), bus, start_s
        self.series = SeriesWriter(self.folder / "signals.csv", [(n, unit_of(n)) for n, _ in LOGGED],
                                   widths={n: w for n, w in LOGGED})
        self.tables = MovementTables(self.folder)
        self._haptics = Appender(self.folder / "haptics.csv")        # rows come from the haptic output's thread
        self._haptics.write(",".join(HAPTICS_COLUMNS) + "\n")
        self._haptics_lock = threading.Lock()
        self.haptic_rows = 0
        self.recorder = record_input(self.folder / "input.mgrec")     # closed with the session data
        self._samples = [(n, HELD_S.get(n)) for n, _ in LOGGED if n not in EVENTS]
        self._last_event: dict[str, Any] = {n: bus.get(n) for n in EVENTS}   # what was there before we started
        self.closed = False

    def frame(self, now_s: float) -> None:
        bus = self.bus
        values = {name: bus.value(name) for name, held_s in self._samples
                  if (bus.fresh(name) if held_s is None else bus.fresh(name, held_s))}
        for name, seen in self._last_event.items():
            signal = bus.get(name)
            if signal is not None and signal is not seen:     # each publish is a new Signal: a new event
                values[name] = signal.value
                self._last_event[name] = signal
        self.series.write(now_s - self.start_s, values)

    def movement(self, kind: str, fields: dict) -> None:
        self.tables.record(kind, fields)

    def haptic(self, time_s: float, device: str, tactor: int, intensity: float, duration_ms: float,
               mode: str) -> None:
        """One tactor command sent (``time_s`` since the session started). Safe from any thread; one write per row,
        so a row is never split; after ``close`` a late command from the output thread is dropped."""
        row = f"{time_s:.4f},{_cell(device)},{int(tactor)},{intensity:.3f},{duration_ms:.1f},{_cell(mode)}\n"
        with self._haptics_lock:
            if self.closed:
                return
            self._haptics.write(row)
            self.haptic_rows += 1

    def close(self, write_c3d: bool = True) -> None:
        with self._haptics_lock:
            if self.closed:
                return
            self.closed = True
            self._haptics.close()
        self.series.close()
        self.tables.close()
        self.recorder.close()
        if write_c3d and self.series.rows >= 2:
            try:
                write_pois_c3d(self.folder)
            except (ValueError, RuntimeError, OSError) as exc:   # the other files are already safe
                log.warning("could not write pois.c3d: %s", exc)


def _cell(text: str) -> str:
    """A device or mode name as one CSV cell (names come from rig files: no commas or quotes slip through)."""
    return str(text).replace(",", "_").replace('"', "_").replace("\n", " ")
