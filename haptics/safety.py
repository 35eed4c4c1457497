"""Safety: per-tactor limits of intensity and duty cycle, and the emergency stop that reaches a running game.

`SafetyLimits` clamps each tactor's intensity (the device's ``max_intensity``, lowered per tactor by
``max_intensity_per_tactor``) and `DutyGuard` keeps each tactor from being on for more than ``max_duty`` of any
one-second window: a tactor that used its share is held off until half of it is free again.

>>> limits = SafetyLimits(max_intensity=0.8, max_intensity_per_tactor={2: 0.5}, max_duty=0.5)
>>> limits.clamp(0, 1.0), limits.clamp(2, 0.9)
(0.8, 0.5)
>>> guard = DutyGuard(tactor_count=1, max_duty=0.5)
>>> [guard.apply(t / 10, [1.0])[0] for t in range(14)]     # 0.5 s on, held off until 0.25 s of it left the window
[1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]

The emergency stop from another terminal (``python -m haptics stop``) is a flag file in the run folder
(`run_dir`): every running `haptics.output.HapticOutput` looks for it every `STOP_POLL_S` from its own thread,
so it works while the game's frame loop is stuck, turns every motor off and refuses commands until
``python -m haptics stop --release`` removes it.

>>> import tempfile
>>> folder = tempfile.mkdtemp()
>>> _ = request_stop("therapist", folder); stop_requested(folder)
'therapist'
>>> release_stop(folder), stop_requested(folder) is None
(True, True)
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from haptics.commands import clamp01

DUTY_WINDOW_S = 1.0           # the window max_duty is a fraction of
DUTY_RESUME = 0.5             # a held tactor resumes when its on-time in the window is below this share of its budget
STOP_POLL_S = 0.05            # how often a running output looks for the emergency-stop flag
STOP_FILE = "stop"
RUN_DIR_ENV = "MAGUPTA_HAPTICS_RUN_DIR"


@dataclass
class SafetyLimits:
    max_intensity: float = 1.0                                       # per device, 0..1
    max_intensity_per_tactor: dict[int, float] = field(default_factory=dict)
    max_duty: float = 1.0                                            # fraction of any 1 s window a tactor may be on

    def __post_init__(self) -> None:
        if not 0.0 < self.max_intensity <= 1.0:
            raise ValueError(f"max_intensity {self.max_intensity!r} must be within 0..1 (exclusive of 0)")
        if not 0.0 < self.max_duty <= 1.0:
            raise ValueError(f"max_duty {self.max_duty!r} must be a fraction within 0..1 (exclusive of 0)")
        for tactor, value in self.max_intensity_per_tactor.items():
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"max_intensity_per_tactor[{tactor}] {value!r} must be within 0..1")

    def clamp(self, tactor: int, intensity: float) -> float:
        limit = min(self.max_intensity, self.max_intensity_per_tactor.get(tactor, 1.0))
        return min(clamp01(intensity), limit)

    def as_dict(self) -> dict[str, object]:
        return {"max_intensity": self.max_intensity, "max_duty": self.max_duty,
                "max_intensity_per_tactor": dict(self.max_intensity_per_tactor)}


class DutyGuard:
    """Holds off any tactor that was on for more than ``max_duty`` of the last `DUTY_WINDOW_S`."""

    def __init__(self, tactor_count: int, max_duty: float, window_s: float = DUTY_WINDOW_S) -> None:
        self.max_duty, self.window_s = max_duty, window_s
        self.budget_s = max_duty * window_s
        self._spans: list[deque[list[float]]] = [deque() for _ in range(tactor_count)]   # [on_s, off_s or inf]
        self.held = [False] * tactor_count
        self.limited = 0              # times a tactor was held off

    def on_time(self, tactor: int, now_s: float) -> float:
        spans, start = self._spans[tactor], now_s - self.window_s
        while spans and spans[0][1] <= start:
            spans.popleft()
        return sum(min(off, now_s) - max(on, start) for on, off in spans if min(off, now_s) > max(on, start))

    def _switch(self, tactor: int, on: bool, now_s: float) -> None:
        spans = self._spans[tactor]
        is_on = bool(spans) and spans[-1][1] == float("inf")
        if on and not is_on:
            spans.append([now_s, float("inf")])
        elif not on and is_on:
            spans[-1][1] = now_s

    def apply(self, now_s: float, wanted: Sequence[float]) -> list[float]:
        """``wanted`` levels, with the tactors over their share set to 0."""
        if self.max_duty >= 1.0:
            return list(wanted)
        out = []
        for tactor, level in enumerate(wanted):
            used = self.on_time(tactor, now_s)
            if self.held[tactor] and used <= DUTY_RESUME * self.budget_s:
                self.held[tactor] = False
            if level > 0 and not self.held[tactor] and used >= self.budget_s - 1e-9:
                self.held[tactor] = True
                self.limited += 1
            value = 0.0 if self.held[tactor] else level
            self._switch(tactor, value > 0, now_s)
            out.append(value)
        return out

    def next_check_s(self, now_s: float, levels: Sequence[float]) -> float:
        """When a tactor that is on uses up its share, or a held one may resume."""
        if self.max_duty >= 1.0:
            return float("inf")
        due = float("inf")
        for tactor, level in enumerate(levels):
            if level > 0:
                due = min(due, now_s + max(1e-4, self.budget_s - self.on_time(tactor, now_s)))
            elif self.held[tactor]:
                due = min(due, now_s + 0.01)
        return due


# --- the emergency stop from another terminal ----------------------------------------------------------------
def run_dir(folder: str | os.PathLike[str] | None = None) -> Path:
    """Where running outputs register and look for the stop flag: ``folder``, $MAGUPTA_HAPTICS_RUN_DIR, or
    $XDG_RUNTIME_DIR/magupta-haptics, or the temp folder's magupta-haptics-<uid>."""
    if folder is not None:
        return Path(folder)
    if os.environ.get(RUN_DIR_ENV):
        return Path(os.environ[RUN_DIR_ENV])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / "magupta-haptics"
    return Path(tempfile.gettempdir()) / f"magupta-haptics-{os.getuid() if hasattr(os, 'getuid') else 'user'}"


