"""Crash-safe file writes: a patient's file is either the old version or the new one, never half.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "inventory.yaml"
>>> atomic_write_text(path, "a: 1\\n")
>>> atomic_write_text(path, "a: 2\\n")
>>> path.read_text(), path.with_name(path.name + ".previous").read_text()
('a: 2\\n', 'a: 1\\n')

A file another library writes (a C3D by ezc3d) goes the same way through `atomic_write_file`, which hands the
library a temporary path next to the target:

>>> atomic_write_file(path.with_name("points.bin"), lambda tmp: tmp.write_bytes(b"C3D"))
>>> path.with_name("points.bin").read_bytes()
b'C3D'
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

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
    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
    atomic_write_file(path, write, keep_previous, keep_suffix=False)


def atomic_write_file(path: Path, write: Callable[[Path], Any], keep_previous: bool = False,
                      keep_suffix: bool = True) -> None:
    """Call ``write(tmp)`` to fill a temporary file beside ``path``, then fsync it and rename it over ``path``: a
    reader sees the old file or the new one, never half. The temporary name ends in ``path``'s own suffix
    (``keep_suffix``), for libraries that add theirs otherwise (ezc3d writes ``x.tmp`` as ``x.tmp.c3d``). If
    ``write`` raises, the temporary file is removed and ``path`` is untouched. A process killed meanwhile leaves
    a hidden ``.<name>.*.tmp…`` (see `temp_files_of`), never a torn ``path``."""
    path = Path(path)
    ensure_private_dir(path.parent)
    suffix = f".tmp{path.suffix}" if keep_suffix else ".tmp"
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp_name))
        fd = os.open(tmp_name, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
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


def temp_files_of(path: Path) -> list[Path]:
    """The temporary files an interrupted `atomic_write_file` of ``path`` left behind."""
    path = Path(path)
    suffixes = {".tmp", f".tmp{path.suffix}"}
    return sorted({p for suffix in suffixes for p in path.parent.glob(f".{path.name}.*{suffix}")})


def _fsync_dir(directory: Path) -> None:
    # The rename is only durable once the directory entry itself is on disk.
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
