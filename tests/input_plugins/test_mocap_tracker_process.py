"""The live tracker runs in a child process: the graph's thread (and the game's render thread beside it) never
steps the tracker; counted in frames, not time."""
import time

import numpy as np

from input_plugins.clock import SteppedClock
from input_plugins.node import Context
from input_plugins.plugins.tracking import MocapTrackerNode
from input_plugins.sample import Sample
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.track import tracker as tracker_module
from mocap.track.worker import MAX_IN_FLIGHT


def _subject(tmp_path, frames=40):
    trial = simulate_trial(seed=2, motion="reach", seconds=4.0)
    path = tmp_path / "skeleton.yaml"
    truth_skeleton(trial.body, trial.layout).save(path)
    return path, trial.points_mm[:frames]


def _counting_steps(monkeypatch):
    calls = {"steps": 0}
    original = tracker_module.Tracker.step

    def step(self, points):
        calls["steps"] += 1
        return original(self, points)
    monkeypatch.setattr(tracker_module.Tracker, "step", step)
    return calls


def _collect(node):
    got = []
    node.connect(got.append)
    return got


def test_on_a_stepped_clock_every_frame_is_tracked_in_the_child_and_none_in_this_process(tmp_path, monkeypatch):
    path, frames = _subject(tmp_path)
    calls = _counting_steps(monkeypatch)
    clock = SteppedClock()
    node = MocapTrackerNode({"skeleton": str(path)}, Context(clock=clock))
    got = _collect(node)
    node.open()
    try:
        for k, points in enumerate(frames):
            clock.advance(1 / 60)
            node.on_sample(Sample(k / 60, "mocap.points", points))
        poses = [s for s in got if s.stream == "mocap.pose"]
        assert node.session.frames == len(frames) and len(poses) == len(frames)
        assert [s.time_s for s in poses] == [k / 60 for k in range(len(frames))]     # in order, none lost
        assert calls["steps"] == 0                     # this process never stepped a tracker
        assert node.stats()["frames"] >= 1 and node.stats()["process_pid"] != 0
    finally:
        node.close()


def test_on_a_live_clock_a_frame_is_handed_over_without_waiting_and_a_lagging_child_skips_frames(tmp_path,
                                                                                              monkeypatch):
    path, frames = _subject(tmp_path, frames=60)
    calls = _counting_steps(monkeypatch)
    node = MocapTrackerNode({"skeleton": str(path)}, Context())
    got = _collect(node)
    node.open()
    try:
        for k, points in enumerate(frames):       # faster than any tracker: the child is still starting
            node.on_sample(Sample(k / 60, "mocap.points", points))
        session = node.session
        assert session.in_flight <= MAX_IN_FLIGHT
        assert session.submitted + session.skipped == len(frames) and session.skipped > 0
        for _ in range(6000):                      # drain: poll as the graph does until every frame came back
            node.poll(0.0)
            if session.in_flight == 0:
                break
            time.sleep(0.01)
        assert session.in_flight == 0 and session.frames == session.submitted
        assert calls["steps"] == 0
        assert len([s for s in got if s.stream == "mocap.pose"]) == session.frames
    finally:
        node.close()


def test_in_process_when_asked_the_same_signals_come_out(tmp_path):
    path, frames = _subject(tmp_path, frames=20)
    outputs = []
    for process in (True, False):
        clock = SteppedClock()
        node = MocapTrackerNode({"skeleton": str(path), "process": process}, Context(clock=clock))
        got = _collect(node)
        node.open()
        try:
            for k, points in enumerate(frames):
                node.on_sample(Sample(k / 60, "mocap.points", points))
        finally:
            node.close()
        outputs.append([(s.stream, s.time_s) for s in got])
        last_pose = [s.value for s in got if s.stream == "mocap.pose"][-1]
        outputs[-1].append(np.round(last_pose["root_m"], 4).tolist())
    assert outputs[0] == outputs[1]


def test_garbage_frames_are_dropped_and_counted_through_the_process(tmp_path):
    path, frames = _subject(tmp_path, frames=3)
    node = MocapTrackerNode({"skeleton": str(path)}, Context(clock=SteppedClock()))
    node.open()
    try:
        node.on_sample(Sample(0.0, "mocap.points", frames[0]))
        node.on_sample(Sample(0.1, "mocap.points", "garbage"))
        assert node.dropped == 1 and node.session.frames == 1
    finally:
        node.close()
