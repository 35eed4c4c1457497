"""ArUco detection, rendering, ChArUco calibration and the CLI, on rendered images with known poses."""
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from input_plugins.aruco.charuco import (
    MIN_VIEWS,
    board_image,
    calibrate,
    calibrate_folder,
    find_corners,
    make_board,
    write_camera_file,
)
from input_plugins.aruco.detect import Detector, detect_markers, load_camera
from input_plugins.aruco.markers import ArucoError, invert, pose_signal, rigid, rotation_error_deg
from input_plugins.aruco.render import Look, PlacedMarker, render_markers, render_planar
from mocap.optical.cameras import Camera, load_cameras, save_cameras

ROOT = Path(__file__).resolve().parents[2]


def webcam(dist=(-0.06, 0.03, 0.0, 0.0, 0.0)):
    return Camera("webcam", 960, 540, K=np.array([[800.0, 0, 479.5], [0, 800, 269.5], [0, 0, 1]]),
                  dist=np.array(dist), R=np.eye(3), t=np.zeros(3))


def facing_camera(tilt_deg=0.0, axis="x", spin_deg=0.0):
    """A marker facing the camera (its z towards it), tilted away by ``tilt_deg``."""
    front = np.diag([1.0, -1.0, -1.0])
    tilt = Rotation.from_euler(axis, tilt_deg, degrees=True).as_matrix()
    spin = Rotation.from_euler("z", spin_deg, degrees=True).as_matrix()
    return tilt @ front @ spin


@pytest.fixture(scope="module")
def camera_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("aruco") / "webcam.yaml"
    save_cameras(path, [webcam()])
    return path


# --- detection -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("distance_mm, tilt_deg, axis, marker_mm", [
    (350.0, 10.0, "x", 50.0), (700.0, 35.0, "y", 80.0), (1200.0, 55.0, "x", 120.0), (900.0, 25.0, "y", 50.0)])
def test_a_rendered_marker_is_found_within_one_percent_and_one_degree(distance_mm, tilt_deg, axis, marker_mm):
    camera = webcam()
    rotation = facing_camera(tilt_deg, axis, spin_deg=17.0)
    translation = np.array([0.08, -0.05, 1.0]) * distance_mm
    image = render_markers(camera, [PlacedMarker(11, marker_mm, rotation, translation)],
                           look=Look(noise_sd=2.0, blur_px=0.5, gradient=0.3), rng=np.random.default_rng(5))
    [pose] = detect_markers(image, camera, marker_mm)
    distance = np.linalg.norm(translation)
    assert pose.id == 11
    assert np.linalg.norm(pose.translation_mm - translation) / distance < 0.01
    assert rotation_error_deg(pose.rotation, rotation) < 1.0
    assert pose.reprojection_px < 0.5


def test_grey_and_colour_images_give_the_same_pose():
    camera = webcam()
    marker = PlacedMarker(3, 60.0, facing_camera(30.0), np.array([10.0, 20.0, 500.0]))
    colour = render_markers(camera, [marker])
    grey = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    a, b = detect_markers(colour, camera, 60.0)[0], detect_markers(grey, camera, 60.0)[0]
    assert np.allclose(a.translation_mm, b.translation_mm, atol=1e-6)


def test_several_markers_of_several_sizes_each_with_its_own_pose():
    camera = webcam()
    markers = [PlacedMarker(0, 100.0, facing_camera(40.0), np.array([-120.0, 40.0, 700.0])),
               PlacedMarker(5, 40.0, facing_camera(20.0, "y"), np.array([100.0, -30.0, 500.0]))]
    image = render_markers(camera, markers, rng=np.random.default_rng(1), look=Look(noise_sd=1.5))
    poses = Detector(camera, {0: 100.0, 5: 40.0}).detect(image)
    assert [p.id for p in poses] == [0, 5]
    for pose, marker in zip(poses, markers, strict=True):
        error = np.linalg.norm(pose.translation_mm - marker.translation_mm)
        assert error < 0.01 * np.linalg.norm(marker.translation_mm)
    # A marker whose size is not given is left out rather than posed at a wrong scale.
    assert [p.id for p in Detector(camera, {0: 100.0}).detect(image)] == [0]


