"""The vibrotactor board: the frame protocol, the twin's firmware behaviour, the host driver over a real pty, and
the watchdog when the host process is killed (judged on the twin's own clock)."""
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from haptics import TactorCommand
from haptics.devices.board_protocol import (
    PING,
    PONG,
    SET,
    VERSION,
    VERSION_REPLY,
    FrameParser,
    carrier_on_steps,
    decode_version_reply,
    encode,
)
from haptics.devices.board_twin import BoardPty, BoardTwin
from haptics.rig_output import output_from_config
from input_plugins.devices.twin import PTY_POLL_S
from tests.haptics.helpers import wait_for

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_the_twin_answers_like_the_firmware():
    clock = Clock()
    board = BoardTwin(tactors=12, clock=clock)
    board.write(encode(VERSION) + encode(PING, b"\x2a"))
    replies = FrameParser().feed(board.answers())
    assert [cmd for cmd, _ in replies] == [VERSION_REPLY, PONG]
    info = decode_version_reply(replies[0][1])
    assert (info.tactors, info.carrier_hz, info.watchdog_ms) == (12, 250, 100) and replies[1][1] == b"\x2a"
    bad = bytearray(encode(SET, bytes(12)))
    bad[-1] ^= 0xFF
    board.write(bytes(bad) + encode(0x55) + encode(SET, bytes(13)))
    assert sorted(payload for cmd, payload in FrameParser().feed(board.answers())) == [b"\x01", b"\x02", b"\x03"]
    assert board.errors == 3


def test_watchdog_on_the_twins_clock():
    clock = Clock()
    board = BoardTwin(tactors=2, clock=clock)
    board.write(encode(SET, b"\xff\x00"))
    for k in range(1, 10):                     # keep-alives every 40 ms hold it on
        clock.t = 0.04 * k
        board.write(encode(SET, b"\xff\x00"))
        assert not board.check() and board.raw == [255, 0]
    clock.t = 0.36 + 0.0999
    assert not board.check()
    clock.t = 0.36 + 0.1
    assert board.check() and board.raw == [0, 0]
    assert board.trips[0].off_s - board.trips[0].last_rx_s == pytest.approx(0.1)
    assert not board.check()                   # off stays off, one trip


def test_the_carrier_is_250_hz_with_the_intensity_as_its_on_share():
    board = BoardTwin(tactors=1)
    board.write(encode(SET, b"\xff"))
    drive = [board.carrier(0, k / 8000) for k in range(64)]       # two periods of 4 ms at 8 kHz
    assert drive[:32] == drive[32:] and sum(drive[:32]) == 16
    assert carrier_on_steps(0) == 0 and carrier_on_steps(64) == 4


def test_pulses_reach_the_twin_over_a_real_pty(tmp_path):
    out = output_from_config([{"type": "vibrotactor_board", "name": "sleeve", "twin": True,
                                     "max_intensity": 0.8}], "test.yaml", run_folder=tmp_path)
    sent = []
    out.on_command = lambda *row: sent.append(row)
    with out:
        board = out.device("sleeve").board_twin
        out.submit([TactorCommand("sleeve", 3, 1.0, 60_000.0, "test")])
        assert wait_for(lambda: board.raw[3] == 204)                 # 0.8 of 255
        count = len(board.received)
        assert wait_for(lambda: len(board.received) >= count + 5)    # keep-alives flow while nothing changes
        assert sent[0][1:] == ("sleeve", 3, 0.8, 60_000.0, "test")
        out.all_off("therapist's key")
        assert wait_for(lambda: board.raw == [0] * 12)
    assert not board.trips                                            # the host never fell silent


def test_a_board_that_disappears_is_lost_and_reopened(tmp_path):
    out = output_from_config([{"type": "vibrotactor_board", "name": "sleeve", "twin": True},
                                    {"type": "simulated_haptics", "name": "vest", "tactors": 8}], "test.yaml",
                                   run_folder=tmp_path)
    with out:
        device = out.device("sleeve")
        device.port.close()                                  # unplugged under the driver
        out.submit([TactorCommand("vest", 1, 0.5, 60_000.0, "test")])
        assert wait_for(lambda: out.stats()["reopen_attempts"]["sleeve"] >= 1 and not out.stats()["lost"])
        assert out.state()["vest"][1] == 0.5


