"""Session tables written as they happen: signal time series and per-movement records, as CSV.

Both write through `durable.Appender`: rows reach the OS within 0.2 s and the disk within a second, also when no
row follows (the appender's background syncer sees to that), so a killed game loses at most the last 0.2 s and a
power cut the last second. Every header carries the units.

>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> signals = [("gait.speed_kmh", "km/h"), ("hand.left.pos_m", "m")]
>>> series = SeriesWriter(folder / "signals.csv", signals, widths={"hand.left.pos_m": 3})
>>> series.write(0.5, {"gait.speed_kmh": 3.2, "hand.left.pos_m": (0.1, 0.2, 1.5)})
>>> series.close()
>>> for line in (folder / "signals.csv").read_text().splitlines():
...     print(line)
time_s,gait.speed_kmh [km/h],hand.left.pos_m.x [m],hand.left.pos_m.y [m],hand.left.pos_m.z [m]
0.5,3.2,0.1,0.2,1.5
"""
from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from durable import Appender

AXES = ("x", "y", "z")


class SeriesWriter:
    """One row per call: time, then each signal (vectors spread over .x .y .z columns)."""

    def __init__(self, path: Path, signals: Iterable[tuple[str, str]], widths: dict[str, int] | None = None) -> None:
        self.signals = list(signals)
        self.widths = widths or {}
        self.file = Appender(Path(path))
        self.writer = csv.writer(self.file)        # one Appender.write per row, under the appender's lock
        header = ["time_s"]
        for name, unit in self.signals:
            suffix = f" [{unit}]" if unit else ""
            width = self.widths.get(name, 1)
            header += [f"{name}{suffix}"] if width == 1 else [f"{name}.{AXES[i]}{suffix}" for i in range(width)]
        self.writer.writerow(header)
        self.rows = 0

    def write(self, time_s: float, values: dict[str, Any]) -> None:
        row: list[Any] = [round(time_s, 4)]
        for name, _ in self.signals:
            value, width = values.get(name), self.widths.get(name, 1)
            if width == 1:
                row.append("" if value is None else (round(value, 5) if isinstance(value, float) else value))
            elif isinstance(value, (tuple, list)) and len(value) == width:
                row += [round(float(v), 5) for v in value]
            else:
                row += [""] * width
        self.writer.writerow(row)
        self.rows += 1

    def close(self) -> None:
        self.file.close()


class MovementTables:
    """``movements_<kind>.csv`` per kind of movement; columns from its first record, the rest in ``extra``."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self._tables: dict[str, tuple[Appender, Any, list[str]]] = {}

    def record(self, kind: str, fields: dict[str, Any]) -> None:
        if kind not in self._tables:
            columns = list(fields)
            file = Appender(self.folder / f"movements_{kind}.csv")
            writer = csv.writer(file)
            writer.writerow(columns + ["extra"])
            self._tables[kind] = (file, writer, columns)
        file, writer, columns = self._tables[kind]
        cell = [json.dumps(fields.get(c)) if isinstance(fields.get(c), (list, dict)) else fields.get(c, "")
                for c in columns]
        extra = {k: v for k, v in fields.items() if k not in columns}
        writer.writerow(cell + [json.dumps(extra) if extra else ""])

    def close(self) -> None:
        for file, _, _ in self._tables.values():
            file.close()
