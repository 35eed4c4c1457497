"""The fusers on the synthetic three-sensor walk-through: accuracy against the truth, hand-over, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from mocap.markerless.fusion import FilteredFuser, ThesisFuser
from mocap.markerless.fusion.thesis import merge
from mocap.markerless.fusion.views import views_of
from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose, PoseMessage

from .synthetic import Sensor, Walker, run, walk_through


def _errors(frames, fuser, truth_id=1):
    """(T, J) joint errors of the fused person nearest the truth (NaN where nothing fused), and the ids used."""
    out = np.full((len(frames), len(JOINTS)), np.nan)
    ids = []
    fused = []
    for k, (t, truth, messages) in enumerate(frames):
        people = fuser.update(t, messages)
        fused.append(people)
        if truth_id not in truth or not people:
            ids.append(None)
            continue
        errors = [np.linalg.norm(p.positions_m - truth[truth_id], axis=1) for p in people]
        best = int(np.argmin([np.nanmean(e) for e in errors]))
        out[k] = errors[best]
        ids.append(people[best].person_id)
    return out, ids, fused


def _single(frames, sensor):
    out = np.full((len(frames), len(JOINTS)), np.nan)
    for k, (_, truth, messages) in enumerate(frames):
        for person in messages[sensor].people:
            e = np.linalg.norm(person.positions_m - truth[1], axis=1)
            if np.nanmean(e) < 0.5:
                out[k] = e
    return out


@pytest.fixture(scope="module")
def walk():
    sensors, people, duration = walk_through(seed=1)
    return run(sensors, people, duration)


def test_filtered_beats_every_single_sensor_and_the_thesis_over_the_same_frames(walk):
    best, _, _ = _errors(walk, FilteredFuser())
    thesis, _, _ = _errors(walk, ThesisFuser())
    for sensor in range(3):
        single = _single(walk, sensor)
        frames = np.isfinite(single).any(axis=1)
        e_single, e_thesis, e_best = (np.nanmean(e[frames]) for e in (single, thesis, best))
        # measured (seed 1): single 0.100/0.101/0.105 m, thesis 0.089/0.077/0.091, filtered 0.088/0.074/0.084
        assert e_best < 0.9 * e_single, (sensor, e_single, e_best)
        assert e_best < e_thesis, (sensor, e_thesis, e_best)


def test_filtered_gains_more_on_white_noise():
    """Without the sensors' slow wobble the filter's averaging shows: ≥ 30 % below each single sensor."""
    sensors, people, duration = walk_through(seed=2)
    for s in sensors:
        s.ar_rho = 0.0
    frames = run(sensors, people, duration)
    best, _, _ = _errors(frames, FilteredFuser())
    for sensor in range(3):
        single = _single(frames, sensor)
        rows = np.isfinite(single).any(axis=1)
        assert np.nanmean(best[rows]) < 0.72 * np.nanmean(single[rows])


def test_hand_over_keeps_one_id_and_makes_no_jump(walk):
    error, ids, fused = _errors(walk, FilteredFuser())
    seen = [i for i in ids if i is not None]
    assert len(seen) > 0.9 * len(walk) and set(seen) == {seen[0]}
    pelvis = INDEX["pelvis"]
    at_hand_over, pelvis_steps = [], []
    cells_before = None
    for k in range(1, len(walk)):
        cells = frozenset(m.cell for m in walk[k][2] if m.people)
        if fused[k] and fused[k - 1]:
            moved = fused[k][0].positions_m - fused[k - 1][0].positions_m
            truth_moved = walk[k][1][1] - walk[k - 1][1][1]
            beyond = np.linalg.norm(moved - truth_moved, axis=1)     # a jump: motion the person did not make
            pelvis_steps.append(beyond[pelvis])
            if cells != cells_before:
                at_hand_over.append(np.nanmax(beyond))
        cells_before = cells
    # measured (seed 1): 7.5 cm at worst for any joint in a frame where the cells change (10.6 cm with the
    # correction uncapped), 5.8 cm for the pelvis (its noise at 4 m)
    assert len(at_hand_over) >= 4 and max(at_hand_over) < 0.10
    assert max(pelvis_steps) < 0.08


def test_a_crossing_bystander_keeps_their_own_id():
    sensors, people, duration = walk_through(seed=3, bystander=True)
    frames = run(sensors, people, duration)
    fuser = FilteredFuser()
    patient_ids, bystander_ids = set(), set()
    for t, truth, messages in frames:
        for person in fuser.update(t, messages):
            pelvis = person.positions_m[INDEX["pelvis"]]
            if not np.isfinite(pelvis).all():
                continue
            nearest = min(truth, key=lambda pid: np.linalg.norm(truth[pid][INDEX["pelvis"]] - pelvis))
            (patient_ids if nearest == 1 else bystander_ids).add(person.person_id)
    assert len(patient_ids) == 1 and patient_ids.isdisjoint(bystander_ids)


def test_thesis_uses_only_the_top_confidence_and_slerps_rotations():
    def person(x, conf, quat):
        p = PersonPose.empty(1)
        p.positions_m[0], p.confidence[0] = (x, 0.0, 1.0), conf
        p.orientations_xyzw = np.full((len(JOINTS), 4), np.nan)
        p.orientations_xyzw[0] = quat
        return p
    half = np.sin(np.pi / 4), np.cos(np.pi / 4)
    views = views_of([PoseMessage("a", 0, 0, [person(0.0, 1.0, (0, 0, 0, 1))]),
                      PoseMessage("b", 0, 0, [person(0.2, 1.0, (0, 0, half[0], half[1]))]),
                      PoseMessage("c", 0, 0, [person(5.0, 0.5, (1, 0, 0, 0))])])
    merged = merge(1, views)
    assert merged.positions_m[0].tolist() == pytest.approx([0.1, 0.0, 1.0])
    q = merged.orientations_xyzw[0]
    assert np.degrees(2 * np.arctan2(q[2], q[3])) == pytest.approx(45.0)
    assert not np.isfinite(merged.positions_m[1]).any() and merged.confidence[1] == 0


@pytest.mark.parametrize("fuser_type", [ThesisFuser, FilteredFuser])
def test_missing_joints_empty_cells_and_nobody_do_not_crash(fuser_type):
    fuser = fuser_type()
    nobody = PersonPose.empty(4)
    one = PersonPose.empty(2)
    one.positions_m[INDEX["head"]], one.confidence[INDEX["head"]] = (0.0, 0.0, 1.7), 1.0
    odd = PersonPose.empty(3)
    odd.positions_m[INDEX["pelvis"]] = (np.nan, 0.0, 1.0)        # a NaN coordinate with a confidence
    odd.confidence[INDEX["pelvis"]] = 1.0
    odd.positions_m[INDEX["neck"]], odd.confidence[INDEX["neck"]] = (0.0, 0.1, 1.5), 7.0     # > 1
    assert fuser.update(0.0, []) == []
    assert fuser.update(0.033, [PoseMessage("a", 0.033, 1, [])]) == []
    assert fuser.update(0.066, [PoseMessage("a", 0.066, 2, [nobody])]) == []
    people = fuser.update(0.1, [PoseMessage("a", 0.1, 3, [one]), PoseMessage("b", 0.1, 3, [odd])])
    assert len(people) == 1                                       # both near the same place: one person
    p = people[0]
    assert p.joint("head") is not None and p.joint("wrist_l") is None
    assert 0 <= p.confidence.max() <= 1
    fuser.reset()
    assert fuser.update(0.2, []) == []


def test_filtered_coasts_a_lost_joint_then_gives_it_up():
    fuser = FilteredFuser(max_coast_s=0.3)
    walker = Walker((0.0, 0.0), 0.0, 0.5)
    for k in range(30):
        t = k / 30
        p = PersonPose(1, walker.joints(t), np.ones(len(JOINTS)))
        if k >= 20:
            p.positions_m[INDEX["wrist_l"]], p.confidence[INDEX["wrist_l"]] = np.nan, 0.0
        [out] = fuser.update(t, [PoseMessage("a", t, k, [p])])
        if k == 22:
            assert 0 < out.confidence[INDEX["wrist_l"]] < 1      # coasting, less sure
        if k == 29:
            assert out.joint("wrist_l") is None                  # 0.3 s without data: given up
    lengths = fuser.bone_lengths_m(1)
    assert lengths["hip_l-knee_l"] == pytest.approx(0.45, abs=0.01)


def test_inferred_joints_barely_move_a_tracked_one():
    fuser = FilteredFuser()
    walker = Walker((0.0, 0.0), 0.0, 0.0)
    for k in range(30):
        t = k / 30
        truth = walker.joints(t)
        inferred = truth + 0.3                                    # a wild guess of the other sensor
        [out] = fuser.update(t, [PoseMessage("a", t, k, [PersonPose(1, truth, np.ones(len(JOINTS)))]),
                                 PoseMessage("b", t, k, [PersonPose(5, inferred, np.full(len(JOINTS), 0.5))])])
    assert np.nanmax(np.linalg.norm(out.positions_m - truth, axis=1)) < 0.03


def test_a_lone_sensor_is_followed_without_lag_beyond_a_few_centimetres():
    sensor = Sensor("k", (0.0, 3.0, 1.3), -np.pi / 2, seed=5, sigma0_m=0.0, sigma_per_m2=0.0, dropout=0.0,
                    extrinsic_error=(0.0, 0.0), inferred_bias_m=0.0)
    frames = run([sensor], {1: Walker((-1.5, 0.0), 0.0, 1.0, 0.0, 3.0)}, 3.0)
    error, _, _ = _errors(frames, FilteredFuser())
    assert np.nanmean(error[15:]) < 0.03


def test_messages_of_unsynchronised_cells_are_carried_forward_to_the_frame():
    """Cells at their own 30 Hz phases; the node fuses each cell's latest message at its own 30 Hz clock."""
    sensors, people, duration = walk_through(seed=5)
    for s in sensors:
        s.extrinsic_error = (0.0, 0.0)
    walker = people[1]
    latest = {}
    results = {"best": [], "thesis": []}
    fusers = {"best": FilteredFuser(), "thesis": ThesisFuser()}
    for k in range(int(duration * 90)):
        t = k / 90                                       # 90 Hz ticks: cell k reports on ticks k, k + 3, ...
        sensor = sensors[k % 3]
        latest[sensor.name] = sensor.observe(t, {1: walker.joints(t)})
        if k % 3 == 2:                                   # the node's frame
            for name, fuser in fusers.items():
                out = fuser.update(t, list(latest.values()))
                if out:
                    results[name].append(np.nanmean(np.linalg.norm(out[0].positions_m - walker.joints(t), axis=1)))
    # measured: filtered 0.085 m (0.0854 without carrying messages forward), thesis 0.091 m
    assert np.mean(results["best"]) < 0.97 * np.mean(results["thesis"])


