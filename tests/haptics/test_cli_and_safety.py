"""``python -m haptics`` and the safety paths that need a real thread or process: the stop from another terminal,
the stuck frame loop, the crash."""
import json
import os
import subprocess
import sys
import textwrap

from haptics import TactorCommand
from haptics.__main__ import main
from haptics.devices.board_protocol import SET, STOP_ALL
from haptics.devices.board_twin import BoardPty, BoardTwin
from haptics.rig_output import output_from_config
from tests.haptics.helpers import wait_for

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_saltation_prints_one_json(capsys):
    code, out, _ = run(["saltation", "--arm-length-m", "0.6", "--speed-m-s", "0.3", "--pulse-ms", "50",
                        "--pulses-per-tactor", "2", "--tactors", "3", "--calibration-factor", "1.1"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["t_interval_ms"] == 935.0 and len(doc["schedule"]) == 6
    assert set(doc["schedule"][0]) == {"tactor", "on_ms", "off_ms"}
    code, out, _ = run(["saltation", "--arm-length-m", "0.6", "--speed-m-s", "0.3", "--pulse-ms", "50",
                        "--pulses-per-tactor", "1", "--direction", "medial"], capsys)
    assert [p["tactor"] for p in json.loads(out)["schedule"]] == [7, 4, 5]


def test_impossible_values_exit_2_with_one_line(capsys):
    code, out, err = run(["saltation", "--arm-length-m", "0.3", "--speed-m-s", "3", "--pulse-ms", "50",
                          "--pulses-per-tactor", "2", "--tactors", "3"], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and "lower the speed to at most 1 m/s" in err
    assert "shorter pulses" not in err                  # 16.7 ms each would be needed: below the 20 ms felt
    code, out, err = run(["saltation", "--arm-length-m", "0.3", "--speed-m-s", "2", "--pulse-ms", "100",
                          "--pulses-per-tactor", "1", "--tactors", "3"], capsys)
    assert code == 2 and "(--pulse-ms <= 50)" in err and "t_pulse_ms" not in err   # the flags the therapist typed
    code, out, err = run(["saltation", "--arm-length-m", "0.6", "--speed-m-s", "0.3", "--pulse-ms", "200",
                          "--pulses-per-tactor", "20", "--tactors", "3"], capsys)
    assert code == 2 and "take 12000 ms" in err and "e+" not in err
    code, out, err = run(["saltation", "--arm-length-m", "0.6", "--speed-m-s", "0.3", "--pulse-ms", "10",
                          "--pulses-per-tactor", "1", "--tactors", "3"], capsys)
    assert code == 2 and out == "" and err.startswith("python -m haptics saltation: --pulse-ms 10 must be within")
    try:
        main(["saltation", "--arm-length-m", "long", "--speed-m-s", "3", "--pulse-ms", "50",
              "--pulses-per-tactor", "2", "--tactors", "3"])
    except SystemExit as exit_:
        assert exit_.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_list_says_what_works_here(capsys, tmp_path):
    code, out, _ = run(["list", "--run-dir", str(tmp_path)], capsys)
    doc = json.loads(out)
    assert code == 0 and {d["type"] for d in doc["devices"]} == {"vibrotactor_board", "bhaptics", "thirdspace_vest",
                                                                 "simulated_haptics"}
    assert doc["stop_flag"] is None


def test_stop_from_another_terminal_reaches_a_running_output(capsys, tmp_path):
    out = output_from_config([{"type": "simulated_haptics", "name": "sleeve"}], "t.yaml", run_folder=tmp_path)
    with out:
        sleeve = out.device("sleeve")
        out.submit([TactorCommand("sleeve", 0, 0.9, 60_000.0, "test")])
        assert wait_for(lambda: sleeve.levels[0] == 0.9)
        code, text, err = run(["stop", "--run-dir", str(tmp_path), "--reason", "therapist"], capsys)
        assert code == 0 and json.loads(text)["running"] == [os.getpid()] and err == ""
        assert wait_for(lambda: sleeve.levels[0] == 0.0)
        assert out.stats()["stopped"] == "therapist"
        run(["stop", "--release", "--run-dir", str(tmp_path)], capsys)
        assert wait_for(lambda: out.stats()["stopped"] is None)
        out.submit([TactorCommand("sleeve", 0, 0.9, 60_000.0, "test")])
        assert wait_for(lambda: sleeve.levels[0] == 0.9)


def test_a_stop_that_reaches_no_running_output_says_so(capsys, tmp_path):
    code, text, err = run(["stop", "--run-dir", str(tmp_path / "elsewhere")], capsys)
    assert code == 0 and json.loads(text)["running"] == []
    assert "no running output is registered in" in err and "--run-dir" in err and err.count("\n") == 1
    run(["stop", "--release", "--run-dir", str(tmp_path / "elsewhere")], capsys)


def test_a_stuck_frame_loop_is_caught_by_the_output_thread(tmp_path):
    out = output_from_config([{"type": "simulated_haptics", "name": "sleeve"}], "t.yaml", run_folder=tmp_path)
    with out:
        sleeve = out.device("sleeve")
        out.submit([TactorCommand("sleeve", 2, 0.5, 60_000.0, "test")])
        # the frame loop beats while it waits, so a slow machine cannot stall it before the pulse starts
        assert wait_for(lambda: (out.heartbeat(), sleeve.levels[2] == 0.5)[1])
        # the "frame loop" (this test) stops calling heartbeat: the output thread turns everything off itself
        assert wait_for(lambda: sleeve.levels[2] == 0.0)
        assert out.stats()["stalls"] == 1 and "stalled" in out.stats()["last_all_off"]


CRASHING_HOST = textwrap.dedent("""
    import sys, time
    from haptics import TactorCommand, from_config
    out = from_config([{"type": "vibrotactor_board", "name": "sleeve", "port": sys.argv[1]}],
                      "crash-test", run_folder=sys.argv[2])
    out.start()
    out.submit([TactorCommand("sleeve", t, 0.6, 600_000.0, "test") for t in range(12)])
    deadline = time.monotonic() + 20
    while out.state()["sleeve"] != [0.6] * 12 and time.monotonic() < deadline:
        out.heartbeat(); time.sleep(0.005)
    time.sleep(0.1)
    raise RuntimeError("a bug in the game")
""")


def test_a_crash_turns_the_motors_off_before_the_watchdog_would(tmp_path):
    board = BoardTwin(tactors=12)
    with BoardPty(board) as pty:
        host = subprocess.run([sys.executable, "-c", CRASHING_HOST, pty.port, str(tmp_path)], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
        assert "RuntimeError: a bug in the game" in host.stderr
        assert wait_for(lambda: board.raw == [0] * 12)
    assert any(cmd == SET and payload == bytes([153] * 12) for _, cmd, payload in board.received)
    assert any(cmd == STOP_ALL for _, cmd, _ in list(board.received)[3:])     # the host said so: not the watchdog
    assert not board.trips
