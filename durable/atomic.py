"""Crash-safe file writes: a patient's file is either the old version or the new one, never half.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "inventory.yaml"
>>> atomic_write_text(path, "a: 1\\n")
>>> atomic_write_text(path, "a: 2\\n")
>>> path.read_text(), path.with_name(path.name + ".previous").read_text()
('a: 2\\n', 'a: 1\\n')
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

FILE_MODE = 0o600
DIR_MODE = 0o700


def ensure_private_dir(path: Path) -> Path:
    """Create ``path`` (and parents) readable by the owner only."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True, mode=DIR_MODE)
    os.chmod(path, DIR_MODE)
    return path


def atomic_write_text(path: Path, text: str, keep_previous: bool = True) -> None:
    """Write ``text`` to ``path`` via a temp file, fsync and rename; keep the old file as ``.previous``."""
    path = Path(path)
    ensure_private_dir(path.parent)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp_name, FILE_MODE)
        if keep_previous and path.exists():
            previous = path.with_name(path.name + ".previous")
            # A hard link keeps the old version without a moment where `path` is missing.
            if previous.exists():
                previous.unlink()
            os.link(path, previous)
        os.replace(tmp_name, path)
        _fsync_dir(path.parent)
    except BaseException:
        if os.path.exists(tmp_name):
            os.unlink(tmp_name)
        raise


def _fsync_dir(directory: Path) -> None:
    # The rename is only durable once the directory entry itself is on disk.
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
