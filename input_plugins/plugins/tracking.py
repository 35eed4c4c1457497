"""Motion capture in the input graph, past the marker sources: the simulated tracker and the skeleton tracker.

Marker sources (``marker_source``, in `input_plugins.devices.markers`) emit ``mocap.points`` samples: an (n, 3)
array of anonymous points in millimetres, one per capture frame. `MocapTrackerNode` turns them into the movement
signals the game reads (``gait.speed_kmh``, ``reach.*``, ``head.*`` ...; see `mocap.parameters.movement`) and the
live skeleton posture (``mocap.pose``).

Rig snippets::

    - type: mocap_tracker                 # skeleton: from the file, or from the simulated tracker's calibration
      skeleton: patients/p01/skeleton.yaml
      inputs:
        - type: marker_source
          source: udp                     # file | udp | tcp | qualisys | natnet
          port: 5760

    - type: mocap_tracker                 # the default rig: the simulated patient seen by a simulated tracker
      inputs:
        - type: simulated_markers
          inputs:
            - type: simulated_patient
              publish_body: false
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from input_plugins.catalogue import unit_of
from input_plugins.devices.markers.source import POINTS
from input_plugins.node import Filter, Node, NodeError, Param
from input_plugins.sample import Sample

if TYPE_CHECKING:
    from mocap.simulate.live import BodyState
    from mocap.skeleton import Skeleton
    from mocap.track.session import TrackingSession
    from mocap.track.tracker import TrackedFrame
    from mocap.track.worker import SessionProcess, TrackedResult

log = logging.getLogger(__name__)

SILENT_AFTER_S = 0.1        # the simulated tracker stops when the simulated patient stops publishing
SKELETON = "mocap.skeleton"


LIVE_HISTORY_FRAMES = 60 * 120    # one minute at 120 Hz


class FollowsPatient(Node):
    """A simulated capture system watching the simulated patient (mixed in before its node class): it keeps the
    patient's latest ``body.state`` in ``state`` (and when it came in ``_state_s``, which the node starts at None),
    drops the simulator's other streams (``sim.*``) and passes every other sample on."""
    state: BodyState
    _state_s: float | None

    def on_sample(self, sample: Sample) -> None:
        if sample.stream == "body.state" and isinstance(sample.value, dict):
            from mocap.simulate.live import BodyState
            self.state = BodyState.from_value(sample.value)
            self._state_s = sample.time_s
        elif sample.stream.startswith("sim.") or sample.stream == "body.state":
            return
        else:
            self.emit(sample)            # speech, EMG and the rest pass through


