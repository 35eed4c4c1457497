"""The output thread's rules, one turn at a time on a stepped clock (`HapticOutput.step`)."""
import threading
import time

import pytest

from haptics import HapticOutput, OutputConfigError, TactorCommand
from haptics.devices.base import DeviceError
from haptics.devices.simulated import SimulatedHaptics
from haptics.modes.saltation import saltation_commands
from haptics.rig_output import output_from_config
from haptics.safety import release_stop, request_stop
from tests.haptics.helpers import wait_for


class Clock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture
def rig(tmp_path):
    clock = Clock()
    out = output_from_config([{"type": "simulated_haptics", "name": "sleeve", "tactors": 12},
                                    {"type": "simulated_haptics", "name": "vest", "tactors": 8, "max_duty": 0.5}],
                                   "test.yaml", clock=clock, run_folder=tmp_path)
    sent = []
    out.on_command = lambda *row: sent.append(row)
    out.start(thread=False)
    yield out, clock, sent
    out.close()


def at(out, clock, t):
    clock.t = t
    out.step()
    return out.state()


def test_a_saltation_stroke_turns_each_tactor_on_at_its_time(rig):
    out, clock, sent = rig
    out.submit(saltation_commands("sleeve", "distal", 0.6, 0.5, start_s=101.0, t_pulse_ms=100))
    assert at(out, clock, 100.5)["sleeve"] == [0.0] * 12
    assert at(out, clock, 101.0)["sleeve"][0] == 1.0
    assert at(out, clock, 101.1)["sleeve"][0] == 0.0
    assert at(out, clock, 101.55)["sleeve"][4] == 1.0
    assert at(out, clock, 102.1)["sleeve"][8] == 1.0
    assert [(row[1], row[2], row[5]) for row in sent] == [("sleeve", 0, "saltation"), ("sleeve", 4, "saltation"),
                                                           ("sleeve", 8, "saltation")]
    assert out.step(101.0) >= 101.0            # the thread is told when the next change is due


def test_the_next_wake_is_the_next_pulse_edge(rig):
    out, clock, _ = rig
    out.submit([TactorCommand("sleeve", 3, 0.5, 40.0, "cue", start_s=100.2)])
    clock.t = 100.0
    assert out.step() == pytest.approx(100.05)        # the stop-flag poll comes first
    clock.t = 100.19
    assert out.step() == pytest.approx(100.2)


def test_all_off_is_immediate_and_forgets_pending_pulses(rig):
    out, clock, _ = rig
    out.submit([TactorCommand("sleeve", t, 1.0, 5000.0, "test") for t in range(12)])
    assert at(out, clock, 100.0)["sleeve"] == [1.0] * 12
    out.submit([TactorCommand("sleeve", 0, 1.0, 100.0, "test", start_s=101.0)])
    out.all_off("sensor lost")
    assert out.state()["sleeve"] == [0.0] * 12
    assert out.device("sleeve").levels == [0.0] * 12
    assert at(out, clock, 101.01)["sleeve"] == [0.0] * 12
    assert out.stats()["last_all_off"] == "sensor lost"


def test_a_stuck_frame_loop_turns_everything_off_until_the_next_submit(rig):
    out, clock, _ = rig
    out.heartbeat(0.0)
    out.submit([TactorCommand("sleeve", 1, 0.7, 10_000.0, "guidance")])
    assert at(out, clock, 100.2)["sleeve"][1] == 0.7
    assert at(out, clock, 100.26)["sleeve"][1] == 0.0          # 0.26 s without a heartbeat
    assert out.stats()["stalls"] == 1 and out.stats()["stalled"]
    assert at(out, clock, 100.5)["sleeve"][1] == 0.0
    out.submit([TactorCommand("sleeve", 1, 0.7, 100.0, "guidance")])
    assert at(out, clock, 100.51)["sleeve"][1] == 0.7
    assert not out.stats()["stalled"]


def test_heartbeats_keep_it_going(rig):
    out, clock, _ = rig
    out.submit([TactorCommand("sleeve", 1, 0.7, 10_000.0, "guidance")])
    for k in range(50):
        clock.t = 100.0 + k / 60
        out.heartbeat(clock.t)
        out.step()
    assert out.state()["sleeve"][1] == 0.7 and out.stats()["stalls"] == 0


