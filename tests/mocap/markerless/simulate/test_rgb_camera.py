"""The simulated RGB camera: OpenCV conventions (so a DLT triangulates its keypoints), a detector's noise and
confidences, hidden joints guessed with low confidence, per-camera ids."""
import numpy as np
import pytest

from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.simulate.rgb_camera import SimulatedRgbCamera, camera_looking_at
from mocap.markerless.simulate.world import LabPatient, Walker, World, random_body


@pytest.fixture(scope="module")
def world():
    return World([LabPatient(0, seed=23, position_m=(2.5, 0.0), heading_deg=180.0)])


def dlt(cameras, points_px):
    """Linear triangulation of one point from several views (the textbook DLT, in mm)."""
    rows = []
    for camera, (u, v) in zip(cameras, points_px, strict=True):
        P = camera.projection()
        rows += [u * P[2] - P[0], v * P[2] - P[1]]
    _, _, vt = np.linalg.svd(np.array(rows))
    return vt[-1][:3] / vt[-1][3]


def test_two_cameras_keypoints_triangulate_to_the_truth(world):
    a = SimulatedRgbCamera(camera_looking_at("a", (0.0, -1.0, 1.5), (2.5, 0.0, 1.0)), seed=1, noise_fraction=0.0)
    b = SimulatedRgbCamera(camera_looking_at("b", (0.0, 1.0, 1.5), (2.5, 0.0, 1.0)), seed=2, noise_fraction=0.0)
    truth = world.truth(0.0)
    fa, fb = a.observe(0.0, truth).people[0], b.observe(0.0, truth).people[0]
    for name in ("nose", "wrist_l", "knee_r", "ankle_l"):
        k = INDEX[name]
        point_mm = dlt([a.camera, b.camera], [fa.keypoints_px[k], fb.keypoints_px[k]])
        assert point_mm / 1000.0 == pytest.approx(truth[0][k], abs=1e-6)


def test_noise_scales_with_the_person_in_the_image_and_confidences_say_what_was_seen(world):
    camera = SimulatedRgbCamera(camera_looking_at("c", (0.0, 0.0, 1.3), (2.5, 0.0, 1.0)), seed=3)
    truth = world.truth(0.0)
    exact = camera.camera.project(truth[0] * 1000.0)
    errors, confidences = [], []
    for k in range(30):
        person = camera.observe(k / 30, truth).people[0]
        errors.append(np.linalg.norm(person.keypoints_px - exact, axis=1))
        confidences.append(person.confidence)
    height_px = np.ptp(exact[:, 1])
    assert 0.003 * height_px < np.nanmedian(errors) < 0.03 * height_px
    conf = np.array(confidences)
    assert conf[:, INDEX["spine_mid"]].max() == 0.0          # MediaPipe has no spine joint
    assert conf[:, INDEX["nose"]].min() > 0.8                 # facing the camera
    assert person.person_id == 1


def test_a_joint_hidden_by_the_body_is_guessed_with_low_confidence():
    side_on = World([LabPatient(0, seed=23, position_m=(2.5, 0.0), heading_deg=90.0)])   # the right side away
    camera = SimulatedRgbCamera(camera_looking_at("c", (0.0, 0.0, 1.3), (2.5, 0.0, 1.0)), seed=4)
    person = camera.observe(0.0, side_on.truth(0.0)).people[0]
    assert person.confidence[INDEX["elbow_r"]] < 0.5 < person.confidence[INDEX["elbow_l"]]
    assert np.isfinite(person.keypoints_px[INDEX["elbow_r"]]).all()


def test_coco_set_out_of_the_image_and_new_ids_after_leaving():
    walker = Walker(5, random_body(np.random.default_rng(1)), [(3.0, 0.0), (3.0, 6.0), (3.0, 0.0)], speed_kmh=5.0)
    world = World([walker])
    camera = SimulatedRgbCamera(camera_looking_at("c", (0.0, 0.0, 1.3), (3.0, 0.0, 1.0)), seed=5, joint_set="coco")
    ids = []
    for k in range(int(walker.end_s * 30) + 5):
        frame = camera.observe(k / 30, world.truth(k / 30))
        ids.append(tuple(p.person_id for p in frame.people))
        for p in frame.people:
            assert p.keypoints_px.shape == (len(JOINTS), 2)
            assert np.isnan(p.keypoints_px[INDEX["heel_l"]]).all() and p.confidence[INDEX["heel_l"]] == 0
            assert camera.truth_id(p.person_id) == 5
    assert ids[0] == (1,) and () in ids and ids[-1] == (2,)
    wire = frame.to_wire()
    assert wire["joints"] == list(JOINTS) and len(wire["people"][0]["keypoints_px"]) == 2 * len(JOINTS)
    with pytest.raises(ValueError, match="joint_set must be one of"):
        SimulatedRgbCamera(camera.camera, joint_set="openpose")