def test_a_nodes_merge_counts_as_many_sensors_as_it_merged():
    def node(name, x, sources):
        p = PersonPose.empty(1)
        p.positions_m[INDEX["pelvis"]], p.confidence[INDEX["pelvis"]] = (x, 0.0, 1.0), 1.0
        return PoseMessage(name, 0.0, 0, [p], [PoseMessage(f"{name}_{k}", 0.0, 0, [p]) for k in range(sources)])
    [merged] = ThesisFuser().update(0.0, [node("room_a", 0.0, 2), node("room_b", 0.3, 1)])
    assert merged.positions_m[INDEX["pelvis"], 0] == pytest.approx(0.1)          # (2 × 0 + 1 × 0.3) / 3
    [filtered] = FilteredFuser().update(0.0, [node("room_a", 0.0, 2), node("room_b", 0.3, 1)])
    assert filtered.positions_m[INDEX["pelvis"], 0] == pytest.approx(0.1)


def test_a_hidden_arm_moves_with_its_mirrored_shoulder_along_the_line_of_sight():
    from mocap.markerless.fusion.filtered import _anchor_hidden_limbs, _mirror_far_side
    # a side view from a sensor at 1.3 m looking along +x: the person's right side is far (x larger); the tracker
    # puts the hidden right shoulder, elbow and wrist 12 cm too near the sensor along its line of sight, the elbow
    # also 3 cm off across it (its own error, which the shoulder's correction must not undo)
    sensor = np.array([0.0, 0.0, 1.3])
    truth = np.full((len(JOINTS), 3), np.nan)
    for name, xyz in {"neck": (2.5, 0.0, 1.45), "shoulder_l": (2.32, 0.0, 1.42), "shoulder_r": (2.68, 0.0, 1.42),
                      "elbow_r": (2.7, 0.02, 1.12), "wrist_r": (2.72, 0.05, 0.88)}.items():
        truth[INDEX[name]] = xyz
    c = np.where(np.isfinite(truth[:, 0]), 1.0, 0.0)
    raw = truth.copy()
    for name in ("shoulder_r", "elbow_r", "wrist_r"):
        c[INDEX[name]] = 0.5
        ray = truth[INDEX[name]] - sensor
        raw[INDEX[name]] -= 0.12 * ray / np.linalg.norm(ray)
    raw[INDEX["elbow_r"], 1] += 0.03
    z, cz = raw[None], c[None]
    mirrored, cm = _mirror_far_side(z, cz)
    assert np.linalg.norm(mirrored[0, INDEX["shoulder_r"]] - truth[INDEX["shoulder_r"]]) < 0.01
    anchored = _anchor_hidden_limbs(z, mirrored, cm, sensor[None])[0]
    for name in ("elbow_r", "wrist_r"):       # the depth error gone, the elbow's own sideways error kept
        error = anchored[INDEX[name]] - truth[INDEX[name]]
        error[1] -= 0.03 if name == "elbow_r" else 0.0
        assert np.linalg.norm(error) < 0.02, (name, error)
    assert np.allclose(anchored[INDEX["shoulder_l"]], raw[INDEX["shoulder_l"]])      # tracked: left alone
    # a tracked elbow stops the shift: the wrist below it keeps the sensor's place
    c2 = cm.copy()
    c2[0, INDEX["elbow_r"]] = 1.0
    stopped = _anchor_hidden_limbs(z, mirrored, c2, sensor[None])[0]
    assert np.allclose(stopped[INDEX["wrist_r"]], raw[INDEX["wrist_r"]])