def test_the_edge_refinement_beats_opencvs_corners_on_a_small_marker():
    camera = webcam(dist=(0, 0, 0, 0, 0))
    translation = np.array([30.0, 20.0, 1400.0])
    rotation = facing_camera(30.0)
    image = render_markers(camera, [PlacedMarker(2, 50.0, rotation, translation)])
    refined = Detector(camera, 50.0).detect(image)[0]
    plain = Detector(camera, 50.0, refine=False).detect(image)[0]
    error, plain_error = (np.linalg.norm(p.translation_mm - translation) for p in (refined, plain))
    assert error < 0.5 * plain_error


def test_no_marker_no_poses():
    camera = webcam()
    image = render_markers(camera, [], look=Look(noise_sd=3.0, clutter=6))
    assert detect_markers(image, camera, 50.0) == []


def test_bad_images_and_camera_files_are_named(tmp_path, camera_file):
    camera = webcam()
    with pytest.raises(ArucoError, match=r"missing\.png: \(file\): no such image"):
        detect_markers(tmp_path / "missing.png", camera, 50.0)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    with pytest.raises(ArucoError, match=r"broken\.png: \(file\): not an image OpenCV can read"):
        detect_markers(broken, camera, 50.0)
    with pytest.raises(ArucoError, match=r"nope\.yaml: \(file\): no such file"):
        detect_markers(np.zeros((540, 960), np.uint8), tmp_path / "nope.yaml", 50.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text(camera_file.read_text().replace("K:", "Kx:"))
    with pytest.raises(ArucoError, match=r"bad\.yaml: cameras\[0\]\.Kx: unknown key"):
        load_camera(bad)
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((100, 200), np.uint8))
    with pytest.raises(ArucoError, match=r"small\.png: 200×100 px, the camera 'webcam' is 960×540"):
        detect_markers(small, camera, 50.0)
    with pytest.raises(ArucoError, match="marker_mm: -1 is not a positive size"):
        detect_markers(np.zeros((540, 960), np.uint8), camera, -1.0)


def test_pose_signals_and_transforms():
    rotation = Rotation.from_euler("ZXY", [30.0, 10.0, -5.0], degrees=True).as_matrix()
    assert pose_signal(rotation, np.array([1000.0, 0.0, -500.0])) == (1.0, 0.0, -0.5, 30.0, 10.0, -5.0)
    transform = rigid(rotation, np.array([1.0, 2.0, 3.0]))
    assert np.allclose(invert(transform) @ transform, np.eye(4))


# --- rendering -------------------------------------------------------------------------------------------------------
def test_a_rendered_marker_lands_where_the_camera_projects_it():
    """The corners OpenCV finds (before any refinement of ours) lie within a pixel of the true projection, with the
    lens distortion applied: the renderer and the camera model agree."""
    camera = webcam(dist=(-0.15, 0.05, 0.001, -0.001, 0.0))
    marker = PlacedMarker(4, 120.0, facing_camera(25.0), np.array([250.0, 120.0, 600.0]))
    image = render_markers(camera, [marker])
    corners, ids = Detector(camera, 120.0).corners(image)
    from input_plugins.aruco.markers import marker_corners_mm
    truth = camera.project(marker_corners_mm(120.0) @ marker.rotation.T + marker.translation_mm)
    assert ids == [4] and np.abs(corners[0] - truth).max() < 1.0


def test_a_marker_behind_the_camera_or_not_in_the_dictionary_is_refused():
    camera = webcam()
    with pytest.raises(ArucoError, match="behind the camera"):
        render_markers(camera, [PlacedMarker(1, 50.0, facing_camera(), np.array([0.0, 0.0, -100.0]))])
    with pytest.raises(ArucoError, match="marker id 77 is not in DICT_4X4_50"):
        render_markers(camera, [PlacedMarker(77, 50.0, facing_camera(), np.array([0.0, 0.0, 500.0]))])


