"""Reward rules and the inventory (reference 7.3.2.1).

The rules are data (``assets/data/rewards.yaml``): artifact types with values, a bonus for every set of
the same type, a minimum reward for effort, and nine tablets that unlock in order by total points *and*
pieces of given types. Collected artifacts are never taken away.

>>> rules = RewardRules.load()
>>> inventory = Inventory()
>>> award = rules.grant(inventory, {"shell": 5}, source="example")
>>> award.bonus_points, [t for t in award.new_tablets]
(2.5, [1])
>>> inventory.points(rules)
7.5
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from assets import DATA_DIR
from game.errors import ConfigError

RULES_PATH = DATA_DIR / "rewards.yaml"
TABLET_COUNT = 9


@dataclass(frozen=True)
class ArtifactType:
    key: str
    label: str
    value: int
    colour: tuple[float, float, float]


@dataclass(frozen=True)
class TabletRule:
    number: int
    points: float
    types: dict[str, int]

    def describe_needs(self, inventory: Inventory, rules: RewardRules) -> str:
        """What is still missing, in plain words ('8 more points, 2 more Jade figurine')."""
        parts = []
        missing_points = self.points - inventory.points(rules)
        if missing_points > 0:
            parts.append(f"{missing_points:g} more points")
        for key, count in self.types.items():
            missing = count - inventory.counts.get(key, 0)
            if missing > 0:
                parts.append(f"{missing} more {rules.artifacts[key].label}")
        return ", ".join(parts) or "ready"


@dataclass
class Award:
    """What one grant added: shown on the results screen and back on the ship."""

    source: str
    artifacts: dict[str, int]
    bonus_points: float
    new_tablets: list[int]
    effort_topped_up: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {"source": self.source, "artifacts": dict(self.artifacts), "bonus_points": self.bonus_points,
                "new_tablets": list(self.new_tablets), "effort_topped_up": self.effort_topped_up}


@dataclass
class Inventory:
    counts: dict[str, int] = field(default_factory=dict)
    bonus_points: float = 0.0
    tablets: list[int] = field(default_factory=list)
    history: list[dict[str, Any]] = field(default_factory=list)

    def points(self, rules: RewardRules) -> float:
        owned = sum(rules.artifacts[k].value * n for k, n in self.counts.items() if k in rules.artifacts)
        return owned + self.bonus_points

    def to_dict(self) -> dict[str, Any]:
        return {"schema": 1, "counts": dict(self.counts), "bonus_points": self.bonus_points,
                "tablets": list(self.tablets), "history": list(self.history)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: Path | str = "<inventory>") -> Inventory:
        if not isinstance(data, Mapping):
            raise ConfigError(path, "", "is not a mapping", "restore it from the .previous copy beside it")
        if data.get("schema", 1) != 1:
            raise ConfigError(path, "schema", f"version {data.get('schema')} is newer than this game understands",
                              "update Magupta")
        counts = data.get("counts", {}) or {}
        if not isinstance(counts, Mapping) or not all(isinstance(v, int) and v >= 0 for v in counts.values()):
            raise ConfigError(path, "counts", "must map artifact types to whole numbers >= 0",
                              "restore it from the .previous copy beside it")
        tablets = data.get("tablets", []) or []
        if not isinstance(tablets, list) or not all(isinstance(t, int) for t in tablets):
            raise ConfigError(path, "tablets", "must be a list of tablet numbers")
        return cls(counts=dict(counts), bonus_points=float(data.get("bonus_points", 0.0)),
                   tablets=sorted(tablets), history=list(data.get("history", []) or []))


class RewardRules:
    def __init__(self, artifacts: dict[str, ArtifactType], set_size: int, set_factor: float,
                 effort: dict[str, Any], tablets: list[TabletRule]) -> None:
        self.artifacts, self.set_size, self.set_factor = artifacts, set_size, set_factor
        self.effort, self.tablets = effort, tablets

    # --- loading ---------------------------------------------------------------------------------
    @classmethod
    def load(cls, path: Path = RULES_PATH) -> RewardRules:
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(path, "", f"cannot be read: {exc}") from exc
        return cls.from_dict(data, path)

    @classmethod
    def from_dict(cls, data: Any, path: Path | str = "<rules>") -> RewardRules:
        if not isinstance(data, dict):
            raise ConfigError(path, "", "must be a mapping with artifacts, bonus, effort and tablets")
        artifacts = {}
        for key, spec in (data.get("artifacts") or {}).items():
            if not isinstance(spec, dict) or not isinstance(spec.get("value"), int) or spec["value"] <= 0:
                raise ConfigError(path, f"artifacts.{key}.value", "must be a whole number > 0")
            artifacts[key] = ArtifactType(key, str(spec.get("label", key)), spec["value"],
                                          tuple(spec.get("colour", (1.0, 1.0, 1.0))))
        if not artifacts:
            raise ConfigError(path, "artifacts", "lists no artifact types", "add at least one, e.g. shell: {value: 1}")
        bonus = data.get("bonus") or {}
        set_size = bonus.get("set_size", 5)
        if not isinstance(set_size, int) or set_size < 2:
            raise ConfigError(path, "bonus.set_size", f"{set_size!r} must be a whole number >= 2")
        effort = dict(data.get("effort") or {})
        if effort and effort.get("artifact") not in artifacts:
            raise ConfigError(path, "effort.artifact", f"{effort.get('artifact')!r} is not an artifact type",
                              f"use one of {sorted(artifacts)}")
        tablets = []
        for index, spec in enumerate(data.get("tablets") or []):
            types = dict(spec.get("types") or {})
            unknown = sorted(set(types) - set(artifacts))
            if unknown:
                raise ConfigError(path, f"tablets[{index}].types", f"unknown artifact types {unknown}",
                                  f"use {sorted(artifacts)}")
            tablets.append(TabletRule(int(spec["number"]), float(spec.get("points", 0)), types))
        if [t.number for t in tablets] != list(range(1, TABLET_COUNT + 1)):
            raise ConfigError(path, "tablets", f"must number the {TABLET_COUNT} tablets 1..{TABLET_COUNT} in order")
        return cls(artifacts, set_size, float(bonus.get("set_factor", 0.5)), effort, tablets)

    # --- granting --------------------------------------------------------------------------------
    def set_bonus(self, key: str) -> float:
        """Bonus points for completing one set of ``key``."""
        return self.artifacts[key].value * self.set_size * self.set_factor

    def grant(self, inventory: Inventory, artifacts: Mapping[str, int], source: str,
              effort_fraction: float | None = None, when: str | None = None) -> Award:
        """Add ``artifacts`` to ``inventory`` with set bonuses, effort top-up and tablet unlocking."""
        given = {k: int(n) for k, n in artifacts.items() if int(n) > 0}
        unknown = sorted(set(given) - set(self.artifacts))
        if unknown:
            raise ValueError(f"unknown artifact types {unknown}; known: {sorted(self.artifacts)}")
        topped_up = False
        if effort_fraction is not None and self.effort:
            if effort_fraction >= self.effort.get("min_active_fraction", 0.5):
                key, minimum = self.effort["artifact"], int(self.effort.get("min_count", 1))
                if sum(given.values()) < minimum:
                    given[key] = given.get(key, 0) + minimum - sum(given.values())
                    topped_up = True
        bonus = 0.0
        for key, count in given.items():
            before = inventory.counts.get(key, 0)
            after = before + count
            bonus += (after // self.set_size - before // self.set_size) * self.set_bonus(key)
            inventory.counts[key] = after
        inventory.bonus_points += bonus
        new_tablets = self.unlock(inventory)
        award = Award(source, given, bonus, new_tablets, topped_up)
        inventory.history.append({**award.as_dict(), **({"when": when} if when else {})})
        return award

    def unlock(self, inventory: Inventory) -> list[int]:
        """Unlock every tablet, in order, whose needs are met; return the newly unlocked numbers."""
        new = []
        for tablet in self.tablets:
            if tablet.number in inventory.tablets:
                continue
            if self.tablet_ready(tablet, inventory):
                inventory.tablets.append(tablet.number)
                new.append(tablet.number)
            else:
                break   # tablets are read in order: the story does not skip a chapter
        return new

    def tablet_ready(self, tablet: TabletRule, inventory: Inventory) -> bool:
        return inventory.points(self) >= tablet.points and all(
            inventory.counts.get(k, 0) >= n for k, n in tablet.types.items())

    def next_tablet(self, inventory: Inventory) -> TabletRule | None:
        return next((t for t in self.tablets if t.number not in inventory.tablets), None)

    def to_next_bonus(self, inventory_counts: Mapping[str, int], key: str) -> int:
        """How many more of ``key`` complete the next set (for the mini-games' counters)."""
        return self.set_size - inventory_counts.get(key, 0) % self.set_size
