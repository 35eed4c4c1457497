"""The skeleton calibration assistant's logic (reference 4.1): record trials, calibrate each, suggest the best.

The scene shows it; this holds the state, so it is tested without rendering. Trials come from a capture: on the
simulated rig the simulated patient does the gym motion in front of a simulated passive tracker
(`SimulatedCapture`); with a rig that has a `marker_source` (a real tracker's stream, or a file), every frame it
emits during a trial is recorded (`StreamCapture`). Calibration runs in a worker thread so the screen stays alive
(a 20 s trial takes seconds); so does tracking a trial with the skeleton it gave, which the scene plays back
(`replay`), asked for when the scene shows it and queued after any calibration.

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

import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from game.skeleton_replay import Replay, track_replay
from mocap.calibrate.pipeline import Calibration, calibrate
from mocap.io import PointData
from mocap.simulate.markers import Artefacts
from mocap.simulate.trial import simulate_trial

TRIALS = 3                 # the assistant asks for three gym motions, and suggests the best
TRIAL_S = 20.0             # "about 10-20 seconds" (reference 4.1)
# The simulated lab: a well set-up tracker loses a few markers now and then and sees a stray reflection.
LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.1)


class SimulatedCapture:
    """The simulated patient's gym motion, captured as unlabelled points (mm), one trial per ``seed`` offset."""

    def __init__(self, seed: int, seconds: float = TRIAL_S, rate_hz: float = 60.0,
                 artefacts: Artefacts = LAB, still_joints: tuple[str, ...] = ()) -> None:
        self.seed, self.seconds, self.rate_hz, self.artefacts = seed, seconds, rate_hz, artefacts
        self.still_joints = still_joints      # a patient who keeps these joints still (``knee_l`` ...)
        self.points_mm = np.zeros((0, 0, 3))

    def begin(self, trial: int) -> None:
        """Start take ``trial`` (0, 1, ...): the same person every time (the seed is their body), moving anew."""
        if trial == 0 or not hasattr(self, "_trial"):
            self._trial = simulate_trial(seed=self.seed, seconds=self.seconds, rate_hz=self.rate_hz,
                                         artefacts=self.artefacts, still_joints=self.still_joints)
            self.points_mm = self._trial.points_mm
        else:
            self.points_mm = _another_take(self._trial, np.random.default_rng(self.seed * 100 + trial),
                                           self.artefacts, self.still_joints)

    @property
    def frames(self) -> int:
        return self.points_mm.shape[0]

    def recorded(self, elapsed_s: float) -> int:
        """Frames of the take so far: the simulated take plays at its rate."""
        return min(self.frames, int(elapsed_s * self.rate_hz))

    def take(self) -> np.ndarray:
        return self.points_mm.copy()

    def latest(self, frame: int) -> np.ndarray:
        return self.points_mm[min(frame, self.frames - 1)] if self.frames else np.zeros((0, 3))


class StreamCapture:
    """Takes recorded from a live node of the input graph (a `marker_source`): every ``mocap.points`` frame it
    emits while a take runs, until ``seconds`` of frames are in. The graph may run in its own thread; the frames
    are handed over under a lock. A file source states its rate; a stream's is measured from the samples' times."""

    def __init__(self, node, seconds: float = TRIAL_S, nominal_rate_hz: float = 60.0) -> None:
        self.node, self.seconds = node, seconds
        data = getattr(node, "_data", None)                    # a file source knows its rate
        self._rate_known = hasattr(data, "rate_hz")
        self.rate_hz = float(data.rate_hz) if self._rate_known else nominal_rate_hz
        self._lock = threading.Lock()
        self._frames: list[np.ndarray] = []
        self._times: list[float] = []
        self._recording = False
        node.connect(self._on_sample)

    @property
    def frames(self) -> int:
        return int(round(self.seconds * self.rate_hz))

    def begin(self, trial: int) -> None:
        with self._lock:
            self._frames, self._times, self._recording = [], [], True

    def _on_sample(self, sample) -> None:
        if sample.stream != "mocap.points":
            return
        with self._lock:
            if self._recording:
                self._frames.append(np.asarray(sample.value, dtype=float).reshape(-1, 3))
                self._times.append(sample.time_s)
                span = self._times[-1] - self._times[0]
                if not self._rate_known and len(self._times) > 10 and span > 0:
                    self.rate_hz = round((len(self._times) - 1) / span, 1)   # so the take lasts its seconds
                self._recording = len(self._frames) < self.frames

    def recorded(self, elapsed_s: float) -> int:
        with self._lock:
            return len(self._frames)

    def take(self) -> np.ndarray:
        """The take as (frames, channels, 3), NaN where a frame had fewer points; the rate from the stream."""
        with self._lock:
            frames = list(self._frames)
        channels = max((len(f) for f in frames), default=0)
        out = np.full((len(frames), channels, 3), np.nan)
        for k, f in enumerate(frames):
            out[k, :len(f)] = f
        return out

    def latest(self, frame: int) -> np.ndarray:
        with self._lock:
            return self._frames[-1] if self._frames else np.zeros((0, 3))

    def close(self) -> None:
        """Leave the node: a closed assistant must not keep receiving (and a new one would listen twice)."""
        self.node.disconnect(self._on_sample)


def _another_take(trial, rng: np.random.Generator, artefacts: Artefacts,
                  still_joints: tuple[str, ...] = ()) -> np.ndarray:
    """Another take of the same subject: fresh noise and occlusions over the same body and layout."""
    from mocap.simulate.markers import capture, marker_positions_mm
    from mocap.simulate.motion import gym_motion, pose
    from mocap.simulate.trial import hold_still, shuffle_channels
    motion = gym_motion(trial.body, rng, trial.motion.frames / trial.rate_hz, trial.rate_hz)
    hold_still(motion, still_joints)
    centres, rotations = pose(trial.body, motion)
    exact = marker_positions_mm(trial.layout, centres, rotations)
    captured = capture(exact, trial.rate_hz, artefacts, rng)
    points, _ = shuffle_channels(captured.positions_mm, captured.ghosts_mm, rng)
    return points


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
    def __init__(self, capture: "SimulatedCapture | StreamCapture", trials: int = TRIALS) -> None:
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
