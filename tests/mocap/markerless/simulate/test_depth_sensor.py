"""The simulated depth sensor reports what a Kinect's skeleton tracker would: its view, its noise, its occlusions,
its three confidence levels, and users lost at the edge coming back under a new id."""
import numpy as np
import pytest

from mocap.markerless.joints import INDEX
from mocap.markerless.pose import PoseMessage
from mocap.markerless.simulate.depth_sensor import DepthNoise, SensorPose, SimulatedDepthSensor
from mocap.markerless.simulate.occlusion import Wall
from mocap.markerless.simulate.world import LabPatient, Walker, World, random_body

FRONT = SensorPose((0.0, 0.0, 1.3))


@pytest.fixture(scope="module")
def subject():
    return LabPatient(0, seed=23).subject


def standing(subject, x_m, y_m=0.0, heading_deg=180.0, person_id=0):
    return LabPatient(person_id, subject=subject, position_m=(x_m, y_m), heading_deg=heading_deg)


def run(sensor, world, frames, start=0):
    return [sensor.observe(k / 30, world.truth(k / 30)) for k in range(start, start + frames)]


def test_a_person_in_view_is_acquired_after_acquire_s_and_one_out_of_range_never(subject):
    near, far = World([standing(subject, 2.5)]), World([standing(subject, 5.5)])
    messages = run(SimulatedDepthSensor("k", FRONT, seed=1, acquire_s=0.3), near, 20)
    first = next(k for k, m in enumerate(messages) if m.people)
    assert 8 <= first <= 10                                    # 0.3 s at 30 Hz
    assert all(len(m.people) == 1 for m in messages[first:])
    assert not any(m.people for m in run(SimulatedDepthSensor("k", FRONT, seed=1), far, 20))
    behind = SimulatedDepthSensor("k", SensorPose((0.0, 0.0, 1.3), yaw_deg=180.0), seed=1)
    assert not any(m.people for m in run(behind, near, 20))


def test_confidences_are_the_three_nite_levels_and_nan_goes_with_zero(subject):
    world = World([standing(subject, 2.0, heading_deg=90.0)])        # side on: some joints inferred
    for m in run(SimulatedDepthSensor("k", FRONT, seed=2), world, 30)[12:]:
        person = m.people[0]
        assert set(np.unique(person.confidence)) <= {0.0, 0.5, 1.0}
        assert np.array_equal(np.isnan(person.positions_m).any(axis=1), person.confidence == 0)
        assert (person.confidence == 0.5).any()


def test_the_kinect_joint_set_has_no_ears_or_heels_and_all_has_them(subject):
    world = World([standing(subject, 2.5)])
    kinect = run(SimulatedDepthSensor("k", FRONT, seed=3), world, 15)[-1].people[0]
    for name in ("ear_l", "ear_r", "heel_l", "heel_r"):
        assert kinect.joint(name) is None
    assert kinect.joint("nose") is not None                  # facing the sensor: the face tracker has it
    everything = run(SimulatedDepthSensor("k", FRONT, seed=3, joint_set="all"), world, 15)[-1].people[0]
    assert everything.joint("heel_l") is not None and everything.joint("ear_r") is not None
    turned = World([standing(subject, 2.5, heading_deg=0.0)])      # the back to the sensor: no face
    assert run(SimulatedDepthSensor("k", FRONT, seed=3), turned, 15)[-1].people[0].joint("nose") is None


def test_the_far_arm_is_inferred_and_biased_when_seen_from_the_side(subject):
    # Facing +y, the person's left is -x: away from a sensor at x = 0 looking along +x.
    patient = standing(subject, 2.2, heading_deg=90.0)
    world = World([patient])
    messages = run(SimulatedDepthSensor("k", FRONT, seed=4, joint_set="all"), world, 120)[15:]
    conf = np.array([m.people[0].confidence for m in messages])
    far = [INDEX[n] for n in ("elbow_r", "wrist_r", "hand_r")]
    near = [INDEX[n] for n in ("elbow_l", "wrist_l", "hand_l")]
    assert (conf[:, far] == 0.5).mean() > 0.9 and (conf[:, near] == 1.0).mean() > 0.9
    truth = world.truth(0.0)[0]
    error = np.array([np.linalg.norm(m.people[0].positions_m - truth, axis=1) for m in messages])
    assert np.median(error[:, far]) > 2 * np.median(error[:, near])


def test_noise_grows_with_distance(subject):
    def spread(x_m):
        world = World([standing(subject, x_m)])
        messages = run(SimulatedDepthSensor("k", FRONT, seed=5), world, 300)[15:]
        p = np.array([m.people[0].positions_m[INDEX["elbow_l"]] for m in messages])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).mean())      # frame-to-frame jitter
    assert spread(4.2) > 1.5 * spread(1.6)


