"""optical_cameras: the camera processes, their messages, lost and corrupt cameras, the folder and uvc sources."""
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from input_plugins.clock import SteppedClock
from input_plugins.devices.optical import messages
from input_plugins.devices.optical.cameras import BLOBS, CAMERAS, LOST, OpticalCameras
from input_plugins.devices.optical.folder import FolderCameras
from input_plugins.devices.optical.simulated import SimulatedCameras
from input_plugins.devices.optical.uvc import UvcCameras
from input_plugins.graph import Graph
from input_plugins.node import Context, NodeError
from tests.input_plugins.optical_helpers import SMALL, Collect, alive, true_ring_file, wait_gone


def _cameras(tmp_path, **config):
    clock = SteppedClock()
    node = OpticalCameras({"source": "simulated", **SMALL, "cameras": str(true_ring_file(tmp_path)),
                           "skeleton": False, **config}, Context(clock=clock))
    sink = Collect({}, node.context)
    sink.add_input(node)
    return node, sink, clock


def _step(graph, clock, frames):
    for _ in range(frames):
        clock.advance(1 / 60)
        graph.poll()


# --- the wire ----------------------------------------------------------------------------------------------------
def test_messages_round_trip_and_every_kind_of_junk_is_refused():
    centres = np.array([[1.5, 2.5], [300.25, 400.125]])
    blobs = messages.decode(messages.encode_blobs("cam2", 1, 42, 0.7, centres, np.array([9.0, 12.0]), 0.4))
    assert (blobs["camera"], blobs["index"], blobs["frame"], blobs["n"]) == ("cam2", 1, 42, 2)
    assert np.array_equal(blobs["centres_px"], centres) and blobs["areas_px"].tolist() == [9.0, 12.0]
    frame = messages.decode(messages.encode_frame(3, 0.05, np.ones((2, 3)), np.zeros((1, 7)), image=17))
    assert frame["points_mm"].shape == (2, 3) and frame["capsules"].shape == (1, 7) and frame["image"] == 17
    assert messages.decode(messages.encode_stop())["kind"] == "stop"
    import msgpack
    good = msgpack.unpackb(messages.encode_blobs("c", 0, 1, 0.0, centres, np.zeros(2), 0.0))
    junk = [b"", b"\x00\xff garbage", msgpack.packb([1, 2]), msgpack.packb({**good, "v": 99}),
            msgpack.packb({**good, "kind": "selfie"}), msgpack.packb({**good, "frame": "one"}),
            msgpack.packb({**good, "n": 3}), msgpack.packb({**good, "centres_px": b"\x00" * 5}),
            msgpack.packb({**good, "centres_px": np.full(4, np.nan).tobytes()}),
            messages.encode_blobs("c", 0, 1, 0.0, centres, np.zeros(2), 0.0)[:-4]]
    for wire in junk:
        with pytest.raises(messages.MessageError):
            messages.decode(wire)


def test_non_finite_numbers_bad_images_and_bool_counts_are_refused():
    import msgpack
    centres = np.array([[1.5, 2.5]])
    good = msgpack.unpackb(messages.encode_blobs("c", 0, 1, 0.0, centres, np.zeros(1), 0.0))
    frame = msgpack.unpackb(messages.encode_frame(3, 0.05, np.ones((1, 3)), np.zeros((1, 7)), image=2))
    junk = [{**good, "time_s": float("nan")}, {**good, "ms_2d": float("inf")},
            {**good, "areas_px": np.full(1, np.nan, "<f4").tobytes()}, {**good, "n": True},
            {**frame, "image": "two"}, {**frame, "image": -1}, {**frame, "image": 2.5},
            {**frame, "capsules": np.full(7, np.inf).tobytes()}, {**good, "n": 10**12}]
    for doc in junk:
        with pytest.raises(messages.MessageError):
            messages.decode(msgpack.packb(doc))
    hidden = messages.decode(msgpack.packb({**frame, "points_mm": np.full(3, np.nan).tobytes()}))
    assert np.isnan(hidden["points_mm"]).all()      # a hidden marker still travels


