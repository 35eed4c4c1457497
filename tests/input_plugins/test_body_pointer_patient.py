"""The simulated patient points: an arm azimuth besides the elevation, its head and shoulders on the bus, and an
autopilot that holds the wrist where it is asked (the menus' body pointer, issue 25)."""
import math

import pytest

from input_plugins.autopilot import Autopilot
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.simulated_patient import SimulatedPatient


@pytest.fixture
def rig():
    clock = SteppedClock()
    bus = SignalBus(clock)
    return clock, bus, SimulatedPatient(bus)


def test_the_head_and_shoulders_are_published_with_the_hands(rig):
    _, bus, patient = rig
    patient.update(0.05)
    assert bus.value("shoulder.left.pos_m") == (-0.2, 0.0, 1.45) and bus.value("shoulder.right.pos_m")[0] == 0.2
    assert bus.value("head.pos_m")[2] == pytest.approx(1.62)
    assert bus.value("body.state")["azimuth_deg"] == {"left": 0.0, "right": 0.0}


@pytest.mark.parametrize("azimuth", [-60.0, 0.0, 45.0])
def test_an_arm_swung_by_its_azimuth_keeps_its_length(rig, azimuth):
    _, bus, patient = rig
    patient.elevation_deg["left"], patient.azimuth_deg["left"] = 80.0, azimuth
    patient.publish(0.05)
    hand, shoulder = bus.value("hand.left.pos_m"), bus.value("shoulder.left.pos_m")
    assert math.dist(hand, shoulder) == pytest.approx(patient.body.arm_length_m)
    assert math.copysign(1, hand[0] - shoulder[0]) == math.copysign(1, azimuth) or azimuth == 0.0


@pytest.mark.parametrize("offset", [(0.0, 0.5, 0.0), (-0.25, 0.4, -0.2), (0.3, 0.3, 0.15)])
def test_the_autopilot_holds_the_wrist_where_it_is_asked(rig, offset):
    clock, bus, patient = rig
    pilot = Autopilot(patient)
    pilot.point_at("right", offset)
    for _ in range(80):
        clock.advance(0.05)
        pilot.update(0.05)
    hand, shoulder = bus.value("hand.right.pos_m"), bus.value("shoulder.right.pos_m")
    assert hand[0] - shoulder[0] == pytest.approx(offset[0], abs=1e-6)
    assert hand[2] - shoulder[2] == pytest.approx(offset[2], abs=1e-6)
    assert hand[1] - shoulder[1] > 0.25                                   # in front of the body: pointing
    assert patient.elevation_deg["left"] == 0.0                           # the other arm rests
    pilot.stop_pointing()
    for _ in range(200):
        clock.advance(0.05)
        pilot.update(0.05)
    assert patient.azimuth_deg["right"] == 0.0                            # back to its schedule: reaching ahead


def test_pointing_asks_for_a_side_it_knows(rig):
    with pytest.raises(ValueError, match="side"):
        Autopilot(rig[2]).point_at("middle", (0, 0, 0))
