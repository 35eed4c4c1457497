"""Cameras: OpenCV's projection to the last digit, undistortion that inverts it, a camera file that round-trips and
refuses what it cannot use with the file, the field and the fix."""
import cv2
import numpy as np
import pytest
import yaml

from mocap.optical.cameras import Camera, CameraFileError, load_camera_file, load_cameras, look_at, save_cameras
from mocap.optical.simulate import ring_of_cameras


@pytest.fixture
def cam():
    return ring_of_cameras(4, seed=3)[1]


def _grid(cam, n=400, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([-1500, -1500, 0], [1500, 1500, 2000], size=(n, 3))


def test_project_matches_cv2_project_points(cam):
    points = _grid(cam)
    rvec, _ = cv2.Rodrigues(cam.R)
    expected, _ = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, cam.t, cam.K, cam.dist)
    assert np.abs(cam.project(points) - expected.reshape(-1, 2)).max() < 1e-8


def test_rational_model_matches_cv2():
    dist = np.array([-0.2, 0.05, 1e-3, -1e-3, 0.01, 0.02, -0.01, 0.003])
    cam = Camera("r", 1280, 1024, np.array([[1000.0, 0, 640], [0, 1000, 512], [0, 0, 1]]), dist, np.eye(3),
                 np.array([0.0, 0, 3000]))
    points = np.random.default_rng(1).uniform([-1500, -1200, -500], [1500, 1200, 500], size=(200, 3))
    expected, _ = cv2.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), cam.t, cam.K, dist)
    assert np.abs(cam.project(points) - expected.reshape(-1, 2)).max() < 1e-8
    assert np.abs(cam.undistort_px(cam.project(points)) - (cam.projection() @ np.c_[points, np.ones(200)].T)
                  [:2].T / (points[:, 2] + 3000)[:, None]).max() < 1e-6


def test_points_behind_the_camera_are_nan(cam):
    behind = cam.centre_mm - 1000 * cam.R[2]           # a metre behind, on the optical axis
    px = cam.project(np.array([behind, [0.0, 0, 1000], [np.nan, 0, 0]]))
    assert np.isnan(px[0]).all() and np.isfinite(px[1]).all() and np.isnan(px[2]).all()


def test_undistort_inverts_the_distortion_over_the_whole_image(cam):
    points = _grid(cam, 2000)
    ideal = cam.projection() @ np.c_[points, np.ones(len(points))].T
    ideal = (ideal[:2] / ideal[2]).T
    recovered = cam.undistort_px(cam.project(points))
    assert np.abs(recovered - ideal).max() < 1e-6
    # cv2.undistortPoints agrees (to its own, looser, iteration)
    ref = cv2.undistortPoints(cam.project(points).reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K).reshape(-1, 2)
    assert np.abs(recovered - ref).max() < 0.05


def test_normalised_is_k_inverse_of_undistorted(cam):
    px = np.array([[10.0, 20.0], [640, 512], [1270, 1000]])
    n = cam.normalised(px)
    u = cam.undistort_px(px)
    back = (cam.K @ np.c_[n, np.ones(3)].T).T[:, :2]
    assert np.allclose(back, u)


def test_centre_and_projection(cam):
    P = cam.projection()
    centre = np.append(cam.centre_mm, 1.0)
    assert np.abs(P @ centre).max() < 1e-6 * np.abs(P).max()


def test_in_view():
    cam = ring_of_cameras(1, width=640, height=512)[0]
    px = np.array([[-0.5, 0], [639.5, 511.5], [639.6, 10], [5, -1], [np.nan, 3]])
    assert cam.in_view(px).tolist() == [True, True, False, False, False]
    assert cam.in_view(px, margin_px=1).tolist() == [False, False, False, False, False]


def test_look_at_puts_the_target_on_the_axis_upright():
    R, t = look_at(np.array([3000.0, 3000, 2500]), np.array([0.0, 0, 1000]))
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1)
    cam_target = R @ np.array([0.0, 0, 1000]) + t
    assert np.allclose(cam_target[:2], 0, atol=1e-9) and cam_target[2] > 0
    above = R @ np.array([0.0, 0, 2000]) + t
    assert above[1] < 0                                 # higher in the world is up (smaller v) in the image


def test_ring_of_cameras_sees_the_whole_volume_and_is_reproducible():
    cams = ring_of_cameras(4, seed=5)
    again = ring_of_cameras(4, seed=5)
    assert all(np.array_equal(a.R, b.R) and np.array_equal(a.K, b.K) for a, b in zip(cams, again, strict=True))
    corners = np.array([[x, y, z] for x in (-1500, 1500) for y in (-1500, 1500) for z in (0, 2000)], dtype=float)
    for c in cams:
        assert c.in_view(c.project(corners)).all()
        assert c.centre_mm[2] > 2000
        assert -0.1 <= c.dist[0] <= 0.05
    assert ring_of_cameras(4, seed=6)[0].K[0, 0] != cams[0].K[0, 0]


# --- the camera file ---------------------------------------------------------------------------------------------

