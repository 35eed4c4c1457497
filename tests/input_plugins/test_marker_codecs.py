"""The marker codecs at their device folders: ours (UDP/TCP), Qualisys QTM's 3DNoLabels and NatNet's frames;
damaged bytes are refused by name."""
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.devices.markers.points import BadFrame, TcpFrames, decode_frame, encode_frame, frame_for_tcp
from input_plugins.devices.natnet.codec import (
    NATNET_FRAME,
    NATNET_HEADER,
    natnet_connect,
    natnet_frame,
    natnet_server_info,
    parse_natnet_frame,
    parse_natnet_server_info,
)
from input_plugins.devices.qtm.codec import (
    QTM_3D_NO_LABELS,
    QTM_DATA,
    QTM_HEADER,
    QtmPackets,
    parse_qtm_data,
    qtm_command,
    qtm_data_packet,
)


def test_a_frame_round_trips_with_nan_points():
    points = np.array([[1.5, -2.0, 3.25], [np.nan, np.nan, np.nan], [1000.0, 2000.0, 0.0]])
    frame = decode_frame(encode_frame(42, 3.5, points))
    assert frame.number == 42 and frame.time_s == 3.5
    np.testing.assert_array_equal(frame.points_mm, points.astype(np.float32))


def test_metres_are_converted_to_millimetres():
    payload = bytearray(encode_frame(1, 0.0, np.array([[1.0, 2.0, 3.0]])))
    payload[18:20] = struct.pack("<H", 1)                           # the flags: metres
    payload[-4:] = struct.pack("<I", zlib.crc32(bytes(payload[:-4])))
    assert decode_frame(bytes(payload)).points_mm.tolist() == [[1000.0, 2000.0, 3000.0]]


@pytest.mark.parametrize("damage, message", [
    (lambda b: b[:10], "shorter"), (lambda b: b"XXXX" + b[4:], "magic"),
    (lambda b: b[:-5] + bytes([b[-5] ^ 1]) + b[-4:], "CRC"), (lambda b: b + b"\0", "need"),
])
def test_damaged_frames_are_refused_with_the_field(damage, message):
    with pytest.raises(BadFrame, match=message):
        decode_frame(damage(encode_frame(3, 1.0, np.zeros((4, 3)))))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_never_crash_the_decoders(data):
    try:
        decode_frame(data)
    except BadFrame:
        pass
    try:
        parse_qtm_data(data)
    except BadFrame:
        pass
    for version in ((3, 1), (4, 1)):
        try:
            parse_natnet_frame(data, version)
        except BadFrame:
            pass
    stream = TcpFrames()
    stream.feed(data)
    list(stream.frames())


def test_tcp_frames_resynchronise_after_junk_and_wait_for_the_rest():
    one = frame_for_tcp(encode_frame(1, 0.1, np.ones((3, 3))))
    two = frame_for_tcp(encode_frame(2, 0.2, np.ones((5, 3))))
    stream = TcpFrames()
    stream.feed(b"\x00\x01garbage" + one + two[:7])
    assert [f.number for f in stream.frames()] == [1]
    stream.feed(two[7:])
    assert [f.number for f in stream.frames()] == [2]
    assert stream.dropped_bytes == 9


def test_qualisys_3d_no_labels_with_and_without_residuals():
    points = np.array([[10.0, 20.0, 30.0], [-1.0, 0.5, 2.0]])
    for residual in (False, True):
        packet = qtm_data_packet(77, 1_500_000, points, residual=residual)
        size, kind = QTM_HEADER.unpack_from(packet)
        assert size == len(packet) and kind == QTM_DATA
        frame = parse_qtm_data(packet[QTM_HEADER.size:])
        assert frame.number == 77 and frame.time_s == 1.5
        np.testing.assert_allclose(frame.points_mm, points)


def test_a_qualisys_component_that_lies_about_its_count_is_refused():
    body = bytearray(qtm_data_packet(1, 0, np.zeros((2, 3)))[QTM_HEADER.size:])
    struct.pack_into("<I", body, 16 + 8, 50)                       # 50 markers claimed, room for 2
    with pytest.raises(BadFrame, match="50 markers"):
        parse_qtm_data(bytes(body))
    no_points = struct.pack("<qII", 0, 1, 1) + struct.pack("<II", 8, 3)   # one analog component only
    with pytest.raises(BadFrame, match="3DNoLabels"):
        parse_qtm_data(no_points)
    assert QTM_3D_NO_LABELS == 2


@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)])
def test_natnet_frames_skip_rigid_bodies_and_skeletons_and_drop_occluded_markers(version):
    points_m = np.array([[0.1, 0.2, 1.5], [-0.4, 0.25, 0.9], [0.0, 0.0, 0.02]])
    packet = natnet_frame(1234, points_m, version, rigid_bodies=3, skeletons=2, occluded=2)
    message, _ = NATNET_HEADER.unpack_from(packet)
    frame = parse_natnet_frame(packet[NATNET_HEADER.size:], version)
    assert message == NATNET_FRAME and frame.number == 1234
    np.testing.assert_allclose(frame.points_mm, points_m * 1000, atol=1e-3)     # metres -> mm


def test_natnet_damage_is_refused_with_the_field():
    packet = natnet_frame(1, np.zeros((4, 3)), (3, 1))[NATNET_HEADER.size:]
    with pytest.raises(BadFrame, match="labelled markers"):
        parse_natnet_frame(packet[:-60], (3, 1))
    sized = bytearray(natnet_frame(1, np.zeros((4, 3)), (4, 1))[NATNET_HEADER.size:])
    struct.pack_into("<i", sized, 4, -7)                                        # the marker set count
    with pytest.raises(BadFrame, match="marker set count -7"):
        parse_natnet_frame(bytes(sized), (4, 1))
    with pytest.raises(BadFrame, match="3.1 or 4.1"):
        parse_natnet_frame(packet, (2, 9))


def test_natnet_server_info_and_connect():
    info = natnet_server_info((4, 1))
    assert parse_natnet_server_info(info[NATNET_HEADER.size:]) == (4, 1)
    connect = natnet_connect((3, 1))
    assert NATNET_HEADER.unpack_from(connect) == (0, 270) and connect[4:8] == b"Ping"
    assert connect[4 + 265:4 + 267] == bytes([3, 1])


def test_qtm_packets_reassemble_across_chunks_and_drop_a_corrupt_size():
    stream = qtm_command("Version 1.25") + qtm_data_packet(3, 0, np.ones((2, 3)))
    packets = QtmPackets()
    packets.feed(stream[:5])
    assert list(packets.packets()) == []
    packets.feed(stream[5:] + QTM_HEADER.pack(3, 99) + qtm_command("lost after the bad size"))
    kinds = [kind for kind, _ in packets.packets()]
    assert kinds == [1, QTM_DATA] and packets.corrupt == 1
