import math

import pytest

from input_plugins.bus import SENSOR_LOST_AFTER_S, BusReader, SignalBus
from input_plugins.catalogue import CATALOGUE
from input_plugins.clock import SteppedClock


def test_values_carry_unit_and_age():
    clock = SteppedClock(10.0)
    bus = SignalBus(clock)
    bus.publish("gait.speed_kmh", 3.4)
    clock.advance(0.2)
    signal = bus.get("gait.speed_kmh")
    assert (signal.value, signal.unit, signal.time_s) == (3.4, "km/h", 10.0)
    assert bus.age_s("gait.speed_kmh") == pytest.approx(0.2)


def test_a_signal_is_lost_after_half_a_second_and_returns():
    clock = SteppedClock()
    bus = SignalBus(clock)
    assert bus.lost(["head.rotation_deg"]) == ["head.rotation_deg"]
    assert math.isinf(bus.age_s("head.rotation_deg"))
    bus.publish("head.rotation_deg", 12.0)
    clock.advance(SENSOR_LOST_AFTER_S + 0.01)
    assert bus.lost(["head.rotation_deg"]) == ["head.rotation_deg"]
    bus.publish("head.rotation_deg", 13.0)
    assert bus.lost(["head.rotation_deg"]) == []


def test_the_reader_cannot_publish():
    reader = BusReader(SignalBus())
    assert not hasattr(reader, "publish")


def test_catalogue_covers_the_required_signals():
    required = ["gait.speed_kmh", "reach.left.height_m", "reach.right.height_m", "hand.left.pos_m", "hand.right.pos_m",
                "head.flexion_deg", "head.rotation_deg", "head.lateral_deg", "head.flexion_dps", "head.rotation_dps",
                "head.lateral_dps", "emg.trapezius_left.rms_uv", "emg.trapezius_right.rms_uv", "speech.command",
                "pose", "pointer.pose"]
    assert set(required) <= set(CATALOGUE)


def test_clock_refuses_to_go_back():
    with pytest.raises(ValueError):
        SteppedClock().advance(-1)
