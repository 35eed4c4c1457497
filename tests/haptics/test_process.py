"""The output in a process of its own: the same calls, the heartbeat across the pipe, the choice of "auto"."""
from haptics import TactorCommand
from haptics.process import ProcessOutput
from haptics.rig_output import output_from_config
from tests.haptics.helpers import wait_for


def test_auto_puts_real_hardware_in_a_process_and_keeps_simulations_here():
    assert isinstance(output_from_config([{"type": "vibrotactor_board", "port": "/dev/ttyACM0"}], "r.yaml"),
                      ProcessOutput)
    assert not isinstance(output_from_config([{"type": "vibrotactor_board", "twin": True}], "r.yaml"),
                          ProcessOutput)
    assert not isinstance(output_from_config([{"type": "simulated_haptics"}], "r.yaml"), ProcessOutput)
    assert isinstance(output_from_config([{"type": "simulated_haptics"}], "r.yaml", process=True),
                      ProcessOutput)


def test_commands_records_heartbeat_and_stop_across_the_pipe(tmp_path):
    out = output_from_config([{"type": "vibrotactor_board", "name": "sleeve", "twin": True},
                                    {"type": "simulated_haptics", "name": "vest", "tactors": 8}], "r.yaml",
                                   process=True, run_folder=tmp_path)
    sent = []
    out.on_command = lambda *row: sent.append(row)
    out.start()
    try:
        out.submit([TactorCommand("vest", 3, 0.5, 60_000.0, "cue")])
        # the frame loop beats while it waits, so a slow machine cannot stall it before the pulse starts
        assert wait_for(lambda: (out.heartbeat(), out.state()["vest"][3] == 0.5)[1])
        assert wait_for(lambda: (out.heartbeat(), len(sent) == 1)[1])
        assert sent[0][1:] == ("vest", 3, 0.5, 60_000.0, "cue")
        # no more heartbeats: the child's thread stops everything by itself
        assert wait_for(lambda: out.state()["vest"][3] == 0.0)
        assert wait_for(lambda: out.stats().get("stalls") == 1)
        out.submit([TactorCommand("sleeve", 1, 0.4, 60_000.0, "cue")])
        assert wait_for(lambda: out.state()["sleeve"][1] == 0.4)
        out.all_off("therapist's key")
        assert wait_for(lambda: out.state()["sleeve"][1] == 0.0)
        assert wait_for(lambda: out.stats().get("last_all_off") == "therapist's key")
        assert out.stats()["process"]["alive"]
    finally:
        out.close()
    assert not out.stats()["process"]["alive"]


def test_an_output_process_that_dies_is_started_again(tmp_path):
    out = output_from_config([{"type": "simulated_haptics", "name": "vest", "tactors": 8}], "r.yaml",
                                   process=True, run_folder=tmp_path)
    out.start()
    try:
        first = out.stats()["process"]["pid"]
        out._process.kill()                              # an OOM kill, say
        assert wait_for(lambda: out.stats()["process"]["restarts"] == 1)   # noticed, devices reported lost
        assert wait_for(lambda: out.stats()["process"]["alive"] and out.stats()["process"]["pid"] != first)
        assert wait_for(lambda: out.stats().get("lost") == [])
        out.submit([TactorCommand("vest", 4, 0.7, 60_000.0, "cue")])
        assert wait_for(lambda: out.state()["vest"][4] == 0.7)
    finally:
        out.close()
