"""A patient's small YAML files (inventory, mini-game settings), read safely and written atomically.

Until the profiles issue folds them into a schema-versioned ``profile.yaml`` each is its own file under
``patients/<id>/``. A corrupt file is refused with a message naming it; it is never overwritten.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "inventory.yaml"
>>> save_mapping(path, {"schema": 1, "counts": {"shell": 2}})
>>> load_mapping(path)["counts"]
{'shell': 2}
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from profiles.atomic import atomic_write_text
from profiles.datadir import ensure_patient_dir
from profiles.errors import ProfileError


def inventory_path(data_dir: Path, patient_id: str) -> Path:
    return ensure_patient_dir(data_dir, patient_id) / "inventory.yaml"


def settings_path(data_dir: Path, patient_id: str) -> Path:
    """The therapist's mini-game parameter settings: ``{game_id: {parameter: value}}``."""
    return ensure_patient_dir(data_dir, patient_id) / "minigame_settings.yaml"


def results_path(data_dir: Path, patient_id: str) -> Path:
    """Each mini-game's measures from its last finished run: ``{game_id: {measure: value}}``."""
    return ensure_patient_dir(data_dir, patient_id) / "minigame_results.yaml"


def load_mapping(path: Path) -> dict[str, Any]:
    """The stored mapping; ``{}`` when the file does not exist yet."""
    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ProfileError(path, f"is unreadable ({exc.__class__.__name__})",
                           f"restore it from {path.name}.previous beside it") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ProfileError(path, "is not a mapping", f"restore it from {path.name}.previous beside it")
    return data


def save_mapping(path: Path, data: dict[str, Any]) -> None:
    atomic_write_text(Path(path), yaml.safe_dump(data, sort_keys=False))