class SimulatedMarkers(FollowsPatient, Filter):
    """The simulated patient seen by a simulated passive tracker (LAB artefacts): it follows ``body.state`` from
    the simulated_patient node and emits ``mocap.points`` at ``rate_hz``. When it opens it records the same
    subject's gym motion and calibrates it with the real calibration, and emits the skeleton (``mocap.skeleton``)
    for the tracker: the default rig's signals come out of the real calibration and tracking."""
    type_name = "simulated_markers"
    description = "a simulated optical tracker watching the simulated patient (mocap.points, calibrated once)"
    params = {"seed": Param(int, 23, "the simulated subject (body and marker layout; 23: 1.81 m, 36 markers)"),
              "rate_hz": Param(float, 60.0, "capture frames per second"),
              "calibration_s": Param(float, 10.0, "length of the simulated gym motion calibrated at start")}

    _skeletons: dict[tuple[int, float], Skeleton] = {}    # per process: (seed, seconds) -> skeleton, calibrated once

    def open(self) -> None:
        from mocap.simulate.live import BodyState, LiveSubject
        self.subject = LiveSubject.from_seed(self.config["seed"])
        self.state = BodyState()
        self.skeleton = self._calibrated()
        self._last_s: float | None = None
        self._state_s: float | None = None
        self._announced = False

    def _calibrated(self) -> Skeleton:
        key = (self.config["seed"], self.config["calibration_s"])
        if key not in self._skeletons:
            from mocap.calibrate.pipeline import CalibrationOptions, calibrate
            from mocap.io import PointData
            from mocap.simulate.live import LAB
            from mocap.simulate.trial import simulate_trial
            from mocap.simulate.truth import truth_skeleton
            trial = simulate_trial(seed=self.config["seed"], motion="gym", seconds=self.config["calibration_s"],
                                   artefacts=LAB)
            result = calibrate(PointData(Path("simulated gym motion"), trial.rate_hz, [], trial.points_mm),
                               CalibrationOptions())
            calibrated = result.skeleton
            if result.ok and calibrated is not None and calibrated.template == "full_body":
                skeleton = calibrated
                log.info("simulated_markers: calibrated the simulated subject (%.1f mm² error)", result.error_mm2)
            else:
                # Should the calibration refuse this subject, the game still runs on its true skeleton.
                log.warning("simulated_markers: calibration gave %s; tracking with the simulator's true skeleton",
                            result.problems or result.warnings or (calibrated.template if calibrated else "nothing"))
                skeleton = truth_skeleton(trial.body, trial.layout)
            self._skeletons[key] = skeleton
        return self._skeletons[key]

    def poll(self, now_s: float) -> None:
        if not self._announced:
            self.emit(Sample(now_s, SKELETON, self.skeleton.to_dict()))
            self._announced = True
        period = 1.0 / self.config["rate_hz"]
        if self._state_s is not None and now_s - self._state_s > SILENT_AFTER_S:
            self._last_s = now_s      # the patient's sensors are unplugged (F8): the tracker sees nobody
            return
        if self._last_s is None:
            self._last_s = now_s - period
        steps = int((now_s - self._last_s) / period + 1e-9)
        for _ in range(min(steps, 6)):
            self._last_s += period
            self.emit(Sample(self._last_s, POINTS, self.subject.capture(self.state, period), "mm"))
        if steps > 6:
            self._last_s = now_s


