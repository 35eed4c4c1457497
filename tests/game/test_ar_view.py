"""The AR view on the software renderer: the webcam image behind the scene, the 3D scene registered to the table.

No ShowBase here (one per process, and other modules of a worker may want it): each test builds the parts the AR
view is handed (an offscreen buffer, a render root, a camera NodePath with a Camera node under it) on the global
graphics engine and removes them after. The webcam images are synthetic: table points projected with cv2 through a
known K, distortion and pose and drawn as green dots; the 3D scene has a red ring at each of those table points.
When the registration is right, every red ring is drawn around its green dot. One test runs a real ShowBase in a
subprocess, to check the background survives ShowBase's own clears.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from game.ar_view import MARKER_LOST_NOTICE, ARView, camera_pose_in_table, letterbox

panda3d = pytest.importorskip("panda3d.core")
from panda3d.core import (  # noqa: E402
    Camera,
    Filename,
    FrameBufferProperties,
    GeomNode,
    GeomTriangles,
    GeomVertexData,
    GeomVertexFormat,
    GeomVertexWriter,
    GraphicsEngine,
    GraphicsPipe,
    GraphicsPipeSelection,
    NodePath,
    PerspectiveLens,
    WindowProperties,
    loadPrcFileData,
)
from panda3d.core import Geom as PandaGeom  # noqa: E402

from input_plugins.bus import SignalBus  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
#: the marker's centre, 10 cm along its x and y, a diagonal, and 6 cm above the marker (+z is out of the table)
TABLE_POINTS_M = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, 0.1, 0.0], [0.0, 0.0, 0.06]])
#: spread wider, for a wide-angle webcam close to the table, where the lens distortion moves the dots by ~16 px
WIDE_POINTS_M = np.array([[0.0, 0.0, 0.0], [0.15, 0.0, 0.0], [0.0, 0.15, 0.0], [0.15, 0.15, 0.0], [-0.1, 0.1, 0.0],
                          [0.0, 0.0, 0.06]])
RED, GREEN = (0, 0, 255), (0, 255, 0)           # BGR, as the webcam's image
#: the registration tests' mode: the world life-size, its origin on the marker, not cut to a diorama
LIFE_SIZE = {"miniature_scale": 1.0, "pivot": None, "diorama_size_m": None}


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


class Stage:
    """What ShowBase would hand the AR view: an offscreen window, render, camera NodePath, Camera node, 3D region."""

    def __init__(self, size: tuple[int, int]) -> None:
        loadPrcFileData("test_ar_view", "load-display p3tinydisplay\nwindow-type offscreen\n"
                        "print-pipe-types false\nnotify-level-display fatal\nnotify-level-x11display fatal")
        self.engine = GraphicsEngine.getGlobalPtr()
        self.pipe = GraphicsPipeSelection.getGlobalPtr().makeModulePipe("p3tinydisplay")
        fb = FrameBufferProperties()
        fb.setRgbColor(True)
        fb.setDepthBits(16)
        self.window = self.engine.makeOutput(self.pipe, "ar-test", 0, fb, WindowProperties.size(*size),
                                             GraphicsPipe.BFRefuseWindow)
        assert self.window is not None, "the software renderer could not open an offscreen buffer"
        self.window.setClearColor((0.3, 0.3, 0.35, 1))     # the scene's own sky colour
        self.window.setClearColorActive(True)
        self.window.setClearDepthActive(True)
        self.render = NodePath("render")
        self.camera = self.render.attachNewNode("camera")
        self.lens = PerspectiveLens()
        self.lens.setFov(70)
        self.lens.setNearFar(0.1, 2000)
        self.cam = self.camera.attachNewNode(Camera("cam", self.lens))
        self.region = self.window.makeDisplayRegion()
        self.region.setCamera(self.cam)
        self.camera.setPos(0, -3, 1)         # where the scene put its camera

    def rings(self, points_m: np.ndarray, inner_m: float = 0.006, outer_m: float = 0.01) -> NodePath:
        """A red ring facing the camera at each table point: the 3D scene's markers."""
        root = self.render.attachNewNode("markers")
        for point in points_m:
            ring = root.attachNewNode(_ring(inner_m, outer_m))
            ring.setPos(*point)
            ring.setBillboardPointEye()
            ring.setColor(1, 0, 0, 1)
            ring.setLightOff()
            ring.setTwoSided(True)
        return root

    def shot(self, path: Path) -> np.ndarray:
        """Render, save the PNG, return the picture as an (H, W, 3) BGR array (rows top-down)."""
        self.engine.renderFrame()
        self.engine.renderFrame()
        self.window.saveScreenshot(Filename.fromOsSpecific(str(path)))
        picture = cv2.imread(str(path))
        assert picture is not None, path
        return picture

    def close(self) -> None:
        self.engine.removeWindow(self.window)


