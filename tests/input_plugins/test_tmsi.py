"""The TMSi block codec on fixtures derived from the documented layouts, garbage, split reads and random bytes."""
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.devices.tmsi.codec import (
    Block,
    ack_error,
    build_block,
    decode_absolute,
    frontend_info_request,
    id_read_request,
    keep_alive,
    parse_blocks,
    parse_frontend_info,
)


@pytest.mark.parametrize("made,expected", [
    (frontend_info_request(), "AA AA 00 03 56 52"),
    (keep_alive(), "AA AA 00 27 56 2E"),
    (build_block(0x30), "AA AA 00 30 56 25"),
    (id_read_request(0, 0x80), "AA AA 02 22 00 00 80 00 D4 32"),
])
def test_requests_match_the_derived_fixtures(made, expected):
    assert made == bytes.fromhex(expected)


def test_every_word_including_the_checksum_sums_to_zero():
    block = build_block(0x01, bytes(range(40)))
    assert sum(struct.unpack(f"<{len(block) // 2}H", block)) % 65536 == 0


def test_blocks_round_trip_with_garbage_and_bad_checksums_dropped():
    good = build_block(0x01, b"\x10\x00\x20\x00")
    bad = bytearray(build_block(0x01, b"\x01\x00"))
    bad[-1] ^= 0xFF
    blocks, tail, dropped = parse_blocks(b"\x13\x37" + good + bytes(bad) + keep_alive())
    assert [b.type for b in blocks] == [0x01, 0x27] and blocks[0].payload == b"\x10\x00\x20\x00"
    assert dropped == 2 and tail == b""


def test_a_block_split_across_reads_waits_for_its_end():
    block = build_block(0x02, bytes(30))
    for cut in range(1, len(block)):
        first, tail, _ = parse_blocks(block[:cut])
        assert first == []
        second, tail, dropped = parse_blocks(tail + block[cut:])
        assert second == [Block(0x02, bytes(30))] and dropped == 0


def test_long_blocks_carry_a_32_bit_length():
    payload = bytes(600)
    block = build_block(0x01, payload)
    assert block[2] == 0xFF and parse_blocks(block)[0][0].payload == payload


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_crash_the_block_parser(data):
    blocks, tail, dropped = parse_blocks(data)
    assert len(tail) <= len(data) and dropped >= 0


def test_frontend_info():
    fields = [14, 1, 0x03, 0, 0x5678, 0x1234, 8, 4, 1, 1, 64, 64, 14, 2048, 0, 0]
    info = parse_frontend_info(struct.pack("<16H", *fields))
    assert info.user_channels == 14 and info.serial_number == 0x12345678
    assert info.sample_rate_hz == 1024.0
    with pytest.raises(ValueError, match="28 bytes"):
        parse_frontend_info(b"\x00" * 10)


def test_absolute_samples_sign_extension_and_overflow():
    payload = (1000).to_bytes(3, "little", signed=True) + (-5).to_bytes(3, "little", signed=True) + \
        (-(1 << 23)).to_bytes(3, "little", signed=True) + (7).to_bytes(2, "little", signed=True)
    values, used = decode_absolute(payload, [24, 24, 24, 16])
    assert values == [1000, -5, None, 7] and used == 11
    with pytest.raises(ValueError):
        decode_absolute(payload[:4], [24, 24])


def test_ack_errors():
    assert ack_error(Block(0x00, struct.pack("<HH", 3, 2))) == "checksum error"
    assert ack_error(Block(0x00, struct.pack("<HH", 3, 0x12))) == "device error 0x12"
    with pytest.raises(ValueError):
        ack_error(Block(0x01, b""))
