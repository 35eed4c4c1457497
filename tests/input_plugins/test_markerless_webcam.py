"""The webcam cell's worker: a video made from the shared sample image through OpenCV and MediaPipe into the lab,
the anchors (PnP from the person's size, feet on the floor), the extrinsics, and honest errors and probes."""
import time
from pathlib import Path

import numpy as np
import pytest

from input_plugins.devices.markerless import webcam
from input_plugins.devices.markerless.webcam import (
    WebcamWorker,
    anchor_floor,
    anchor_pnp,
    camera_to_lab_from_file,
    camera_to_lab_from_pose,
    pinhole_K,
    probe,
)
from mocap.markerless.joints import INDEX
from mocap.markerless.mediapipe_pose import mediapipe_missing
from mocap.optical.cameras import look_at

SAMPLE = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "images" / \
    "mediapipe_samples_pose_test_image.jpg"
MISSING = mediapipe_missing()
needs_mediapipe = pytest.mark.skipif(MISSING is not None, reason=f"mediapipe unavailable: {MISSING}")
needs_image = pytest.mark.skipif(not SAMPLE.is_file(), reason=f"the shared sample image is absent ({SAMPLE})")
STALL_S = 120.0              # no new pose for this long: the worker is stuck (a generous bound, not a budget)


def _video(path, frames, size=(320, 240), image=None):
    import cv2
    if image is not None:
        size = (image.shape[1], image.shape[0])
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, size)
    assert writer.isOpened()
    for k in range(frames):
        writer.write(image if image is not None else np.full((size[1], size[0], 3), 90 + k, np.uint8))
    writer.release()
    return path


def _collect(worker, count):
    got, last = [], time.monotonic()
    while len(got) < count:
        new = worker.read()
        if new:
            got += new
            last = time.monotonic()
        elif time.monotonic() - last > STALL_S or (worker.finished and not new and len(got) < count and
                                                   worker._queue.empty()):
            break
        time.sleep(0.01)
    return got


@needs_mediapipe
@needs_image
def test_a_video_of_the_sample_person_lands_in_the_lab(tmp_path):
    import cv2
    video = _video(tmp_path / "person.avi", 6, image=cv2.imread(str(SAMPLE)))
    worker = WebcamWorker({"cell": "front", "device": str(video), "realtime": False,
                           "position_m": [3.0, 0.0, 1.0], "yaw_deg": 180.0, "pitch_deg": 0.0})
    try:
        messages = _collect(worker, 6)
    finally:
        worker.close()
    assert len(messages) == 6 and worker.finished and worker.stats()["detected"] == 6
    assert [m.frame for m in messages] == list(range(6))
    assert np.allclose([m.time_s for m in messages], np.arange(6) / 30.0)
    pelvis = []
    for message in messages:
        assert message.cell == "front"
        (person,) = message.people
        p = person.positions_m
        assert p[INDEX["head"], 2] > p[INDEX["neck"], 2] > p[INDEX["pelvis"], 2]              # z up
        assert p[INDEX["shoulder_l"], 1] > p[INDEX["shoulder_r"], 1]    # facing the camera, so facing +x: left +y
        assert p[INDEX["nose"], 0] > p[INDEX["head"], 0]                # the nose ahead of the ears' middle
        assert 0.25 < np.linalg.norm(p[INDEX["shoulder_l"]] - p[INDEX["shoulder_r"]]) < 0.5     # metres
        assert 0.0 <= person.confidence.min() and person.confidence.max() <= 1.0
        pelvis.append(p[INDEX["pelvis"]])
    pelvis = np.array(pelvis)
    distance = 3.0 - pelvis[:, 0]
    assert np.all((1.0 < distance) & (distance < 4.0))                  # in front of the camera, a plausible range
    assert np.abs(pelvis[:, 1]).max() < 0.6                             # near the optical axis (she sits mid-image)
    assert np.ptp(pelvis, axis=0).max() < 0.05                          # the same image: the same place


