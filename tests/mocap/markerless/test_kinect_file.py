"""Kinect v2 skeleton files (KERAAL) read into pose messages in the lab: the real files (../shared/data/kinect),
the camera-to-lab transform, and bad files named with the line and the fix."""
import io
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.markerless.joints import INDEX, JOINTS, KINECT_V2_25
from mocap.markerless.kinect_file import (
    ROW_VALUES,
    KinectFileError,
    auto_placement,
    camera_to_lab,
    read_kinect_file,
)
from mocap.markerless.pose import PoseMessage

KINECT = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "kinect"
FILES = {name: KINECT / f"keraal_G3-Kinect-{name}-P1T1-Unknown-C-0.txt" for name in ("CTK", "ELK", "RTK")}
needs_data = pytest.mark.skipif(not all(p.is_file() for p in FILES.values()),
                                reason=f"the shared KERAAL files are absent ({KINECT})")


def _row(positions, quaternions=None):
    data = np.zeros((25, 7))
    data[:, :3] = positions
    if quaternions is not None:
        data[:, 3:] = quaternions
    return " ".join(f"{v:.6f}" for v in data.ravel())


@needs_data
@pytest.mark.parametrize("exercise, frames", [("CTK", 197), ("ELK", 193), ("RTK", 193)])
def test_keraal_files_become_messages_in_the_lab(exercise, frames):
    recording = read_kinect_file(FILES[exercise])
    assert recording.frames == frames and recording.rate_hz == 30.0
    assert recording.duration_s == pytest.approx(frames / 30.0)
    # Every body joint is there; the end joints carry no orientation (zeros in the file).
    assert recording.seen.all()
    kinect = {n: k for k, n in enumerate(KINECT_V2_25)}
    assert np.isnan(recording.orientations_xyzw[:, kinect["Head"]]).all()
    have = np.isfinite(recording.orientations_xyzw).all(axis=2)
    assert np.allclose(np.linalg.norm(recording.orientations_xyzw[have], axis=1), 1.0)
    transform = auto_placement(recording)
    messages = list(recording.messages("kinect_front", transform, start_s=10.0))
    assert len(messages) == frames
    assert [m.frame for m in messages[:3]] == [0, 1, 2]
    assert np.allclose(np.diff([m.time_s for m in messages]), 1 / 30.0)
    assert messages[0].time_s == 10.0
    for message in messages[::20]:
        (person,) = message.people
        z = person.positions_m[:, 2]
        assert z[INDEX["head"]] > z[INDEX["neck"]] > z[INDEX["spine_mid"]] > z[INDEX["pelvis"]] > z[INDEX["knee_l"]]
        # A person facing the sensor: their left (lab +y) is the sensor's right (its -x).
        assert person.positions_m[INDEX["shoulder_l"], 1] > person.positions_m[INDEX["shoulder_r"], 1]
        assert np.isnan(person.positions_m[INDEX["nose"]]).all() and person.confidence[INDEX["nose"]] == 0
        assert np.isnan(person.orientations_xyzw[INDEX["head"]]).all()
        assert PoseMessage.from_wire(message.to_wire()).people[0].joint("head") is not None
    # The guessed placement: the pelvis over the origin, the feet near the floor.
    pelvis = np.array([m.people[0].positions_m[INDEX["pelvis"]] for m in messages])
    assert np.abs(np.median(pelvis[:, :2], axis=0)).max() < 1e-9
    feet = np.array([m.people[0].positions_m[[INDEX["foot_l"], INDEX["foot_r"]], 2] for m in messages])
    assert 0.0 < np.median(feet) < 0.15


def test_camera_to_lab_is_a_rotation_and_places_the_axis():
    for yaw, pitch in ((180.0, 0.0), (90.0, -15.0), (-30.0, 10.0)):
        T = camera_to_lab((1.0, 2.0, 1.3), yaw, pitch)
        assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3)) and np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
        ahead = T @ [0.0, 0.0, 2.0, 1.0]            # 2 m along the optical axis
        heading = np.degrees(np.arctan2(ahead[1] - 2.0, ahead[0] - 1.0))
        assert heading == pytest.approx(yaw if yaw <= 180 else yaw - 360, abs=1e-9)
        assert ahead[2] - 1.3 == pytest.approx(2.0 * np.sin(np.radians(pitch)))
        up = T[:3, :3] @ [0.0, 1.0, 0.0]
        assert up[2] == pytest.approx(np.cos(np.radians(pitch)))


def test_orientations_are_turned_into_the_lab():
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (25, 1))       # every joint aligned with the camera's axes
    text = _row(np.tile([0.1, 0.2, 2.5], (25, 1)), quaternions) + "\n"
    recording = read_kinect_file(io.StringIO(text), name="q.txt")
    T = camera_to_lab((2.5, 0.0, 1.0), 180.0, -10.0)
    positions, confidence, orientations = recording.canonical(0, T)
    lab = Rotation.from_quat(orientations[INDEX["spine_mid"]]).as_matrix()
    assert np.allclose(lab, T[:3, :3])                           # camera axes expressed in the lab
    assert np.isnan(orientations[INDEX["nose"]]).all()


def test_missing_joints_and_empty_cells_are_not_seen():
    positions = np.tile([0.1, 0.2, 2.5], (25, 1))
    positions[KINECT_V2_25.index("WristLeft")] = 0.0           # the SDK's untracked joint: zeros
    line = _row(positions).split()
    line[KINECT_V2_25.index("HandRight") * 7] = "nan"
    line[KINECT_V2_25.index("KneeLeft") * 7 + 1] = "x"
    text = " ".join(line) + "\n\n# a comment\n" + _row(np.zeros((25, 3))) + "\n"
    recording = read_kinect_file(io.StringIO(text), name="holes.txt")
    assert recording.frames == 2
    message = recording.message(0)
    person = message.people[0]
    for joint in ("wrist_l", "hand_r", "knee_l"):
        assert person.joint(joint) is None
    assert person.joint("wrist_r") is not None
    assert recording.message(1).people == []                    # nobody in the second frame
    assert recording.frame_at(0.05) == 1 and recording.frame_at(1.0) == 0
    assert recording.frame_at(1.0, loop=False) is None
    assert len(JOINTS) == person.positions_m.shape[0]


def test_bad_files_name_the_line_and_the_fix(tmp_path):
    with pytest.raises(KinectFileError, match=r"none.txt: no such file; fix"):
        read_kinect_file(tmp_path / "none.txt")
    bad = tmp_path / "bad.txt"
    bad.write_text(_row(np.ones((25, 3))) + "\n" + "1 2 3\n")
    with pytest.raises(KinectFileError, match=rf"bad.txt: line 2: 3 numbers, a Kinect v2 row has {ROW_VALUES}.*fix"):
        read_kinect_file(bad)
    empty = tmp_path / "empty.txt"
    empty.write_text("\n\n")
    with pytest.raises(KinectFileError, match="empty.txt: no frames; fix"):
        read_kinect_file(empty)
    with pytest.raises(KinectFileError, match="rate_hz"):
        read_kinect_file(bad, rate_hz=0.0)
    recording = read_kinect_file(io.StringIO(_row(np.ones((25, 3)))), name="one")
    with pytest.raises(KinectFileError, match="4×4"):
        recording.canonical(0, np.eye(3))
