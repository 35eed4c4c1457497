"""Stand-ins the haptics tests give a mini-game's services: a reward kind, a silent audio, the Temple's rewards
(shared by tests/game/test_haptics_contacts.py and tests/minigames/test_haptics_in_games.py)."""
from __future__ import annotations

from game.minigame_api import RewardCollector

REWARD_KINDS = ("shell", "coin", "jade", "mask")


class Kind:
    label, colour = "piece", (1.0, 1.0, 1.0)


class Quiet:
    """An audio service that plays nothing."""

    def play(self, *args, **kwargs):
        pass

    play_at = tone = ambience = play


def rewards() -> RewardCollector:
    """A reward collector over `REWARD_KINDS` (sets of five), each kind a plain `Kind`."""
    return RewardCollector({k: Kind() for k in REWARD_KINDS}, {}, set_size=5)