def _ring(inner_m: float, outer_m: float, segments: int = 48) -> GeomNode:
    data = GeomVertexData("ring", GeomVertexFormat.getV3(), PandaGeom.UHStatic)
    writer = GeomVertexWriter(data, "vertex")
    for i in range(segments):
        angle = 2 * np.pi * i / segments
        for radius in (inner_m, outer_m):
            writer.addData3(radius * np.cos(angle), 0, radius * np.sin(angle))
    triangles = GeomTriangles(PandaGeom.UHStatic)
    for i in range(segments):
        a, b, c, d = 2 * i, 2 * i + 1, (2 * i + 2) % (2 * segments), (2 * i + 3) % (2 * segments)
        triangles.addVertices(a, b, d)
        triangles.addVertices(a, d, c)
    geom = PandaGeom(data)
    geom.addPrimitive(triangles)
    node = GeomNode("ring")
    node.addGeom(geom)
    return node


@pytest.fixture
def stage_factory():
    stages: list[Stage] = []

    def make(size: tuple[int, int]) -> Stage:
        stages.append(Stage(size))
        return stages[-1]

    yield make
    for stage in stages:
        stage.close()


def look_at_table(distance_mm: float = 450.0, tilt_deg: float = 35.0, yaw_deg: float = 20.0) -> np.ndarray:
    """A table→camera transform (mm) of a webcam looking down at the marker from ``distance_mm``, tilted."""
    rvec = np.array([np.pi - np.radians(tilt_deg), 0.0, 0.0])     # about x: looking down onto the table
    rotation, _ = cv2.Rodrigues(rvec)
    spin, _ = cv2.Rodrigues(np.array([0.0, 0.0, np.radians(yaw_deg)]))
    rotation = rotation @ spin
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = [-30.0, 20.0, distance_mm]    # the marker a little off the optical axis
    return pose


