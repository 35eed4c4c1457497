"""The ``aruco_markers`` node: a folder of rendered images and the simulated table on a SignalBus, corrupt frames,
a missing camera file, a camera that goes away, and the rig file."""
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices.aruco import source as aruco_source
from input_plugins.devices.aruco.capture import Reader, SimulatedTable, simulated_camera
from input_plugins.devices.aruco.source import ArucoMarkerSource
from input_plugins.graph import Graph
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.registry import Registry
from input_plugins.rig import load_rig
from mocap.optical.cameras import save_cameras

ROOT = Path(__file__).resolve().parents[2]
SIGNALS = {"aruco.0.pose", "aruco.1.pose", "aruco.table.pose", "aruco.camera_from_table", "aruco.pointer.pose",
           "aruco.frame"}
TIP_MM = np.array([0.0, -120.0, 0.0])
WAIT_S = 60.0            # generous: the machine may be busy; a stall shows as no progress, not as slowness


def step_until(graph, clock, done, what, dt_s=1 / 30):
    """Advance the stepped clock a frame at a time and poll until ``done()``; fail if nothing happens for WAIT_S."""
    deadline = time.monotonic() + WAIT_S
    while not done():
        clock.advance(dt_s)
        graph.poll()
        time.sleep(0.005)
        assert time.monotonic() < deadline, f"no {what} within {WAIT_S:g} s"


@pytest.fixture(scope="module")
def scene_folder(tmp_path_factory):
    """Five images of the simulated table (the pointer moving), a camera file, and the truth of each image."""
    folder = tmp_path_factory.mktemp("aruco_frames")
    camera = simulated_camera()
    save_cameras(folder / "camera.yaml", [camera])
    frames = folder / "frames"
    frames.mkdir()
    scene = SimulatedTable(table_mm=80.0, pointer_mm=50.0)
    from input_plugins.aruco.render import Look, render_markers
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    for i, t in enumerate(times):
        image = render_markers(camera, scene.markers(t), look=Look(noise_sd=2.0, blur_px=0.4),
                               rng=np.random.default_rng(i))
        cv2.imwrite(str(frames / f"{i:04d}.png"), image)
    return folder, scene, times


def test_a_folder_of_images_publishes_every_signal_with_the_true_poses(scene_folder):
    folder, scene, times = scene_folder
    clock = SteppedClock()
    bus = SignalBus(clock=clock)
    context = Context(clock=clock, bus=bus)
    node = ArucoMarkerSource({"capture": str(folder / "frames"), "camera": str(folder / "camera.yaml"),
                              "marker_mm": 50, "marker_sizes_mm": {0: 80}, "loop": False, "rate_hz": 30}, context)
    emitted = []
    graph = bus_graph([node], context)
    graph.tap(emitted.append)                 # what a recording or a TCP client sees
    graph.open()
    try:
        step_until(graph, clock, lambda: node.frames_done == len(times), "five frames")
    finally:
        graph.close()
    assert set(bus.names()) == SIGNALS
    assert node.stats()["frames"] == 5 and node.stats()["corrupt_frames"] == 0
    assert bus.counts["aruco.frame"] == 5 and not [s for s in emitted if s.stream == "aruco.frame"]
    # The pointer's tip in the table frame, image by image (in order), against the scene's truth (within 3 mm).
    poses = [s.value for s in emitted if s.stream == "aruco.pointer.pose"][: len(times)]
    assert len(poses) == len(times)
    for frame, value in enumerate(poses):
        truth = scene.pointer_in_table(times[frame])
        tip_m = (truth[:3, :3] @ TIP_MM + truth[:3, 3]) / 1000.0
        assert np.linalg.norm(np.array(value[:3]) - tip_m) < 0.003, (frame, value, tip_m)
    # The table marker: the camera's pose in its frame, and the transform the AR view uses.
    truth = scene.camera_from_table()
    assert np.allclose(np.array(bus.value("aruco.camera_from_table")), truth, atol=2.0)      # mm (and ~rad)
    camera_in_table_m = -truth[:3, :3].T @ truth[:3, 3] / 1000.0
    assert np.allclose(bus.value("aruco.table.pose")[:3], camera_in_table_m, atol=0.003)
    frame = bus.value("aruco.frame")
    assert frame["image"].shape == (480, 640, 3) and frame["image"].dtype == np.uint8
    assert np.allclose(frame["K"], simulated_camera().K) and len(frame["dist"]) == 5
    assert bus.get("aruco.1.pose").unit == "m, deg"


def test_a_corrupt_image_is_dropped_and_counted(scene_folder, tmp_path):
    folder, _, _ = scene_folder
    frames = tmp_path / "frames"
    frames.mkdir()
    for name in ("0000.png", "0001.png"):
        (frames / name).write_bytes((folder / "frames" / name).read_bytes())
    (frames / "0002.png").write_bytes(b"\x89PNG\r\n\x1a\n this is no image")
    cv2.imwrite(str(frames / "0003.png"), np.zeros((100, 100, 3), np.uint8))        # the wrong size
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock=clock))
    node = ArucoMarkerSource({"capture": str(frames), "camera": str(folder / "camera.yaml"), "loop": False,
                              "marker_sizes_mm": {0: 80}}, context)
    graph = bus_graph([node], context)
    graph.open()
    try:
        step_until(graph, clock, lambda: node.frames_done + node.corrupt_frames == 4, "four frames")
    finally:
        graph.close()
    assert node.frames_done == 2 and node.corrupt_frames == 2 and node.dropped == 2 and not node.lost
    assert "100×100 px" in node.stats()["last_problem"]


