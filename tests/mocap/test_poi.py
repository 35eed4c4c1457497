"""Points of interest, virtual marker sets, the body frame, and left and right told apart by calibration."""
import numpy as np
import pytest

from mocap.calibrate.pipeline import calibrate
from mocap.io import PointData
from mocap.poi import MARKER_SETS, add_virtual_marker_set, body_frame, reference_position, standard_pois
from mocap.simulate.live import LAB
from mocap.simulate.trial import simulate_trial
from mocap.simulate.truth import truth_skeleton
from mocap.skeleton import load_skeleton


def test_virtual_markers_sit_where_their_names_say(tmp_path):
    trial = simulate_trial(seed=61, seconds=0.2)
    skeleton = truth_skeleton(trial.body, trial.layout)
    for name in MARKER_SETS:
        add_virtual_marker_set(skeleton, name)
    skeleton.save(tmp_path / "s.yaml")
    again = load_skeleton(tmp_path / "s.yaml")
    poi = {p.name: p for p in again.points_of_interest}
    assert poi["LASI"].marker_set == "helen_hayes" and poi["C7"].marker_set == "upper_body"
    where = {name: reference_position(again, p.segment) + p.position_mm for name, p in poi.items()}
    assert where["LASI"][1] > 0 > where["RASI"][1]                  # left is +y in the simulator
    assert where["LASI"][0] > where["SACR"][0]                      # the front of the pelvis is forward
    assert where["LHEE"][2] < where["LANK"][2] < where["LKNE"][2]
    assert where["LFHD"][2] > where["C7"][2]
    with pytest.raises(ValueError, match="helen_hayes"):
        add_virtual_marker_set(again, "plug_in_gait_full")


def test_standard_pois_include_joints_heels_and_shoulder_tops():
    trial = simulate_trial(seed=62, seconds=0.2)
    names = {p.name for p in standard_pois(truth_skeleton(trial.body, trial.layout))}
    assert {"wrist_l", "ankle_r", "heel_l", "heel_r", "shoulder_top_l", "neck"} <= names


def test_calibration_names_left_and_right_legs_by_their_side():
    trial = simulate_trial(seed=23, motion="gym", seconds=10.0, artefacts=LAB)
    result = calibrate(PointData(None, trial.rate_hz, [], trial.points_mm))
    assert result.ok and result.skeleton.template == "full_body"
    forward, left, up = body_frame(result.skeleton)
    assert np.allclose(left, [0, 1, 0], atol=0.05) and np.allclose(up, [0, 0, 1], atol=0.05)
    for side, sign in (("l", 1), ("r", -1)):
        for bone in ("thigh", "foot", "upper_arm", "hand"):
            assert sign * reference_position(result.skeleton, f"{bone}_{side}")[1] > 40
