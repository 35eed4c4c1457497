"""TMSi Mobi / Porti / Mobita (Fronted "Nexus" protocol): the block codec, tested on byte fixtures.

Facts from ``../shared/reference/DEVICES.md`` section 2 (one reference decoder, block types confirmed
by the Mobi code): a block is the sync word ``AA AA``, a length in 16-bit words (0xFF: a u32 length
follows), a type byte, the payload, and a checksum word such that the sum of **all** words, checksum
included, is 0 mod 2^16. Words are little-endian.

This module frames, checks and builds blocks, decodes FrontendInfo and the absolute samples of
ChannelData; the amplifier driver (start-up sequence, IDData channel descriptors, the VLDelta bit
stream) comes next.

>>> frontend_info_request().hex(" ")
'aa aa 00 03 56 52'
>>> parse_blocks(bytes.fromhex("AAAA0027562E"))[0]
[Block(type=39, payload=b'')]
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

SYNC = b"\xaa\xaa"
TYPES = {0x00: "ack", 0x01: "channel_data", 0x02: "frontend_info", 0x03: "frontend_info_request",
         0x22: "id_read_request", 0x23: "id_data", 0x27: "keep_alive", 0x2F: "vl_delta_data",
         0x30: "vl_delta_info_request", 0x31: "vl_delta_info"}
ACK_ERRORS = {0: "ok", 1: "unknown type", 2: "checksum error", 3: "bad data", 4: "too large"}
MAX_WORDS = 1 << 16


@dataclass(frozen=True)
class Block:
    type: int
    payload: bytes

    @property
    def name(self) -> str:
        return TYPES.get(self.type, f"type 0x{self.type:02x}")


def _checksum(words_le: bytes) -> int:
    total = sum(struct.unpack(f"<{len(words_le) // 2}H", words_le)) & 0xFFFF
    return (-total) & 0xFFFF


def build_block(block_type: int, payload: bytes = b"") -> bytes:
    """A whole block with its checksum (payload padded to whole words)."""
    if len(payload) % 2:
        payload += b"\x00"
    words = len(payload) // 2
    if words < 0xFF:
        head = SYNC + bytes([words, block_type])
    else:
        head = SYNC + bytes([0xFF, block_type]) + struct.pack("<I", words)
    body = head + payload
    return body + struct.pack("<H", _checksum(body))


def frontend_info_request() -> bytes:
    return build_block(0x03)


def keep_alive() -> bytes:
    return build_block(0x27)


def id_read_request(start: int, words: int = 0x80) -> bytes:
    return build_block(0x22, struct.pack("<HH", start, min(words, 0x80)))


def parse_blocks(data: bytes) -> tuple[list[Block], bytes, int]:
    """Blocks found in ``data``, the unparsed tail (kept for the next read), and blocks dropped for a bad
    checksum or garbage before a sync word (counted, never guessed at)."""
    blocks, dropped, i = [], 0, 0
    resyncing = False                         # the bytes after a rejected block are already counted
    while True:
        start = data.find(SYNC, i)
        if start < 0:
            rest = data[i:]
            tail = rest[-1:] if rest.endswith(b"\xaa") else b""     # maybe the first half of a sync word
            if len(rest) > len(tail) and not resyncing:
                dropped += 1
            return blocks, tail, dropped
        if start > i and not resyncing:
            dropped += 1                      # bytes that were not a block
        resyncing = False
        if len(data) < start + 4:
            return blocks, data[start:], dropped
        words, block_type = data[start + 2], data[start + 3]
        head = 4
        if words == 0xFF:
            if len(data) < start + 8:
                return blocks, data[start:], dropped
            words = struct.unpack_from("<I", data, start + 4)[0]
            head = 8
            if words > MAX_WORDS:             # impossible length: not a real block, look further
                dropped += 1
                i, resyncing = start + 2, True
                continue
        end = start + head + 2 * words + 2
        if len(data) < end:
            return blocks, data[start:], dropped
        block = data[start:end]
        if _checksum(block[:-2]) != struct.unpack_from("<H", block, len(block) - 2)[0]:
            dropped += 1
            i, resyncing = start + 2, True    # a sync word inside garbage: resynchronise on the next one
            continue
        blocks.append(Block(block_type, bytes(block[head:-2])))
        i = end


@dataclass(frozen=True)
class FrontendInfo:
    user_channels: int
    rate_setting: int
    mode: int
    serial_number: int
    base_sample_rate: int

    @property
    def sample_rate_hz(self) -> float:
        return self.base_sample_rate / 2 ** self.rate_setting


def parse_frontend_info(payload: bytes) -> FrontendInfo:
    """u16 fields: nrofuserchannels, currentsampleratesetting, mode, maxRS232, serialnumber (u32, low word
    first), nrEXG, nrAUX, hw, sw, cmdbuf, sendbuf, nrofswchannels, basesamplerate, ..."""
    if len(payload) < 28:
        raise ValueError(f"FrontendInfo needs at least 28 bytes, got {len(payload)}")
    fields = struct.unpack_from("<14H", payload)
    serial = fields[4] | (fields[5] << 16)
    return FrontendInfo(fields[0], fields[1], fields[2], serial, fields[13])


def decode_absolute(payload: bytes, bits_per_channel: list[int]) -> tuple[list[int | None], int]:
    """The absolute sample of each channel (LE, sign-extended; the most negative code = overflow -> None)
    and the number of bytes used."""
    values, offset = [], 0
    for bits in bits_per_channel:
        size = bits // 8
        if offset + size > len(payload):
            raise ValueError(f"ChannelData too short for {len(bits_per_channel)} channels")
        raw = int.from_bytes(payload[offset:offset + size], "little", signed=True)
        values.append(None if raw == -(1 << (bits - 1)) else raw)
        offset += size
    return values, offset


def ack_error(block: Block) -> str:
    """The meaning of an Ack's error word."""
    if block.type != 0x00 or len(block.payload) < 4:
        raise ValueError("not an Ack block")
    _descriptor, code = struct.unpack_from("<HH", block.payload)
    if 0x11 <= code <= 0x1C:
        return f"device error 0x{code:02x}"
    return ACK_ERRORS.get(code, f"error {code}")
