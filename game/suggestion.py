"""The ship's "Suggested next task": the mini-game the patient has played least, then least recently.

Variety matters in the protocol (each game trains a different movement), so a game never played comes
first, then the one with the fewest plays, ties broken by which was played longest ago.

>>> history = [{"source": "temple"}, {"source": "cronos"}, {"source": "temple"}]
>>> suggest_next(["temple", "cronos", "winds"], history)
('winds', 'not played yet')
>>> suggest_next(["temple", "cronos"], history)
('cronos', 'played 1 time so far')
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence


def suggest_next(game_ids: Sequence[str], history: Iterable[Mapping]) -> tuple[str, str] | None:
    if not game_ids:
        return None
    plays = {g: 0 for g in game_ids}
    last_seen = {g: -1 for g in game_ids}
    for index, entry in enumerate(history):
        source = entry.get("source")
        if source in plays:
            plays[source] += 1
            last_seen[source] = index
    best = min(game_ids, key=lambda g: (plays[g], last_seen[g], list(game_ids).index(g)))
    if plays[best] == 0:
        return best, "not played yet"
    return best, f"played {plays[best]} time{'s' if plays[best] != 1 else ''} so far"