def webcam_image(size: tuple[int, int], K: np.ndarray, dist: np.ndarray, pose_mm: np.ndarray,
                 points_m: np.ndarray = TABLE_POINTS_M) -> tuple[np.ndarray, np.ndarray]:
    """A plain image of the table with a green dot where each table point projects (through ``dist``), the marker
    square (50 mm) outlined; returns the image and the pinhole (undistorted) pixel of each point."""
    width, height = size
    image = np.full((height, width, 3), (70, 55, 40), np.uint8)
    rvec, _ = cv2.Rodrigues(pose_mm[:3, :3])
    tvec = pose_mm[:3, 3]

    def project(points_mm: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
        pixels, _ = cv2.projectPoints(points_mm.astype(np.float64), rvec, tvec, K, coefficients)
        return pixels.reshape(-1, 2)

    square = np.array([[-25, 25, 0], [25, 25, 0], [25, -25, 0], [-25, -25, 0]], float)
    outline = project(square, dist)
    cv2.polylines(image, [np.round(outline * 16).astype(np.int32)], True, (230, 230, 230), 2, cv2.LINE_AA, shift=4)
    for x, y in project(points_m * 1000, dist):
        cv2.circle(image, (int(round(x * 16)), int(round(y * 16))), 3 * 16, GREEN, -1, cv2.LINE_AA, shift=4)
    return image, project(points_m * 1000, np.zeros(5))


def camera_matrix(size: tuple[int, int], fx: float, fy: float | None = None, dx: float = 0, dy: float = 0):
    width, height = size
    return np.array([[fx, 0, width / 2 - 0.5 + dx], [0, fy or fx, height / 2 - 0.5 + dy], [0, 0, 1]])


def publish(bus: SignalBus, image: np.ndarray, K: np.ndarray, dist: np.ndarray, number: int,
            pose_mm: np.ndarray | None) -> None:
    bus.publish("aruco.frame", {"image": image, "K": K.tolist(), "dist": dist.tolist(), "frame": number})
    if pose_mm is not None:
        bus.publish("aruco.camera_from_table", pose_mm.tolist())


def centroid(picture: np.ndarray, centre: tuple[float, float], colour: str, box_px: int = 18):
    """The centroid (window px) of the red or green pixels within ``box_px`` of ``centre``, or None."""
    x, y = int(round(centre[0])), int(round(centre[1]))
    x0, y0 = max(0, x - box_px), max(0, y - box_px)
    crop = picture[y0:y + box_px + 1, x0:x + box_px + 1].astype(int)
    blue, green, red = crop[..., 0], crop[..., 1], crop[..., 2]
    mask = (red > 180) & (green < 90) & (blue < 90) if colour == "red" else (green > 180) & (red < 90) & (blue < 90)
    ys, xs = np.nonzero(mask)
    if len(xs) < 4:
        return None
    return np.array([xs.mean() + x0, ys.mean() + y0])


def window_pixel(image_px: np.ndarray, image_size, window_size) -> np.ndarray:
    """Where an image pixel (OpenCV centres at integers) lands in the letterboxed window (pixel centres)."""
    scale, x0, y0 = letterbox(image_size, window_size)
    return np.array([x0 + (image_px[0] + 0.5) * scale - 0.5, y0 + (image_px[1] + 0.5) * scale - 0.5])


def check_registration(picture: np.ndarray, pinhole_px: np.ndarray, image_size, window_size, tolerance_px=2.0,
                       points_m: np.ndarray = TABLE_POINTS_M):
    for point, pixel in zip(points_m, pinhole_px, strict=True):
        expected = window_pixel(pixel, image_size, window_size)
        dot = centroid(picture, expected, "green")
        ring = centroid(picture, expected, "red", box_px=24)
        assert dot is not None, f"no green dot of the image near {expected} for table point {point}"
        assert ring is not None, f"no red 3D marker near {expected} for table point {point}"
        assert np.linalg.norm(dot - expected) <= tolerance_px, (point, dot, expected)
        assert np.linalg.norm(ring - dot) <= tolerance_px, f"table point {point}: 3D at {ring}, image at {dot}"


CASES = {
    # name: image size, window size, fx, fy, principal point offset, distortion, distance (mm), table points
    "pillarbox_640x480_in_16x9": ((640, 480), (800, 450), 620.0, None, (0, 0), np.zeros(5), 450, TABLE_POINTS_M),
    "letterbox_1280x720_in_4x3": ((1280, 720), (640, 480), 900.0, None, (0, 0), np.zeros(5), 450, TABLE_POINTS_M),
    "off_centre_non_square": ((640, 480), (640, 400), 600.0, 630.0, (37.0, -22.0), np.zeros(5), 450, TABLE_POINTS_M),
    "distorted_wide_angle": ((640, 480), (800, 450), 480.0, None, (12.0, 9.0),
                             np.array([-0.35, 0.12, 0.001, -0.0015, 0.0]), 300, WIDE_POINTS_M),
    "pincushion": ((640, 480), (640, 480), 520.0, None, (-8.0, 5.0), np.array([0.3, 0.05, 0.0, 0.0, 0.0]), 300,
                   WIDE_POINTS_M),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_3d_markers_land_on_the_image_dots(case, stage_factory, tmp_path):
    image_size, window_size, fx, fy, (dx, dy), dist, distance_mm, points_m = CASES[case]
    K = camera_matrix(image_size, fx, fy, dx, dy)
    pose = look_at_table(distance_mm)
    image, pinhole_px = webcam_image(image_size, K, dist, pose, points_m)
    if dist.any():      # the lens distortion moves the dots far more than the tolerance: undistortion is tested
        drawn, _ = cv2.projectPoints(points_m * 1000, cv2.Rodrigues(pose[:3, :3])[0], pose[:3, 3], K, dist)
        assert np.abs(drawn.reshape(-1, 2) - pinhole_px).max() > 10
    stage = stage_factory(window_size)
    stage.rings(points_m)
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE)
    publish(bus, image, K, dist, 1, pose)
    assert ar.update() == "tracking"
    picture = stage.shot(tmp_path / f"ar-{case}.png")
    check_registration(picture, pinhole_px, image_size, window_size, points_m=points_m)
    # The bars of a letterboxed image are black, the image inside them is the webcam's.
    scale, x0, y0 = letterbox(image_size, window_size)
    if x0 >= 2:
        assert picture[window_size[1] // 2, int(x0) // 2].max() < 10
    if y0 >= 2:
        assert picture[int(y0) // 2, window_size[0] // 2].max() < 10
    if dist[0] > 0:     # undistorting a pincushion pulls the corners from outside the image: black, as cv2's
        corner = picture[int(y0) + 3, int(x0) + 3]
        assert corner.max() < 10, corner
        reference = cv2.undistort(image, K, dist)
        assert reference[3, 3].max() == 0
    ar.close()


def test_undistortion_mesh_matches_opencv():
    """The mesh's grid points undistort back onto the grid, and between them the triangles' interpolation stays
    within 0.1 px of OpenCV's exact mapping (a strong wide-angle distortion)."""
    from game.ar_view import undistortion_mesh
    size, K = (640, 480), camera_matrix((640, 480), 480.0, None, 12.0, 9.0)
    dist = np.array([-0.35, 0.12, 0.001, -0.0015, 0.0])
    corners, sources, triangles = undistortion_mesh(K, dist, size)
    exact_enough = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    back = cv2.undistortPoints(sources.reshape(-1, 1, 2), K, dist, R=None, P=K, criteria=exact_enough).reshape(-1, 2)
    assert np.abs(back - corners).max() < 0.01
    rng = np.random.default_rng(3)
    for a, b, c in triangles[rng.choice(len(triangles), 200, replace=False)]:
        weights = rng.dirichlet(np.ones(3), 5)
        inside = weights @ corners[[a, b, c]]
        interpolated = weights @ sources[[a, b, c]]
        rays = np.column_stack([(inside - K[:2, 2]) / np.diag(K)[:2], np.ones(len(inside))])
        exact, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
        assert np.abs(exact.reshape(-1, 2) - interpolated).max() < 0.1
    assert len(undistortion_mesh(K, np.zeros(5), size)[2]) == 2


def test_the_examples_in_the_docstrings():
    import doctest

    import game.ar_view
    failures, tried = doctest.testmod(game.ar_view)
    assert failures == 0 and tried >= 3


def test_the_camera_sits_where_the_pose_says():
    """Straight above the marker, 0.5 m up, looking down: Panda3D's camera at (0, 0, 0.5) looking along -z."""
    top_down = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 500], [0, 0, 0, 1.0]])
    pose = camera_pose_in_table(top_down)
    assert np.allclose(pose[:3, 3], [0, 0, 0.5])
    assert np.allclose(pose[:3, 1], [0, 0, -1])       # Panda3D's forward (+y) is the table's down
    assert np.allclose(pose[:3, 2], [0, 1, 0])        # its up (+z) is the image's up: table +y (OpenCV -y)


