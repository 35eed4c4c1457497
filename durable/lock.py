"""Which files a live process is still writing: an advisory lock held on the open file for as long as it is open.

The kernel drops the lock when the process ends however it ends (a kill, a crash, a power-off), so a file that is
not `in_use` was left by a process that is gone. That is how a cut-off session is told from one still running in
another process (the game while ``python -m profiles report`` reads the same patient). POSIX ``flock``; where it
does not exist (Windows) or the file system refuses it (some network shares) nothing is locked and nothing counts
as in use: the files are written as ever, only that one question cannot be answered.

>>> import os, tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "events.jsonl"
>>> fd = os.open(path, os.O_WRONLY | os.O_CREAT)
>>> lock_exclusive(fd, path)
>>> in_use(path)
True
>>> os.close(fd); in_use(path)
False
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

try:
    import fcntl
except ImportError:          # Windows: no flock
    fcntl = None  # type: ignore[assignment]


log = logging.getLogger(__name__)


class InUseError(OSError):
    """Another live process holds the file open for writing."""


def lock_exclusive(fd: int, path: Path | str) -> None:
    """Take the exclusive lock on the open ``fd`` (of ``path``); `InUseError` if another open file holds it."""
    if fcntl is None:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise InUseError(f"{path} is being written by another running Magupta process") from None
    except OSError as exc:       # a file system without flock: write unlocked rather than not at all
        log.warning("cannot lock %s (%s): another process will not see that it is in use", path, exc.strerror)


def in_use(path: Path | str) -> bool:
    """Whether a live process (this one included, through another open file) holds ``path``'s lock."""
    if fcntl is None:
        return False
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:              # no flock on this file system: the question has no answer
        return False
    finally:
        os.close(fd)         # closing releases the lock we may just have taken
    return False
