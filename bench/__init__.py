"""Benchmarks. Each prints one JSON object; ``python -m bench`` runs them all."""
from __future__ import annotations

import os
from pathlib import Path

# The real recordings come from outside the project: ``MAGUPTA_RECORDINGS`` names a folder holding ``mocap/*.c3d``.
# Without it the benchmarks' real-recording parts say so instead of running.
RECORDINGS_SKIPPED = {"skipped": "set MAGUPTA_RECORDINGS to a folder of recordings"}


def recordings_mocap() -> Path | None:
    """``$MAGUPTA_RECORDINGS/mocap``, or None when the variable is unset or that folder is missing."""
    folder = os.environ.get("MAGUPTA_RECORDINGS", "")
    mocap = Path(folder) / "mocap"
    return mocap if folder and mocap.is_dir() else None


def recordings_path(folder: str) -> Path:
    """``$MAGUPTA_RECORDINGS/<folder>`` (images, kinect ...); a path that does not exist when the variable is unset."""
    root = os.environ.get("MAGUPTA_RECORDINGS", "")
    return Path(root or "MAGUPTA_RECORDINGS-is-not-set") / folder
