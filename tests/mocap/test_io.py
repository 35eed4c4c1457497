"""Marker files: round trips, units, and a clear message for each kind of bad file."""
import numpy as np
import pytest

from mocap.io import MocapInputError, read_points, write_c3d, write_trc


def _points():
    points = np.arange(5 * 2 * 3, dtype=float).reshape(5, 2, 3) + 1.0
    points[2, 1] = np.nan
    return points


def test_c3d_round_trip_keeps_missing_markers_missing(tmp_path):
    write_c3d(tmp_path / "a.c3d", ["A", "B"], _points(), 100.0)
    data = read_points(tmp_path / "a.c3d")
    assert data.rate_hz == 100.0 and data.labels == ["A", "B"]
    assert np.isnan(data.points_mm[2, 1]).all()
    assert np.allclose(data.points_mm[0], _points()[0])


def test_trc_round_trip(tmp_path):
    write_trc(tmp_path / "a.trc", ["A", "B"], _points(), 60.0)
    data = read_points(tmp_path / "a.trc")
    assert data.rate_hz == 60.0 and data.labels == ["A", "B"]
    assert np.isnan(data.points_mm[2, 1]).all()
    assert np.allclose(data.points_mm[4], _points()[4], atol=1e-3)


def test_trc_in_metres_is_scaled_to_millimetres(tmp_path):
    write_trc(tmp_path / "m.trc", ["A", "B"], _points(), 60.0)
    text = (tmp_path / "m.trc").read_text().replace("\tmm\t", "\tm\t", 1)
    (tmp_path / "m.trc").write_text(text)
    assert np.allclose(read_points(tmp_path / "m.trc").points_mm[0], _points()[0] * 1000, atol=1)


@pytest.mark.parametrize("name, content, words", [
    ("trial.csv", "a,b\n1,2\n", "C3D or TRC"),
    ("trial.c3d", "this is not a c3d file", "not a readable C3D"),
    ("trial.trc", "hello\n", "PathFileType"),
])
def test_bad_files_say_what_is_wrong(tmp_path, name, content, words):
    (tmp_path / name).write_text(content)
    with pytest.raises(MocapInputError, match=words) as caught:
        read_points(tmp_path / name)
    assert name in str(caught.value)


def test_unknown_units_are_refused_with_the_fix(tmp_path):
    write_trc(tmp_path / "u.trc", ["A", "B"], _points(), 60.0)
    text = (tmp_path / "u.trc").read_text().replace("\tmm\t", "\tfurlongs\t", 1)
    (tmp_path / "u.trc").write_text(text)
    with pytest.raises(MocapInputError, match="millimetres"):
        read_points(tmp_path / "u.trc")


def test_missing_file():
    with pytest.raises(MocapInputError, match="no such file"):
        read_points("/nonexistent/trial.c3d")


def test_real_vicon_trial_reads_in_millimetres(shared_data):
    data = read_points(shared_data / "mocap" / "pycgm_Test_Static_trial.c3d")
    assert data.rate_hz == 120.0 and data.labels[:2] == ["LFHD", "RFHD"]
    assert 1000 < np.nanmax(data.points_mm[:, :39, 2]) < 2000    # a standing adult's head, in mm


def test_model_outputs_declared_by_the_c3d_are_not_read_as_markers(tmp_path):
    """An exported Vicon trial stores joint angles as "points"; degrees read as millimetres would be markers
    jumping about the origin."""
    import ezc3d
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [60.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("A", "LKneeAngles", "B", "CentreOfMass")
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d.add_parameter("POINT", "ANGLES", ["LKneeAngles"])
    c3d.add_parameter("POINT", "MODELED_MARKERS", ["CentreOfMass"])
    c3d.add_parameter("POINT", "TYPE_GROUPS", ["ANGLES", "ANGLE", "MODELED_MARKERS", "MODELED_MARKER"])
    points = np.ones((4, 4, 5))
    points[:3, 2] = 7.0
    c3d["data"]["points"] = points
    c3d.write(str(tmp_path / "modelled.c3d"))
    data = read_points(tmp_path / "modelled.c3d")
    assert data.labels == ["A", "B"] and data.not_markers == ("LKneeAngles", "CentreOfMass")
    assert data.points_mm.shape == (5, 2, 3) and np.all(data.points_mm[:, 1] == 7.0)


def test_real_vicon_movement_trial_leaves_out_its_angles_forces_and_powers(shared_data):
    data = read_points(shared_data / "mocap" / "pycgm_Test_Movement_trial.c3d")
    assert "LKneeAngles" in data.not_markers and "CentreOfMass" in data.not_markers
    assert not any(label.endswith(("Angles", "Moment", "Power", "Force")) for label in data.labels)
    assert data.labels[:3] == ["LBHD", "T10", "CLAV"] and data.points_mm.shape[1] == len(data.labels)
