"""Frame time per scene: game logic + input versus rendering, from a headless autoplay run.

The goal is logic + input <= 2 ms per frame (a 60 Hz frame has 16.7 ms). Absolute times vary from
machine to machine, so the same run also times a fixed pure-Python reference workload; the figure
``logic_per_reference`` divides by it and stays comparable on a noisy or slower machine. The software
renderer is far slower than a GPU, so render times here are an upper bound, not what a patient sees.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL_LOGIC_MS = 2.0
DWELL_FRAMES = 240      # frames per scene: enough for a stable median and p95


def reference_ms(repeats: int = 7) -> float:
    """Median time of a fixed workload shaped like game logic (attribute access, small math, dicts)."""
    def work():
        state = {"x": 0.0, "y": 0.0}
        for i in range(20000):
            state["x"] = state["x"] * 0.99 + i * 0.001
            state["y"] = max(state["y"], state["x"])
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append((time.perf_counter() - start) * 1000)
    return sorted(times)[len(times) // 2]


def _autoplay(rig: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        timing = Path(tmp) / "timing.json"
        subprocess.run([sys.executable, str(ROOT / "main.py"), "--headless", "--autoplay", "--data-dir", tmp,
                        "--rig", str(ROOT / rig), "--timing-json", str(timing), "--seconds", "900",
                        "--render-every-frame",
                        "--autoplay-dwell", str(DWELL_FRAMES)], cwd=ROOT, check=True, capture_output=True)
        return json.loads(timing.read_text())


def run() -> dict:
    """The goal is judged on the direct rig (game logic and a light input graph). The default rig is timed too:
    there the simulated optical tracker and the skeleton tracker run inside the frame, because autoplay polls the
    graph once per frame on a stepped clock; in live play they run in the graph's own thread instead."""
    before = reference_ms()
    scenes = _autoplay("rigs/simulated-direct.yaml")
    tracked = _autoplay("rigs/simulated.yaml")
    after = reference_ms()
    reference = (before + after) / 2
    for figures in scenes.values():
        figures["logic_per_reference"] = round(figures["logic_ms_median"] / reference, 4)
        figures["meets_goal"] = figures["logic_ms_p95"] <= GOAL_LOGIC_MS
    worst = max(f["logic_ms_p95"] for f in scenes.values())
    return {"goal_logic_ms": GOAL_LOGIC_MS, "reference_ms": round(reference, 3), "worst_logic_ms_p95": worst,
            "all_scenes_meet_goal": worst <= GOAL_LOGIC_MS, "scenes": scenes,
            "default_rig_with_tracking_in_the_frame": {
                name: {"logic_ms_median": f["logic_ms_median"], "logic_ms_p95": f["logic_ms_p95"]}
                for name, f in tracked.items()}}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