def test_new_texture_only_on_a_new_frame_number_and_size_changes(stage_factory, tmp_path):
    stage = stage_factory((640, 360))
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE)
    K, dist, pose = camera_matrix((640, 480), 600.0), np.zeros(5), look_at_table()
    image, _ = webcam_image((640, 480), K, dist, pose)
    publish(bus, image, K, dist, 7, pose)
    for _ in range(3):
        ar.update()
    assert ar.stats["texture_updates"] == 1
    modified = ar.texture.getImageModified()
    publish(bus, image.copy(), K, dist, 7, pose)       # the same frame number again: nothing to upload
    ar.update()
    assert ar.stats["texture_updates"] == 1 and ar.texture.getImageModified() == modified
    publish(bus, image, K, dist, 8, pose)
    ar.update()
    assert ar.stats["texture_updates"] == 2 and ar.texture.getImageModified() != modified
    # A webcam switched to 1280×720 (a new K with it): a new texture size, the image still registered.
    K720 = camera_matrix((1280, 720), 900.0)
    big, pinhole_px = webcam_image((1280, 720), K720, dist, pose)
    publish(bus, big, K720, dist, 9, pose)
    stage.rings(TABLE_POINTS_M)
    assert ar.update() == "tracking"
    assert ar.stats["size_changes"] == 1 and ar.texture.getXSize() >= 1280
    check_registration(stage.shot(tmp_path / "ar-resized.png"), pinhole_px, (1280, 720), (640, 360))
    ar.close()


def test_missing_signals_leave_the_scene_alone(stage_factory):
    stage = stage_factory((320, 240))
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE)
    for _ in range(3):
        assert ar.update() == "inactive"
    assert not ar.active and ar.notice is None and not ar.region.isActive()
    assert stage.cam.node().getLens() == stage.lens and stage.camera.getPos() == (0, -3, 1)
    bus.publish("aruco.camera_from_table", look_at_table().tolist())      # a pose without an image: still nothing
    assert ar.update() == "inactive" and stage.cam.node().getLens() == stage.lens
    ar.close()


