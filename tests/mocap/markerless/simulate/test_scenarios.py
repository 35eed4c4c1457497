"""The scenarios: 5.4.4.2's three sensors and the walk past them with two hand-overs, a therapist crossing, room to
room through a door, the game's patient before the sensors; seeds split into tuning and report sets."""
import numpy as np
import pytest

from mocap.markerless.joints import INDEX
from mocap.markerless.simulate import scenarios
from mocap.markerless.simulate.scenarios import REPORT_SEEDS, TUNING_SEEDS, build, describe


def tracking(scenario, person_id):
    """Per sensor, the frames (bool array) in which it tracks ``person_id``, and the track ids it used."""
    seen = {s.name: [] for s in scenario.sensors}
    ids = {s.name: set() for s in scenario.sensors}
    for frame in scenario.run():
        for s in scenario.sensors:
            mine = [p.person_id for p in frame.messages[s.name].people if s.truth_id(p.person_id) == person_id]
            seen[s.name].append(bool(mine))
            ids[s.name].update(mine)
    return {k: np.array(v) for k, v in seen.items()}, ids


@pytest.fixture(scope="module")
def walk():
    return build("walk_through", TUNING_SEEDS[0], bystander=True)


def test_three_sensors_as_in_5_4_4_2(walk):
    poses = [s.pose for s in walk.sensors]
    assert [p.position_m[1] for p in poses] == [-2.5, 0.0, 2.5]
    assert {p.position_m[2] for p in poses} == {1.3} and {p.pitch_deg for p in poses} == {0.0}
    assert walk.nodes == {"node_1": ["kinect_1"], "node_2": ["kinect_2"], "node_3": ["kinect_3"]}
    assert len(walk.cameras) == 3 and walk.duration_s == pytest.approx(len(walk.times_s) / walk.rate_hz, abs=0.04)
    assert describe(walk)["bystanders"] == [scenarios.BYSTANDER]


def test_the_subject_is_handed_over_from_sensor_to_sensor(walk):
    seen, _ = tracking(walk, walk.subject_id)
    order = sorted(seen, key=lambda name: np.flatnonzero(seen[name])[0])
    assert len(order) == 3 and all(seen[name].sum() > 30 for name in order)
    for a, b in zip(order, order[1:], strict=False):
        both = seen[a] & seen[b]
        assert both.any()                                   # an overlap: both track the subject at once
        assert np.flatnonzero(seen[a])[0] < np.flatnonzero(seen[b])[0]
    assert not (seen[order[0]] & seen[order[2]]).any()      # the outer two never see them together


def test_the_therapist_is_in_the_truth_and_seen_by_some_sensor(walk):
    assert walk.world.roles[scenarios.BYSTANDER] == "bystander"
    assert walk.truth_m.shape == (len(walk.times_s), 2, 27, 3)
    seen, _ = tracking(walk, scenarios.BYSTANDER)
    assert any(v.any() for v in seen.values())


def test_room_to_room_hands_over_at_the_door_and_walls_hide_the_other_room():
    scenario = build("room_to_room", TUNING_SEEDS[1])
    assert scenario.nodes == {"room_a": ["kinect_a1", "kinect_a2"], "room_b": ["kinect_b1"]}
    seen, _ = tracking(scenario, scenario.subject_id)
    room_a = seen["kinect_a1"] | seen["kinect_a2"]
    room_b = seen["kinect_b1"]
    assert room_a[:60].any() and room_b[-30:].all() and not room_a[-10:].any()
    assert (room_a & room_b).any()                          # both nodes see them in the doorway
    y = scenario.truth_m[:, 0, INDEX["pelvis"], 1]
    assert not room_b[y < 1.0].any()                        # deep in room A: behind the wall for kinect_b1