def test_sensor_positions_are_checked():
    fuser = FilteredFuser(sensor_positions_m={"k1": (0.0, -2.5, 1.3)})
    fuser.set_sensor_position("k2", [0.0, 0.0, 1.3])
    assert sorted(fuser.sensor_positions_m) == ["k1", "k2"]
    fuser.set_sensor_position("k1", None)
    assert sorted(fuser.sensor_positions_m) == ["k2"]
    with pytest.raises(ValueError, match="sensor position of cell 'k3'.*x, y, z"):
        fuser.set_sensor_position("k3", (1.0, 2.0))


def test_a_person_back_after_every_cell_lost_them_restarts_where_they_are_seen():
    """All cells lose the person for a quarter second (a therapist passing in front): the coasted state is stale,
    nothing was shown meanwhile, so the joints restart where the cells see them (moving with the person) instead of
    catching up over frames and overshooting (15 cm 'jumps' on the walk-through with a therapist crossing)."""
    def where(t):
        return min(t, 32 / 30)                                  # walking at 1 m/s along x, stopping unseen

    def cell(t, seen=True):
        person = PersonPose.empty(1)
        for name, height in (("pelvis", 1.0), ("neck", 1.5), ("hip_l", 0.95), ("hip_r", 0.95)):
            person.positions_m[INDEX[name]] = (where(t), 0.1 if name == "hip_l" else -0.1 if name == "hip_r" else 0.0,
                                               height)
            person.confidence[INDEX[name]] = 1.0
        return PoseMessage("k1", t, 0, [person] if seen else [])
    fuser = FilteredFuser(rate_hz=30.0)
    ids, errors = set(), []
    for k in range(80):
        t = k / 30
        people = fuser.update(t, [cell(t, seen=not 30 <= k < 38)])
        for person in people:
            ids.add(person.person_id)
            errors.append((k, abs(float(person.positions_m[INDEX["pelvis"], 0]) - where(t))))
    assert len(ids) == 1 and not any(30 <= k < 38 for k, _ in errors)
    back = [e for k, e in errors if k >= 38]
    # measured: 0 from the first frame back (without the restart: 12 mm, then 9, 9, 8 ...)
    assert back[0] < 0.002 and max(back) < 0.005, back[:6]