@needs_mediapipe
def test_nobody_in_a_blank_video_and_the_end_is_reported(tmp_path):
    video = _video(tmp_path / "blank.avi", 4)
    worker = WebcamWorker({"device": str(video), "realtime": False, "cell": "blank"})
    try:
        messages = _collect(worker, 4)
    finally:
        worker.close()
    assert len(messages) == 4 and all(m.people == [] for m in messages)
    assert worker.finished and worker.read() == []


@needs_mediapipe
def test_bad_devices_and_options_are_named(tmp_path):
    with pytest.raises(OSError, match=r"no such camera or video file; fix"):
        WebcamWorker({"device": str(tmp_path / "none.mp4")})
    broken = tmp_path / "broken.avi"
    broken.write_bytes(b"not a video")
    with pytest.raises(OSError, match="broken.avi"):
        worker = WebcamWorker({"device": str(broken), "realtime": False})
        try:
            for _ in range(500):
                worker.read()
                time.sleep(0.01)
        finally:
            worker.close()
    with pytest.raises(ValueError, match="unknown option 'fps'"):
        WebcamWorker({"fps": 30})
    with pytest.raises(ValueError, match="anchor 'hips'"):
        WebcamWorker({"anchor": "hips"})
    with pytest.raises(ValueError, match="pose_from_camera_file needs `camera:`"):
        WebcamWorker({"pose_from_camera_file": True})


def test_probe_is_honest(monkeypatch):
    status = probe()
    assert status.startswith(("usable", "unavailable"))
    if MISSING is None and not webcam.video_devices():
        assert "device not found" in status
    monkeypatch.setattr("mocap.markerless.mediapipe_pose.mediapipe_missing",
                        lambda: "mediapipe is not installed; fix: make mediapipe")
    assert probe() == "unavailable: mediapipe is not installed; fix: make mediapipe"


def _body():
    """A standing body in camera axes (x right, y down, z away), hips at 0: head up, feet 0.9 m down."""
    body = np.array([[0.0, -0.65, -0.05], [0.18, -0.45, 0.0], [-0.18, -0.45, 0.0], [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0],
                     [0.1, 0.45, 0.02], [-0.1, 0.45, -0.02], [0.1, 0.9, 0.05], [-0.1, 0.92, 0.0]])
    return body


def test_pnp_anchor_recovers_the_hips():
    body = _body()
    truth = np.array([0.2, 0.1, 2.7])
    seen = (body + truth)[:, :2] / (body + truth)[:, 2:]
    assert np.allclose(anchor_pnp(body, seen, np.ones(len(body))), truth)
    assert anchor_pnp(body[:3], seen[:3], np.ones(3)) is None           # too few points
    noisy = seen + np.random.default_rng(1).normal(0, 0.002, seen.shape)
    assert np.linalg.norm(anchor_pnp(body, noisy, np.ones(len(body))) - truth) < 0.1