def request_stop(reason: str = "python -m haptics stop", folder: str | os.PathLike[str] | None = None) -> Path:
    path = run_dir(folder)
    path.mkdir(parents=True, exist_ok=True)
    flag = path / STOP_FILE
    tmp = flag.with_suffix(".tmp")
    tmp.write_text(json.dumps({"reason": reason, "time": time.time(), "pid": os.getpid()}))
    os.replace(tmp, flag)
    return flag


def release_stop(folder: str | os.PathLike[str] | None = None) -> bool:
    try:
        (run_dir(folder) / STOP_FILE).unlink()
    except FileNotFoundError:
        return False
    return True


def stop_requested(folder: str | os.PathLike[str] | None = None) -> str | None:
    """The stop flag's reason, or None when there is no flag (one stat, cheap enough to poll)."""
    flag = run_dir(folder) / STOP_FILE
    try:
        text = flag.read_text()
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"stop flag unreadable ({exc})"
    try:
        return str(json.loads(text).get("reason", "emergency stop"))
    except (ValueError, AttributeError):
        return "emergency stop"


def register_output(pid: int, devices: Sequence[Mapping[str, object]],
                    folder: str | os.PathLike[str] | None = None) -> Path | None:
    """Note a running output in the run folder, for ``python -m haptics stop`` and ``list`` to report."""
    try:
        path = run_dir(folder)
        path.mkdir(parents=True, exist_ok=True)
        entry = path / f"output-{pid}.json"
        entry.write_text(json.dumps({"pid": pid, "devices": list(devices), "started": time.time()}))
        return entry
    except OSError:
        return None


def running_outputs(folder: str | os.PathLike[str] | None = None) -> list[dict[str, object]]:
    """The registered outputs whose process is still alive (stale entries are removed)."""
    out = []
    for entry in sorted(run_dir(folder).glob("output-*.json")):
        try:
            info = json.loads(entry.read_text())
            pid = int(info["pid"])
            os.kill(pid, 0)
        except ProcessLookupError:
            entry.unlink(missing_ok=True)
            continue
        except (OSError, ValueError, KeyError, TypeError):
            continue
        out.append(info)
    return out