def test_intensity_and_duty_limits(tmp_path):
    clock = Clock()
    out = output_from_config([{"type": "simulated_haptics", "name": "s", "tactors": 2, "max_intensity": 0.8,
                                     "max_intensity_per_tactor": {1: 0.3}, "max_duty": 0.5}], "t.yaml",
                                   clock=clock, run_folder=tmp_path)
    out.start(thread=False)
    out.submit([TactorCommand("s", 0, 1.0, 3000.0, "test"), TactorCommand("s", 1, 1.0, 3000.0, "test")])
    assert at(out, clock, 100.0)["s"] == [0.8, 0.3]
    assert at(out, clock, 100.49)["s"] == [0.8, 0.3]
    assert at(out, clock, 100.5)["s"] == [0.0, 0.0]            # half of the last second used
    assert at(out, clock, 101.2)["s"] == [0.0, 0.0]
    assert at(out, clock, 101.26)["s"] == [0.8, 0.3]           # a quarter left the window
    assert out.stats()["duty_limited"] == 2
    sent = []
    out.on_command = lambda *row: sent.append(row)
    at(out, clock, 101.8)                                     # used its share again: held off
    out.submit([TactorCommand("s", 0, 0.6, 100.0, "cue")])    # a pulse while held: recorded as what the skin got
    at(out, clock, 101.81)
    assert out.state()["s"][0] == 0.0 and [(row[2], row[3], row[5]) for row in sent] == [(0, 0.0, "cue")]
    out.close()


def test_a_newer_guidance_command_replaces_the_older(rig):
    out, clock, sent = rig
    out.submit([TactorCommand("sleeve", 2, 0.9, 150.0, "guidance")])
    at(out, clock, 100.0)
    clock.t = 100.016
    out.submit([TactorCommand("sleeve", 2, 0.4, 150.0, "guidance")])
    assert at(out, clock, 100.016)["sleeve"][2] == 0.4
    clock.t = 100.032
    out.submit([TactorCommand("sleeve", 2, 0.0, 150.0, "guidance")])      # arrived: stop
    assert at(out, clock, 100.032)["sleeve"][2] == 0.0
    assert [row[3] for row in sent] == [0.9, 0.4]


def test_a_lost_device_is_reopened_with_backoff_and_the_others_go_on(rig):
    out, clock, _ = rig
    sleeve = out.device("sleeve")
    assert isinstance(sleeve, SimulatedHaptics)
    sleeve.fail_next_send = True
    out.submit([TactorCommand("sleeve", 0, 0.5, 100.0, "cue"), TactorCommand("vest", 0, 0.5, 100.0, "cue")])
    state = at(out, clock, 100.0)
    assert out.stats()["lost"] == ["sleeve"] and state["vest"][0] == 0.5
    at(out, clock, 100.4)
    assert out.stats()["reopen_attempts"]["sleeve"] == 0
    at(out, clock, 100.51)                                   # BACKOFF_START_S later
    assert out.stats()["lost"] == [] and out.stats()["reopen_attempts"]["sleeve"] == 1


class Unplugged(SimulatedHaptics):
    """A device that is not there for its first ``absent`` opens."""

    def __init__(self, absent):
        super().__init__("sleeve", 4)
        self.absent, self.opens = absent, []

    def open(self):
        self.opens.append(self.clock())
        if len(self.opens) <= self.absent:
            raise DeviceError("sleeve: not plugged in")
        super().open()


def test_the_reopen_backoff_doubles_to_its_ceiling_and_resets(tmp_path, monkeypatch):
    clock = Clock()
    sleeve = Unplugged(absent=7)
    monkeypatch.setattr(sleeve, "clock", clock)
    out = HapticOutput([sleeve, SimulatedHaptics("vest", 2)], clock=clock, run_folder=tmp_path)
    out.start(thread=False)
    for k in range(4000):                                  # 40 s in 10 ms turns
        clock.t = 100.0 + k / 100
        out.step()
    # the first open at 100, then 0.5, 1, 2, 4, 8, 8, 8 s apart (input_plugins/node.py's backoff)
    gaps = [round(b - a, 2) for a, b in zip(sleeve.opens, sleeve.opens[1:], strict=False)]
    assert gaps == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0, 8.0]
    assert out.stats()["lost"] == [] and out.stats()["reopen_attempts"]["sleeve"] == 7
    assert out._states["sleeve"].backoff_s == 0.5          # found: the next loss starts over
    out.close()