def test_the_simulated_table_publishes_the_signals_on_a_bus():
    clock = SteppedClock()
    bus = SignalBus(clock=clock)
    context = Context(clock=clock, bus=bus)
    node = ArucoMarkerSource({"simulated": True, "marker_sizes_mm": {0: 80}, "rate_hz": 20}, context)
    graph = bus_graph([node], context)
    graph.open()
    try:
        step_until(graph, clock, lambda: bus.counts.get("aruco.pointer.pose", 0) >= 3, "pointer poses", 1 / 20)
    finally:
        graph.close()
    assert set(bus.names()) == SIGNALS
    signal = bus.get("aruco.pointer.pose")
    truth = node.scene.pointer_in_table(signal.time_s)
    tip_m = (truth[:3, :3] @ TIP_MM + truth[:3, 3]) / 1000.0
    assert np.linalg.norm(np.array(signal.value[:3]) - tip_m) < 0.003
    # The pointer marker's orientation in the table frame: two markers' rotation errors composed (each about a
    # degree for a 50-80 mm marker some 60 px wide with this noise), so within 3 degrees.
    rotation = Rotation.from_euler("ZXY", signal.value[3:], degrees=True).as_matrix()
    angle = np.degrees(np.arccos(np.clip((np.trace(rotation @ truth[:3, :3].T) - 1) / 2, -1, 1)))
    assert angle < 3.0


def test_a_missing_camera_file_is_named(tmp_path):
    node = ArucoMarkerSource({"capture": str(tmp_path), "camera": str(tmp_path / "webcam.yaml")})
    with pytest.raises(NodeError, match=r"webcam\.yaml: \(file\): no such file"):
        node.open()
    with pytest.raises(NodeError, match="`camera:` is needed"):
        ArucoMarkerSource({"capture": "0"}).open()
    with pytest.raises(NodeError, match="pointer_tip_mm"):
        ArucoMarkerSource({"simulated": True, "pointer_tip_mm": [0, 1]}).open()


def test_no_camera_here_is_reported_lost_and_retried(tmp_path):
    """A device index with no camera behind it: the node is lost with the reason, the rest of the graph runs."""
    save_cameras(tmp_path / "camera.yaml", [simulated_camera()])
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock=clock))
    node = ArucoMarkerSource({"capture": "97", "camera": str(tmp_path / "camera.yaml")}, context)
    graph = bus_graph([node], context)
    graph.open()
    assert node.lost and "camera 97 cannot be opened" in node.last_error
    retry_at = node.retry_at_s
    clock.advance(retry_at + 0.01)
    graph.poll()
    assert node.lost and node.retry_at_s > retry_at          # tried again, later next time (backoff)
    graph.close()


class FlakyCamera(Reader):
    """A free-running camera that delivers three images, then is unplugged."""
    free_running = True
    description = "flaky camera"

    def __init__(self, image):
        self.image, self.count = image, 0

    def read(self, frame, time_s):
        self.count += 1
        if self.count > 3:
            raise OSError("aruco_markers: camera 'flaky' gave no frame (unplugged?)")
        time.sleep(0.01)
        return self.image


def test_a_camera_that_goes_away_is_lost_then_reopened(scene_folder, monkeypatch):
    folder, _, _ = scene_folder
    image = cv2.imread(str(folder / "frames" / "0000.png"))
    monkeypatch.setattr(ArucoMarkerSource, "_reader", lambda self, camera, sizes: FlakyCamera(image))
    bus = SignalBus()
    context = Context(bus=bus)
    # silent_s far off: only the unplugging may make it lost, not a busy machine's slow first frame.
    node = ArucoMarkerSource({"capture": "0", "camera": str(folder / "camera.yaml"), "silent_s": 1000.0,
                              "marker_sizes_mm": {0: 80}}, context)
    graph = Graph([bus_graph([node], context).sinks[0]])
    graph.open()
    deadline = time.monotonic() + WAIT_S
    while not node.lost:
        graph.poll()
        time.sleep(0.01)
        assert time.monotonic() < deadline, "the unplugged camera was never reported"
    assert "unplugged" in node.last_error and node.frames_done == 3
    while node.lost:                          # the graph reopens it after its backoff (0.5 s)
        graph.poll()
        time.sleep(0.01)
        assert time.monotonic() < deadline, "the camera was never reopened"
    graph.close()


def test_a_slow_capture_never_blocks_the_poll(scene_folder, monkeypatch):
    folder, _, _ = scene_folder

    class Stuck(Reader):
        free_running = True
        description = "stuck camera"

        def __init__(self):
            self.release = __import__("threading").Event()

        def read(self, frame, time_s):
            self.release.wait(WAIT_S)
            raise OSError("released")

    stuck = Stuck()
    monkeypatch.setattr(ArucoMarkerSource, "_reader", lambda self, camera, sizes: stuck)
    node = ArucoMarkerSource({"capture": "0", "camera": str(folder / "camera.yaml"), "silent_s": 1000.0})
    node.open()
    try:
        for _ in range(50):
            node.poll(0.0)                    # returns at once although the camera's read never does
        assert node.frames_done == 0 and not node.lost
    finally:
        stuck.release.set()
        node.close()


def test_the_rig_file_and_the_plugin_list():
    registry = Registry.discover()
    assert "aruco_markers" in registry.types
    status = registry.plugins["aruco_markers"].status()
    assert "simulated" in status and "camera:" in status
    graph = load_rig(ROOT / "rigs" / "aruco-simulated.yaml", registry, Context(bus=SignalBus()))
    types = {node.type_name for node in graph.nodes}
    assert {"aruco_markers", "mocap_tracker", "bus"} <= types


def test_the_module_names_every_signal_it_publishes():
    for name in ("aruco.<id>.pose", "aruco.table.pose", "aruco.camera_from_table", "aruco.pointer.pose",
                 "aruco.frame"):
        assert name in aruco_source.__doc__
