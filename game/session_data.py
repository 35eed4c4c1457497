"""What a session writes besides its events: the signals' time series, movement tables, the raw input
recording (replayable with ``python -m input_plugins replay``) and the wrists as C3D.

Files in the session folder: ``signals.csv``, ``movements_<kind>.csv``, ``input.mgrec`` and, when the
session closes normally, ``pois.c3d``. The raw input recording is started by ``record_input(path)``, which the host
hands in (it taps the input graph; the game never sees the recorder's format)::

    data = SessionData(session.folder, bus, clock(), record_input)
    data.frame(clock())                                   # every frame
    data.movement("reach", {"game": "lantern_lift", "arm": "left", "max_height_m": 1.9})
    data.close()
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.catalogue import CATALOGUE
from profiles.c3d_export import write_points_c3d
from profiles.tables import MovementTables, SeriesWriter

log = logging.getLogger(__name__)

#: the body signals every session logs (vectors get three columns)
LOGGED = [("gait.speed_kmh", 1), ("reach.left.height_m", 1), ("reach.right.height_m", 1), ("hand.left.pos_m", 3),
          ("hand.right.pos_m", 3), ("head.flexion_deg", 1), ("head.rotation_deg", 1), ("head.lateral_deg", 1),
          ("head.flexion_dps", 1), ("head.rotation_dps", 1), ("head.lateral_dps", 1),
          ("emg.trapezius_left.rms_uv", 1), ("emg.trapezius_right.rms_uv", 1)]
POIS = [("LWRI", "hand.left.pos_m"), ("RWRI", "hand.right.pos_m")]


class SessionData:
    def __init__(self, folder: Path, bus, start_s: float, record_input: Callable[[Path], Any]) -> None:
        self.folder, self.bus, self.start_s = Path(folder), bus, start_s
        self.series = SeriesWriter(self.folder / "signals.csv", [(n, CATALOGUE[n].unit) for n, _ in LOGGED],
                                   widths={n: w for n, w in LOGGED})
        self.tables = MovementTables(self.folder)
        self.recorder = record_input(self.folder / "input.mgrec")     # closed with the session data
        self._times: list[float] = []
        self._pois: list[list] = []

    def frame(self, now_s: float) -> None:
        bus = self.bus
        values = {name: bus.value(name) for name, _ in LOGGED if bus.fresh(name)}
        t_s = now_s - self.start_s
        self.series.write(t_s, values)
        self._times.append(t_s)
        self._pois.append([values.get(signal) or (math.nan, math.nan, math.nan) for _, signal in POIS])

    def movement(self, kind: str, fields: dict) -> None:
        self.tables.record(kind, fields)

    def close(self, write_c3d: bool = True) -> None:
        self.series.close()
        self.tables.close()
        self.recorder.close()
        if write_c3d and len(self._times) >= 2:
            try:
                write_points_c3d(self.folder / "pois.c3d", [label for label, _ in POIS], np.array(self._times),
                                 np.array(self._pois, dtype=float))
            except (ValueError, RuntimeError, OSError) as exc:   # the other files are already safe
                log.warning("could not write pois.c3d: %s", exc)