def test_the_reconstruction_drops_and_counts_junk_announcements_lost_lists_and_blobs(tmp_path):
    from input_plugins.devices.optical.reconstruction import OpticalReconstruction
    from input_plugins.sample import Sample
    from mocap.optical.cameras import load_cameras
    entries = [cam.to_dict() for cam in load_cameras(true_ring_file(tmp_path))]
    node = OpticalReconstruction({})
    node.open()
    for value in ({"cameras": entries, "match": "index", "rate_hz": 0},
                  {"cameras": entries, "match": "index", "rate_hz": "fast"},
                  {"cameras": entries, "match": ["time"], "rate_hz": 60}):
        node.on_sample(Sample(0.0, CAMERAS, value))
    assert node.dropped == 3 and node.reconstructor is None
    node.on_sample(Sample(0.0, CAMERAS, {"cameras": entries, "match": "time", "rate_hz": 60}))
    assert node.reconstructor is not None and node.rate_hz == 60
    for value in (5, ["one"], [float("inf")]):
        node.on_sample(Sample(0.0, LOST, value))
    for value in ({"camera": 0, "frame": float("inf"), "time_s": 0.0, "centres_px": np.zeros((0, 2))},
                  {"camera": 0, "frame": 1, "time_s": float("nan"), "centres_px": np.zeros((0, 2))},
                  {"camera": 0, "frame": 1, "time_s": 0.0, "centres_px": np.full((1, 2), np.nan)}):
        node.on_sample(Sample(0.0, BLOBS, value))
    assert node.dropped == 9 and node.live == {0, 1, 2, 3} and not any(node._queues.values())
    with pytest.raises(NodeError, match="rate_hz -1"):
        OpticalReconstruction({"rate_hz": -1.0}).open()


def test_a_rate_of_zero_is_refused_at_open_not_a_division_by_zero(tmp_path):
    node, _, _ = _cameras(tmp_path, rate_hz=0.0, processes=False)
    with pytest.raises(NodeError, match="rate_hz 0; fix: give the frames per second"):
        node.open()
    assert node.links == []


# --- simulated cameras, a process each -------------------------------------------------------------------------------
def test_simulated_cameras_in_processes_send_blobs_and_close_leaves_no_process(tmp_path):
    node, sink, clock = _cameras(tmp_path, images=True)
    graph = Graph([sink])
    graph.open()
    assert not node.lost, node.last_error
    pids = [link.handle.pid for link in node.links]
    assert len(set(pids)) == 4 and os.getpid() not in pids and all(alive(p) for p in pids)
    _step(graph, clock, 12)
    announced = sink.of(CAMERAS)[0].value
    assert [c["name"] for c in announced["cameras"]] == ["cam1", "cam2", "cam3", "cam4"]
    assert announced["match"] == "index"
    blobs = sink.of(BLOBS)
    assert {b.value["camera"] for b in blobs} == {0, 1, 2, 3}
    assert len(blobs) == 4 * 12                         # lockstep: every frame of every camera, none skipped
    counts = [len(b.value["centres_px"]) for b in blobs]
    assert min(counts) >= 20, counts                    # the standing subject's 36 markers, some hidden by the body
    assert all(link.stats()["skipped_triggers"] == 0 for link in node.links)
    graph.close()
    assert wait_gone(pids), "camera processes outlived close()"


def test_a_corrupt_message_is_dropped_and_counted_and_a_killed_camera_is_lost(tmp_path):
    import zmq
    node, sink, clock = _cameras(tmp_path, images=False, silent_s=0.5, lockstep_s=3.0)
    graph = Graph([sink])
    graph.open()
    pids = [link.handle.pid for link in node.links]
    try:
        intruder = zmq.Context.instance().socket(zmq.PUSH)
        intruder.setsockopt(zmq.LINGER, 0)
        intruder.connect(node.links[1].handle.endpoints[1])
        intruder.send(b"not msgpack at all")
        intruder.send(messages.encode_blobs("cam2", 1, 0, 0.0, np.zeros((3, 2)), np.zeros(3), 0.0)[:-5])
        _step(graph, clock, 10)
        intruder.close()
        assert node.dropped == 2 and not node.lost, node.last_error
        os.kill(pids[2], signal.SIGKILL)
        _step(graph, clock, 10)
        assert node.links[2].lost and not node.lost
        assert sink.of(LOST)[-1].value == [2]
        before = {i: node.links[i].frames for i in (0, 1, 3)}
        _step(graph, clock, 5)
        assert all(node.links[i].frames == before[i] + 5 for i in (0, 1, 3))     # the rest go on
        os.kill(pids[0], signal.SIGKILL)
        os.kill(pids[1], signal.SIGKILL)
        _step(graph, clock, 5)
        assert node.lost and "fewer than two cameras" in node.last_error         # the graph reopens it later
        assert wait_gone(pids)
    finally:
        graph.close()
    assert wait_gone(pids)


ORPHAN = textwrap.dedent("""
    import os, sys, time
    from input_plugins.devices.optical.process import CameraProcess
    from mocap.optical.simulate import ring_of_cameras
    camera = ring_of_cameras(1, 320, 256)[0].to_dict()
    handle = CameraProcess({"source": "simulated", "index": 0, "camera": camera, "images": False})
    deadline = time.monotonic() + 30
    while not handle.receive(0.1) and time.monotonic() < deadline:
        pass
    print(handle.pid, flush=True)
    os._exit(0)          # dies without closing anything, as a killed game would
""")


