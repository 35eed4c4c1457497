"""Find mini-games: every folder under ``minigames/`` (and extra folders), plus entry points.

A broken mini-game never stops the game: it is skipped and a notice naming the file says why.

>>> report = discover([BUILTIN_DIR], use_entry_points=False)
>>> "lantern_lift" in report.games
True
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import inspect
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from game.minigame_api import MiniGame
from input_plugins.catalogue import CATALOGUE

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "minigames"
ENTRY_POINT_GROUP = "magupta.minigames"


@dataclass
class MiniGameEntry:
    id: str
    cls: type
    origin: str      # "folder <path>" or "entry point <name>"


@dataclass
class DiscoveryReport:
    games: dict[str, MiniGameEntry] = field(default_factory=dict)
    notices: list[str] = field(default_factory=list)


def class_problems(cls: object) -> list[str]:
    """Everything that keeps ``cls`` from being a usable mini-game."""
    if not (inspect.isclass(cls) and issubclass(cls, MiniGame)):
        return [f"{cls!r} is not a subclass of game.minigame_api.MiniGame"]
    problems = []
    if not isinstance(cls.name, str) or not cls.name.strip():
        problems.append("has no name")
    for attribute in ("description", "rationale"):
        if not getattr(cls, attribute, ""):
            problems.append(f"has no {attribute} (the therapist reads it)")
    unknown = [s for s in cls.signals if s not in CATALOGUE]
    if unknown:
        problems.append(f"asks for unknown signals {unknown}; known: see input_plugins/catalogue.py")
    if cls.update is MiniGame.update:
        problems.append("does not define update(dt_s)")
    for key, parameter in dict(cls.parameters).items():
        problems.extend(f"parameter {key!r}: {p}" for p in parameter.problems())
    return problems


def _load_folder(folder: Path) -> object:
    init = folder / "__init__.py"
    module_name = f"magupta_minigame_{folder.name}"
    spec = importlib.util.spec_from_file_location(module_name, init, submodule_search_locations=[str(folder)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[module_name]
        raise
    if not hasattr(module, "minigame"):
        raise LookupError("defines no `minigame = <YourMiniGameClass>`; add that line at the end of __init__.py")
    return module.minigame


def _describe_exception(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else ""
    return f"{exc.__class__.__name__}: {exc}{where}"


def discover(folders: list[Path], use_entry_points: bool = True) -> DiscoveryReport:
    report = DiscoveryReport()

    def add(game_id: str, cls: object, origin: str, where: str) -> None:
        problems = class_problems(cls)
        if problems:
            report.notices.append(f"Skipped mini-game {where}: " + "; ".join(problems))
        elif game_id in report.games:
            report.notices.append(f"Skipped mini-game {where}: the id {game_id!r} is already taken by "
                                  f"{report.games[game_id].origin}; rename its folder")
        else:
            report.games[game_id] = MiniGameEntry(game_id, cls, origin)

    for root in folders:
        root = Path(root)
        if not root.is_dir():
            report.notices.append(f"Mini-game folder {root} does not exist; check --minigames-dir")
            continue
        for folder in sorted(p for p in root.iterdir() if p.is_dir()):
            if folder.name.startswith(("_", ".")):
                continue
            where = str(folder / "__init__.py")
            if not (folder / "__init__.py").exists():
                report.notices.append(f"Skipped {folder}: not a mini-game folder (no __init__.py)")
                continue
            try:
                cls = _load_folder(folder)
            except Exception as exc:   # a broken mini-game must not stop the others
                report.notices.append(f"Skipped mini-game {where}: {_describe_exception(exc)}")
                continue
            add(folder.name, cls, f"folder {folder}", where)

    if use_entry_points:
        points = list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
        loaded = []
        for point in points:   # validate every entry point before any is activated
            where = f"entry point {point.name} = {point.value}"
            try:
                loaded.append((point, point.load(), where))
            except Exception as exc:
                report.notices.append(f"Skipped mini-game {where}: {_describe_exception(exc)}")
        for point, cls, where in loaded:
            add(point.name, cls, f"entry point {point.name}", where)
    return report