def test_the_games_patient_is_seen_by_the_two_sensors_it_stands_between():
    scenario = build("wide_area_lab", TUNING_SEEDS[2])
    assert scenario.world.roles[scenarios.PATIENT] == "patient"
    seen, ids = tracking(scenario, scenarios.PATIENT)
    assert seen["kinect_2"][15:].mean() > 0.95 and seen["kinect_3"][15:].mean() > 0.95
    truth = scenario.truth_m[:, 0]
    wrist_height = truth[:, INDEX["wrist_l"], 2]
    assert wrist_height.max() > truth[:, INDEX["head"], 2].max()     # the script raises the arms


def test_seeds_split_and_fix_the_scenario():
    assert not set(TUNING_SEEDS) & set(REPORT_SEEDS) and len(REPORT_SEEDS) >= 10
    a, b, c = build("walk_through", 3), build("walk_through", 3), build("walk_through", 4)
    assert np.array_equal(a.truth_m, b.truth_m)
    assert a.notes != c.notes
    assert np.array_equal(next(iter(a.run())).truth[1], next(iter(b.run())).truth[1])
    with pytest.raises(ValueError, match="unknown simulated scenario 'corridor'; choose from"):
        build("corridor", 0)


def test_a_ring_of_rgb_cameras_sees_the_patient_from_all_sides():
    scenario = build("wide_area_lab", TUNING_SEEDS[3], rgb_ring=4)
    assert [c.name for c in scenario.cameras] == ["rgb_1", "rgb_2", "rgb_3", "rgb_4"]
    frame = next(iter(scenario.run(with_cameras=True)))
    assert all(len(frame.images[c.name].people) == 1 for c in scenario.cameras)
    walk = build("walk_through", TUNING_SEEDS[3], rgb_ring=3)
    assert len(walk.cameras) == 3


def test_facing_the_sensors_while_stepping_sideways_infers_less_than_walking_past():
    def inferred_share(scenario):
        counts = []
        for frame in scenario.run():
            for s in scenario.sensors:
                for p in frame.messages[s.name].people:
                    if s.truth_id(p.person_id) == scenario.subject_id:
                        counts.append(float((p.confidence == 0.5).mean()))
        return np.mean(counts)
    side_on, facing = build("walk_through", 5), build("walk_through", 5, facing_sensors=True)
    assert "side-stepping" in facing.notes
    assert inferred_share(facing) < 0.5 * inferred_share(side_on)


def test_the_calibration_walk_keeps_the_whole_person_in_both_views_of_each_pair():
    scenario = scenarios.calibration_walk(TUNING_SEEDS[0], seconds_per_pair=20.0)
    assert [s.frame for s in scenario.sensors] == ["sensor"] * 3
    seen, _ = tracking(scenario, scenario.subject_id)
    names = [s.name for s in scenario.sensors]
    for a, b in zip(names, names[1:], strict=False):
        both = seen[a] & seen[b]
        assert both.sum() / scenario.rate_hz > 17.0, (a, b, both.sum())      # most of each pair's 20 s
    with pytest.raises(ValueError, match="no floor area both see"):
        far_apart = scenarios.three_sensors(0, frame="sensor")[::2]
        far_apart[1] = scenarios.SimulatedDepthSensor("far", scenarios.SensorPose((0.0, 20.0, 1.3)))
        scenarios.calibration_walk(0, sensors=far_apart)


def test_the_patient_starts_and_stops_walking_without_a_jump():
    scenario = scenarios.wide_area_lab(TUNING_SEEDS[0])
    feet = scenario.truth_m[:, 0][:, [INDEX["ankle_l"], INDEX["ankle_r"], INDEX["foot_l"], INDEX["foot_r"]]]
    step = np.linalg.norm(np.diff(feet, axis=0), axis=2)
    # measured: 5.5 cm at most in a frame (3 km/h swing); a step to 3 km/h at 12 s used to move an ankle 29 cm
    assert step.max() < 0.07, (step.max(), np.argmax(step.max(axis=1)) / scenario.rate_hz)
