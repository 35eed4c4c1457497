"""What the optical input-layer tests share: a registry that knows the optical nodes, a small camera ring on disk,
a sink that keeps what it gets."""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from input_plugins.devices.optical.cameras import OpticalCameras
from input_plugins.devices.optical.reconstruction import OpticalReconstruction
from input_plugins.node import Sink
from input_plugins.registry import PluginInfo, Registry
from input_plugins.sample import Sample

SMALL = {"count": 4, "width": 640, "height": 512, "rig_seed": 0}


class Collect(Sink):
    """Keeps every sample it gets, in order."""
    type_name = "collect"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.samples: list[Sample] = []

    def on_sample(self, sample: Sample) -> None:
        self.samples.append(sample)

    def of(self, stream: str) -> list[Sample]:
        """The samples of ``stream``."""
        return [s for s in self.samples if s.stream == stream]


def optical_registry() -> Registry:
    """The installed plugins, plus the optical nodes should this checkout's entry points not be installed yet."""
    registry = Registry.discover()
    for name, cls in (("optical_cameras", OpticalCameras), ("optical_reconstruction", OpticalReconstruction)):
        if name not in registry.types:
            registry.plugins[name] = PluginInfo(name, "built-in", cls)
    return registry


def true_ring_file(folder: Path, count: int = 4, width: int = 640, height: int = 512, seed: int = 0) -> Path:
    """The simulated ring's true cameras as a camera file (skips the wand calibration at open)."""
    from mocap.optical.cameras import save_cameras
    from mocap.optical.simulate import ring_of_cameras
    path = folder / f"ring{count}_{width}x{height}_{seed}.yaml"
    save_cameras(path, ring_of_cameras(count, width, height, seed=seed), extra={"units": "mm"})
    return path


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        try:
            os.kill(pid, 0)
        except OSError:
            return False
        return True
    return state not in ("Z", "X")


def wait_gone(pids: list[int], timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not any(alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return not any(alive(p) for p in pids)