def test_a_board_that_does_not_answer_is_reported(tmp_path):
    master, slave = os.openpty()
    try:
        out = output_from_config([{"type": "vibrotactor_board", "name": "sleeve", "port": os.ttyname(slave)}],
                                       "test.yaml", run_folder=tmp_path, process=False)
        out.start(thread=False)
        assert out.stats()["lost"] == ["sleeve"]
        assert "no VERSION answer" in out.stats()["devices"]["sleeve"]["error"]
        out.close()
    finally:
        os.close(master)
        os.close(slave)


HOST = textwrap.dedent("""
    import sys, time
    from haptics import TactorCommand, from_config
    out = from_config([{"type": "vibrotactor_board", "name": "sleeve", "port": sys.argv[1]}],
                      "kill-test", run_folder=sys.argv[2], process=sys.argv[3] == "process")
    out.start()
    out.submit([TactorCommand("sleeve", t, 0.6, 600_000.0, "test") for t in range(12)])
    print(out.stats().get("process", {}).get("pid", 0), flush=True)
    while True:                      # a frame loop: heartbeats keep the output from stopping by itself
        out.heartbeat()
        time.sleep(0.01)
""")


def reap(host):
    """Kill the host process if a failed test left it running, and close its pipes."""
    if host.poll() is None:
        host.kill()
        host.wait()
    host.stdout.close()
    host.stderr.close()


def test_the_watchdog_stops_the_motors_when_the_game_process_is_killed(tmp_path):
    board = BoardTwin(tactors=12)
    with BoardPty(board, realtime=True) as pty:       # the board is a microcontroller: nothing preempts it
        host = subprocess.Popen([sys.executable, "-c", HOST, pty.port, str(tmp_path), "thread"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            assert wait_for(lambda: board.raw == [153] * 12 or host.poll() is not None), "the host never came up"
            assert host.poll() is None, host.stderr.read().decode()
            frames = len(board.received)
            assert wait_for(lambda: len(board.received) >= frames + 5)       # keep-alives flow
            host.send_signal(signal.SIGKILL)
            host.wait(timeout=10)
            assert wait_for(lambda: board.trips, timeout_s=10)
        finally:
            reap(host)
    trip = board.trips[0]
    assert board.raw == [0] * 12
    # Judged on the twin's own timestamps: off no later than 100 ms after the last frame, plus one poll period,
    # plus however late this machine woke the twin's loop (measured by the twin; a microcontroller has no such delay).
    assert trip.off_s - trip.last_rx_s <= 0.1 + PTY_POLL_S + trip.late_s
    assert trip.off_s - trip.last_rx_s >= 0.1


def test_with_the_output_in_its_own_process_a_killed_game_stops_the_motors_at_once(tmp_path):
    board = BoardTwin(tactors=12)
    with BoardPty(board) as pty:
        host = subprocess.Popen([sys.executable, "-c", HOST, pty.port, str(tmp_path), "process"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            child = int(host.stdout.readline() or 0)
            assert child, host.stderr.read()
            assert wait_for(lambda: board.raw == [153] * 12 or host.poll() is not None), "the host never came up"
            host.send_signal(signal.SIGKILL)
            host.wait(timeout=10)
            assert wait_for(lambda: board.raw == [0] * 12, timeout_s=10)
            assert wait_for(lambda: not os.path.exists(f"/proc/{child}") or
                            open(f"/proc/{child}/stat").read().split()[2] == "Z", timeout_s=10)
        finally:
            reap(host)
    # the output process saw its pipe close and said STOP_ALL itself: the watchdog had nothing to do
    assert not board.trips


def test_reopening_a_silent_board_does_not_hold_up_the_other_devices(tmp_path):
    master, slave = os.openpty()                      # a port that exists but never answers
    try:
        out = output_from_config([{"type": "vibrotactor_board", "name": "sleeve", "port": os.ttyname(slave)},
                                        {"type": "simulated_haptics", "name": "vest", "tactors": 8}], "test.yaml",
                                       run_folder=tmp_path, process=False)
        with out:
            state = out._states["sleeve"]
            assert wait_for(lambda: state.reopening is not None)        # a 1 s handshake under way in its thread
            out.submit([TactorCommand("vest", 2, 0.5, 60_000.0, "test")])
            assert wait_for(lambda: out.device("vest").levels[2] == 0.5)
            assert out.stats()["lost"] == ["sleeve"]       # (that it was still under way: test_output.py, by an event)
    finally:
        os.close(master)
        os.close(slave)
