"""A sensor placed in the rig from a calibration walk both it and a placed neighbour recorded (reference 5.4.1)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from input_plugins.devices.markerless.cells import lab_from_sensor
from input_plugins.devices.markerless.place import PlaceError, main, place, pose_of, set_cell_pose
from mocap.markerless.csv_io import write_long_csv
from mocap.markerless.simulate.scenarios import TUNING_SEEDS, calibration_walk

RIG = """# a lab of two sensors
schema: 1
graph:
  type: bus
  inputs:
    - type: markerless_root
      tree:
        - cell: left          # placed by tape measure
          type: simulated_depth_sensor
          position_m: {a_position}
          yaw_deg: {a_yaw}
          pitch_deg: {a_pitch}
        - cell: right         # to be placed
          type: simulated_depth_sensor
          yaw_deg: 0          # a guess
"""


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    scenario = calibration_walk(TUNING_SEEDS[0], seconds_per_pair=12.0)
    a, b = scenario.sensors[:2]
    recorded = {a.name: [], b.name: []}
    for frame in scenario.run():
        for name in recorded:
            recorded[name].append(frame.messages[name])
    folder = tmp_path_factory.mktemp("walk")
    paths = []
    for sensor in (a, b):
        seen = [m for m in recorded[sensor.name] if len(m.people) == 1]
        path = folder / f"{sensor.name}.csv"
        write_long_csv(path, np.array([m.time_s for m in seen]), np.array([m.people[0].positions_m for m in seen]),
                       np.array([m.people[0].confidence for m in seen]))
        paths.append(path)
    return a, b, paths


def _rig(tmp_path, sensor):
    pose = pose_of(sensor.sensor_to_lab)
    path = tmp_path / "lab.yaml"
    path.write_text(RIG.format(a_position=pose["position_m"], a_yaw=pose["yaw_deg"], a_pitch=pose["pitch_deg"]))
    return path


def test_the_neighbour_is_placed_within_3_cm_and_2_degrees_and_written_keeping_the_comments(walk, tmp_path):
    a, b, (csv_a, csv_b) = walk
    rig = _rig(tmp_path, a)
    before = rig.read_text()
    out = place(rig, "left", csv_a, "right", csv_b, write=True)
    assert out["written"] and out["before"]["yaw_deg"] == 0
    text = rig.read_text()
    assert "# placed by tape measure" in text and "# to be placed" in text and text.startswith("# a lab")
    assert (tmp_path / "lab.yaml.previous").read_text() == before
    entry = yaml.safe_load(text)["graph"]["inputs"][0]["tree"][1]
    placed = lab_from_sensor(entry["position_m"], entry["yaw_deg"], entry["pitch_deg"])
    assert np.linalg.norm(placed[:3, 3] - b.sensor_to_lab[:3, 3]) < 0.03
    cos = (np.trace(placed[:3, :3].T @ b.sensor_to_lab[:3, :3]) - 1) / 2
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 2.0
    assert abs(out["after"]["roll_deg"]) < 2.0


def test_without_write_the_rig_is_untouched_and_the_command_prints_json(walk, tmp_path, capsys):
    a, _, (csv_a, csv_b) = walk
    rig = _rig(tmp_path, a)
    before = rig.read_text()
    assert main([str(rig), "left", str(csv_a), "right", str(csv_b)]) == 0
    assert rig.read_text() == before
    assert '"after"' in capsys.readouterr().out


def test_bad_input_names_the_file_and_the_fix(walk, tmp_path, capsys):
    a, _, (csv_a, csv_b) = walk
    rig = _rig(tmp_path, a)
    with pytest.raises(PlaceError, match=r"lab.yaml: no cell named 'middle'.*cells: left, right"):
        place(rig, "left", csv_a, "middle", csv_b)
    unplaced = tmp_path / "unplaced.yaml"
    unplaced.write_text(rig.read_text().replace("position_m:", "where:"))
    with pytest.raises(PlaceError, match="'left' needs position_m"):
        place(unplaced, "left", csv_a, "right", csv_b)
    empty = tmp_path / "empty.csv"
    empty.write_text("time_s,joint,x_m,y_m,z_m,confidence\n")
    assert main([str(rig), "left", str(csv_a), "right", str(empty)]) == 2
    assert "empty.csv" in capsys.readouterr().err


def test_pose_keys_are_replaced_in_place_or_added_under_the_type():
    text = "  - cell: k\n    type: x\n    pitch_deg: 5   # tilted\n  - cell: other\n    yaw_deg: 3\n"
    out = set_cell_pose(text, "k", {"position_m": [1, 2, 3], "yaw_deg": 90, "pitch_deg": -4})
    assert out.splitlines() == ["  - cell: k", "    type: x", "    position_m: [1.0, 2.0, 3.0]", "    yaw_deg: 90.0",
                                "    pitch_deg: -4.0   # tilted", "  - cell: other", "    yaw_deg: 3"]
    with pytest.raises(PlaceError, match="block style"):
        set_cell_pose("tree: [{cell: k}]\n", "k", {"position_m": [0, 0, 0], "yaw_deg": 0, "pitch_deg": 0})
