"""A patient's sessions read back from their logs: what each mini-game measured, when.

>>> rows = session_rows(Path("/nonexistent"))
>>> rows
[]
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from profiles.session_log import read_events


@dataclass
class SessionRow:
    folder: Path
    started: datetime | None
    closed: bool
    games: dict[str, dict]          # game id -> the measures of its last finished run in the session
    plays: dict[str, int]           # game id -> how many runs ended (finished or not)

    @property
    def week(self) -> str:
        if self.started is None:
            return "?"
        year, week, _ = self.started.isocalendar()
        return f"{year}-W{week:02d}"


def _started(folder: Path) -> datetime | None:
    try:
        meta = json.loads((folder / "session.json").read_text())
        return datetime.fromisoformat(meta["started"])
    except (OSError, ValueError, KeyError):
        return None


def session_rows(sessions_dir: Path) -> list[SessionRow]:
    """Every session under ``sessions_dir`` in time order; a cut-off session is kept and marked."""
    rows = []
    if not Path(sessions_dir).is_dir():
        return rows
    for folder in sorted(p for p in Path(sessions_dir).iterdir() if p.is_dir()):
        try:
            events = read_events(folder)
        except OSError:
            continue
        games, plays = {}, {}
        for event in events:
            if event.get("kind") == "minigame_end":
                game = event.get("game", "?")
                plays[game] = plays.get(game, 0) + 1
                if not event.get("aborted") and isinstance(event.get("measures"), dict):
                    games[game] = event["measures"]
        closed = (folder / "summary.json").exists()
        rows.append(SessionRow(folder, _started(folder), closed, games, plays))
    return sorted(rows, key=lambda r: (r.started is None, r.started or datetime.min, r.folder.name))
