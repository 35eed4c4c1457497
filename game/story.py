"""The nine story tablets' text (``assets/data/tablets.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from assets import DATA_DIR
from game.errors import ConfigError

STORY_PATH = DATA_DIR / "tablets.yaml"


@dataclass(frozen=True)
class Tablet:
    number: int
    title: str
    text: str


def load_tablets(path: Path = STORY_PATH) -> list[Tablet]:
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        tablets = [Tablet(int(t["number"]), str(t["title"]), " ".join(str(t["text"]).split()))
                   for t in data["tablets"]]
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(path, "tablets", f"cannot be read: {exc}",
                          "each tablet needs number, title and text") from exc
    return sorted(tablets, key=lambda t: t.number)
