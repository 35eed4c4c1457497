"""MarkerlessBody on what a simulated Kinect sees of the simulated patient (mocap.markerless.simulate: noise growing
with distance, self-occlusion, inferred joints, the face tracker's nose and eyes): the signals against the truth."""
import numpy as np
import pytest

from mocap.markerless.body import MarkerlessBody
from mocap.markerless.joints import INDEX
from mocap.simulate.live import BodyState

from .test_body import angle_errors, head_states, reach_states

simulate = pytest.importorskip("mocap.markerless.simulate.depth_sensor")
world_module = pytest.importorskip("mocap.markerless.simulate.world")
RATE_HZ = 30.0


def through_a_kinect(states: list[BodyState], seed: int = 23, face_tracking: bool = True,
                     pitch_deg: float = 10.0) -> list[dict]:
    """The patient facing a sensor 2.5 m in front of them at 1 m, as a single-Kinect rig stands."""
    patient = world_module.LabPatient(person_id=0, seed=seed, position_m=(0.0, 0.0), heading_deg=0.0)
    world = world_module.World([patient])
    sensor = simulate.SimulatedDepthSensor("kinect", {"position_m": [2.5, 0.0, 1.0], "yaw_deg": 180.0,
                                                      "pitch_deg": pitch_deg}, seed=seed, face_tracking=face_tracking)
    body = MarkerlessBody(rate_hz=RATE_HZ)
    out = []
    for k, state in enumerate(states):
        time_s = k / RATE_HZ
        world.set_state(state, time_s)
        message = sensor.observe(time_s, world.truth(time_s))
        out.append(body.update(time_s, message.people[0] if message.people else None))
    return out


@pytest.mark.parametrize("speed_kmh", [2.0, 4.0])
def test_walking_speed_through_a_simulated_kinect(speed_kmh):
    out = through_a_kinect([BodyState(speed_kmh=speed_kmh)] * 600, seed=5)
    speeds = [v["gait.speed_kmh"] for v in out if "gait.speed_kmh" in v]
    assert speeds and abs(speeds[-1] - speed_kmh) < 0.25


def test_feet_the_kinect_only_guesses_give_no_walking_speed():
    """Tilted up, the sensor has the feet at the bottom of its view: half the time only inferred (biased by 12 %
    when used); the body poses the avatar with them but makes no walking speed of guesses."""
    out = through_a_kinect([BodyState(speed_kmh=4.0)] * 450, seed=5, pitch_deg=-10.0)
    assert sum(v["mocap.tracking"] for v in out) > 350
    speeds = [v["gait.speed_kmh"] for v in out if "gait.speed_kmh" in v]
    assert not speeds or abs(speeds[-1] - 4.0) < 0.25


def test_a_reach_above_the_kinects_view_reports_no_made_up_top():
    """Looking down 10 degrees from 1 m, the sensor loses a wrist above about 1.9 m: those reaches are not
    reported (the marker tracker's top is the wrist's), the ones it sees whole are right."""
    plan = (("l", 90), ("r", 170))
    states = reach_states(plan)
    patient = world_module.LabPatient(person_id=0, seed=23)
    truth = []
    for k, state in enumerate(states):
        patient.set_state(state, k / RATE_HZ)
        truth.append(patient.truth_joints(k / RATE_HZ))
    truth = np.array(truth)
    out = through_a_kinect(states)
    left = [v["reach.left.peak_m"] for v in out if "reach.left.peak_m" in v]
    assert len(left) == 1 and abs(left[0] - truth[60:150, INDEX["wrist_l"], 2].max()) < 0.04
    assert not any("reach.right.peak_m" in v for v in out)


def test_head_angles_through_a_simulated_kinect_with_and_without_its_face_tracker():
    states = head_states()
    with_face = through_a_kinect(states, face_tracking=True)
    for axis in ("flexion", "lateral", "rotation"):
        errors = angle_errors(with_face, states, axis)
        assert np.isfinite(errors).mean() > 0.8
        assert np.sqrt(np.nanmean(errors ** 2)) < 10.0, axis
    without = through_a_kinect(states, face_tracking=False)
    assert not any(key.startswith("head.rotation") for v in without for key in v)
    assert np.sqrt(np.nanmean(angle_errors(without, states, "flexion") ** 2)) < 13.0
