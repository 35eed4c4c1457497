"""TMSi Mobi / Porti / Mobita (Fronted "Nexus" protocol): the block codec, tested on byte fixtures.

A block is the sync word ``AA AA``, a length in 16-bit words (0xFF: a u32 length follows), a type byte, the
payload, and a checksum word such that the sum of **all** words, checksum included, is 0 mod 2^16. Words are
little-endian. The block types come from one reference decoder and were confirmed against the Mobi's code.

This module frames, checks and builds blocks and decodes FrontendInfo, the IDData device record with its channel
descriptors, VLDeltaInfo, and ChannelData / VLDeltaData (the absolute samples and the VLDelta bit stream). The
driver that talks to an amplifier is `input_plugins.devices.tmsi.driver`; the amplifier's twin is
`input_plugins.devices.tmsi.twin`; docs/devices.md has the start-up sequence.

The IDData record and descriptor offsets, strings and VLDeltaInfo follow the same reference decoder (buffer_bci's
tmsi.c); they are not confirmed on hardware here. What stays unconfirmed is marked **UNCONFIRMED** at the one
function it lives in.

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
    blocks: list[Block] = []
    dropped, i = 0, 0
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
    raw: bytes = b""            # the payload as received, written back with a new mode and rate setting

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
    return FrontendInfo(fields[0], fields[1], fields[2], serial, fields[13], bytes(payload))


MODE_NO_DATA = 0x01         # mode bit 0: the amplifier sends no samples
MODE_STORAGE_OFF = 0x02     # mode bit 1: no recording to its memory card


def frontend_info_write(info: FrontendInfo, mode: int, rate_setting: int | None = None) -> bytes:
    """FrontendInfo written back (type 0x02) with ``mode`` and the rate setting: how acquisition is
    configured, started (mode bit 0 cleared) and stopped (mode = 0x01); the amplifier answers with an Ack."""
    payload = bytearray(info.raw)
    struct.pack_into("<H", payload, 2, rate_setting if rate_setting is not None else info.rate_setting)
    struct.pack_into("<H", payload, 4, mode)
    return build_block(0x02, bytes(payload))


CHANNEL_TYPES = {1: "EXG", 2: "BIP", 3: "AUX", 4: "DIG", 5: "TIME", 10: "ZAAG"}
UNITS = {0: "bit", 1: "V", 2: "%", 3: "bpm", 4: "bar", 5: "psi", 6: "mH2O", 7: "mHg", 8: "bit"}


@dataclass(frozen=True)
class ChannelDescriptor:
    """One channel of IDData: value = a * raw + b in unit * 10**exponent."""
    name: str
    type: int
    subtype: int
    format: int              # 0x01xx signed, low byte = bits
    a: float
    b: float
    unit_id: int
    exponent: int

    @property
    def bits(self) -> int:
        return self.format & 0xFF

    @property
    def signed(self) -> bool:
        return bool(self.format & 0x0100)

    @property
    def kind(self) -> str:
        return CHANNEL_TYPES.get(self.type, f"type {self.type}")

    def to_microvolts(self, raw: float) -> float:
        """Scaled value in µV for a voltage channel (unit 1 = volt)."""
        return (self.a * raw + self.b) * 10.0 ** (self.exponent + 6)


@dataclass(frozen=True)
class InputDevice:
    serial_number: int
    description: str
    channels: tuple[ChannelDescriptor, ...]


def id_data_complete(payload: bytes) -> bool:
    """The IDData read is complete when a block's payload ends with FF FF (start-up step 3)."""
    return payload.endswith(b"\xff\xff")


def _string(data: bytes, offset: int) -> str:
    """A string of IDData: a u16 size in words (itself included), then the text, NUL padded."""
    if offset + 2 > len(data):
        raise ValueError(f"IDData string pointer 0x{offset:04x} is past the end ({len(data)} bytes)")
    size = 2 * (struct.unpack_from("<H", data, offset)[0] - 1)
    text = data[offset + 2:offset + 2 + max(0, size)]
    return text.split(b"\x00")[0].decode("latin-1").strip()


def parse_id_data(data: bytes) -> InputDevice:
    """The device record and every channel descriptor from the concatenated IDData payloads.

    Record (u16 unless noted; pointers are word offsets from the start of the data): size, total size,
    serial (u32), id, -> description, number of channels, descriptor size, -> first descriptor entry.
    Each entry: -> type descriptor, -> name, gain correction (f32), offset correction (f32). A type
    descriptor: size, type, subtype, format, a (f32), b (f32), unit id (u8), exponent (i8).
    Bad pointers raise ValueError naming the field (the caller drops the reply and asks again).
    """
    def u16(offset: int, what: str) -> int:
        if offset + 2 > len(data):
            raise ValueError(f"IDData field {what} at byte {offset} is past the end ({len(data)} bytes)")
        return struct.unpack_from("<H", data, offset)[0]
    if len(data) < 20:
        raise ValueError(f"IDData needs at least 20 bytes for the device record, got {len(data)}")
    serial = struct.unpack_from("<I", data, 4)[0]
    description = _string(data, 2 * u16(10, "description pointer"))
    count = u16(12, "number of channels")
    if count > 256:
        raise ValueError(f"IDData says {count} channels: not a device record")
    entry = 2 * u16(16, "channel table pointer")
    channels = []
    for k in range(count):
        at = entry + 12 * k
        type_at = 2 * u16(at, f"channel {k} type pointer")
        name = _string(data, 2 * u16(at + 2, f"channel {k} name pointer"))
        if type_at + 18 > len(data):
            raise ValueError(f"IDData channel {k} type descriptor at byte {type_at} is past the end")
        _size, kind, subtype, fmt = struct.unpack_from("<4H", data, type_at)
        a, b = struct.unpack_from("<ff", data, type_at + 8)
        unit, exponent = struct.unpack_from("<Bb", data, type_at + 16)
        channels.append(ChannelDescriptor(name, kind, subtype, fmt, a, b, unit, exponent))
    return InputDevice(serial, description, tuple(channels))