def test_round_trip_keeps_everything_and_the_extra_keys(tmp_path):
    cams = ring_of_cameras(3, seed=1)
    path = tmp_path / "cameras.yaml"
    save_cameras(path, cams, extra={"calibration": {"reprojection_px": {"cam1": np.float64(0.12)}}})
    loaded, extra = load_camera_file(path)
    for a, b in zip(cams, loaded, strict=True):
        assert a.name == b.name and (a.width, a.height) == (b.width, b.height)
        for key in ("K", "dist", "R", "t"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert extra == {"units": "mm", "calibration": {"reprojection_px": {"cam1": 0.12}}}
    doc = yaml.safe_load(path.read_text())
    assert list(doc)[0] == "cameras"


def test_save_is_atomic_and_keeps_the_previous(tmp_path):
    path = tmp_path / "cameras.yaml"
    save_cameras(path, ring_of_cameras(2, seed=1))
    save_cameras(path, ring_of_cameras(2, seed=2))
    assert load_cameras(path.with_name("cameras.yaml.previous"))[0].K[0, 0] == ring_of_cameras(2, seed=1)[0].K[0, 0]
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_four_coefficients_are_padded(tmp_path):
    doc = {"cameras": [_entry(dist=[0.1, 0.01, 0, 0])]}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert load_cameras(path)[0].dist.tolist() == [0.1, 0.01, 0, 0, 0]


def _entry(**change):
    entry = {"name": "a", "width": 640, "height": 480, "K": [[500.0, 0, 320], [0, 500, 240], [0, 0, 1]],
             "dist": [0, 0, 0, 0, 0], "R": np.eye(3).tolist(), "t": [0, 0, 3000]}
    entry.update(change)
    return entry


BAD = [
    (dict(R=[[-1, 0, 0], [0, 1, 0], [0, 0, 1]]), "cameras[1].R", "det -1.000000"),
    (dict(R=[[1, 0.01, 0], [0, 1, 0], [0, 0, 1]]), "cameras[1].R", "orthogonality error 0.01"),
    (dict(R=[[1, 0, 0], [0, 1, 0]]), "cameras[1].R", "shape (2, 3)"),
    (dict(K=[[500, 0, 320], [1, 500, 240], [0, 0, 1]]), "cameras[1].K", "upper triangular"),
    (dict(K=[[-500, 0, 320], [0, 500, 240], [0, 0, 1]]), "cameras[1].K", "positive"),
    (dict(dist=[0, 0, 0]), "cameras[1].dist", "3 coefficients"),
    (dict(t=[0, 0]), "cameras[1].t", "shape (2,)"),
    (dict(t=["x", 0, 0]), "cameras[1].t", "not a list of numbers"),
    (dict(width=0), "cameras[1].width", "positive whole number"),
    (dict(height=480.5), "cameras[1].height", "positive whole number"),
    (dict(name="a"), "cameras[1].name", "repeats cameras[0]"),
    (dict(name="a/b"), "cameras[1].name", "not a usable name"),
    (dict(dsit=[0, 0, 0, 0, 0]), "cameras[1].dsit", "unknown key"),
    ({7: "x"}, "cameras[1].7", "unknown key"),                       # a number key next to the names
    (dict(t=[True, False, 1]), "cameras[1].t", "not a list of numbers"),
    (dict(t="3000"), "cameras[1].t", "not a list of numbers"),
    (dict(K=[[500, 0, 320], [0, 500, 240], [0, 0, "1"]]), "cameras[1].K", "not a list of numbers"),
    (dict(t=[[0], [0, 1], 3000]), "cameras[1].t", "not a list of numbers"),
    (dict(width=10**30), "cameras[1].width", "up to 65536"),
    (dict(height=True), "cameras[1].height", "positive whole number"),
    (dict(name=".."), "cameras[1].name", "not a usable name"),
    (dict(name=True), "cameras[1].name", "not a usable name"),
]


@pytest.mark.parametrize("change, field, problem", BAD)
def test_bad_entries_name_the_file_the_field_and_the_fix(tmp_path, change, field, problem):
    second = _entry(name="b")
    second.update(change)
    path = tmp_path / "cams.yaml"
    path.write_text(yaml.safe_dump({"cameras": [_entry(), second]}))
    with pytest.raises(CameraFileError) as err:
        load_cameras(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {field}: ") and problem in message and "; fix: " in message
    assert err.value.field == field


def test_missing_keys_and_bad_files(tmp_path):
    path = tmp_path / "c.yaml"
    entry = _entry()
    del entry["t"]
    path.write_text(yaml.safe_dump({"cameras": [entry]}))
    with pytest.raises(CameraFileError, match=r"cameras\[0\].t: missing; fix: give t as"):
        load_cameras(path)
    path.write_text("cameras: [\n")
    with pytest.raises(CameraFileError, match="not valid YAML"):
        load_cameras(path)
    path.write_text("units: m\ncameras: []\n")
    with pytest.raises(CameraFileError, match="units: 'm' is not supported; fix: give t in millimetres"):
        load_cameras(path)
    path.write_text("cameras: []\n")
    with pytest.raises(CameraFileError, match="cameras: not a non-empty list"):
        load_cameras(path)
    path.write_text(yaml.safe_dump({"cameras": [_entry()], "calibration": "wand"}))
    with pytest.raises(CameraFileError, match="calibration: a str, not a mapping; fix: "):
        load_camera_file(path)
    path.write_text("something: 1\n")
    with pytest.raises(CameraFileError, match="cameras: missing"):
        load_cameras(path)
    with pytest.raises(CameraFileError, match=r"\(file\): no such file"):
        load_cameras(tmp_path / "nope.yaml")
