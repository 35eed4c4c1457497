"""The skeleton calibration assistant's logic (reference 4.1): record trials, calibrate each, suggest the best.

The scene shows it (through `game.calibration_service`); this holds the state, so it is tested without rendering.
Trials come from a capture the host picks (`input_plugins.capture`): on the simulated rig the simulated patient
does the gym motion in front of a simulated passive tracker (`SimulatedCapture`); with a rig that has a
`marker_source` (a real tracker's stream, or a file), every frame it emits during a trial is recorded
(`StreamCapture`). Calibration runs in a worker thread so the screen stays alive
(a 20 s trial takes seconds); so does tracking a trial with the skeleton it gave, which the scene plays back
(`replay`), asked for when the scene shows it and queued after any calibration.

>>> from input_plugins.capture import SimulatedCapture
>>> session = CalibrationSession(SimulatedCapture(seed=3, seconds=3.0), trials=1)
>>> session.start_trial()
>>> while session.recording:
...     session.update(0.5)
>>> session.wait()
>>> len(session.results), session.results[0].source
(1, 'trial 1')
>>> session.wait_for_replays()
>>> session.replay(session.results[0]).labelled_fraction > 0.9
True
"""
from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from game.skeleton_replay import Replay, track_replay
from mocap.calibrate.pipeline import Calibration, calibrate
from mocap.io import PointData

TRIALS = 3                 # the assistant asks for three gym motions, and suggests the best
TRIAL_S = 20.0             # "about 10-20 seconds" (reference 4.1)


class Capture(Protocol):
    """Where takes come from (`input_plugins.capture`: the simulated tracker, or a rig's marker stream)."""

    seconds: float             # how long a take lasts
    rate_hz: float             # its frame rate (a stream's may be measured as it arrives)

    @property
    def frames(self) -> int: ...                            # frames in a whole take

    def begin(self, trial: int) -> None: ...                # start take ``trial`` (0, 1, ...)

    def recorded(self, elapsed_s: float) -> int: ...        # frames in so far

    def take(self) -> np.ndarray: ...                       # the take, (frames, channels, 3) mm, NaN where none

    def latest(self, frame: int) -> np.ndarray: ...         # the points of ``frame`` (channels, 3) mm


@dataclass
class TrialState:
    number: int
    frames: int = 0
    future: Future | None = None
    result: Calibration | None = None
    points_mm: np.ndarray | None = None    # the trial as recorded, for tracking it once calibrated
    replay_future: Future | None = None
    replay: Replay | None = None       # the trial tracked with its skeleton, when it has one
    replay_error: str | None = None    # why it could not be tracked


class CalibrationSession:
    def __init__(self, capture: Capture, trials: int = TRIALS) -> None:
        self.capture = capture
        self.wanted = trials
        self.trials: list[TrialState] = []
        self.recording: TrialState | None = None
        self.elapsed_s = 0.0
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="calibration")

    # --- recording -------------------------------------------------------------------------------
    def start_trial(self) -> None:
        state = TrialState(len(self.trials) + 1)
        self.capture.begin(state.number - 1)
        self.trials.append(state)
        self.recording, self.elapsed_s = state, 0.0

    def update(self, dt_s: float) -> None:
        """Advance the recording by ``dt_s``; a finished trial goes to the calibration thread."""
        state = self.recording
        if state is None:
            return
        self.elapsed_s += dt_s
        state.frames = self.capture.recorded(self.elapsed_s)
        if state.frames >= self.capture.frames:
            points = self.capture.take()
            data = PointData(Path(f"trial {state.number}"), self.capture.rate_hz, [], points)
            state.future = self._pool.submit(calibrate, data)
            state.points_mm = points
            self.recording = None

    @property
    def trial_s(self) -> float:
        """How long a trial records."""
        return self.capture.seconds

    @property
    def seconds_left(self) -> float:
        """Of the trial being recorded (0 when none is)."""
        if self.recording is None:
            return 0.0
        return (self.capture.frames - self.recording.frames) / self.capture.rate_hz

    def current_points_mm(self) -> np.ndarray:
        """The points the tracker sees now (channels, 3), NaN in empty channels."""
        if self.recording is None or self.capture.frames == 0:
            return np.zeros((0, 3))
        return self.capture.latest(self.recording.frames)

    # --- results ---------------------------------------------------------------------------------
    def poll(self) -> None:
        for state in self.trials:
            if state.future is not None and state.result is None and state.future.done():
                state.result = state.future.result()
            if state.replay_future is not None and state.replay is None and state.replay_error is None \
                    and state.replay_future.done():
                try:
                    state.replay = state.replay_future.result()
                except Exception as error:      # noqa: BLE001 - the picture is optional; the skeleton is not lost
                    # A refused skeleton can be any tree: if the tracker cannot follow it, the table still says
                    # why it was refused, and the pane says it cannot be shown, rather than the assistant stopping.
                    state.replay_error = f"{type(error).__name__}: {error}"

    def wait(self) -> None:
        for state in self.trials:
            if state.future is not None:
                state.future.result()
        self.poll()

    @property
    def results(self) -> list[Calibration]:
        self.poll()
        return [s.result for s in self.trials if s.result is not None]

    @property
    def calibrating(self) -> bool:
        self.poll()
        return any(s.future is not None and s.result is None for s in self.trials)

    @property
    def finished(self) -> bool:
        return len(self.trials) >= self.wanted and self.recording is None and not self.calibrating

    def replay(self, result: Calibration) -> Replay | None:
        """The trial ``result`` came from, tracked with its skeleton (None when it gave none, or not yet).

        Tracking is asked for here, on the first call, and queued after any calibration: only the trials someone
        looks at are tracked, and it never slows a calibration down."""
        self.poll()
        state = next((s for s in self.trials if s.result is result), None)
        if state is None:
            return None
        if state.replay_future is None and result.skeleton is not None:
            state.replay_future = self._pool.submit(track_replay, result.skeleton, state.points_mm,
                                                    self.capture.rate_hz)
        return state.replay

    def replay_problem(self, result: Calibration) -> str | None:
        """Why the trial ``result`` came from could not be tracked with its skeleton (None when it could)."""
        self.poll()
        return next((s.replay_error for s in self.trials if s.result is result), None)

    def wait_for_replays(self) -> None:
        """Block until every trial is calibrated and tracked (scripts and tests; the scene polls instead)."""
        self.wait()
        for result in self.results:
            self.replay(result)
        for state in self.trials:
            if state.replay_future is not None:
                state.replay_future.exception()
        self.poll()

    def best(self) -> Calibration | None:
        """The suggestion: the usable trial with the lowest error of formula 4.2."""
        usable = [r for r in self.results if r.ok]
        return min(usable, key=lambda r: r.error_mm2) if usable else None

    def accept(self, folder: Path) -> Path:
        """Store the suggested skeleton with the patient's profile (atomic write); returns its path."""
        best = self.best()
        if best is None:
            raise ValueError("no usable calibration to accept; record another trial")
        path = Path(folder) / "skeleton.yaml"
        best.skeleton.save(path)
        return path

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        if hasattr(self.capture, "close"):
            self.capture.close()
