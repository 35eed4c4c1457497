"""Patient profiles on disk: one private folder per pseudonymous ID, ``profile.yaml`` written atomically.

>>> import tempfile, pathlib
>>> store = ProfileStore(pathlib.Path(tempfile.mkdtemp()))
>>> profile = store.load_or_create("P-0042", alias="Sailor")
>>> profile.set_baseline("walking_speed_kmh", 3.6, why="first session")
True
>>> store.save(profile)
>>> store.load("P-0042").baselines
{'walking_speed_kmh': 3.6}
>>> [p.patient for p in store.profiles()]
['P-0042']
"""
from __future__ import annotations

import shutil
import zipfile
from pathlib import Path
from typing import Any

import yaml

from durable.atomic import atomic_write_text, ensure_private_dir
from profiles.datadir import patient_dir, validate_patient_id
from profiles.errors import ProfileError
from profiles.profile import Profile

PROFILE_FILE = "profile.yaml"


def load_mapping(path: Path) -> dict[str, Any]:
    """A YAML mapping from ``path``; ``{}`` when the file does not exist. Refuses anything unreadable."""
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
    atomic_write_text(Path(path), yaml.safe_dump(data, sort_keys=False, allow_unicode=True))


class ProfileStore:
    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)

    def folder(self, patient: str) -> Path:
        return patient_dir(self.data_dir, patient)

    def path(self, patient: str) -> Path:
        return self.folder(patient) / PROFILE_FILE

    def exists(self, patient: str) -> bool:
        return self.path(patient).exists()

    def load(self, patient: str) -> Profile:
        path = self.path(patient)
        if not path.exists():
            raise ProfileError(path, "does not exist", f"create it by starting the game with --patient {patient}")
        profile = Profile.from_dict(load_mapping(path), str(path))
        if profile.patient != patient:
            raise ProfileError(path, f"belongs to patient {profile.patient!r}, not {patient!r}",
                               "the folder was renamed by hand; rename it back")
        return profile

    def load_or_create(self, patient: str, alias: str = "") -> Profile:
        validate_patient_id(patient)
        if self.exists(patient):
            return self.load(patient)
        profile = Profile.new(patient, alias)
        self.save(profile)
        return profile

    def save(self, profile: Profile) -> None:
        ensure_private_dir(self.folder(profile.patient))
        save_mapping(self.path(profile.patient), profile.to_dict())

    def profiles(self) -> list[Profile]:
        """Every readable profile; unreadable ones are skipped here (``load`` names the problem)."""
        root = self.data_dir / "patients"
        found = []
        for folder in sorted(root.iterdir()) if root.is_dir() else []:
            if (folder / PROFILE_FILE).exists():
                try:
                    found.append(self.load(folder.name))
                except (ProfileError, ValueError):
                    continue
        return found

    def export(self, patient: str, out_zip: Path) -> Path:
        """Everything stored about ``patient`` in one zip (the right of access)."""
        folder = self.folder(patient)
        if not folder.is_dir():
            raise ProfileError(folder, "does not exist", "check the patient ID with `python -m profiles list`")
        out_zip = Path(out_zip)
        with zipfile.ZipFile(out_zip, "w", zipfile.ZIP_DEFLATED) as archive:
            for file in sorted(folder.rglob("*")):
                if file.is_file():
                    archive.write(file, Path(patient) / file.relative_to(folder))
        return out_zip

    def delete(self, patient: str) -> None:
        """Erase everything stored about ``patient`` (the right to erasure)."""
        folder = self.folder(patient)
        if not folder.is_dir():
            raise ProfileError(folder, "does not exist", "check the patient ID with `python -m profiles list`")
        shutil.rmtree(folder)
