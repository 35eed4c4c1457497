"""The calibration assistant's logic: trials recorded in time, calibrated in the background, the best suggested."""
import numpy as np
import pytest

from game.calibration_session import CalibrationSession
from input_plugins.capture import SimulatedCapture
from mocap.skeleton import load_skeleton


@pytest.fixture(scope="module")
def finished():
    session = CalibrationSession(SimulatedCapture(seed=7, seconds=8.0), trials=2)
    for _ in range(2):
        session.start_trial()
        while session.recording is not None:
            session.update(0.25)
    session.wait()
    yield session
    session.close()


def test_recording_advances_with_time_and_shows_the_cloud():
    session = CalibrationSession(SimulatedCapture(seed=7, seconds=3.0), trials=1)
    session.start_trial()
    session.update(1.0)
    assert session.recording is not None and session.recording.frames == 60
    points = session.current_points_mm()
    assert points.shape[1] == 3 and np.isfinite(points).all(axis=1).sum() >= 30
    session.update(2.5)
    assert session.recording is None and session.trials[0].future is not None
    session.close()


def test_each_take_is_the_same_person_moving_anew():
    capture = SimulatedCapture(seed=7, seconds=3.0)
    capture.begin(0)
    first = capture.points_mm.copy()
    capture.begin(1)
    assert capture.points_mm.shape[0] == first.shape[0]
    spread_first = np.nanmax(first[0, :, 2]) - np.nanmin(first[0, :, 2])
    spread_second = np.nanmax(capture.points_mm[0, :, 2]) - np.nanmin(capture.points_mm[0, :, 2])
    assert spread_second == pytest.approx(spread_first, abs=30)        # the same height in the T-pose
    assert not np.array_equal(np.nan_to_num(first[-1]), np.nan_to_num(capture.points_mm[-1]))


def test_every_trial_is_calibrated_and_the_best_is_suggested(finished):
    assert finished.finished and len(finished.results) == 2
    best = finished.best()
    assert best is not None and best.ok
    assert best.error_mm2 == min(r.error_mm2 for r in finished.results if r.ok)


def test_each_trial_is_tracked_with_its_own_skeleton_for_the_replay(finished):
    finished.wait_for_replays()
    for state, result in zip(finished.trials, finished.results, strict=False):
        replay = finished.replay(result)
        assert replay is state.replay and replay.frames == len(state.points_mm)
        assert len(replay.bones) == 19 and replay.labelled_fraction > 0.9     # 15 segments: 14 joints, 5 ends
        assert {name for name, _, _ in replay.bones} == {s.name for s in result.skeleton.segments}


def test_accepting_stores_the_skeleton_atomically(finished, tmp_path):
    path = finished.accept(tmp_path)
    skeleton = load_skeleton(path)
    assert len(skeleton.segments) == len(finished.best().skeleton.segments)
    assert not list(tmp_path.glob("*.tmp*"))


def test_nothing_to_accept_without_a_usable_trial(tmp_path):
    session = CalibrationSession(SimulatedCapture(seed=7, seconds=3.0), trials=1)
    with pytest.raises(ValueError, match="record another"):
        session.accept(tmp_path)
    session.close()


def test_a_live_marker_stream_is_recorded_and_calibrated(tmp_path):
    """A rig's marker_source (here a C3D played at its rate, as a live stream would arrive) feeds the assistant."""
    from input_plugins.clock import SteppedClock
    from input_plugins.devices.markers.source import MarkerSource
    from input_plugins.node import Context
    from mocap.io import write_c3d
    from mocap.simulate.markers import Artefacts
    from mocap.simulate.trial import simulate_trial
    trial = simulate_trial(seed=7, seconds=10.0, artefacts=Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02,
                                                                      ghosts_per_s=0.5, jump_probability=0.0))
    path = tmp_path / "gym.c3d"
    write_c3d(path, [f"P{c}" for c in range(trial.points_mm.shape[1])], trial.points_mm, trial.rate_hz)
    clock = SteppedClock()
    source = MarkerSource({"source": "file", "path": str(path), "loop": False}, Context(clock=clock))
    source.open()
    from input_plugins.capture import StreamCapture
    capture = StreamCapture(source, seconds=8.0)
    session = CalibrationSession(capture, trials=1)
    for _ in range(30):                            # frames before the take starts are not recorded
        clock.advance(1 / 60)
        source.poll(clock())
    session.start_trial()
    while session.recording is not None:
        clock.advance(1 / 60)
        source.poll(clock())
        session.update(1 / 60)
        assert session.current_points_mm().shape[1] == 3
    session.wait()
    assert session.trials[0].frames == 480 and capture.rate_hz == pytest.approx(60.0)
    result = session.results[0]
    assert result.ok, result.problems
    session.close()
    assert capture._on_sample not in source._outputs          # a closed assistant no longer listens


def test_a_stream_that_does_not_say_its_rate_is_timed():
    from input_plugins.capture import StreamCapture
    from input_plugins.sample import Sample

    class Stream:                                       # a network source: no file, no stated rate
        stated_rate_hz = None

        def connect(self, listener):
            self.listener = listener

        def disconnect(self, listener):
            self.listener = None
    stream = Stream()
    capture = StreamCapture(stream, seconds=0.5, nominal_rate_hz=60.0)
    assert capture.frames == 30
    capture.begin(0)
    for k in range(200):
        stream.listener(Sample(k / 100, "mocap.points", np.full((3 if k % 2 else 5, 3), float(k)), "mm"))
        stream.listener(Sample(k / 100, "gait.speed_kmh", 1.0, "km/h"))   # other streams are not points
    take = capture.take()
    assert capture.rate_hz == pytest.approx(100.0) and capture.frames == 50
    assert take.shape == (50, 5, 3) and np.isnan(take[1, 3:]).all()     # 0.5 s at 100 Hz; short frames NaN


def test_a_patient_who_keeps_a_knee_still_is_told_which_joint_to_move():
    session = CalibrationSession(SimulatedCapture(seed=7, seconds=8.0, still_joints=("knee_r",)), trials=1)
    session.start_trial()
    while session.recording is not None:
        session.update(0.25)
    session.wait()
    result = session.results[0]
    assert not result.ok and result.lacked_motion == ["knee_r"]
    session.close()


def test_a_skeleton_the_tracker_cannot_follow_is_said_and_stops_nothing(monkeypatch):
    import game.calibration_session as module

    def broken(*_):
        raise ValueError("no chain to follow")
    monkeypatch.setattr(module, "track_replay", broken)
    session = CalibrationSession(SimulatedCapture(seed=7, seconds=3.0), trials=1)
    session.start_trial()
    while session.recording is not None:
        session.update(0.5)
    session.wait_for_replays()
    result = session.results[0]
    assert result.skeleton is not None and session.replay(result) is None
    assert session.replay_problem(result) == "ValueError: no chain to follow"
    session.close()
