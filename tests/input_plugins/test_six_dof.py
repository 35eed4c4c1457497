"""SpaceNavigator (spacenavd socket and raw HID) and Razer Hydra: byte fixtures, their twins, faults, fuzz."""
import os
import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices import hid as hidio
from input_plugins.devices.hid_twin import TwinHidBus
from input_plugins.devices.hydra import codec as hydra
from input_plugins.devices.hydra.codec import feature_report, hydra_block, hydra_report, parse_hydra_report
from input_plugins.devices.hydra.driver import HydraSource
from input_plugins.devices.hydra.twin import HydraTwin
from input_plugins.devices.spacenav import codec as spacenav
from input_plugins.devices.spacenav.codec import (
    SPNAV_EVENT,
    SpaceNavState,
    parse_spacenav_hid,
    parse_spnav,
    spnav_button,
)
from input_plugins.devices.spacenav.driver import SpaceNavHidSource, SpaceNavSocketSource
from input_plugins.devices.spacenav.twin import HID_RECORD, SpacenavdTwin, SpaceNavHidTwin
from input_plugins.graph import Graph
from input_plugins.node import Context
from input_plugins.plugins.bus_sink import bus_graph


def spnav_motion(x, y, z, rx, ry, rz, period=16):
    """An event as spacenavd packs it (its own axes), built by hand to check the codec's."""
    return SPNAV_EVENT.pack(0, x, y, z, rx, ry, rz, period)


# --- spacenavd protocol --------------------------------------------------------------------------
def test_motion_and_buttons_in_our_axes():
    data = spnav_motion(10, 20, 30, 1, 2, 3) + SPNAV_EVENT.pack(1, 0, 0, 0, 0, 0, 0, 0) + \
        SPNAV_EVENT.pack(2, 1, 0, 0, 0, 0, 0, 0)
    events, rest, dropped = parse_spnav(data)
    # spnav x right, y up, z towards the user -> ours x right, y forward (-z), z up (y); h = ry, p = rx, r = -rz
    assert events == [("motion", (10, -30, 20, 2, 1, -3), 16), ("press", 0), ("release", 1)]
    assert rest == b"" and dropped == 0


def test_a_partial_event_waits_for_the_rest():
    data = spnav_motion(1, 2, 3, 4, 5, 6)
    events, rest, _ = parse_spnav(data[:20])
    assert events == [] and rest == data[:20]
    events, rest, _ = parse_spnav(rest + data[20:])
    assert len(events) == 1 and rest == b""


def test_implausible_events_are_dropped_and_counted():
    garbage = SPNAV_EVENT.pack(7, 0, 0, 0, 0, 0, 0, 0) + spnav_motion(10**8, 0, 0, 0, 0, 0) + \
        SPNAV_EVENT.pack(1, 999, 0, 0, 0, 0, 0, 0)
    events, _, dropped = parse_spnav(garbage + spnav_motion(1, 1, 1, 1, 1, 1))
    assert len(events) == 1 and dropped == 3


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=256))
def test_random_bytes_never_crash_the_spnav_parser(data):
    events, rest, dropped = parse_spnav(data)
    assert len(events) + dropped == len(data) // 32 and len(rest) == len(data) % 32


def test_the_socket_source_against_the_spacenavd_twin(tmp_path):
    path = tmp_path / "spnav.sock"
    daemon = SpacenavdTwin(path)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = SpaceNavSocketSource({"socket": str(path), "speed_m_s": 1.0}, context)
    graph = bus_graph([source], context)
    graph.open()
    assert not source.lost
    daemon.send(spnav_motion(0, 0, -350, 0, 0, 0) + spnav_button(0, True) + b"\x07" * 32)
    time.sleep(0.05)
    for _ in range(11):
        graph.poll()
        clock.advance(0.05)
    bus = context.bus
    assert bus.value("pointer.velocity")[1] == pytest.approx(1.0)        # pushed away from the user
    assert bus.value("pointer.pose")[1] == pytest.approx(0.5, abs=0.06)  # 0.5 s at 1 m/s
    assert bus.value("pointer.buttons") == 1
    assert source.dropped == 1
    daemon.close()
    time.sleep(0.05)
    graph.poll()
    assert source.lost and "closed" in source.last_error
    graph.close()


