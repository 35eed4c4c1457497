"""How the tree performs over loopback processes: messages lost, and latency from a cell to the game's signals.

    python -m input_plugins.devices.markerless.measure [--cells 8] [--rate-hz 30] [--seconds 20] [--kind recording]

starts a `markerless_root` with ``--cells`` cells straight under it, each its own process (``--kind recording``: a
Kinect v2 file replayed, so the figures are the tree's own cost; ``simulated``: simulated depth sensors watching
the simulated patient), polls its graph in a thread at ``--poll-hz`` as the game does (250 Hz), and prints one
JSON object: frames triggered and merged, frames merged without every cell (``incomplete``), triggers never
answered (``unanswered``), and the latency from the moment the frame's *first* cell message left its cell to the
root's emitting the frame's signals (median, 95th percentile, ms; the first message is the oldest, so this is the
frame's worst cell). tqdm on stderr.

>>> synthetic_kinect_rows(2)[0].count(" ") + 1          # 25 joints × x y z qx qy qz qw
175
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def synthetic_kinect_rows(frames: int) -> list[str]:
    """A standing, swaying person 3 m in front of a Kinect v2, as the file's rows."""
    rows = []
    for f in range(frames):
        row = np.zeros((25, 7))
        row[:, 0] = 0.1 * np.sin(f / 10) + 0.05 * np.cos(np.arange(25))
        row[:, 1] = np.linspace(-0.9, 0.7, 25)
        row[:, 2] = 3.0
        row[:, 3:] = [0.0, 0.0, 0.0, 1.0]
        rows.append(" ".join(f"{v:.5f}" for v in row.ravel()))
    return rows


def tree_of(cells: int, kind: str, folder: Path) -> list[dict[str, Any]]:
    if kind == "recording":
        path = folder / "standing.txt"
        path.write_text("\n".join(synthetic_kinect_rows(300)) + "\n")
        return [{"cell": f"k{i}", "type": "kinect_recording", "path": str(path), "position_m": [3.0, 0.02 * i, 1.0]}
                for i in range(cells)]
    # Simulated sensors in an arc around the patient, 3 m away, all looking at the treadmill.
    out = []
    for i in range(cells):
        angle = np.radians(-60.0 + 120.0 * i / max(1, cells - 1))
        out.append({"cell": f"k{i}", "type": "simulated_depth_sensor", "seed": i,
                    "position_m": [round(3.0 * float(np.cos(angle)), 3), round(3.0 * float(np.sin(angle)), 3), 1.3],
                    "yaw_deg": round(float(np.degrees(angle)) + 180.0, 3)})
    return out


def measure(cells: int = 8, rate_hz: float = 30.0, seconds: float = 20.0, kind: str = "recording",
            poll_hz: float = 250.0, progress: bool = True) -> dict[str, Any]:
    from input_plugins.bus import SignalBus
    from input_plugins.devices.markerless.root import MarkerlessRoot
    from input_plugins.graph import Graph
    from input_plugins.node import Context
    from input_plugins.plugins.bus_sink import BusSink
    with tempfile.TemporaryDirectory() as folder:
        context = Context(bus=SignalBus())
        root = MarkerlessRoot({"tree": tree_of(cells, kind, Path(folder)), "rate_hz": rate_hz, "processes": True,
                               "world": "patient" if kind == "simulated" else "none"}, context)
        sink = BusSink({}, context)
        sink.add_input(root)
        graph = Graph([sink], name="measure")
        started = time.monotonic()
        graph.open()
        if root.lost:
            raise RuntimeError(f"the tree did not open: {root.last_error}")
        open_s = time.monotonic() - started
        graph.start(rate_hz=poll_hz)
        try:
            bar: Any = None
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=int(seconds), desc=f"{cells} cells at {rate_hz:g} Hz", unit="s", file=sys.stderr)
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                time.sleep(1.0)
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        finally:
            graph.stop()
            stats = root.stats()
            graph.close()
    children = stats["tree"]["children"]
    return {"cells": cells, "kind": kind, "rate_hz": rate_hz, "seconds": seconds, "poll_hz": poll_hz,
            "open_s": round(open_s, 2), "frames_triggered": stats["frames_triggered"],
            "frames_merged": stats["frames_merged"], "incomplete": stats["tree"]["incomplete"],
            "unanswered": sum(c["unanswered"] for c in children), "restarts": sum(c["restarts"] for c in children),
            "cell_messages": sum(c["frames"] for c in children),
            "latency_ms_median": stats["latency_ms_median"], "latency_ms_p95": stats["latency_ms_p95"],
            "message_latency_ms_median": stats.get("message_latency_ms_median"),
            "latency_parts_ms_median": stats.get("latency_parts_ms_median"), "body_errors": stats["body_errors"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m input_plugins.devices.markerless.measure",
                                     description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--cells", type=int, default=8)
    parser.add_argument("--rate-hz", type=float, default=30.0)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--kind", choices=("recording", "simulated"), default="recording")
    parser.add_argument("--poll-hz", type=float, default=250.0)
    args = parser.parse_args(argv)
    print(json.dumps(measure(args.cells, args.rate_hz, args.seconds, args.kind, args.poll_hz)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