def test_marker_lost_then_webcam_gone(stage_factory, tmp_path):
    clock = Clock()
    bus = SignalBus(clock=clock)
    stage = stage_factory((640, 360))
    stage.rings(TABLE_POINTS_M)
    notices: list[str] = []
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE,
                notify=notices.append, hold_pose_s=0.5, frame_timeout_s=1.0)
    K, dist, pose = camera_matrix((640, 480), 600.0), np.zeros(5), look_at_table()
    image, pinhole_px = webcam_image((640, 480), K, dist, pose)
    publish(bus, image, K, dist, 1, pose)
    assert ar.update() == "tracking" and stage.region.isActive()
    assert stage.cam.node().getLens() != stage.lens
    placed = stage.camera.getMat(stage.render)
    # The marker covered: new images, no pose. Within hold_pose_s the last pose holds.
    for number in range(2, 6):
        clock.now_s += 0.1
        publish(bus, image, K, dist, number, None)
        assert ar.update() == "tracking"
    assert stage.camera.getMat(stage.render) == placed
    clock.now_s += 0.2
    publish(bus, image, K, dist, 6, None)
    assert ar.update() == "marker_lost"
    assert ar.notice == MARKER_LOST_NOTICE and notices == [MARKER_LOST_NOTICE]
    assert not stage.region.isActive()                 # the 3D overlay hidden, the image still shown
    picture = stage.shot(tmp_path / "ar-marker-lost.png")
    expected = window_pixel(pinhole_px[0], (640, 480), (640, 360))
    assert centroid(picture, expected, "green") is not None and centroid(picture, expected, "red", 24) is None
    # Seen again: tracking, the scene back.
    clock.now_s += 0.1
    publish(bus, image, K, dist, 7, pose)
    assert ar.update() == "tracking" and stage.region.isActive()
    # A new scene places its camera while AR holds it: AR still wins while it tracks...
    stage.camera.setPos(1, -2, 0.5)
    clock.now_s += 0.1
    publish(bus, image, K, dist, 8, pose)
    assert ar.update() == "tracking" and stage.camera.getMat(stage.render) == placed
    # ...and when the webcam is gone (no image for longer than frame_timeout_s) the scene gets its camera back
    # where it last put it, with its own lens.
    clock.now_s += 1.5
    assert ar.update() == "inactive"
    assert not ar.region.isActive() and stage.cam.node().getLens() == stage.lens and stage.region.isActive()
    assert stage.camera.getPos() == (1, -2, 0.5)
    ar.close()


@pytest.mark.parametrize("frame", [
    "not a dict",
    {"image": np.zeros((480, 640, 3), np.float32), "K": np.eye(3).tolist(), "dist": [], "frame": 2},
    {"image": np.zeros((480, 640), np.uint8), "K": np.eye(3).tolist(), "dist": [], "frame": 2},
    {"image": np.zeros((480, 640, 4), np.uint8), "K": np.eye(3).tolist(), "dist": [], "frame": 2},
    {"image": np.zeros((480, 640, 3), np.uint8), "K": [[np.nan, 0, 320], [0, 600, 240], [0, 0, 1]], "dist": [],
     "frame": 2},
    {"image": np.zeros((480, 640, 3), np.uint8), "K": [[600, 0], [0, 600]], "dist": [], "frame": 2},
    {"image": np.zeros((480, 640, 3), np.uint8), "K": np.eye(3).tolist(), "dist": [0.1, 0.2, 0.3], "frame": 2},
    {"image": np.zeros((480, 640, 3), np.uint8), "K": np.eye(3).tolist(), "dist": [], "frame": "two"},
    {"image": np.zeros((480, 640, 3), np.uint8), "K": "K", "dist": [], "frame": 2},
], ids=["not_a_dict", "float_image", "grey_image", "bgra_image", "nan_K", "2x2_K", "3_dist", "str_frame", "str_K"])
def test_a_malformed_frame_is_ignored_and_counted(frame, stage_factory):
    stage = stage_factory((320, 240))
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE)
    bus.publish("aruco.frame", frame)
    assert ar.update() == "inactive" and ar.update() == "inactive"
    assert ar.stats["malformed_frames"] == 1 and ar.last_error.startswith("aruco.frame: ")
    # After a good frame, a bad one keeps the last good image up and is counted.
    K, pose = camera_matrix((640, 480), 600.0), look_at_table()
    image, _ = webcam_image((640, 480), K, np.zeros(5), pose)
    publish(bus, image, K, np.zeros(5), 1, pose)
    assert ar.update() == "tracking"
    bus.publish("aruco.frame", dict(frame) if isinstance(frame, dict) else ["another", "bad", "frame"])
    assert ar.update() == "tracking" and ar.stats["malformed_frames"] == 2 and ar.stats["texture_updates"] == 1
    ar.close()


@pytest.mark.parametrize("pose", [
    np.full((4, 4), np.nan).tolist(), [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "pose", (np.eye(4) * 2).tolist(),
    np.diag([1.0, 1.0, -1.0, 1.0]).tolist()], ids=["nan", "3x3", "str", "scaled", "mirrored"])
def test_a_malformed_pose_is_ignored_and_counted(pose, stage_factory):
    stage = stage_factory((320, 240))
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE)
    K, good = camera_matrix((640, 480), 600.0), look_at_table()
    image, _ = webcam_image((640, 480), K, np.zeros(5), good)
    publish(bus, image, K, np.zeros(5), 1, None)
    bus.publish("aruco.camera_from_table", pose)
    assert ar.update() == "marker_lost" and ar.stats["malformed_poses"] == 1
    bus.publish("aruco.camera_from_table", good.tolist())
    assert ar.update() == "tracking"
    placed = stage.camera.getMat(stage.render)
    bus.publish("aruco.camera_from_table", pose)         # a bad pose after a good one: the good one holds
    assert ar.update() == "tracking" and stage.camera.getMat(stage.render) == placed
    assert ar.stats["malformed_poses"] == 2
    ar.close()