def test_a_camera_process_whose_parent_died_exits_by_itself():
    result = subprocess.run([sys.executable, "-c", ORPHAN], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    pid = int(result.stdout.split()[0])
    assert wait_gone([pid], timeout_s=5.0), "an orphaned camera process kept running"


def test_in_process_cameras_need_no_process(tmp_path):
    node, sink, clock = _cameras(tmp_path, images=True, processes=False)
    graph = Graph([sink])
    graph.open()
    assert {link.handle.pid for link in node.links} == {os.getpid()}
    _step(graph, clock, 3)
    assert len(sink.of(BLOBS)) == 12
    graph.close()


def test_the_simulated_ring_refuses_a_camera_file_of_another_ring(tmp_path):
    other = true_ring_file(tmp_path, count=3)
    node = SimulatedCameras({**SMALL, "cameras": str(other), "skeleton": False})
    with pytest.raises(NodeError, match="cameras are .*cam1.*fix"):
        node.open()


# --- a folder of frames as live cameras -----------------------------------------------------------------------------
def test_a_frames_folder_plays_as_live_cameras(tmp_path):
    from mocap.optical.frames import write_frame
    from mocap.optical.simulate import render, ring_of_cameras
    cameras = ring_of_cameras(3, 320, 256)
    rng = np.random.default_rng(0)
    points = rng.uniform([-600, -600, 300], [600, 600, 1700], (12, 3))
    for k in range(4):
        for camera in cameras:
            write_frame(tmp_path / "frames", camera.name, k, render(camera, points + 5.0 * k, rng=rng))
    cameras_file = true_ring_file(tmp_path, 3, 320, 256)
    node = OpticalCameras({"source": "folder", "path": str(tmp_path / "frames"), "cameras": str(cameras_file),
                           "loop": False}, Context(clock=SteppedClock()))
    assert isinstance(node, FolderCameras)
    sink = Collect({}, node.context)
    sink.add_input(node)
    graph = Graph([sink])
    graph.open()
    assert not node.lost, node.last_error
    _step(graph, node.context.clock, 8)
    blobs = sink.of(BLOBS)
    assert len(blobs) == 3 * 4 and node.finished                  # four frames, then the folder ends
    assert all(len(b.value["centres_px"]) == 12 for b in blobs)
    graph.close()


def test_an_unreadable_frame_loses_its_camera_with_the_file_named_and_the_rest_go_on(tmp_path):
    from mocap.optical.frames import frame_path, write_frame
    from mocap.optical.simulate import ring_of_cameras
    for k in range(3):
        for camera in ring_of_cameras(3, 320, 256):
            write_frame(tmp_path / "frames", camera.name, k, np.zeros((256, 320), np.uint8))
    frame_path(tmp_path / "frames", "cam2", 1).write_bytes(b"not a png")
    node = OpticalCameras({"source": "folder", "path": str(tmp_path / "frames"), "loop": False, "processes": False,
                           "cameras": str(true_ring_file(tmp_path, 3, 320, 256))}, Context(clock=SteppedClock()))
    sink = Collect({}, node.context)
    sink.add_input(node)
    graph = Graph([sink])
    graph.open()
    _step(graph, node.context.clock, 4)
    assert node.links[1].lost and "000001.png: cannot be read as an image" in node.links[1].error
    assert not node.lost and sink.of(LOST)[-1].value == [1]
    assert sorted(b.value["camera"] for b in sink.of(BLOBS)) == [0, 0, 0, 1, 2, 2, 2]
    graph.close()


def test_a_frames_folder_missing_a_camera_names_it(tmp_path):
    cameras_file = true_ring_file(tmp_path, 2, 320, 256)
    from mocap.optical.frames import write_frame
    write_frame(tmp_path / "frames", "cam1", 0, np.zeros((256, 320), np.uint8))
    node = OpticalCameras({"source": "folder", "path": str(tmp_path / "frames"), "cameras": str(cameras_file)})
    with pytest.raises(NodeError, match="cam2.*fix"):
        node.open()


# --- UVC ---------------------------------------------------------------------------------------------------------
def test_uvc_probe_is_honest_and_a_missing_device_is_named(tmp_path):
    status = UvcCameras.probe()
    assert status.startswith(("usable", "device not found", "library missing"))
    if not status.startswith("usable"):
        assert "optical_cameras" in OpticalCameras.probe() or "uvc: " in OpticalCameras.probe()
    every = OpticalCameras.probe()
    assert f"uvc: {status}" in every or every.startswith("library missing"), every    # the dispatcher tells uvc's
    cameras_file = true_ring_file(tmp_path, 2, 320, 256)
    node = OpticalCameras({"source": "uvc", "cameras": str(cameras_file), "devices": ["/dev/no-such-camera", 7],
                           "processes": False})
    assert isinstance(node, UvcCameras) and node.match == "time"
    with pytest.raises(NodeError, match="no-such-camera.*cannot be opened"):
        node.open()
    with pytest.raises(NodeError, match="one device per camera"):
        OpticalCameras({"source": "uvc", "cameras": str(cameras_file), "devices": [0]}).open()
    with pytest.raises(NodeError, match="not one of simulated, folder, uvc"):
        OpticalCameras({"source": "kinect"}).open()