def test_no_spacenavd_is_a_clear_lost_state(tmp_path):
    source = SpaceNavSocketSource({"socket": str(tmp_path / "none.sock")}, Context())
    graph = Graph([source])
    graph.open()
    assert source.lost and "cannot reach spacenavd" in source.last_error
    assert "device not found" in SpaceNavSocketSource.probe() or "usable" in SpaceNavSocketSource.probe()


# --- SpaceNavigator raw HID ------------------------------------------------------------------------
def test_hid_reports_translation_rotation_buttons():
    state = SpaceNavState()
    assert parse_spacenav_hid([1, *struct.pack("<3h", 350, -175, 100)], state)
    assert parse_spacenav_hid([2, *struct.pack("<3h", 10, 20, 30)], state)
    assert parse_spacenav_hid([3, 0b10], state)
    assert state.axes == [350, 175, -100, 30, -10, -20]
    assert state.velocity()[0] == 1.0 and state.buttons == 2


def test_newer_single_report_devices():
    state = SpaceNavState()
    assert parse_spacenav_hid([1, *struct.pack("<6h", 1, 2, 3, 4, 5, 6)], state)
    assert state.axes == [1, -2, -3, 6, -4, -5]


@pytest.mark.parametrize("report", [[], [1], [1, 2, 3], [9, 0, 0, 0, 0, 0, 0], [2, 1]])
def test_bad_hid_reports_change_nothing(report):
    state = SpaceNavState()
    assert not parse_spacenav_hid(report, state)
    assert state.axes == [0.0] * 6


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=64))
def test_random_bytes_never_crash_the_hid_parser(data):
    state = SpaceNavState()
    parse_spacenav_hid(data, state)
    assert all(abs(v) <= 32768 for v in state.axes)


# --- the twin HID bus ------------------------------------------------------------------------------
def test_spacenav_hid_unplugged_is_lost_and_reopened_with_backoff(monkeypatch):
    report = bytes([1, *struct.pack("<3h", 0, -350, 0)])
    plugged = [(dict(HID_RECORD), SpaceNavHidTwin())]
    bus = TwinHidBus(list(plugged), lambda n: SpaceNavHidTwin([report] * 3, fail_after=3 if n == 0 else None))
    monkeypatch.setattr(hidio, "hid_module", lambda: bus)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = SpaceNavHidSource({}, context)
    graph = bus_graph([source], context)
    graph.open()
    graph.poll()
    assert context.bus.value("pointer.velocity")[1] == pytest.approx(1.0)
    clock.advance(0.02)
    graph.poll()
    assert source.lost and "unplugged" in source.last_error
    bus.entries = []                            # gone from the bus too
    for _ in range(20):
        clock.advance(0.1)
        graph.poll()
    assert source.lost and "no SpaceNavigator" in source.last_error
    bus.entries = list(plugged)
    for _ in range(80):
        clock.advance(0.1)
        graph.poll()
    assert not source.lost and len(bus.opened) >= 2


# --- Razer Hydra ---------------------------------------------------------------------------------------
def test_a_hydra_report_parses_both_controllers():
    turned = (int(32767 * np.cos(np.pi / 4)), 0, 0, int(32767 * np.sin(np.pi / 4)))   # 90 deg about z
    report = hydra_report(left=hydra_block((-200, 300, 100), buttons=0x21, trigger=255),
                          right=hydra_block((150, 250, -50), turned, 0x04, (16384, -32768)), sequence=9)
    sequence, controllers = parse_hydra_report(report)
    assert sequence == 9
    left, right = controllers["left"], controllers["right"]
    assert left.position_m == (-0.2, 0.3, 0.1) and left.trigger == 1.0 and left.buttons == 0x21
    assert right.stick == (0.5, -1.0)
    heading, pitch, roll = right.hpr_deg()
    assert heading == pytest.approx(90, abs=0.1) and abs(pitch) < 0.1 and abs(roll) < 0.1
    assert parse_hydra_report(b"\x00" + report)[0] == 9     # with the report ID kept in front