def test_close_gives_back_the_camera_and_removes_the_card(stage_factory):
    stage = stage_factory((320, 240))
    bus = SignalBus(clock=Clock())
    regions = stage.window.getNumDisplayRegions()
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render, **LIFE_SIZE)
    K, pose = camera_matrix((640, 480), 600.0), look_at_table()
    image, _ = webcam_image((640, 480), K, np.zeros(5), pose)
    publish(bus, image, K, np.zeros(5), 1, pose)
    assert ar.update() == "tracking" and stage.camera.getPos() != (0, -3, 1)
    ar.close()
    assert stage.cam.node().getLens() == stage.lens and stage.camera.getPos() == (0, -3, 1)
    assert stage.window.getNumDisplayRegions() == regions and ar.background.isEmpty()
    ar.close()                                           # twice is harmless


SHOWBASE_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from panda3d.core import loadPrcFileData, Filename
    loadPrcFileData("", "load-display p3tinydisplay\\nwindow-type offscreen\\naudio-library-name null\\n"
                    "win-size 480 270\\nprint-pipe-types false\\nnotify-level-display fatal\\n"
                    "notify-level-x11display fatal")
    from direct.showbase.ShowBase import ShowBase
    from game.ar_view import ARView
    from input_plugins.bus import SignalBus
    base = ShowBase(windowType="offscreen")
    base.setBackgroundColor(0.1, 0.2, 0.9, 1)
    bus = SignalBus(clock=lambda: 100.0)        # a still clock: a busy machine's pause cannot age the frame
    ar = ARView.from_base(base, bus, miniature_scale=1.0, pivot=None, diorama_size_m=None)
    image = np.zeros((480, 640, 3), np.uint8)
    image[:, :] = (0, 200, 255)                 # orange in BGR
    K = [[600, 0, 319.5], [0, 600, 239.5], [0, 0, 1]]
    bus.publish("aruco.frame", {"image": image, "K": K, "dist": [], "frame": 1})
    bus.publish("aruco.camera_from_table", np.eye(4).tolist())
    from panda3d.core import CardMaker
    maker = CardMaker("marker")
    maker.setFrame(-0.02, 0.02, -0.02, 0.02)
    marker = base.render.attachNewNode(maker.generate())
    marker.setPos(0, 0, 0.5)                    # 0.5 m along the table's +z: straight ahead of this camera
    marker.setBillboardPointEye()
    marker.setColor(1, 0, 0, 1)
    print(ar.update())
    base.graphicsEngine.renderFrame(); base.graphicsEngine.renderFrame()
    base.win.saveScreenshot(Filename.fromOsSpecific(sys.argv[1]))
    ar.hold_pose_s = 0.0                        # the marker lost: the image stays, the 3D card goes
    bus.publish("aruco.frame", {"image": image, "K": K, "dist": [], "frame": 2}, time_s=bus.clock() + 1e-3)
    bus.publish("aruco.camera_from_table", np.eye(4).tolist(), time_s=bus.clock() - 1.0)
    print(ar.update())
    base.graphicsEngine.renderFrame(); base.graphicsEngine.renderFrame()
    base.win.saveScreenshot(Filename.fromOsSpecific(sys.argv[2]))
    ar.close()
    print(base.cam.node().getLens() == base.camLens)
    base.destroy()
""")


def test_from_showbase_draws_behind_the_scene(tmp_path):
    """ShowBase clears its window to the scene's colour; the AR background is drawn after that and before 3D."""
    shot, lost = tmp_path / "ar-showbase.png", tmp_path / "ar-showbase-marker-lost.png"
    result = subprocess.run([sys.executable, "-c", SHOWBASE_SCRIPT, str(shot), str(lost)], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["tracking", "marker_lost", "True"]
    picture = cv2.imread(str(shot))
    assert picture is not None
    image_part = picture[60, 100].astype(int)
    assert abs(image_part[0] - 0) < 20 and abs(image_part[1] - 200) < 20 and abs(image_part[2] - 255) < 20
    assert picture[135, 240].tolist() == [0, 0, 255]     # the 3D card on top of the image, in the middle
    assert picture[135, 5].max() < 10          # pillarbox bars black, not the scene's blue
    # Marker lost: ShowBase's 3D region stops drawing (its camera set inactive would not), the image stays.
    picture = cv2.imread(str(lost))
    assert np.abs(picture[135, 240].astype(int) - [0, 200, 255]).max() < 20, picture[135, 240]


# --- the miniature: the world as a diorama on the table -------------------------------------------------------------

#: table points for the miniature, well apart at 70 cm: the marker, 10 cm along x, y, the diagonal, one 8 cm up
MINI_POINTS_M = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.05, 0.08]])


