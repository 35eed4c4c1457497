"""A patient's sessions read back from their logs: what each mini-game measured, when, by which measure.

Each finished run of a mini-game ends with a ``minigame_end`` event whose ``measures`` hold the study's
measures (reference 7.5.1.4; the names are the contract of issue 23). A session's value of a measure is
the mean over the session's runs, weighted by what the run's mean was taken over (its reaches, its head
movements, its walking time), so it is the mean over the whole session as the study computed it.
Sessions recorded before the study's measures have only the older ``best_*`` keys: those are read as the
older measure and marked, never mixed silently with the new one.

>>> session_rows(Path("/nonexistent"))
[]
>>> row = SessionRow(Path("s1"), None, True, {}, {}, {"face_of_cronos": [
...     {"mean_reach_left_m": 2.0, "reaches_left": 3}, {"mean_reach_left_m": 2.1, "reaches_left": 1}]})
>>> session_value(row, MEASURES["reach_left_m"])
SessionValue(value=2.025, older=False, runs=2)
>>> old = SessionRow(Path("s0"), None, True, {}, {}, {"face_of_cronos": [{"best_left_m": 1.9}]})
>>> session_value(old, MEASURES["reach_left_m"])
SessionValue(value=1.9, older=True, runs=1)
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import date, datetime, timedelta, timezone
from pathlib import Path
from typing import Any, NamedTuple

from profiles.session_log import read_events


@dataclass(frozen=True)
class Measure:
    """One game measure as the report and the study read it."""
    label: str
    unit: str
    game: str
    name: str                   # the study's measure in the minigame_end event
    weight: str | None          # what a run's mean was taken over (runs of one session are weighted by it)
    older: str | None           # the measure logged before the study's measures, read as a fallback
    older_means: str            # what the older measure was, for the report's footnote
    parameter: str | None       # the profile parameter whose baseline and goal go with it
    better: str = "higher"      # which way is progress ("lower": a shorter relaxation time)


MEASURES: dict[str, Measure] = {
    "walking_speed_kmh": Measure("Walking speed", "km/h", "temple_of_magupta", "mean_speed_kmh", "time_used_s",
                                 None, "", "walking_speed_kmh"),
    "reach_left_m": Measure("Reach height, left", "m", "face_of_cronos", "mean_reach_left_m", "reaches_left",
                            "best_left_m", "the run's highest reach", "reach_height_left_m"),
    "reach_right_m": Measure("Reach height, right", "m", "face_of_cronos", "mean_reach_right_m", "reaches_right",
                             "best_right_m", "the run's highest reach", "reach_height_right_m"),
    "crom_rotation_deg": Measure("Neck rotation arc, left to right (CROM)", "deg", "three_wind_gods",
                                 "mean_rotation_arc_deg", "movements_rotation", "best_rotation_deg",
                                 "the largest one-sided angle from neutral", "cervical_rotation_deg"),
    "crom_flexion_deg": Measure("Neck flexion-extension arc", "deg", "three_wind_gods", "mean_flexion_arc_deg",
                                "movements_flexion", "best_flexion_deg", "the largest one-sided angle from neutral",
                                "cervical_flexion_deg"),
    "crom_lateral_deg": Measure("Neck lateral flexion arc", "deg", "three_wind_gods", "mean_lateral_arc_deg",
                                "movements_lateral", "best_lateral_deg", "the largest one-sided angle from neutral",
                                "cervical_lateral_deg"),
    "relax_s": Measure("Relaxation after a reach", "s", "face_of_cronos", "mean_relax_s", "reaches", None, "", None,
                       better="lower"),
    "smooth_movements": Measure("Smooth head movements", "count", "three_wind_gods", "smooth_movements", None,
                                None, "", None),
}
#: The measures the study analysed (7.5.1.4, Figures 7.10-7.12).
STUDY_MEASURES = ("walking_speed_kmh", "reach_left_m", "reach_right_m", "crom_rotation_deg")


class SessionValue(NamedTuple):
    value: float
    older: bool                 # True: the older measure (see Measure.older_means), not the study's
    runs: int                   # finished runs it is the mean of


@dataclass
class SessionRow:
    folder: Path
    started: datetime | None
    closed: bool
    games: dict[str, dict]          # game id -> the measures of its last finished run in the session
    plays: dict[str, int]           # game id -> how many runs ended (finished or not)
    runs: dict[str, list[dict]] = field(default_factory=dict)   # game id -> measures of every finished run

    @property
    def week(self) -> str:
        """The ISO week, e.g. ``2026-W45`` (``?`` when the start time is unknown)."""
        if self.started is None:
            return "?"
        year, week, _ = self.started.isocalendar()
        return f"{year}-W{week:02d}"


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def session_value(row: SessionRow, measure: Measure) -> SessionValue | None:
    """The session's value of ``measure``: the study's measure if any run has it, else the older one."""
    runs = row.runs.get(measure.game, [])
    found = [(v, _number(r.get(measure.weight)) if measure.weight else None)
             for r in runs if (v := _number(r.get(measure.name))) is not None]
    if found:
        weights = [w for _, w in found]
        if all(w is not None and w > 0 for w in weights):
            total = sum(w for w in weights if w is not None)
            mean = sum(v * (w or 0.0) for v, w in found) / total
        else:                                  # a run without its count: every run counts the same
            mean = sum(v for v, _ in found) / len(found)
        return SessionValue(round(mean, 4), False, len(found))
    if measure.older:
        older = [v for r in runs if (v := _number(r.get(measure.older))) is not None]
        if older:                              # the older measure was a best: the session's best is their max
            return SessionValue(max(older), True, len(older))
    return None


def week_numbers(rows: list[SessionRow]) -> list[int | None]:
    """Each session's study week: 1 is the ISO week (Monday to Sunday) of the patient's first session."""
    mondays = [_monday(r.started.date()) if r.started else None for r in rows]
    first = min((m for m in mondays if m is not None), default=None)
    return [None if m is None or first is None else (m - first).days // 7 + 1 for m in mondays]


def _monday(day: date) -> date:
    return day - timedelta(days=day.weekday())


def _started(folder: Path) -> datetime | None:
    try:
        meta = json.loads((folder / "session.json").read_text())
        started = datetime.fromisoformat(meta["started"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    # The game writes UTC with its offset; a hand-made file without one is read as UTC, so times compare.
    return started if started.tzinfo else started.replace(tzinfo=timezone.utc)


def session_rows(sessions_dir: Path) -> list[SessionRow]:
    """Every session under ``sessions_dir`` in time order; a cut-off session is kept and marked."""
    rows: list[SessionRow] = []
    if not Path(sessions_dir).is_dir():
        return rows
    for folder in sorted(p for p in Path(sessions_dir).iterdir() if p.is_dir()):
        try:
            events = read_events(folder)
        except OSError:
            continue
        games: dict[str, dict] = {}
        plays: dict[str, int] = {}
        runs: dict[str, list[dict]] = {}
        for event in events:
            if event.get("kind") == "minigame_end":
                game = event.get("game", "?")
                plays[game] = plays.get(game, 0) + 1
                if not event.get("aborted") and isinstance(event.get("measures"), dict):
                    games[game] = event["measures"]
                    runs.setdefault(game, []).append(event["measures"])
        closed = (folder / "summary.json").exists()
        rows.append(SessionRow(folder, _started(folder), closed, games, plays, runs))
    return sorted(rows, key=lambda r: (r.started is None, r.started or datetime.min, r.folder.name))