def test_a_user_leaving_the_frustum_is_lost_and_comes_back_under_a_new_id():
    body = random_body(np.random.default_rng(2))
    walker = Walker(7, body, [(2.5, 0.0), (2.5, 3.2), (2.5, 0.0)], speed_kmh=4.0)
    sensor = SimulatedDepthSensor("k", FRONT, seed=6)
    world = World([walker])
    ids, truths = [], set()
    for k in range(int(walker.end_s * 30) + 15):
        message = sensor.observe(k / 30, world.truth(k / 30))
        ids.append(tuple(p.person_id for p in message.people))
        truths.update(sensor.truth_id(p.person_id) for p in message.people)
    assert ids[15] == (1,) and ids[-1] == (2,)                # a new track after coming back
    assert () in ids[15:]                                     # lost in between
    assert truths == {7}


def test_joints_beyond_the_edge_are_inferred_then_dropped_while_the_torso_keeps_the_user(subject):
    # Acquired well inside the view, then standing at its right edge (-y) with the left arm (facing -x, the
    # person's left is -y) held out sideways beyond it.
    patient = standing(subject, 2.0, y_m=-0.8)
    world = World([patient])
    sensor = SimulatedDepthSensor("k", FRONT, seed=7, joint_set="all", edge_margin_m=0.4)
    assert run(sensor, world, 15)[-1].people
    patient.position_m = np.array([2.0, -1.2])
    patient.set_state({"elevation_deg": {"left": 90.0}, "azimuth_deg": {"left": -90.0}}, 0.5)
    person = run(sensor, world, 5, start=15)[-1].people[0]
    assert person.person_id == 1 and person.confidence[INDEX["pelvis"]] == 1.0
    # The elbow 0.33 m beyond the edge (within edge_margin_m): inferred, fitted onto the edge; the wrist 0.6 m
    # beyond: not tracked; the other hand: tracked.
    assert person.confidence[INDEX["elbow_l"]] == 0.5
    elbow = sensor.to_sensor(person.positions_m[INDEX["elbow_l"]])
    assert abs(elbow[1]) < elbow[0] * np.tan(np.radians(70.6 / 2)) + 0.1
    assert person.confidence[INDEX["wrist_l"]] == 0.0 and person.confidence[INDEX["hand_r"]] == 1.0


def test_several_people_get_their_own_tracks(subject):
    other = LabPatient(1, seed=5, position_m=(3.0, 0.9), heading_deg=180.0)
    world = World([standing(subject, 2.5, y_m=-0.7), other])
    sensor = SimulatedDepthSensor("k", FRONT, seed=8)
    message = run(sensor, world, 15)[-1]
    assert len(message.people) == 2
    assert {sensor.truth_id(p.person_id) for p in message.people} == {0, 1}


def test_someone_in_front_hides_the_person_behind(subject):
    behind, front = standing(subject, 3.5), LabPatient(1, seed=5, position_m=(1.8, 0.0), heading_deg=180.0)
    sensor = SimulatedDepthSensor("k", FRONT, seed=9)
    message = run(sensor, World([behind, front]), 20)[-1]
    assert {sensor.truth_id(p.person_id) for p in message.people} == {1}


def test_walls_hide_what_is_behind_them(subject):
    world = World([standing(subject, 2.5)])
    wall = Wall((1.5, -2.0), (1.5, 2.0), height_m=2.5)
    assert not any(m.people for m in run(SimulatedDepthSensor("k", FRONT, seed=1, walls=[wall]), world, 20))


def test_the_same_seed_gives_the_same_messages_and_another_seed_others(subject):
    world = World([standing(subject, 2.5)])
    a = run(SimulatedDepthSensor("k", FRONT, seed=11), world, 20)
    b = run(SimulatedDepthSensor("k", FRONT, seed=11), world, 20)
    c = run(SimulatedDepthSensor("k", FRONT, seed=12), world, 20)
    assert np.array_equal(a[-1].people[0].positions_m, b[-1].people[0].positions_m, equal_nan=True)
    assert not np.array_equal(a[-1].people[0].positions_m, c[-1].people[0].positions_m, equal_nan=True)