@dataclass(frozen=True)
class VLDeltaInfo:
    config: int
    length: int
    transmit_divider: int
    sample_dividers: tuple[int, ...]

    def samples_per_block(self, channel: int) -> int:
        """(TransFreqDiv + 1) / (SampDiv + 1) samples of ``channel`` in each data block."""
        return (self.transmit_divider + 1) // (self.sample_dividers[channel] + 1)


def parse_vldelta_info(payload: bytes, channels: int) -> VLDeltaInfo:
    """Config, Length, TransFreqDiv, then one SampDiv per channel (u16 each)."""
    if len(payload) < 6 + 2 * channels:
        raise ValueError(f"VLDeltaInfo for {channels} channels needs {6 + 2 * channels} bytes, got {len(payload)}")
    config, length, divider = struct.unpack_from("<3H", payload)
    dividers = struct.unpack_from(f"<{channels}H", payload, 6)
    return VLDeltaInfo(config, length, divider, tuple(dividers))


class _Bits:
    """An LSB-first bit reader over bytes."""

    def __init__(self, data: bytes, start_byte: int) -> None:
        self.value = int.from_bytes(data[start_byte:], "little")
        self.position = 0
        self.size = 8 * (len(data) - start_byte)

    def take(self, count: int) -> int:
        if self.position + count > self.size:
            raise EOFError
        out = (self.value >> self.position) & ((1 << count) - 1)
        self.position += count
        return out


def _delta_value(raw: int, length: int) -> int:
    """UNCONFIRMED sign rule of the one reference decoder: an L-bit delta whose top bit is 0
    is negative (ones are prepended); one whose top bit is 1 is used as it is. Kept here, alone, so a
    recording from a real amplifier can settle it."""
    if raw & (1 << (length - 1)):
        return raw
    return raw - (1 << length)


def decode_channel_data(block: Block, channels: tuple[ChannelDescriptor, ...],
                        info: VLDeltaInfo | None) -> list[list[int | None]]:
    """Raw samples per channel for one ChannelData (0x01) or VLDeltaData (0x2F) block; None = overflow.

    Every channel starts with an absolute sample; in VLDelta blocks the deltas that follow go round-robin
    to the channels that want a sample in that period (not overflowed, divider in phase), and are
    integrated. A truncated bit stream raises ValueError (the block is dropped and counted).
    """
    absolute, used = decode_absolute(block.payload, [c.bits for c in channels])
    if block.type != 0x2F or info is None:
        return [[v] for v in absolute]
    wanted = [info.samples_per_block(j) if absolute[j] is not None else 1 for j in range(len(channels))]
    most = max(wanted)
    period = [most // w for w in wanted]
    deltas: list[list[int | None]] = [[] for _ in channels]
    total = sum(w - 1 for w, a in zip(wanted, absolute, strict=True) if a is not None)
    bits = _Bits(block.payload, used)
    j, cycle = 0, 1
    try:
        for _ in range(total):
            length = bits.take(4)
            if length == 0:
                code = bits.take(2)
                value: int | None = {0: 0, 1: 0, 2: None, 3: -1}[code]
            else:
                value = _delta_value(bits.take(length), length)
            while (absolute[j] is None or len(deltas[j]) + 1 >= wanted[j] or cycle % period[j] != 0):
                j += 1
                if j == len(channels):
                    j, cycle = 0, cycle + 1
                if cycle > most:
                    raise ValueError("VLDelta stream has more deltas than the channels want")
            deltas[j].append(value)
            j += 1
            if j == len(channels):
                j, cycle = 0, cycle + 1
    except EOFError:
        raise ValueError(f"VLDelta stream ends early ({total} deltas expected)") from None
    out: list[list[int | None]] = []
    for start, ds in zip(absolute, deltas, strict=True):
        if start is None:
            out.append([None] * (info.samples_per_block(len(out))))    # the whole block is overflow
            continue
        series: list[int | None] = [start]
        level: int | None = start
        for d in ds:
            if d is None or level is None:
                level = None
            else:
                level += d
            series.append(level)
        out.append(series)
    return out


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
