"""The long CSV: round trip, names from other joint sets, several people, interpolation, errors with line and fix."""
from __future__ import annotations

import numpy as np
import pytest

from mocap.markerless.csv_io import CellCsvError, read_long_csv, write_long_csv
from mocap.markerless.joints import INDEX, JOINTS

HEADER = "time_s,joint,x_m,y_m,z_m,confidence\n"


def test_round_trip_keeps_what_was_seen(tmp_path):
    rng = np.random.default_rng(0)
    times = np.arange(5) / 30
    positions = rng.normal(size=(5, len(JOINTS), 3))
    confidence = rng.choice([0.0, 0.5, 1.0], size=(5, len(JOINTS)))
    rows = write_long_csv(tmp_path / "c.csv", times, positions, confidence)
    assert rows == int((confidence > 0).sum())
    back = read_long_csv(tmp_path / "c.csv")
    p, c = back.people[0]
    seen = confidence > 0
    assert back.times_s == pytest.approx(times[seen.any(axis=1)], abs=1e-6)
    assert np.allclose(p[seen], positions[seen], atol=1e-5) and np.all(c[seen] == confidence[seen])
    assert np.isnan(p[~seen]).all() and (c[~seen] == 0).all()


def test_kinect_and_mediapipe_names_people_and_unknown_names(tmp_path):
    path = tmp_path / "k.csv"
    path.write_text("person,time_s,joint,x_m,y_m,z_m,confidence\n"
                    "0,0.0,SpineBase,0,0,0.9,1\n0,0.0,WristLeft,0.2,0.3,1.0,0.5\n"
                    "1,0.0,left_hip,2,0,1,1\n1,0.0,right_hip,2,-0.2,1,1\n1,0.0,HandTipLeft,1,1,1,1\n")
    cell = read_long_csv(path)
    assert sorted(cell.people) == [0, 1] and cell.ignored == []     # HandTipLeft is Kinect's, just unused
    assert cell.people[0][0][0, INDEX["pelvis"]].tolist() == [0, 0, 0.9]
    assert cell.people[1][0][0, INDEX["pelvis"]].tolist() == pytest.approx([2, -0.1, 1])
    message = cell.message_at(0.0)
    assert [p.person_id for p in message.people] == [0, 1]


def test_message_at_interpolates_and_knows_when_the_cell_was_off(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text(HEADER + "0.0,pelvis,0,0,1,1\n0.0,head,0,0,1.7,1\n0.1,pelvis,0.1,0,1,1\n"
                    "5.0,pelvis,1,0,1,1\n")
    cell = read_long_csv(path)
    m = cell.message_at(0.05, max_gap_s=0.15)
    assert m.people[0].joint("pelvis")[0].tolist() == pytest.approx([0.05, 0, 1])
    assert m.people[0].joint("head")[0].tolist() == [0, 0, 1.7]                # seen in the nearer frame only
    assert cell.message_at(2.0, max_gap_s=0.15) is None
    assert cell.message_at(5.0, max_gap_s=0.15).people[0].joint("pelvis")[0].tolist() == [1, 0, 1]


@pytest.mark.parametrize("text, line, words", [
    ("", 1, "empty"),
    ("time_s,joint,x_m,y_m,confidence\n", 1, "lacks z_m"),
    (HEADER + "0.0,pelvis,0,0,1\n", 2, "5 fields"),
    (HEADER + "soon,pelvis,0,0,1,1\n", 2, "time_s is 'soon'"),
    (HEADER + "0.0,pelvis,0,0,1,1\n0.0,pelvis,0,0,1,1\n", 3, "given twice (first on line 2)"),
    (HEADER + "0.0,pelvis,0,0,1,1.5\n", 2, "outside 0..1"),
    (HEADER + "0.0,pelvis,0,0,nan,1\n", 2, "z_m is 'nan'"),
    (HEADER + "0.0,,0,0,1,1\n", 2, "joint name is empty"),
    ("person," + HEADER.replace("\n", "") + "\nA,0.0,pelvis,0,0,1,1\n", 2, "not an integer"),
])
def test_bad_files_name_the_line_and_the_fix(tmp_path, text, line, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(CellCsvError) as caught:
        read_long_csv(path)
    message = str(caught.value)
    assert str(path) in message and words in message and "fix:" in message
    assert caught.value.line == line


def test_no_known_joint_names_and_a_missing_file(tmp_path):
    path = tmp_path / "odd.csv"
    path.write_text(HEADER + "0.0,tail,0,0,1,1\n")
    with pytest.raises(CellCsvError, match="no joint name is known"):
        read_long_csv(path)
    with pytest.raises(CellCsvError, match="cannot be read"):
        read_long_csv(tmp_path / "none.csv")


def test_an_empty_cell_is_a_recording_without_frames(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text(HEADER)
    cell = read_long_csv(path)
    assert len(cell.times_s) == 0 and cell.people == {} and cell.message_at(0.0) is None
