"""The vibrotactor board's frame protocol (ours, open; the firmware is haptics/firmware/vibrotactor_board/).

Every frame, both ways::

    A5  LEN  CMD  PAYLOAD (LEN bytes)  CRC
    sync byte 0xA5; LEN 0..64; CRC-8 (polynomial 0x07, initial 0x00, no reflection) over LEN, CMD and PAYLOAD

Host to board:

| CMD | name | payload | the board |
|---|---|---|---|
| 0x01 | SET | an intensity byte per tactor (0 off .. 255 full), 1..16 | drives all tactors at once; keep-alive |
| 0x02 | STOP_ALL | none | every motor off |
| 0x03 | PING | one sequence byte | answers PONG with it |
| 0x04 | VERSION | none | answers VERSION_REPLY |

Board to host: 0x83 PONG (the sequence byte); 0x84 VERSION_REPLY (protocol version, tactor count, carrier Hz as
u16 LE, watchdog ms as u16 LE, then the firmware's name in ASCII); 0x86 WATCHDOG (none: the board stopped every
motor because the host fell silent); 0x8F ERROR (one code: 1 bad CRC, 2 unknown command, 3 bad length).

The board drives each tactor with a 250 Hz carrier (the skin's most sensitive frequency, 6.6.6): a square wave
whose on-share of each 4 ms period is the intensity (at most half the period). Its watchdog turns every motor off
when no valid frame arrived for 100 ms; the host repeats SET at least every 40 ms.

>>> frame = encode(SET, bytes([0, 128, 255]))
>>> frame.hex(" ")
'a5 03 01 00 80 ff f5'
>>> parser = FrameParser()
>>> parser.feed(b"\\x00garbage" + frame + encode(PING, b"\\x07")[:3]), parser.feed(encode(PING, b"\\x07")[3:])
([(1, b'\\x00\\x80\\xff')], [(3, b'\\x07')])
>>> parser.skipped
8
>>> levels_to_payload([0.0, 0.5, 1.0]), carrier_on_steps(128)
(b'\\x00\\x80\\xff', 8)
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

SYNC = 0xA5
MAX_PAYLOAD = 64
PROTOCOL_VERSION = 1

SET, STOP_ALL, PING, VERSION = 0x01, 0x02, 0x03, 0x04
PONG, VERSION_REPLY, WATCHDOG, ERROR = 0x83, 0x84, 0x86, 0x8F
ERR_CRC, ERR_COMMAND, ERR_LENGTH = 1, 2, 3
NAMES = {SET: "SET", STOP_ALL: "STOP_ALL", PING: "PING", VERSION: "VERSION", PONG: "PONG",
         VERSION_REPLY: "VERSION_REPLY", WATCHDOG: "WATCHDOG", ERROR: "ERROR"}

CARRIER_HZ = 250
WATCHDOG_MS = 100
KEEPALIVE_MS = 40            # the host's SET repeat: 25 Hz, comfortably above the 20 Hz the watchdog needs
CARRIER_STEPS = 32           # the firmware's ticks per carrier period (an 8 kHz timer)
MAX_TACTORS = 16


def crc8(data: bytes) -> int:
    """CRC-8, polynomial 0x07, initial 0, no reflection, no final xor ("CRC-8/SMBUS").

    >>> hex(crc8(b"123456789"))
    '0xf4'
    """
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def encode(cmd: int, payload: bytes = b"") -> bytes:
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes; a frame holds at most {MAX_PAYLOAD}")
    body = bytes([len(payload), cmd]) + payload
    return bytes([SYNC]) + body + bytes([crc8(body)])


def level_byte(level: float) -> int:
    return max(0, min(255, round(level * 255)))


def levels_to_payload(levels: list[float]) -> bytes:
    return bytes(level_byte(v) for v in levels)


def payload_to_levels(payload: bytes) -> list[float]:
    return [b / 255.0 for b in payload]


def carrier_on_steps(intensity_byte: int) -> int:
    """Of the carrier period's CARRIER_STEPS ticks, how many the firmware drives a tactor at this intensity (the
    same integer arithmetic as the .ino): 255 gives half the period, a square wave."""
    return (intensity_byte * (CARRIER_STEPS // 2) + 127) // 255


@dataclass(frozen=True)
class VersionInfo:
    protocol: int
    tactors: int
    carrier_hz: int
    watchdog_ms: int
    firmware: str


def encode_version_reply(info: VersionInfo) -> bytes:
    return encode(VERSION_REPLY, struct.pack("<BBHH", info.protocol, info.tactors, info.carrier_hz,
                                             info.watchdog_ms) + info.firmware.encode("ascii"))


def decode_version_reply(payload: bytes) -> VersionInfo:
    if len(payload) < 6:
        raise ValueError(f"VERSION_REPLY of {len(payload)} bytes; it has at least 6")
    protocol, tactors, carrier, watchdog = struct.unpack_from("<BBHH", payload)
    return VersionInfo(protocol, tactors, carrier, watchdog, payload[6:].decode("ascii", "replace"))


class FrameParser:
    """Frames out of a byte stream: resynchronises on the next 0xA5 after noise or a bad CRC (counted).

    After a bad CRC the host's parser looks again from the byte after the bad frame's 0xA5; the board's
    (``skip_bad_frames``, as the firmware's byte-at-a-time parser does, and so the twin) skips the bad frame whole
    and waits for a 0xA5 after it:

    >>> bad = bytearray(encode(SET, encode(STOP_ALL))); bad[-1] ^= 0xFF      # a bad frame with a good one inside
    >>> FrameParser().feed(bytes(bad)), FrameParser(skip_bad_frames=True).feed(bytes(bad))
    ([(2, b'')], [])
    """

    def __init__(self, skip_bad_frames: bool = False) -> None:
        self.skip_bad_frames = skip_bad_frames
        self._buffer = bytearray()
        self.skipped = 0          # bytes thrown away looking for a frame
        self.bad_crc = 0

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        self._buffer += data
        out = []
        buf = self._buffer
        while buf:
            if buf[0] != SYNC:
                start = buf.find(SYNC)
                drop = len(buf) if start < 0 else start
                del buf[:drop]
                self.skipped += drop
                continue
            if len(buf) < 2:
                break
            length = buf[1]
            if length > MAX_PAYLOAD:
                del buf[:1]
                self.skipped += 1
                continue
            if len(buf) < length + 4:
                break
            body, crc = bytes(buf[1:length + 3]), buf[length + 3]
            if crc8(body) != crc:
                self.bad_crc += 1
                drop = length + 4 if self.skip_bad_frames else 1
                del buf[:drop]
                self.skipped += drop
                continue
            out.append((body[1], body[2:]))
            del buf[:length + 4]
        return out
