"""optical_reconstruction frame matching; rigs/optical-simulated.yaml run headless into the tracker and the bus."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices.optical.cameras import BLOBS, CAMERAS, LOST
from input_plugins.devices.optical.reconstruction import OpticalReconstruction
from input_plugins.node import Context, NodeError
from input_plugins.registry import Registry
from input_plugins.rig import load_rig
from input_plugins.sample import Sample
from tests.input_plugins.optical_helpers import Collect, optical_registry, true_ring_file, wait_gone

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "rigs" / "optical-simulated.yaml"


@pytest.fixture(scope="module")
def scene():
    from mocap.optical.simulate import ring_of_cameras
    cameras = ring_of_cameras(4, 640, 512)
    points = np.random.default_rng(3).uniform([-700, -700, 200], [700, 700, 1800], (15, 3))
    return cameras, points


def _reconstruction(cameras, **config):
    node = OpticalReconstruction(config)
    node.open()
    sink = Collect({})
    sink.add_input(node)
    node.on_sample(Sample(0.0, CAMERAS, {"cameras": [c.to_dict() for c in cameras], "match": "index",
                                         "rate_hz": 60.0}))
    return node, sink


def _blobs(node, camera, frame, centres, time_s=None):
    node.on_sample(Sample(0.0, BLOBS, {"camera": camera, "frame": frame,
                                       "time_s": frame / 60 if time_s is None else time_s, "centres_px": centres}))


def _views(cameras, points, rng):
    return [c.project(points)[rng.permutation(len(points))] for c in cameras]


def test_frames_matched_by_index_become_points_in_mm(scene):
    cameras, points = scene
    node, sink = _reconstruction(cameras)
    rng = np.random.default_rng(0)
    for frame in range(3):
        views = _views(cameras, points, rng)
        for c in (2, 0, 3, 1):                          # cameras answer in any order
            _blobs(node, c, frame, views[c])
    out = [s for s in sink.samples if s.stream == "mocap.points"]
    assert len(out) == 3 and [s.time_s for s in out] == [0.0, 1 / 60, 2 / 60] and out[0].unit == "mm"
    got = out[0].value[np.lexsort(out[0].value.T)]
    assert np.abs(got - points[np.lexsort(points.T)]).max() < 1e-6
    node.on_sample(Sample(0.0, "gait.speed_kmh", 3.0))   # anything else passes on
    assert sink.samples[-1].stream == "gait.speed_kmh"


def test_a_late_or_missing_camera_is_waited_for_then_left_out(scene):
    cameras, points = scene
    # wait_s is wall clock (real cameras): long enough that a busy machine cannot pass it while the test sends
    node, sink = _reconstruction(cameras, wait_s=0.5)
    rng = np.random.default_rng(1)

    def emitted():
        return [s for s in sink.samples if s.stream == "mocap.points"]

    for frame in range(2):
        views = _views(cameras, points, rng)
        for c in (0, 1, 2):                              # camera 3 does not send
            _blobs(node, c, frame, views[c])
    assert not emitted()                                 # waiting for camera 3
    time.sleep(0.6)
    node.poll(0.0)
    assert len(emitted()) == 2 and node.partial == 2 and all(len(s.value) == len(points) for s in emitted())
    _blobs(node, 3, 0, views[3])                         # frame 0 has gone: late, counted
    assert node.late == 1
    node.on_sample(Sample(0.0, LOST, [3]))               # told the camera is lost: no more waiting
    for c in (0, 1, 2):
        _blobs(node, c, 2, views[c])
    assert len(emitted()) == 3
    _blobs(node, 0, 9, views[0])
    time.sleep(0.6)
    node.poll(0.0)                                       # one camera alone cannot make a point
    assert node.incomplete == 1 and len(emitted()) == 3
    _blobs(node, 1, 99, "not an array")
    _blobs(node, 7, 99, views[0])                        # a camera the calibration lacks
    assert node.dropped == 2


def test_free_running_cameras_are_matched_by_time(scene):
    cameras, points = scene
    node, sink = _reconstruction(cameras, match="time")
    rng = np.random.default_rng(2)
    for frame in range(5):
        views = _views(cameras, points, rng)
        for c in range(4):
            _blobs(node, c, 1000 * c + frame, views[c], time_s=frame / 60 + rng.uniform(0, 0.004))
    out = [s for s in sink.samples if s.stream == "mocap.points"]
    assert len(out) >= 4 and all(len(s.value) == len(points) for s in out)
    assert np.all(np.diff([s.time_s for s in out]) > 0.01)


def test_a_bad_camera_file_is_refused_with_its_name(tmp_path):
    bad = tmp_path / "cams.yaml"
    bad.write_text("cameras: []\n")
    with pytest.raises(NodeError, match="cams.yaml"):
        OpticalReconstruction({"cameras": str(bad)}).open()
    with pytest.raises(NodeError, match="match"):
        OpticalReconstruction({"match": "closest"}).open()


# --- the rig ------------------------------------------------------------------------------------------------------
def _rig_variant(tmp_path, **changes):
    """rigs/optical-simulated.yaml with some of the cameras' parameters changed (a smaller, faster rig)."""
    doc = yaml.safe_load(RIG.read_text())
    cameras = doc["graph"]["inputs"][0]["inputs"][0]["inputs"][0]
    assert cameras["type"] == "optical_cameras"
    cameras.update(changes)
    path = tmp_path / "optical-small.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _run(path, seconds, registry=None):
    clock = SteppedClock()
    bus = SignalBus(clock)
    graph = load_rig(path, registry or optical_registry(), Context(clock=clock, bus=bus, autopilot=True))
    graph.open()
    speeds, heights = [], []
    try:
        assert not any(n.lost for n in graph.nodes), [n.last_error for n in graph.nodes]
        cameras = next(n for n in graph.nodes if n.type_name == "optical_cameras")
        pids = [link.handle.pid for link in cameras.links]
        for _ in range(int(seconds * 60)):
            clock.advance(1 / 60)
            graph.poll()
            speeds.append(bus.value("gait.speed_kmh"))
            heights.append(bus.value("reach.left.height_m"))
        stats = {s["type"]: s for s in graph.stats()}
    finally:
        graph.close()
    return speeds, heights, stats, pids


