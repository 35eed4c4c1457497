"""What the host hands the game: the capture the rig calibrates from, the simulator's switches, the recording tap."""
import doctest
import importlib
from pathlib import Path

import pytest

from game.app import AppOptions
from host import build_inputs
from input_plugins.capture import SimulatedCapture, StreamCapture
from input_plugins.recording import read_recording
from tests.conftest import ROOT


@pytest.mark.parametrize("name", ["input_plugins.capture.simulated", "input_plugins.capture.stream",
                                  "input_plugins.capture.controls", "game.calibration_service"])
def test_docstring_examples_run(name):
    failures, tried = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert failures == 0 and tried > 0


def test_the_simulated_rig_calibrates_from_the_simulated_tracker_and_has_a_simulated_patient():
    inputs = build_inputs(AppOptions(autoplay=True))
    session = inputs.calibration.open("demo", seconds=1.0, trials=1)
    assert isinstance(session.capture, SimulatedCapture) and session.trial_s == 1.0
    session.close()
    simulator = inputs.simulator
    assert simulator is not None and simulator.connected
    simulator.unplug()
    assert not simulator.connected
    simulator.plug()
    simulator.walking_speed_kmh = 0.0
    assert simulator.walking_speed_kmh == 0.0


def test_a_rig_with_a_marker_source_calibrates_from_its_stream():
    inputs = build_inputs(AppOptions(rig=ROOT / "rigs" / "natnet_twin.yaml", fixed_dt_s=1 / 30))
    assert inputs.simulator is None and inputs.calibration.source == "marker_source"
    session = inputs.calibration.open("demo", seconds=2.0, trials=1)
    assert isinstance(session.capture, StreamCapture) and session.capture.frames == 120   # 60 Hz until measured
    session.close()


def test_a_connected_game_has_no_simulated_patient_to_switch():
    inputs = build_inputs(AppOptions(connect="127.0.0.1:5999", fixed_dt_s=1 / 30))
    assert inputs.simulator is None and inputs.calibration.source == "simulated tracker"


def test_the_session_recording_taps_the_graph(tmp_path: Path):
    inputs = build_inputs(AppOptions(autoplay=True))
    recorder = inputs.record_input(tmp_path / "input.mgrec")
    inputs.graph.open()
    for _ in range(30):
        inputs.clock.advance(1 / 30)
        inputs.graph.poll()
    inputs.graph.close()
    recorder.close()
    samples, dropped = read_recording(tmp_path / "input.mgrec")
    assert dropped == 0 and "gait.speed_kmh" in {s.stream for s in samples}
