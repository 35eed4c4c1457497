"""Shared pieces of the markerless tree tests: a synthetic Kinect v2 file, process helpers, scripted cells."""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.devices.markerless import cells


def kinect_file(path: Path, frames: int = 90, offset_m: float = 0.0) -> Path:
    """A Kinect v2 skeleton file (25 joints × x y z qx qy qz qw per row): a standing person 3 m from the sensor,
    joints spread over a body's height, swaying slowly."""
    rows = []
    heights = np.linspace(-0.9, 0.7, 25)
    for f in range(frames):
        row = np.zeros((25, 7))
        row[:, 0] = 0.1 * np.sin(f / 10) + offset_m + 0.05 * np.cos(np.arange(25))
        row[:, 1] = heights
        row[:, 2] = 3.0
        row[:, 3:] = [0.0, 0.0, 0.0, 1.0]
        rows.append(" ".join(f"{v:.5f}" for v in row.ravel()))
    path.write_text("\n".join(rows) + "\n")
    return path


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:       # a zombie (exited, not yet reaped) counts as gone
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[1].split()[0] != "Z"
    except OSError:
        return False


def wait_gone(pids: list[int], timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not any(alive(pid) for pid in pids):
            return True
        time.sleep(0.05)
    return False


class ScriptedCell(cells.CellBase):
    """A stand-in sensor for in-process tests: a person at ``x_m`` unless the frame is in ``quiet`` (no answer)
    or ``empty`` (answers "nobody")."""

    kind = "scripted"
    options: dict[str, Any] = {"x_m": 0.0, "quiet": [], "empty": []}

    def observe(self, trigger: dict[str, Any]) -> Any:
        from mocap.markerless.joints import JOINTS
        from mocap.markerless.pose import PersonPose, PoseMessage
        frame = int(trigger["frame"])
        if frame in self.config["quiet"]:
            return None
        if frame in self.config["empty"]:
            return PoseMessage(self.name, float(trigger["time_s"]), frame, [])
        positions = np.column_stack([np.full(len(JOINTS), self.config["x_m"]), np.zeros(len(JOINTS)),
                                     np.linspace(0.1, 1.7, len(JOINTS))])
        return PoseMessage(self.name, float(trigger["time_s"]), frame,
                           [PersonPose(0, positions, np.ones(len(JOINTS)))])


def register_scripted(monkeypatch: Any) -> None:
    monkeypatch.setitem(cells.CELL_TYPES, "scripted", ScriptedCell)
