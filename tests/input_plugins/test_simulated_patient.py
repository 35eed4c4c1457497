import pytest

from input_plugins.autopilot import Autopilot
from input_plugins.bus import SignalBus
from input_plugins.catalogue import CATALOGUE
from input_plugins.clock import SteppedClock
from input_plugins.simulated_patient import EMG_REST_UV, SimulatedPatient


def run(patient, clock, seconds, **kwargs):
    for _ in range(int(seconds / 0.05)):
        clock.advance(0.05)
        patient.update(0.05, **kwargs)


@pytest.fixture
def rig():
    clock = SteppedClock()
    bus = SignalBus(clock)
    return clock, bus, SimulatedPatient(bus)


def test_holding_the_reach_key_raises_the_wrist_overhead(rig):
    clock, bus, patient = rig
    run(patient, clock, 0.5)
    rest = bus.value("reach.left.height_m")
    assert rest == pytest.approx(patient.body.rest_wrist_height_m, abs=0.01)
    run(patient, clock, 2.0, held={"reach_left"})
    assert bus.value("reach.left.height_m") > patient.body.shoulder_height_m + 0.5
    assert bus.value("reach.right.height_m") == pytest.approx(rest, abs=0.01)
    assert bus.value("hand.left.pos_m")[2] == bus.value("reach.left.height_m")


def test_trapezius_activity_follows_the_arm_and_relaxes_slowly(rig):
    clock, bus, patient = rig
    run(patient, clock, 2.0, held={"reach_right"})
    active_right = bus.value("emg.trapezius_right.rms_uv")
    active_left = bus.value("emg.trapezius_left.rms_uv")
    assert active_right > 5 * EMG_REST_UV
    assert EMG_REST_UV * 1.5 < active_left < active_right      # co-contraction of the other side
    run(patient, clock, 0.5)
    half_second = bus.value("emg.trapezius_right.rms_uv")
    run(patient, clock, 6.0)
    assert half_second > 2 * EMG_REST_UV                        # not relaxed yet after half a second
    assert bus.value("emg.trapezius_right.rms_uv") < 1.5 * EMG_REST_UV


def test_head_keys_move_the_head_and_velocity_is_published(rig):
    clock, bus, patient = rig
    run(patient, clock, 0.5, held={"head_rot_left"})
    assert bus.value("head.rotation_deg") == pytest.approx(30, abs=1)
    assert bus.value("head.rotation_dps") == pytest.approx(60, abs=1)
    run(patient, clock, 3.0)
    assert abs(bus.value("head.rotation_deg")) < 1.0


def test_speed_keys_and_spoken_commands(rig):
    clock, bus, patient = rig
    run(patient, clock, 1.0, held={"speed_up"})
    assert bus.value("gait.speed_kmh") == pytest.approx(4.5, abs=0.1)
    patient.update(0.05, pressed=["say_right"])
    assert bus.value("speech.command") == "right"


def test_unplugged_sensors_publish_nothing(rig):
    clock, bus, patient = rig
    run(patient, clock, 0.1)
    patient.connected = False
    run(patient, clock, 1.0, held={"reach_left"})
    assert bus.lost(["reach.left.height_m"]) == ["reach.left.height_m"]


def test_the_autopilot_exercises_every_body_signal(rig):
    clock, bus, patient = rig
    pilot = Autopilot(patient)
    peaks = {"left": 0.0, "right": 0.0, "flexion": 0.0, "rotation": 0.0, "lateral": 0.0}
    words = set()
    for _ in range(int(20 / 0.05)):
        clock.advance(0.05)
        pilot.update(0.05)
        for side in ("left", "right"):
            peaks[side] = max(peaks[side], bus.value(f"reach.{side}.height_m"))
        for axis in ("flexion", "rotation", "lateral"):
            peaks[axis] = max(peaks[axis], abs(bus.value(f"head.{axis}_deg")))
        words.add(bus.value("speech.command"))
    assert peaks["left"] > 2.0 and peaks["right"] > 2.0
    assert all(peaks[a] > 25 for a in ("flexion", "rotation", "lateral"))
    assert {"left", "right"} <= words
    assert bus.value("gait.speed_kmh") > 4.0
    published = set(bus.names())
    body = {n for n in CATALOGUE if n.startswith(("gait.", "reach.", "hand.", "head.", "shoulder.", "speech."))
            or n.endswith(".rms_uv") or n == "pose"}
    assert len(body) == 18 and published >= body        # with head.pos_m and the shoulders, for the body pointer