@pytest.mark.parametrize("report", [b"", b"\x00" * 51, b"\x00" * 52, b"\x01" + b"\x00" * 52])
def test_bad_hydra_reports_are_refused(report):
    assert parse_hydra_report(report) is None


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=50, max_size=54))
def test_random_bytes_never_crash_the_hydra_parser(data):
    parsed = parse_hydra_report(data)
    if parsed is not None:
        for controller in parsed[1].values():
            assert np.isfinite(controller.pose()).all()


def test_motion_mode_report_bytes():
    motion, gamepad = feature_report(True), feature_report(False)
    assert len(motion) == 91 and motion[6] == 1 and motion[8] == 4 and motion[9] == 3 and motion[89] == 6
    assert gamepad[9] == 0 and gamepad[89] == 5
    assert sum(1 for b in motion if b) == 4


def test_the_hydra_source_asks_for_motion_mode_then_streams(monkeypatch):
    twin = HydraTwin()
    monkeypatch.setattr(hidio, "hid_module", twin.bus)
    clock = SteppedClock()
    context = Context(clock=clock, bus=SignalBus(clock))
    source = HydraSource({}, context)
    graph = bus_graph([source], context)
    graph.open()
    data, control = twin.data, twin.control
    for _ in range(12):
        graph.poll()
        clock.advance(0.1)
    assert control.features and control.features[0] == feature_report(True)     # silent for 1 s: motion mode
    data.reports = [hydra_report(right=hydra_block((100, 200, 300), stick=(0, 32767))), b"\xff" * 52]
    graph.poll()
    assert context.bus.value("pointer.pose")[:3] == (0.1, 0.2, 0.3)
    assert context.bus.value("pointer.velocity")[1] == pytest.approx(1.0, abs=1e-3)
    assert context.bus.value("hydra.left.pose") is not None
    assert source.dropped == 1
    graph.close()
    assert control.features[-1] == feature_report(False)                           # gamepad mode restored


def test_probe_without_devices(monkeypatch):
    monkeypatch.setattr(hidio, "hid_module", lambda: TwinHidBus([]))
    assert HydraSource.probe() == "device not found"

    def missing():
        raise ImportError("hidapi is not installed (pip install hidapi)")

    monkeypatch.setattr(hidio, "hid_module", missing)
    assert HydraSource.probe().startswith("library missing")
    assert hydra.VENDOR_ID == 0x1532 and spacenav.FULL_SCALE == 350.0 and os.sep


# --- the twins in rigs ----------------------------------------------------------------------------------
def _run_rig(name, until, stall_guard_s=20.0):
    """Load a shipped rig and poll it on the wall clock until ``until(bus)``; the limit only guards a stall."""
    from input_plugins.registry import Registry
    from input_plugins.rig import RIGS_DIR, load_rig
    bus = SignalBus()
    graph = load_rig(RIGS_DIR / name, Registry.discover(), Context(bus=bus))
    graph.open()
    try:
        assert not any(node.lost for node in graph.nodes), [node.last_error for node in graph.nodes]
        deadline = time.monotonic() + stall_guard_s
        while not until(bus) and time.monotonic() < deadline:
            graph.poll()
            time.sleep(0.01)
        return bus, graph
    finally:
        graph.close()


def test_the_spacenav_twin_rig_moves_the_pointer_through_both_transports():
    bus, graph = _run_rig("spacenav_twin.yaml", lambda bus: (bus.value("pointer.pose") or (0, 0))[1] > 0.05
                          and (bus.value("hid.pointer.pose") or (0, 0))[1] > 0.05)
    assert bus.value("pointer.pose")[1] > 0.05 and bus.value("hid.pointer.pose")[1] > 0.05   # pushed forward
    assert {node.type_name for node in graph.nodes} >= {"spacenav", "spacenav_hid"}


def test_the_hydra_twin_rig_streams_once_motion_mode_is_asked_for():
    bus, graph = _run_rig("hydra_twin.yaml", lambda bus: bus.value("hydra.right.pose") is not None)
    assert bus.value("hydra.left.pose")[:3] == (-0.2, 0.3, 0.0)
    assert bus.value("pointer.velocity")[1] == pytest.approx(0.5)


def test_the_spacenavd_twin_lives_in_a_directory_of_its_own():
    twin = SpacenavdTwin()
    path = twin.path
    assert os.path.exists(path) and "spnav-twin-" in path
    twin.close()
    assert not os.path.exists(path)