class MocapTrackerNode(Filter):
    """The skeleton tracker on a ``mocap.points`` stream; emits the movement signals and ``mocap.pose``.

    On a live clock the tracking runs in a child process (`mocap.track.worker.SessionProcess`): the graph thread
    hands each frame over and emits what has come back at its next poll, so the tracker's Python never holds the
    game's interpreter (and its render thread). On a stepped clock (tests, ``--autoplay``) each frame is waited
    for, so a scripted run sees the same signals on any machine; ``process: false`` tracks in this process."""
    type_name = "mocap_tracker"
    description = "tracks a calibrated skeleton in mocap.points; emits gait, reach, head and pose signals"
    params = {"skeleton": Param(str, "", "skeleton YAML; empty: the one a simulated_markers input calibrates"),
              "walking_direction": Param(list, [], "treadmill direction in lab axes (default: where the subject "
                                                   "faced at calibration)"),
              "floor_mm": Param(float, 0.0, "floor height in lab coordinates"),
              "process": Param(bool, True, "track in a child process (false: in the graph's thread)")}

    def open(self) -> None:
        self.session: TrackingSession | SessionProcess | None = None
        self._announced = False
        if self.config["skeleton"]:
            from mocap.skeleton import SkeletonFileError, load_skeleton
            try:
                self._start(load_skeleton(self.config["skeleton"]), self.config["skeleton"])
            except SkeletonFileError as error:
                raise NodeError(f"mocap_tracker: {error}") from error

    def close(self) -> None:
        remote = self._remote()
        if remote is not None:
            remote.close()
        self.session = None

    def _remote(self) -> SessionProcess | None:
        """The child process tracking for this node, if it tracks in one."""
        from mocap.track.worker import SessionProcess
        session = getattr(self, "session", None)
        return session if isinstance(session, SessionProcess) else None

    def _start(self, skeleton: Skeleton, source: str) -> None:
        from mocap.track.session import TrackingSession
        direction = self.config["walking_direction"] or None
        self._skeleton_doc = skeleton.to_dict()
        if self.config["process"]:
            from mocap.track.model import TrackingModel
            from mocap.track.worker import SessionProcess
            TrackingModel.from_skeleton(skeleton, source)      # a skeleton it cannot track is refused here, now
            self.session = SessionProcess(self._skeleton_doc, source=source, walking_direction=direction,
                                          floor_mm=self.config["floor_mm"], history_frames=LIVE_HISTORY_FRAMES)
            return
        # Live tracking runs for hours: keep the summary's last minute of frames, not every frame.
        self.session = TrackingSession(skeleton, source=source, walking_direction=direction,
                                       floor_mm=self.config["floor_mm"], history_frames=LIVE_HISTORY_FRAMES)

    def on_sample(self, sample: Sample) -> None:
        if sample.stream == SKELETON:
            if self.session is None and isinstance(sample.value, dict):
                from mocap.skeleton import SkeletonFileError, skeleton_from_dict
                try:
                    self._start(skeleton_from_dict(sample.value, "the mocap.skeleton sample"), "simulated_markers")
                except SkeletonFileError as error:        # a skeleton we cannot track: say so, keep waiting
                    self.dropped += 1
                    self.last_error = str(error)
                    log.warning("mocap_tracker: %s", error)
            return
        if sample.stream != POINTS:
            self.emit(sample)
            return
        if self.session is None:
            self.dropped += 1          # points before any skeleton: nothing to track them with
            return
        remote = self._remote()
        if remote is None:
            self._track_here(self.session, sample)
            return
        from input_plugins.clock import SteppedClock
        stepped = isinstance(self.context.clock, SteppedClock)
        self._emit_results(remote.submit(sample.time_s, sample.value, wait=stepped))

    def poll(self, now_s: float) -> None:
        remote = self._remote()
        if remote is not None:
            if remote.error and not remote.alive:
                raise NodeError(f"mocap_tracker: {remote.error}")     # the graph reopens the node
            self._emit_results(remote.results())

    def _emit_results(self, results: list[TrackedResult]) -> None:
        for result in results:
            if result.dropped:
                self.dropped += 1
                continue
            for name, value in result.values.items():
                self.emit(Sample(result.time_s, name, value, unit_of(name)))
            if result.pose is not None:
                self.emit(Sample(result.time_s, "mocap.pose", result.pose))
            self._announce(result.time_s)

    def _track_here(self, session: TrackingSession | SessionProcess, sample: Sample) -> None:
        from mocap.track.session import TrackingSession
        assert isinstance(session, TrackingSession)
        try:
            frame, values = session.feed(sample.time_s, sample.value)
        except Exception:            # a tracking bug must not take the marker source down with it
            if not self.dropped:
                log.exception("mocap_tracker: a frame failed; it is dropped (and counted)")
            self.dropped += 1
            return
        if frame is None:
            self.dropped += 1
            return
        for name, value in values.items():
            self.emit(Sample(sample.time_s, name, value, unit_of(name)))
        if frame.tracking:
            self.emit(Sample(sample.time_s, "mocap.pose", session.pose_message(frame)))
        self._announce(sample.time_s)

    def _announce(self, time_s: float) -> None:
        """After the first tracked frame: the skeleton, for the avatar."""
        if not self._announced:
            self._announced = True
            self.emit(Sample(time_s, SKELETON, self._skeleton_doc))

    def stats(self) -> dict:
        out = super().stats()
        if self.session is not None:
            out.update(self.session.summary())
        return out


def pose_message(session: TrackingSession, frame: TrackedFrame) -> dict[str, Any]:
    """The posture for the avatar (`mocap.track.session.TrackingSession.pose_message`)."""
    return session.pose_message(frame)