def _sea(stage: Stage, z_m: float, half_m: float = 1000.0) -> NodePath:
    """A huge flat blue sea at height ``z_m``: life-size it would cover the whole webcam image."""
    from panda3d.core import CardMaker
    maker = CardMaker("sea")
    maker.setFrame(-half_m, half_m, -half_m, half_m)
    sea = stage.render.attachNewNode(maker.generate())
    sea.setP(-90)                     # the card faces -y; pitched down it lies flat, facing up
    sea.setZ(z_m)
    sea.setColor(0.0, 0.0, 1.0, 1)
    sea.setLightOff()
    sea.setTwoSided(True)
    return sea


def _is_webcam_background(pixel: np.ndarray) -> bool:
    return bool(np.abs(pixel.astype(int) - [70, 55, 40]).max() < 25)


@pytest.mark.parametrize("scale, pivot", [(1 / 40, (3.0, -7.0, 1.5)), (1 / 10, (0.0, 0.0, 0.0)),
                                          (1 / 40, lambda: (-12.0, 4.0, 2.0))], ids=["1to40", "1to10_origin",
                                                                                     "1to40_callable"])
def test_miniature_world_points_land_where_the_scaled_table_points_project(scale, pivot, stage_factory, tmp_path):
    """A 3D marker at world point pivot + p is drawn where the table point s·p is in the webcam image (2 px), with the
    diorama cut on; a sea that life-size would fill the view covers only the diorama's square of table."""
    image_size, window_size = (640, 480), (800, 450)
    K, dist, pose = camera_matrix(image_size, 620.0), np.zeros(5), look_at_table(700)
    image, pinhole_px = webcam_image(image_size, K, dist, pose, MINI_POINTS_M)
    pivot_m = np.asarray(pivot() if callable(pivot) else pivot)
    stage = stage_factory(window_size)
    rings = stage.rings(MINI_POINTS_M / scale, inner_m=0.006 / scale, outer_m=0.01 / scale)
    rings.setPos(*pivot_m)
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render,
                miniature_scale=scale, pivot=pivot)
    publish(bus, image, K, dist, 1, pose)
    assert ar.update() == "tracking"
    assert np.allclose(ar.pivot_m, pivot_m)
    picture = stage.shot(tmp_path / f"ar-miniature-{scale:.3f}.png")
    check_registration(picture, pinhole_px, image_size, window_size, points_m=MINI_POINTS_M)
    _sea(stage, pivot_m[2] - 0.003 / scale)             # 3 mm of table below the ground: under the rings
    picture = stage.shot(tmp_path / f"ar-miniature-{scale:.3f}-sea.png")
    # The sea inside the diorama's square (0.4 m) is drawn, beyond it the webcam's table shows.
    rvec = cv2.Rodrigues(pose[:3, :3])[0]
    inside, outside = np.array([[-0.12, 0.12, 0.0]]), np.array([[0.28, -0.05, 0.0]])
    for table_m, sea_expected in ((inside, True), (outside, False)):
        pixel, _ = cv2.projectPoints(table_m * 1000, rvec, pose[:3, 3], K, dist)
        x, y = np.round(window_pixel(pixel.reshape(2), image_size, window_size)).astype(int)
        assert 0 <= x < window_size[0] and 0 <= y < window_size[1], (table_m, x, y)
        colour = picture[y, x]
        if sea_expected:
            assert colour.tolist() == [255, 0, 0], (table_m, colour)
        else:
            assert _is_webcam_background(colour), (table_m, colour)
    ar.close()


