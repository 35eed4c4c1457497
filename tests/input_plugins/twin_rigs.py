"""Running a shipped twin rig in a test: load it, poll until enough has come, stop on a stall (no progress)."""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from input_plugins.bus import SignalBus
from input_plugins.node import Context
from input_plugins.registry import Registry
from input_plugins.rig import RIGS_DIR, load_rig

STALL_S = 20.0     # wall seconds without one more frame: the twin or the driver is stuck, whatever the machine


def poll_twin_rig(rig_name: str, type_name: str, count: Callable[[Any], int], wanted: int,
                  check: Callable[[Any, SignalBus], None]) -> None:
    """Open ``rigs/<rig_name>``, poll until ``count(node) >= wanted`` for its ``type_name`` node, then ``check``.

    A stall is no progress in ``count`` for :data:`STALL_S`, not a slow machine."""
    bus = SignalBus()
    graph = load_rig(RIGS_DIR / rig_name, Registry.discover(), Context(bus=bus))
    graph.open()
    node = next(n for n in graph.nodes if n.type_name == type_name)
    try:
        assert not node.lost, node.last_error
        last, last_change_s = count(node), time.monotonic()
        while count(node) < wanted and time.monotonic() - last_change_s < STALL_S:
            graph.poll()
            time.sleep(0.005)
            if count(node) != last:
                last, last_change_s = count(node), time.monotonic()
        check(node, bus)
    finally:
        graph.close()
