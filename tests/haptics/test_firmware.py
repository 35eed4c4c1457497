"""The board's firmware itself (haptics/firmware/vibrotactor_board/vibrotactor_board.ino), compiled for this
machine against a stub of the Arduino core (tests/haptics/firmware_host/), answers byte for byte as the twin does:
the same frames, the same errors, the carrier and the watchdog. Skipped where there is no C++ compiler."""
import shutil
import subprocess
from pathlib import Path

import pytest

from haptics.devices.board_protocol import (
    PING,
    SET,
    STOP_ALL,
    VERSION,
    VERSION_REPLY,
    WATCHDOG,
    FrameParser,
    carrier_on_steps,
    decode_version_reply,
    encode,
)
from haptics.devices.board_twin import BoardTwin

HERE = Path(__file__).resolve().parent / "firmware_host"
CXX = shutil.which("g++") or shutil.which("clang++")
pytestmark = pytest.mark.skipif(CXX is None, reason="no C++ compiler to build the firmware for the host")


class Firmware:
    def __init__(self, binary: Path) -> None:
        self.proc = subprocess.Popen([str(binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ask(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def tell(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def bytes_in(self, data: bytes, at_ms: int | None = None) -> bytes:
        if at_ms is not None:
            self.tell(f"T {at_ms}")
        self.tell(f"B {data.hex()}")
        self.tell("L")
        return bytes.fromhex(self.ask("O"))

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def binary(tmp_path_factory):
    out = tmp_path_factory.mktemp("fw") / "vibrotactor_board_host"
    subprocess.run([CXX, "-std=c++11", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{HERE}", "-o", str(out),
                    str(HERE / "harness.cpp")], check=True, capture_output=True)
    return out


@pytest.fixture
def fw(binary):
    firmware = Firmware(binary)
    yield firmware
    firmware.close()


def twin_answers(stream: list[tuple[int, bytes]]) -> bytes:
    clock = [0.0]
    twin = BoardTwin(12, clock=lambda: clock[0])
    out = b""
    for at_ms, data in stream:
        clock[0] = at_ms / 1000
        twin.write(data)
        out += twin.answers()
    return out


def test_version_ping_and_errors_as_the_twin_says(fw):
    bad_crc = bytearray(encode(SET, bytes(12)))
    bad_crc[-1] ^= 0x5A
    hides_a_frame = bytearray(encode(SET, encode(STOP_ALL) + bytes(8)))     # a bad frame with STOP_ALL inside
    hides_a_frame[-1] ^= 0xFF
    stream = [(0, encode(VERSION)), (1, encode(PING, b"\x07")), (2, bytes(bad_crc)), (3, encode(0x55)),
              (4, encode(SET, bytes(13))), (5, b"\x00\x13noise" + encode(PING, b"\x08")),
              (6, bytes(hides_a_frame) + encode(PING, b"\x09"))]
    firmware = b"".join(fw.bytes_in(data, at) for at, data in stream)
    frames, expected = FrameParser().feed(firmware), FrameParser().feed(twin_answers(stream))
    assert [cmd for cmd, _ in frames] == [cmd for cmd, _ in expected]
    info = decode_version_reply(frames[0][1])
    assert frames[0][0] == VERSION_REPLY and (info.protocol, info.tactors, info.carrier_hz, info.watchdog_ms) == (
        1, 12, 250, 100) and info.firmware == "magupta-vibrotactor 1.0"
    assert frames[1:] == expected[1:]


def test_set_gives_the_twins_carrier(fw):
    fw.bytes_in(encode(SET, bytes([255, 128, 64, 1, 0, 0, 0, 0, 0, 0, 0, 200])), 0)
    steps = [int(s) for s in fw.ask("S").split()]
    assert steps == [carrier_on_steps(b) for b in [255, 128, 64, 1, 0, 0, 0, 0, 0, 0, 0, 200]]
    ticks = fw.ask("I 64").split()                     # two 4 ms periods of the 8 kHz timer
    for tactor, want in enumerate(steps):
        drive = [t[tactor] == "1" for t in ticks]
        assert sum(drive) == 2 * want and drive[:32] == drive[32:]
    fw.bytes_in(encode(STOP_ALL), 1)
    assert fw.ask("S") == " ".join(["0"] * 12)


def test_the_watchdog_fires_at_100_ms_as_the_twins_does(fw):
    fw.bytes_in(encode(SET, bytes([90] * 12)), 1000)
    for at in (1040, 1080, 1120):                      # keep-alives
        assert fw.bytes_in(encode(SET, bytes([90] * 12)), at) == b""
    fw.tell("T 1219")
    fw.tell("L")
    assert fw.ask("O") == "" and fw.ask("S") != " ".join(["0"] * 12)
    fw.tell("T 1220")
    fw.tell("L")
    assert FrameParser().feed(bytes.fromhex(fw.ask("O"))) == [(WATCHDOG, b"")]
    assert fw.ask("S") == " ".join(["0"] * 12)
    clock = [1.0]
    twin = BoardTwin(12, clock=lambda: clock[0])
    for at in (1.0, 1.04, 1.08, 1.12):
        clock[0] = at
        twin.write(encode(SET, bytes([90] * 12)))
    clock[0] = 1.219
    assert not twin.check()
    clock[0] = 1.220
    assert twin.check()