def test_without_the_cut_the_life_sized_sea_hides_the_webcam(stage_factory, tmp_path):
    """Why the diorama is cut: the same sea, not cut, covers all of the table in the picture."""
    image_size, window_size = (640, 480), (640, 480)
    K, pose = camera_matrix(image_size, 620.0), look_at_table(700)
    image, _ = webcam_image(image_size, K, np.zeros(5), pose)
    stage = stage_factory(window_size)
    _sea(stage, -0.1)
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render,
                miniature_scale=1 / 40, pivot=None, diorama_size_m=None)
    publish(bus, image, K, np.zeros(5), 1, pose)
    assert ar.update() == "tracking"
    picture = stage.shot(tmp_path / "ar-uncut.png")
    below_horizon = picture[window_size[1] // 2:]
    assert (below_horizon == [255, 0, 0]).all(axis=2).mean() > 0.95
    ar.close()


def test_near_far_scaled_while_tracking_and_the_scene_lens_back_after(stage_factory):
    stage = stage_factory((320, 240))
    scale = 1 / 40
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render,
                miniature_scale=scale)
    K, pose = camera_matrix((640, 480), 600.0), look_at_table()
    image, _ = webcam_image((640, 480), K, np.zeros(5), pose)
    publish(bus, image, K, np.zeros(5), 1, pose)
    assert ar.update() == "tracking"
    lens = stage.cam.node().getLens()
    assert lens != stage.lens
    assert lens.getNear() == pytest.approx(0.01 / scale) and lens.getFar() == pytest.approx(100 / scale)
    assert ar.mask_region.isActive()
    ar.bus.clock.now_s += 5.0                     # the webcam gone: inactive, the scene's lens and near/far back
    assert ar.update() == "inactive"
    assert stage.cam.node().getLens() == stage.lens and not ar.mask_region.isActive()
    assert (stage.lens.getNear(), stage.lens.getFar()) == pytest.approx((0.1, 2000))
    assert stage.camera.getPos() == (0, -3, 1)
    publish(bus, image, K, np.zeros(5), 2, pose)
    assert ar.update() == "tracking" and stage.cam.node().getLens().getNear() == pytest.approx(0.4)
    ar.close()
    assert stage.cam.node().getLens() == stage.lens
    assert (stage.cam.node().getLens().getNear(), stage.cam.node().getLens().getFar()) == pytest.approx((0.1, 2000))
    assert stage.camera.getPos() == (0, -3, 1)


def test_the_pivot_is_ahead_of_the_avatar_else_ahead_of_the_scene_camera(stage_factory):
    """Default pivot: 4 m ahead of the avatar along the scene camera's heading, at its feet's height; without an
    avatar, 6 m ahead of where the scene's camera stands at z = 0, even while AR holds the camera; it follows every
    frame."""
    stage = stage_factory((320, 240))
    stage.camera.setPos(2, -3, 4)
    stage.camera.lookAt(2 + 3, -3 + 4, 3)             # heading along (0.6, 0.8), looking a little down
    world = stage.render.attachNewNode("world")
    avatar = world.attachNewNode("avatar")
    avatar.setPos(5, 8, 0.7)
    bus = SignalBus(clock=Clock())
    ar = ARView(bus, camera=stage.camera, cam=stage.cam, window=stage.window, render=stage.render)
    K, pose = camera_matrix((640, 480), 600.0), look_at_table()
    image, _ = webcam_image((640, 480), K, np.zeros(5), pose)
    publish(bus, image, K, np.zeros(5), 1, pose)
    assert ar.update() == "tracking" and np.allclose(ar.pivot_m, [5 + 2.4, 8 + 3.2, 0.7], atol=1e-5)
    avatar.setPos(6, 9, 0.7)                          # walking: the diorama follows
    ar.update()
    assert np.allclose(ar.pivot_m, [6 + 2.4, 9 + 3.2, 0.7], atol=1e-5)
    ar.ground_z_m = 0.0                               # the ground given: the avatar's feet height is not used
    ar.update()
    assert np.allclose(ar.pivot_m, [6 + 2.4, 9 + 3.2, 0.0], atol=1e-5)
    avatar.removeNode()                               # a scene without an avatar
    ar.update()
    assert np.allclose(ar.pivot_m, [2 + 6 * 0.6, -3 + 6 * 0.8, 0], atol=1e-4)
    # The camera AR placed is where the pivot's diorama needs it: the table pose / s from the pivot.
    expected = camera_pose_in_table(pose)[:3, 3] / ar.miniature_scale + ar.pivot_m
    assert np.allclose(list(stage.cam.getPos(stage.render)), expected, atol=1e-3)
    ar.close()
    assert stage.camera.getPos() == (2, -3, 4)


@pytest.mark.parametrize("kwargs", [{"miniature_scale": 0}, {"miniature_scale": float("nan")},
                                    {"pivot": "elsewhere"}, {"pivot": (1, 2)}, {"diorama_size_m": -0.4}],
                         ids=["zero_scale", "nan_scale", "unknown_pivot", "2d_pivot", "negative_size"])
def test_bad_miniature_settings_are_refused_with_the_fix(kwargs, stage_factory):
    stage = stage_factory((160, 120))
    with pytest.raises(ValueError, match="ARView: "):
        ARView(SignalBus(clock=Clock()), camera=stage.camera, cam=stage.cam, window=stage.window,
               render=stage.render, **kwargs)
