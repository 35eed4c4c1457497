"""Per-scene frame timing: game logic + input versus rendering (the frame-time benchmark reads this)."""
from __future__ import annotations

from collections import defaultdict, deque
from functools import partial

import numpy as np

# Per scene, the last 5 minutes at the autoplay's 30 Hz: the medians and p95 of a scene's recent frames, bounded
# (an hour's soak filled 36 000 a scene, ~6 MB of its memory growth, for the same figures).
KEPT_FRAMES = 9_000


class FrameTimer:
    def __init__(self) -> None:
        recent = partial(deque, maxlen=KEPT_FRAMES)
        self.logic_ms: dict[str, deque[float]] = defaultdict(recent)
        self.render_ms: dict[str, deque[float]] = defaultdict(recent)
        #: frames that built a scene or saved a screenshot: one-off costs, kept out of the per-frame figures
        self.one_off_ms: dict[str, deque[float]] = defaultdict(recent)
        self.frames: dict[str, int] = defaultdict(int)      # every logic frame of a scene, not only those kept

    def add_logic(self, scene: str, ms: float, one_off: bool = False) -> None:
        (self.one_off_ms if one_off else self.logic_ms)[scene].append(ms)
        if not one_off:
            self.frames[scene] += 1

    def add_render(self, scene: str, ms: float) -> None:
        self.render_ms[scene].append(ms)

    def summary(self) -> dict[str, dict[str, float]]:
        out = {}
        for scene, logic in self.logic_ms.items():
            render = self.render_ms.get(scene) or [float("nan")]
            out[scene] = {
                "frames": self.frames.get(scene, len(logic)),
                "logic_ms_median": round(float(np.median(logic)), 4),
                "logic_ms_p95": round(float(np.percentile(logic, 95)), 4),
                "render_ms_median": round(float(np.median(render)), 3),
                "logic_share_of_frame": round(float(np.median(logic) / (np.median(logic) + np.median(render))), 4),
                "scene_load_ms_max": round(max(self.one_off_ms.get(scene) or [0.0]), 2),
            }
        return out