# --- ChArUco calibration ---------------------------------------------------------------------------------------------
BOARD_LOOK = Look(noise_sd=2.0, blur_px=0.5, supersample=2)


def board_views(camera, board, count, seed=1, look=BOARD_LOOK):
    texture, to_board = board_image(board, margin_px=40)
    cols, rows = board.getChessboardSize()
    centre = np.array([cols, rows, 0.0]) * board.getSquareLength() / 2
    rng = np.random.default_rng(seed)
    for _ in range(count):
        rotation = Rotation.from_euler("xyz", [rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-20, 20)],
                                       degrees=True).as_matrix()
        translation = np.array([rng.uniform(-50, 50), rng.uniform(-30, 30), rng.uniform(380, 520)]) - rotation @ centre
        yield render_planar(camera, texture, to_board, rotation, translation, look, rng=rng)


def test_calibrating_rendered_boards_recovers_k(tmp_path):
    camera = Camera("truth", 960, 540, K=np.array([[820.0, 0, 485.0], [0, 815.0, 265.0], [0, 0, 1]]),
                    dist=np.array([-0.1, 0.05, 0.0, 0.0, 0.0]), R=np.eye(3), t=np.zeros(3))
    board = make_board(7, 5, square_mm=30.0, marker_mm=22.0)
    folder = tmp_path / "views"
    folder.mkdir()
    for i, image in enumerate(board_views(camera, board, 10)):
        cv2.imwrite(str(folder / f"{i:03d}.png"), image)
    (folder / "zz_corrupt.png").write_bytes(b"\x89PNG garbage")
    result = calibrate_folder(folder, board)
    assert len(result.views) >= 9 and "zz_corrupt.png" in result.rejected
    assert result.rms_px < 0.5
    K = result.camera.K
    for (i, j) in ((0, 0), (1, 1), (0, 2), (1, 2)):
        assert abs(K[i, j] - camera.K[i, j]) / camera.K[i, j] < 0.03, (i, j, K[i, j])
    out = tmp_path / "webcam.yaml"
    write_camera_file(out, result)
    [written] = load_cameras(out)
    assert (written.width, written.height) == (960, 540) and np.allclose(written.R, np.eye(3))


def test_too_few_views_are_refused_with_the_reason(tmp_path):
    camera = webcam()
    board = make_board(7, 5, square_mm=30.0, marker_mm=22.0)
    views = [find_corners(image, board, f"v{i}") for i, image in enumerate(board_views(camera, board, 2))]
    with pytest.raises(ArucoError, match=f"2 usable views of the board, at least {MIN_VIEWS} needed"):
        calibrate([v for v in views if not isinstance(v, str)], (960, 540))
    blank = np.full((540, 960), 140, np.uint8)
    assert "0 chessboard corners found" in find_corners(blank, board)
    with pytest.raises(ArucoError, match="marker must be smaller than the square"):
        make_board(7, 5, square_mm=20.0, marker_mm=25.0)


def test_a_marker_seen_from_behind_is_not_drawn_mirrored(camera_file):
    """A printed sheet turned away shows its blank back: rendering it mirrored would be a marker no detector knows."""
    camera = load_camera(camera_file)
    away = PlacedMarker(3, 60.0, np.eye(3), np.array([0.0, 0.0, 600.0]))
    towards = PlacedMarker(3, 60.0, np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 600.0]))
    blank = render_markers(camera, [away], look=Look(noise_sd=0.0, blur_px=0.0))
    seen = render_markers(camera, [towards], look=Look(noise_sd=0.0, blur_px=0.0))
    assert np.ptp(blank) < np.ptp(seen) / 4
    assert [m.id for m in detect_markers(seen, camera, 60.0)] == [3]


# --- the command line ------------------------------------------------------------------------------------------------
def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "input_plugins.aruco", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)     # a hang guard, not a speed budget