def test_a_reopen_that_hangs_does_not_hold_up_the_other_devices(tmp_path):
    release = threading.Event()

    class Hanging(SimulatedHaptics):
        def open(self):
            if self.name == "sleeve" and self.is_open is False and getattr(self, "tried", False):
                release.wait(30)                           # a port that never answers its handshake
                raise DeviceError("sleeve: no answer")
            self.tried = True
            if self.name == "sleeve":
                raise DeviceError("sleeve: not plugged in")
            super().open()

    out = HapticOutput([Hanging("sleeve", 4), Hanging("vest", 4)], run_folder=tmp_path)
    with out:
        state = out._states["sleeve"]
        assert wait_for(lambda: state.reopening is not None)          # the reopen is under way, in its thread
        out.submit([TactorCommand("vest", 2, 0.5, 60_000.0, "test")])
        assert wait_for(lambda: out.device("vest").levels[2] == 0.5)  # while it hangs, the vest buzzes
        assert state.reopening is not None and out.stats()["lost"] == ["sleeve"]
        release.set()
        assert wait_for(lambda: state.reopening is None)
    assert out.device("vest").levels == [0.0] * 4


def test_bad_commands_are_counted_not_raised(rig):
    out, clock, _ = rig
    out.submit([TactorCommand("arm", 0, 0.5, 10.0, "cue"), TactorCommand("vest", 8, 0.5, 10.0, "cue")])
    at(out, clock, 100.0)
    assert out.stats()["rejected"] == 2


def test_a_full_inbox_drops_and_counts(tmp_path):
    out = output_from_config([{"type": "simulated_haptics"}], "t.yaml", queue_size=5, clock=Clock(),
                                   run_folder=tmp_path)
    out.submit([TactorCommand("simulated_haptics", 0, 0.5, 10.0, "cue")] * 8)
    assert out.stats()["dropped"] == 3 and out.stats()["pending"] == 5


def test_the_emergency_stop_flag_stops_and_refuses_until_released(rig, tmp_path):
    out, clock, _ = rig
    out.submit([TactorCommand("sleeve", 0, 0.5, 10_000.0, "cue")])
    assert at(out, clock, 100.0)["sleeve"][0] == 0.5
    request_stop("therapist at the desk", tmp_path)
    assert at(out, clock, 100.06)["sleeve"][0] == 0.0
    out.submit([TactorCommand("sleeve", 0, 0.5, 100.0, "cue")])
    assert at(out, clock, 100.07)["sleeve"][0] == 0.0
    assert out.stats()["stopped"] == "therapist at the desk" and out.stats()["refused_stopped"] == 1
    release_stop(tmp_path)
    at(out, clock, 100.2)
    out.submit([TactorCommand("sleeve", 0, 0.5, 100.0, "cue")])
    assert at(out, clock, 100.21)["sleeve"][0] == 0.5


def test_config_errors_name_the_file_and_the_fix():
    with pytest.raises(OutputConfigError, match=r"rigs/x.yaml: outputs\[0\].type 'buzzer' is not a haptic device"):
        output_from_config([{"type": "buzzer"}], "rigs/x.yaml")
    with pytest.raises(OutputConfigError, match="max_duty 1.5 must be a fraction"):
        output_from_config([{"type": "simulated_haptics", "max_duty": 1.5}], "rigs/x.yaml")
    for process in (False, True):
        with pytest.raises(OutputConfigError, match=r"rigs/x.yaml: outputs: haptic devices named twice"):
            output_from_config([{"type": "simulated_haptics"}, {"type": "simulated_haptics"}], "rigs/x.yaml",
                                     process=process)
        with pytest.raises(OutputConfigError, match=r"rigs/x.yaml: outputs\[1\] must be a mapping"):
            output_from_config([{"type": "simulated_haptics"}, None], "rigs/x.yaml", process=process)
    with pytest.raises(OutputConfigError, match=r"outputs\[0\] \(simulated_haptics\): history -1 must be within"):
        output_from_config([{"type": "simulated_haptics", "history": -1}], "rigs/x.yaml")
    with pytest.raises(OutputConfigError, match=r"outputs\[0\] \(thirdspace_vest\): key_index 999 must be within"):
        output_from_config([{"type": "thirdspace_vest", "key_index": 999}], "rigs/x.yaml")
    with pytest.raises(OutputConfigError, match=r"refire_ms -5.0 must be within"):
        output_from_config([{"type": "thirdspace_vest", "refire_ms": -5}], "rigs/x.yaml")


def test_the_thread_runs_and_close_turns_everything_off(tmp_path):
    out = output_from_config([{"type": "simulated_haptics", "name": "sleeve"}], "t.yaml", run_folder=tmp_path)
    with out:
        out.submit([TactorCommand("sleeve", 5, 0.6, 60_000.0, "test")])
        sim = out.device("sleeve")
        for _ in range(2000):
            if sim.levels[5] == 0.6:
                break
            time.sleep(0.005)
        assert sim.levels[5] == 0.6
    assert sim.levels == [0.0] * 12 and not any(tmp_path.glob("output-*.json"))