def test_the_optical_rig_tracks_the_walking_reaching_patient(tmp_path):
    """The rig with a smaller ring, noisy projections instead of images and the true cameras, to be quick; the
    full rig is `test_the_optical_rig_as_shipped`."""
    path = _rig_variant(tmp_path, width=640, height=512, images=False,
                        cameras=str(true_ring_file(tmp_path, 4, 640, 512)))
    speeds, heights, stats, pids = _run(path, 6.0)
    assert len(set(pids)) == 4 and os.getpid() not in pids
    assert wait_gone(pids)
    reconstruction, tracker = stats["optical_reconstruction"], stats["mocap_tracker"]
    assert reconstruction["frames"] >= 355 and reconstruction["incomplete"] == 0
    assert reconstruction["points_per_frame"] > 28                         # of 36 markers, a few hidden by the body
    assert tracker["frames"] >= 355 and tracker["labelled_fraction"] > 0.8
    assert speeds[-1] is not None and abs(speeds[-1] - 4.2) < 0.3            # the autopilot walks at 4.2 km/h
    reached = [h for h in heights if h is not None]
    assert reached and max(reached) > 1.7                                   # the left arm raised overhead


@pytest.mark.slow
def test_the_optical_rig_as_shipped(tmp_path):
    """Rendered 1280×1024 images in four processes, the wand calibration at open, the calibrated skeleton."""
    speeds, heights, stats, pids = _run(RIG, 5.0)
    assert wait_gone(pids)
    calibration = stats["optical_cameras"]
    assert all(c["frames"] >= 295 and not c["lost"] for c in calibration["cameras"])
    assert stats["optical_reconstruction"]["points_per_frame"] > 25
    assert speeds[-1] is not None and abs(speeds[-1] - 4.2) < 0.4
    assert max(h for h in heights if h is not None) > 1.7


@pytest.mark.slow
@pytest.mark.skipif("optical_cameras" not in Registry.discover().types,
                    reason="the optical nodes' entry points are not installed (pip install -e .)")
def test_the_optical_rig_runs_from_the_command_line():
    result = subprocess.run([sys.executable, "-m", "input_plugins", "run", str(RIG), "--seconds", "5", "--quiet",
                             "--autopilot"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
    nodes = {n["type"]: n for n in json.loads(result.stdout.strip().splitlines()[-1])["nodes"]}
    assert nodes["optical_reconstruction"]["frames"] > 0 and not nodes["optical_cameras"]["lost"]


@pytest.mark.slow
def test_the_game_plays_headless_on_the_optical_rig(tmp_path):
    """main.py --autoplay on the optical rig: the scripted patient's reaches reach the mini-game through the
    cameras (the stepped clock keeps the cameras in lockstep, so the run is the same on any machine)."""
    import csv

    from tests.conftest import run_game
    result = run_game("--headless", "--autoplay", "--rig", str(RIG), "--data-dir", str(tmp_path), "--seconds", "12")
    assert result.returncode == 0, result.stderr[-2000:]
    session = next((tmp_path / "patients" / "demo" / "sessions").iterdir())
    reaches = list(csv.DictReader((session / "movements_reach.csv").open()))
    assert reaches and max(float(r["max_height_m"]) for r in reaches) > 1.7
