"""Horn alignment and the skeleton file."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.horn import align, align_about
from mocap.skeleton import Marker, Segment, Skeleton, SkeletonFileError, load_skeleton


def test_align_recovers_many_poses_at_once():
    rng = np.random.default_rng(0)
    model = rng.normal(size=(50, 4, 3)) * 100
    turns = Rotation.random(50, random_state=2)
    seen = np.stack([turns[i].apply(model[i]) for i in range(50)]) + rng.normal(size=(50, 1, 3)) * 500
    rotation, translation = align(model, seen)
    assert np.allclose(rotation, turns.as_matrix(), atol=1e-9)
    back = np.einsum("nij,npj->npi", rotation, model) + translation[:, None]
    assert np.allclose(back, seen, atol=1e-6)


def test_zero_weights_leave_a_point_out():
    model = np.array([[[0, 0, 0], [100, 0, 0], [0, 100, 0], [0, 0, 100.0]]])
    seen = model.copy()
    seen[0, 3] += 500.0                               # a wrong point
    rotation, _ = align(model, seen, np.array([[1, 1, 1, 0.0]]))
    assert np.allclose(rotation[0], np.eye(3), atol=1e-9)


def test_align_about_a_pivot_never_reflects():
    model = np.array([[[100, 0, 0], [0, 50, 0]]], float)
    mirrored = model * [[[-1, 1, 1]]]
    rotation = align_about(model, mirrored)
    assert np.linalg.det(rotation[0]) == pytest.approx(1.0)


def _skeleton():
    return Skeleton([Segment("torso", None, None, [Marker("t1", np.array([1.0, 2, 3]))]),
                     Segment("arm", "torso", np.array([0, 150.0, 300]), [Marker("a1", np.array([0, 80.0, 0]))],
                             280.0)], calibration={"error_mm2": 12.5})


def test_skeleton_round_trip(tmp_path):
    _skeleton().save(tmp_path / "s.yaml")
    loaded = load_skeleton(tmp_path / "s.yaml")
    assert loaded.marker_names == ["t1", "a1"]
    assert np.allclose(loaded.segment("arm").joint_offset_mm, [0, 150, 300])
    assert loaded.calibration["error_mm2"] == 12.5


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace("version: 1", "version: 7"), "version 7"),
    (lambda t: t.replace("parent: torso", "parent: leg"), "parent 'leg'"),
    (lambda t: t.replace("name: a1", "name: t1"), "appears twice"),
    (lambda t: t.replace("format: magupta-skeleton", "format: other"), "not a skeleton file"),
    (lambda t: t + "\n  - [unclosed", "not valid YAML"),
])
def test_bad_skeleton_files_name_the_field(tmp_path, edit, words):
    _skeleton().save(tmp_path / "s.yaml")
    path = tmp_path / "s.yaml"
    path.write_text(edit(path.read_text()))
    with pytest.raises(SkeletonFileError, match=words) as caught:
        load_skeleton(path)
    assert str(path) in str(caught.value)


def test_a_marker_position_must_be_three_numbers(tmp_path):
    _skeleton().save(tmp_path / "s.yaml")
    path = tmp_path / "s.yaml"
    path.write_text(path.read_text().replace("position: [0.0, 80.0, 0.0]", "position: [0.0, 80.0]"))
    with pytest.raises(SkeletonFileError, match=r"segments\[1\]\.markers\[0\]\.position"):
        load_skeleton(path)


def test_hand_written_layout_with_marker_names_only(tmp_path):
    path = tmp_path / "layout.yaml"
    path.write_text("format: magupta-skeleton\nversion: 1\nsegments:\n  - {name: torso, parent: null, "
                    "markers: [C7, STRN]}\n  - {name: head, parent: torso, markers: [LFHD]}\n")
    loaded = load_skeleton(path)
    assert loaded.marker_names == ["C7", "STRN", "LFHD"] and loaded.segments[0].markers[0].position_mm is None