def test_the_sensor_frame_and_the_believed_pose(subject):
    world = World([standing(subject, 2.5, y_m=0.5)])
    pose = SensorPose((0.5, 0.3, 1.2), yaw_deg=10.0, pitch_deg=5.0)
    lab = run(SimulatedDepthSensor("k", pose, seed=13), world, 15)[-1].people[0].positions_m
    sensor = SimulatedDepthSensor("k", pose, seed=13, frame="sensor")
    own = run(sensor, world, 15)[-1].people[0].positions_m
    transform = sensor.sensor_to_lab
    assert own @ transform[:3, :3].T + transform[:3, 3] == pytest.approx(lab, nan_ok=True)
    shifted = SensorPose((0.55, 0.3, 1.2), yaw_deg=10.0, pitch_deg=5.0)
    believed = run(SimulatedDepthSensor("k", pose, seed=13, believed_pose=shifted), world, 15)[-1]
    seen = np.isfinite(lab).all(axis=1)
    assert seen.sum() > 15
    offset = believed.people[0].positions_m[seen] - lab[seen]
    assert offset == pytest.approx(np.tile([0.05, 0, 0], (int(seen.sum()), 1)))


def test_the_spec_round_trips_and_bad_specs_name_the_field(subject):
    sensor = SimulatedDepthSensor("k", {"position_m": [0, 1, 1.3], "yaw_deg": -20}, seed=14, joint_set="all",
                                  noise={"depth_b": 0.002}, walls=[Wall((1, -3), (1, -2))])
    again = SimulatedDepthSensor.from_spec(sensor.to_spec())
    world = World([standing(subject, 2.5, y_m=0.5)])
    a, b = run(sensor, world, 15)[-1], run(again, world, 15)[-1]
    assert np.array_equal(a.people[0].positions_m, b.people[0].positions_m, equal_nan=True)
    with pytest.raises(ValueError, match="position_m must be"):
        SimulatedDepthSensor("k", {"position_m": [0, 1]})
    with pytest.raises(ValueError, match="unknown field.*'colour'"):
        SimulatedDepthSensor.from_spec({"name": "k", "pose": {"position_m": [0, 0, 1]}, "colour": True})
    with pytest.raises(ValueError, match="'pose' is missing"):
        SimulatedDepthSensor.from_spec({"name": "k"})
    with pytest.raises(ValueError, match="noise: unknown field"):
        DepthNoise.from_value({"jitter": 1.0})
    with pytest.raises(ValueError, match="joint_set"):
        SimulatedDepthSensor("k", FRONT, joint_set="coco")


def test_nobody_missing_joints_and_the_wire(subject):
    sensor = SimulatedDepthSensor("k", FRONT, seed=15)
    assert sensor.observe(0.0, {}).people == []
    world = World([standing(subject, 2.5)])
    for k in range(15):
        truth = world.truth(k / 30)
        truth[0][INDEX["wrist_l"]] = np.nan                   # a joint the world does not know
        message = sensor.observe(k / 30, truth)
    person = message.people[0]
    assert person.joint("wrist_l") is None and person.joint("elbow_l") is not None
    back = PoseMessage.from_wire(message.to_wire())
    assert back.people[0].joint("elbow_l")[0] == pytest.approx(person.joint("elbow_l")[0], abs=1e-4)


def test_latency_reports_the_world_as_it_was():
    walker = Walker(3, random_body(np.random.default_rng(4)), [(2.5, -1.0), (2.5, 1.0)], speed_kmh=4.0)
    world = World([walker])
    sensor = SimulatedDepthSensor("k", FRONT, seed=16, latency_s=0.1, noise={"fit_sd_m": 0, "bias_sd_m": 0})
    now, then = [], []
    for k in range(45):
        message = sensor.observe(k / 30, world.truth(k / 30))
        if k > 20:
            pelvis = message.people[0].positions_m[INDEX["pelvis"]]
            now.append(np.linalg.norm(pelvis - world.truth(k / 30)[3][INDEX["pelvis"]]))
            then.append(np.linalg.norm(pelvis - world.truth((k - 3) / 30)[3][INDEX["pelvis"]]))
    assert np.mean(then) < 0.5 * np.mean(now)            # 0.1 s at 1.1 m/s: 11 cm behind
    with pytest.raises(ValueError, match="latency_s"):
        SimulatedDepthSensor("k", FRONT, latency_s=-1.0)


def test_a_person_the_world_knows_nothing_about_and_a_malformed_truth():
    sensor = SimulatedDepthSensor("k", FRONT, seed=17)
    unknown = np.full((len(INDEX), 3), np.nan)
    assert all(not sensor.observe(k / 30, {4: unknown}).people for k in range(15))
    with pytest.raises(ValueError, match=r"person 4's truth must be \(27, 3\)"):
        sensor.observe(1.0, {4: np.zeros((25, 3))})
