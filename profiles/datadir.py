"""Where patient data lives: ``--data-dir`` or a per-user default.

>>> patient_dir(Path("/tmp/magupta-doc"), "P-0042").name
'P-0042'
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from durable.atomic import ensure_private_dir

#: The patient the game uses when none is chosen (a demo profile, never a real person).
DEMO_PATIENT_ID = "demo"
_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def default_data_dir() -> Path:
    """``$XDG_DATA_HOME/magupta``, or ``~/.local/share/magupta``."""
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    return Path(base) / "magupta"


def validate_patient_id(patient_id: str) -> str:
    """A pseudonymous ID that is safe as a folder name; a clear error otherwise."""
    if not _ID_PATTERN.match(patient_id or ""):
        raise ValueError(
            f"patient ID {patient_id!r} is not usable: use 1-64 letters, digits, '-', '_' or '.', "
            "starting with a letter or digit (a pseudonym, never a real name)"
        )
    return patient_id


def patient_dir(data_dir: Path, patient_id: str) -> Path:
    return Path(data_dir) / "patients" / validate_patient_id(patient_id)


def ensure_patient_dir(data_dir: Path, patient_id: str) -> Path:
    return ensure_private_dir(patient_dir(data_dir, patient_id))