def test_cli_render_then_detect_prints_one_json_object(tmp_path, camera_file):
    image = tmp_path / "m.png"
    rendered = run_cli("render", "--camera", camera_file, "--id", 7, "--marker-mm", 60,
                       "--pose", "40,-30,600,160,15,0", "--noise", 1.5, "--out", image)
    assert rendered.returncode == 0, rendered.stderr
    done = run_cli("detect", image, "--camera", camera_file, "--marker-mm", 60)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert list(result) == ["markers"] and len(result["markers"]) == 1
    marker = result["markers"][0]
    assert set(marker) == {"id", "rotation", "translation_mm", "reprojection_px"} and marker["id"] == 7
    assert np.allclose(marker["translation_mm"], [40, -30, 600], atol=6.0)
    truth = Rotation.from_rotvec(np.radians([160, 15, 0])).as_matrix()
    assert rotation_error_deg(np.array(marker["rotation"]), truth) < 1.0


class Ran:
    def __init__(self, returncode, stderr):
        self.returncode, self.stderr = returncode, stderr


def run_main(capsys, *args):
    """The command line's ``main`` in this process (its errors need no interpreter start each: 6 of them here)."""
    from input_plugins.aruco.__main__ import main
    capsys.readouterr()
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:                     # argparse's usage errors
        code = exit_.code
    return Ran(code, capsys.readouterr().err)


def test_cli_errors_name_the_file_and_exit_2(tmp_path, camera_file, capsys):
    run_cli = lambda *args: run_main(capsys, *args)  # noqa: E731  (the real entry point is run above and below)
    missing = run_cli("detect", tmp_path / "none.png", "--camera", camera_file, "--marker-mm", 50)
    assert missing.returncode == 2 and "none.png: (file): no such image" in missing.stderr
    no_camera = run_cli("detect", tmp_path / "none.png", "--camera", tmp_path / "c.yaml", "--marker-mm", 50)
    assert no_camera.returncode == 2 and "c.yaml: (file): no such file" in no_camera.stderr
    bad_size = run_cli("detect", "x.png", "--camera", camera_file, "--marker-mm", "zero")
    assert bad_size.returncode == 2 and "--marker-mm" in bad_size.stderr and "Traceback" not in bad_size.stderr
    bad_pose = run_cli("render", "--camera", camera_file, "--id", 1, "--marker-mm", 50, "--pose", "1,2",
                       "--out", tmp_path / "x.png")
    assert bad_pose.returncode == 2 and "--pose: '1,2' is not 6 numbers" in bad_pose.stderr
    backwards = run_cli("render", "--camera", camera_file, "--id", 7, "--marker-mm", 50, "--pose", "0,0,600,0,0,0",
                        "--out", tmp_path / "b.png")
    assert backwards.returncode == 2 and "turns its back to the camera" in backwards.stderr
    assert not (tmp_path / "b.png").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    refused = run_cli("calibrate", empty, "--board", "7x5", "--square-mm", 30, "--marker-mm", 22,
                      "--out", tmp_path / "o.yaml")
    assert refused.returncode == 2 and "no images" in refused.stderr and not (tmp_path / "o.yaml").exists()


def test_cli_calibrate_writes_the_camera_file_and_a_json_summary(tmp_path):
    camera = webcam()
    board = make_board(5, 4, square_mm=40.0, marker_mm=28.0)
    folder = tmp_path / "views"
    folder.mkdir()
    for i, image in enumerate(board_views(camera, board, 6, seed=3)):
        cv2.imwrite(str(folder / f"{i:03d}.png"), image)
    out = tmp_path / "webcam.yaml"
    done = run_cli("calibrate", folder, "--board", "5x4", "--square-mm", 40, "--marker-mm", 28, "--out", out)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["views_used"] == 6 and summary["rms_px"] < 0.5 and summary["out"] == str(out)
    assert load_cameras(out)[0].name == "webcam"
