"""What the haptics tests share: waiting for a twin, a thread or a process to get somewhere."""
from __future__ import annotations

import time
from collections.abc import Callable


def wait_for(condition: Callable[[], object], timeout_s: float = 30.0) -> bool:
    """Poll ``condition`` until it is true; False if it is still false after ``timeout_s``.

    Not a timing assertion: the bound only keeps a broken run from hanging (a process's start-up on a loaded
    machine fits well inside it)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True