def test_floor_anchor_puts_the_lowest_foot_on_the_floor():
    cam_to_lab = camera_to_lab_from_pose([3.0, 0.0, 1.2], 180.0, -10.0)
    truth_lab_hips = np.array([0.0, 0.0, 0.95])
    rotation, origin = cam_to_lab[:3, :3], cam_to_lab[:3, 3]
    hips_cam = rotation.T @ (truth_lab_hips - origin)
    body = np.array([rotation.T @ v for v in ([0, 0, 0.6], [0.0, 0.1, -0.95], [0.0, -0.1, -0.93])])   # lab offsets
    hips_normalised = hips_cam[:2] / hips_cam[2]
    found = anchor_floor(body, hips_normalised, [1, 2], np.ones(3), cam_to_lab)
    assert found is not None
    lab_feet = (body[1:] + found) @ rotation.T + origin
    assert lab_feet[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(found, hips_cam)
    assert anchor_floor(body, hips_normalised, [1, 2], np.zeros(3), cam_to_lab) is None      # feet not seen


def test_extrinsics_from_a_pose_and_from_a_camera_file_agree():
    cam_to_lab = camera_to_lab_from_pose([2.5, 0.5, 1.4], 200.0, -12.0)
    # The same camera as a camera file: world (lab mm) -> camera R, t, built with look_at from its eye and view.
    eye = np.array([2.5, 0.5, 1.4])
    view = cam_to_lab[:3, :3] @ [0.0, 0.0, 1.0]
    R, t = look_at(eye * 1000.0, (eye + view) * 1000.0)
    from_file = camera_to_lab_from_file(R, t)
    assert np.allclose(from_file, cam_to_lab, atol=1e-9)
    assert np.allclose(pinhole_K(640, 480, 90.0)[0, 0], 320.0)


# --- the camera's pose from a ChArUco board (charuco_extrinsics), on rendered boards -----------------------------

def _placed_camera(position_m, yaw_deg, pitch_deg, dist=(-0.05, 0.01, 0.0, 0.0, 0.0)):
    from mocap.optical.cameras import Camera
    cam_to_lab = camera_to_lab_from_pose(position_m, yaw_deg, pitch_deg)
    R = cam_to_lab[:3, :3].T
    t = -R @ cam_to_lab[:3, 3] * 1000.0
    K = np.array([[900.0, 0.0, 639.5], [0.0, 900.0, 359.5], [0.0, 0.0, 1.0]])
    return Camera("front", 1280, 720, K, np.array(dist), R, t)


def _render_board(camera, board, board_to_lab, seed=0, noise_sd=2.0):
    from input_plugins.aruco.charuco import board_image
    from input_plugins.aruco.render import Look, render_planar
    texture, to_board = board_image(board, margin_px=40)
    rotation = camera.R @ board_to_lab[:3, :3]
    translation = camera.R @ board_to_lab[:3, 3] + camera.t
    return render_planar(camera, texture, to_board, rotation, translation, Look(noise_sd=noise_sd, blur_px=0.5),
                         rng=np.random.default_rng(seed))


def _intrinsics_only(camera):
    from mocap.optical.cameras import Camera
    return Camera(camera.name, camera.width, camera.height, camera.K, camera.dist, np.eye(3), np.zeros(3))


@pytest.mark.parametrize("position_m, yaw_deg, pitch_deg, placement", [
    ([2.2, 0.3, 1.6], 185.0, -25.0, ("floor", [-350.0, 250.0, 0.0], 0.0)),      # looking down at a board on the floor
    ([2.8, -0.4, 1.3], 170.0, -5.0, ("upright", [-350.0, 250.0, 1500.0], 0.0)),  # a board standing, facing +x
])
def test_charuco_board_gives_the_cameras_pose_in_mm_and_degrees(position_m, yaw_deg, pitch_deg, placement):
    from input_plugins.devices.markerless.charuco_extrinsics import (
        board_on_floor,
        board_upright,
        camera_extrinsics,
        make_board,
    )
    board = make_board(7, 5, square_mm=100.0, marker_mm=75.0)
    kind, origin, angle = placement
    board_to_lab = board_on_floor(origin, angle) if kind == "floor" else board_upright(origin, angle)
    truth = _placed_camera(position_m, yaw_deg, pitch_deg)
    images = [_render_board(truth, board, board_to_lab, seed=k) for k in range(3)]
    found = camera_extrinsics(images, _intrinsics_only(truth), board, board_to_lab)
    report = found.report(origin)
    assert report["corners"] >= 60 and report["views"] == ["image 0", "image 1", "image 2"]    # 24 a board
    assert report["rms_px"] < 0.5
    assert np.linalg.norm(np.array(report["position_mm"]) - np.array(position_m) * 1000.0) < 10.0     # mm
    assert report["yaw_deg"] == pytest.approx(yaw_deg if yaw_deg <= 180 else yaw_deg - 360, abs=0.3)
    assert report["pitch_deg"] == pytest.approx(pitch_deg, abs=0.3)
    assert abs(report["roll_deg"]) < 0.3
    # The fitted camera file places the webcam exactly as the pose it came from.
    assert np.allclose(camera_to_lab_from_file(found.R, found.t_mm)[:3, :3],
                       camera_to_lab_from_pose(position_m, yaw_deg, pitch_deg)[:3, :3], atol=0.01)


def test_charuco_extrinsics_file_and_command_line(tmp_path, capsys):
    import json

    import cv2

    from input_plugins.devices.markerless.charuco_extrinsics import main
    from mocap.optical.cameras import load_cameras, save_cameras
    board_args = ["--board", "7x5", "--square-mm", "100", "--marker-mm", "75"]
    from input_plugins.devices.markerless.charuco_extrinsics import board_on_floor, make_board
    board = make_board(7, 5, square_mm=100.0, marker_mm=75.0)
    truth = _placed_camera([2.0, 0.0, 1.5], 180.0, -30.0)
    image = tmp_path / "board.png"
    cv2.imwrite(str(image), _render_board(truth, board, board_on_floor([-350.0, 250.0, 0.0], 0.0)))
    intrinsics = tmp_path / "webcam.yaml"
    save_cameras(intrinsics, [_intrinsics_only(truth)])
    placed = tmp_path / "placed.yaml"
    assert main([str(image), "--camera", str(intrinsics), *board_args, "--floor=-350,250,0,0",
                 "--out", str(placed)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert np.allclose(report["position_m"], [2.0, 0.0, 1.5], atol=0.01)
    assert report["pitch_deg"] == pytest.approx(-30.0, abs=0.3)
    camera = load_cameras(placed)[0]
    assert np.allclose(camera.centre_mm, [2000.0, 0.0, 1500.0], atol=10.0)
    # An image without the board: the error says why and what to do.
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((720, 1280, 3), 140, np.uint8))
    assert main([str(blank), "--camera", str(intrinsics), *board_args, "--floor", "0,0,0,0"]) == 2
    error = capsys.readouterr().err
    assert "0 board corners in 0 images" in error and "blank.png" in error and "fix:" in error


def test_charuco_bad_inputs_are_named():
    from input_plugins.devices.markerless.charuco_extrinsics import (
        ExtrinsicsError,
        camera_extrinsics,
        make_board,
        sensor_angles_deg,
    )
    board = make_board(7, 5, square_mm=100.0, marker_mm=75.0)
    camera = _intrinsics_only(_placed_camera([2.0, 0.0, 1.5], 180.0, -30.0))
    with pytest.raises(ExtrinsicsError, match="not a 4×4 rigid transform"):
        camera_extrinsics([], camera, board, np.eye(3))
    with pytest.raises(ExtrinsicsError, match="image 0: 640×480 px, the camera file says 1280×720"):
        camera_extrinsics([np.zeros((480, 640, 3), np.uint8)], camera, board, np.eye(4))
    rolled = camera_to_lab_from_pose([0, 0, 1], 30.0, 10.0)[:3, :3]
    from scipy.spatial.transform import Rotation
    with_roll = rolled @ Rotation.from_euler("z", 7.0, degrees=True).as_matrix()   # about the OpenCV view axis
    yaw, pitch, roll = sensor_angles_deg(with_roll)
    assert (round(yaw, 6), round(pitch, 6), round(roll, 6)) == (30.0, 10.0, 7.0)


@needs_mediapipe
def test_an_unplugged_camera_is_reported_after_its_last_poses(monkeypatch):
    import cv2

    class FakeCamera:
        """A camera that delivers three grey frames, then nothing (unplugged)."""
        def __init__(self, device):
            self.left, self.asked = 3, {}

        def isOpened(self):
            return True

        def set(self, prop, value):
            self.asked[prop] = value
            return True

        def read(self):
            if self.left == 0:
                return False, None
            self.left -= 1
            return True, np.full((120, 160, 3), 100, np.uint8)

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoCapture", FakeCamera)
    worker = WebcamWorker({"device": "0", "cell": "live"})
    try:
        got, deadline = [], time.monotonic() + STALL_S
        while time.monotonic() < deadline:
            try:
                got += worker.read()
            except OSError as error:
                assert "camera '0' gave no frame (unplugged?)" in str(error)
                break
            time.sleep(0.01)
        else:
            pytest.fail("the unplugged camera was never reported")
    finally:
        worker.close()
    assert len(got) == 3 and all(m.people == [] for m in got)      # what it gave before it went is delivered
    assert worker.source.capture.asked == {cv2.CAP_PROP_FRAME_WIDTH: 640, cv2.CAP_PROP_FRAME_HEIGHT: 480}
    assert got[0].time_s > 0 and got[0].time_s < got[-1].time_s                      # a live camera's clock
