"""The markerless cells behind one protocol: simulated depth sensor, Kinect recording, live Kinect, webcam."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from input_plugins.devices.markerless import wire
from input_plugins.devices.markerless.cells import CELL_TYPES, KinectLiveCell, lab_from_sensor, make_cell, truth_rows
from input_plugins.devices.markerless.measure import measure
from input_plugins.devices.markerless.process import InProcessChild
from tests.input_plugins.markerless_helpers import kinect_file

KERAAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "kinect" / \
    "keraal_G3-Kinect-RTK-P1T1-Unknown-C-0.txt"


def test_every_cell_kind_is_known_and_an_unknown_option_is_named():
    assert set(CELL_TYPES) == {"simulated_depth_sensor", "kinect_recording", "kinect_live", "webcam"}
    with pytest.raises(ValueError, match="cell w: unknown option 'resolution' for webcam; known: anchor, camera"):
        make_cell({"cell": "w", "type": "webcam", "resolution": 720})
    with pytest.raises(ValueError, match="position_m must be"):
        make_cell({"cell": "k", "type": "kinect_recording", "position_m": "here"})


def test_the_sensor_convention_x_along_the_view_yaw_about_z_pitch_up():
    facing_back = lab_from_sensor([3.0, 0.0, 1.3], 180.0, 0.0)
    assert np.allclose(facing_back @ [2.0, 0.0, 0.0, 1.0], [1.0, 0.0, 1.3, 1.0])
    tilted_down = lab_from_sensor([0.0, 0.0, 1.0], 0.0, -30.0)
    assert (tilted_down @ [1.0, 0.0, 0.0, 1.0])[2] < 1.0


def test_a_simulated_depth_sensor_cell_sees_the_people_of_its_trigger():
    from mocap.markerless.simulate.world import LabPatient
    from mocap.simulate.live import BodyState
    cell = make_cell({"cell": "k", "type": "simulated_depth_sensor", "position_m": [3.0, 0.0, 1.3],
                      "yaw_deg": 180.0, "pitch_deg": -5.0, "seed": 4})
    assert cell.sensor.pose.pitch_deg == 5.0              # the simulator counts down as positive; rigs, up
    patient = LabPatient(0)
    patient.set_state(BodyState(), 0.0)
    people = []
    for frame in range(20):                               # the tracker acquires a user after 0.3 s in view
        trigger = {"frame": frame, "time_s": frame / 30, "people": [{"id": 0, "positions_m":
                                                                      truth_rows(patient.truth_joints(frame / 30))}]}
        message = cell.observe(trigger)
        assert message is not None and message.cell == "k" and message.frame == frame
        people.append(len(message.people))
    assert people[0] == 0 and people[-1] == 1
    pelvis = message.people[0].joint("pelvis")
    assert pelvis is not None and np.linalg.norm(pelvis[0][:2]) < 0.15       # in the lab, on the treadmill
    assert not cell.observe({"frame": 20, "time_s": 20 / 30, "people": []}).people    # nobody: an empty pose


def test_a_kinect_recording_replays_on_the_graphs_clock_and_ends_empty_without_loop(tmp_path):
    path = str(kinect_file(tmp_path / "k.txt", frames=10))
    looped = make_cell({"cell": "k", "type": "kinect_recording", "path": path, "position_m": [3.0, 0.0, 1.0]})
    once = make_cell({"cell": "k", "type": "kinect_recording", "path": path, "loop": False})
    start_s = 100.0                                      # the first trigger is the recording's start
    shown = [looped.observe({"frame": f, "time_s": start_s + f / 30}) for f in (0, 1, 10, 11)]
    assert [m.frame for m in shown] == [0, 1, 10, 11] and [m.time_s for m in shown][0] == start_s
    first = shown[0].people[0].positions_m
    assert np.allclose(shown[2].people[0].positions_m, first, equal_nan=True)     # frame 10 of 10: looped to 0
    once.observe({"frame": 0, "time_s": 0.0})
    assert once.observe({"frame": 12, "time_s": 12 / 30}).people == []
    with pytest.raises(ValueError, match="cell k: .*line 1: 3 numbers"):
        (tmp_path / "bad.txt").write_text("1 2 3\n")
        make_cell({"cell": "k", "type": "kinect_recording", "path": str(tmp_path / "bad.txt")})


@pytest.mark.skipif(not KERAAL.is_file(), reason="../shared/data/kinect (KERAAL) is not here")
def test_a_keraal_recording_placed_automatically_stands_over_the_origin():
    cell = make_cell({"cell": "keraal", "type": "kinect_recording", "path": str(KERAAL), "auto_placement": True})
    message = cell.observe({"frame": 0, "time_s": 0.0})
    pelvis = message.people[0].joint("pelvis")
    assert pelvis is not None and np.linalg.norm(pelvis[0][:2]) < 0.3 and 0.3 < pelvis[0][2] < 1.3
    person = message.people[0]
    assert -0.05 < float(np.nanmin(person.positions_m[person.seen(), 2])) < 0.15      # the feet on the floor


def test_the_live_kinect_says_precisely_what_is_missing():
    status = KinectLiveCell.probe()
    assert status.startswith(("unavailable", "usable"))
    if status.startswith("unavailable"):
        child = InProcessChild({"role": "cell", "cell": "femto", "type": "kinect_live"})
        (message,) = [wire.decode(m) for m in child.receive()]
        assert message["kind"] == "error" and message["message"].startswith("cell femto: kinect_live unavailable")


def test_a_webcam_cell_without_a_camera_says_so():
    child = InProcessChild({"role": "cell", "cell": "front", "type": "webcam", "device": "/dev/video_nothing_here"})
    (message,) = [wire.decode(m) for m in child.receive()]
    assert message["kind"] == "error" and message["message"], message


def test_cells_in_processes_at_30_hz_live_lose_nothing():
    # Counted, not timed: every trigger answered, every frame merged, nothing restarted.
    figures = measure(cells=3, rate_hz=30.0, seconds=2.0, progress=False)
    assert figures["frames_merged"] >= 30
    assert figures["frames_merged"] >= figures["frames_triggered"] - 2      # the last frames may be in flight
    assert figures["unanswered"] == 0 and figures["restarts"] == 0
