"""The fusers, the patient choice and the extrinsics on helper C's simulated depth sensors (the 5.4.4.2
walk-through), tuning seeds only (`mocap.markerless.simulate.scenarios.TUNING_SEEDS`: report seeds are for G's
benchmark and must not be tuned on)."""
from __future__ import annotations

import numpy as np
import pytest

scenarios = pytest.importorskip("mocap.markerless.simulate.scenarios",
                                reason="the simulated sensors (mocap.markerless.simulate) are not here yet")

from mocap.markerless.extrinsics import estimate_extrinsics  # noqa: E402
from mocap.markerless.fusion import FilteredFuser, ThesisFuser  # noqa: E402
from mocap.markerless.fusion.patient import PatientSelector  # noqa: E402
from mocap.markerless.joints import INDEX  # noqa: E402

SEED = scenarios.TUNING_SEEDS[0]


def _score(scenario):
    frames = list(scenario.run())
    names = [s.name for s in scenario.sensors]
    fusers = {"thesis": ThesisFuser(), "best": FilteredFuser()}
    error = {n: np.full((len(frames), 27), np.nan) for n in fusers}
    single = np.full((len(names), len(frames), 27), np.nan)
    ids = {n: set() for n in fusers}
    jump = {n: 0.0 for n in fusers}
    last = {n: None for n in fusers}
    for k, frame in enumerate(frames):
        truth = frame.truth[scenario.subject_id]
        messages = [frame.messages[n] for n in names]
        for name, fuser in fusers.items():
            near = [p for p in fuser.update(frame.time_s, messages)
                    if np.nanmean(np.linalg.norm(p.positions_m - truth, axis=1)) < 0.5]
            if near:
                error[name][k] = np.linalg.norm(near[0].positions_m - truth, axis=1)
                ids[name].add(near[0].person_id)
                if last[name] is not None:
                    beyond = (near[0].positions_m - last[name][0]) - (truth - last[name][1])
                    jump[name] = max(jump[name], float(np.nanmax(np.linalg.norm(beyond, axis=1))))
                last[name] = (near[0].positions_m.copy(), truth)
            else:
                last[name] = None
        for s, message in enumerate(messages):
            for person in message.people:
                e = np.linalg.norm(person.positions_m - truth, axis=1)
                if np.nanmean(e) < 0.5:
                    single[s, k] = e
    return error, single, ids, jump


@pytest.fixture(scope="module")
def walk():
    return _score(scenarios.walk_through(SEED))


def test_filtered_beats_each_sensor_and_the_thesis_on_the_simulated_walk_through(walk):
    error, single, _, _ = walk
    for s in range(single.shape[0]):
        rows = np.isfinite(single[s]).any(axis=1)
        e_single, e_thesis, e_best = (float(np.nanmean(e[rows])) for e in (single[s], error["thesis"], error["best"]))
        # measured (seed 0): single 0.053/0.055/0.057 m, thesis 0.048/0.041/0.051, filtered 0.041/0.032/0.037
        # (tuning seeds 0-7: filtered/single 0.66-0.78 for the worst sensor, the thesis's 0.87-0.95)
        assert e_best < 0.82 * e_single and e_best < 0.9 * e_thesis, (s, e_single, e_thesis, e_best)


def test_one_id_and_no_jump_over_10_cm_through_both_hand_overs(walk):
    _, _, ids, jump = walk
    assert len(ids["best"]) == 1
    # measured (seed 0): 8.8 cm at worst for any joint in any frame (the thesis's merge: 25 cm); other tuning seeds
    # reach 10-20 cm in a frame or two right after acquisition, at the frustum's edge, where the sensor clamps an
    # inferred foot or elbow while it swings (a joint held still while the truth moves counts as a jump here)
    assert jump["best"] < 0.10 < jump["thesis"]


@pytest.mark.parametrize("known_sensors", [True, False])
def test_30_percent_below_the_best_sensor_on_its_own_joint_frames(known_sensors):
    """Issue 21's goal as the benchmark scores it: the best single sensor (lowest mean error over the joint-frames
    it reported) against the fused subject on exactly those joint-frames, with and without the fuser knowing where
    the sensors are (the hidden limbs' depth along each sensor's line of sight)."""
    scenario = scenarios.walk_through(SEED)
    fuser = FilteredFuser(sensor_positions_m=scenario.sensor_positions_m if known_sensors else None)
    frames = len(scenario.times_s)
    sensor_error = {s.name: np.full((frames, 27), np.nan) for s in scenario.sensors}
    fused = np.full((frames, 27), np.nan)
    for k, frame in enumerate(scenario.run()):
        truth = frame.truth[scenario.subject_id]
        for sensor in scenario.sensors:
            for person in frame.messages[sensor.name].people:
                if sensor.truth_id(person.person_id) == scenario.subject_id:
                    sensor_error[sensor.name][k] = np.linalg.norm(person.positions_m - truth, axis=1)
        for person in fuser.update(frame.time_s, list(frame.messages.values())):
            if np.linalg.norm(person.positions_m[INDEX["pelvis"], :2] - truth[INDEX["pelvis"], :2]) < 0.6:
                fused[k] = np.where(person.confidence > 0, np.linalg.norm(person.positions_m - truth, axis=1), np.nan)
    means = {n: float(np.nanmean(e[np.isfinite(e) & np.isfinite(fused)])) for n, e in sensor_error.items()}
    best = min(means, key=means.__getitem__)
    mask = np.isfinite(sensor_error[best]) & np.isfinite(fused)
    ratio = float(fused[mask].mean()) / means[best]
    # measured (seed 0, the tuning seeds' hardest): 0.69 with the sensors' positions and without (tuning seeds 0-7
    # pooled, as the bench: 36.6 % and 36.2 % below the best sensor; report seeds 100-119: 38.3 % and 37.7 %)
    assert ratio < 0.71, (best, means, ratio)


def test_the_therapist_walking_past_never_takes_the_avatar():
    scenario = scenarios.walk_through(SEED, bystander=True)
    names = [s.name for s in scenario.sensors]
    fuser, chooser = FilteredFuser(), PatientSelector(anyone=True, dwell_s=0.3)
    chosen, wrong = set(), 0
    for frame in scenario.run():
        patient = chooser.select(frame.time_s, fuser.update(frame.time_s, [frame.messages[n] for n in names]))
        if patient is None:
            continue
        chosen.add(patient.person_id)
        pelvis = patient.positions_m[INDEX["pelvis"]]
        wrong += int(np.linalg.norm(pelvis - frame.truth[scenario.subject_id][INDEX["pelvis"]]) > 0.5)
    assert len(chosen) == 1 and wrong == 0


def test_extrinsics_of_neighbouring_sensors_from_the_walk_through():
    scenario = scenarios.walk_through(SEED, frame="sensor")
    a, b = scenario.sensors[0], scenario.sensors[1]
    tracks = {a.name: ([], [], []), b.name: ([], [], [])}
    for frame in scenario.run():
        for name in tracks:
            people = frame.messages[name].people
            if people:
                tracks[name][0].append(frame.time_s)
                tracks[name][1].append(people[0].positions_m)
                tracks[name][2].append(people[0].confidence)
    fit = estimate_extrinsics(*(np.array(v) for v in tracks[a.name]), *(np.array(v) for v in tracks[b.name]))
    truth = np.linalg.inv(a.sensor_to_lab) @ b.sensor_to_lab
    angle = np.degrees(np.arccos(np.clip((np.trace(truth[:3, :3].T @ fit.rotation) - 1) / 2, -1, 1)))
    shift = np.linalg.norm(fit.translation_m - truth[:3, 3])
    # measured (seed 0): 4.8 cm, 1.0° from 328 pairs (tuning seeds 0-7, both pairs: 0.3-12 cm, mean 4.5 cm; 0.4-2.7°,
    # mean 1.1°): two sensors 2.5 m apart see the subject at 2.4 m together for about half a second, and 1° is
    # already 4 cm at the 2.4 m from B's origin to the data
    assert angle < 2.0 and shift < 0.06, (angle, shift, fit.pairs)


def test_triangulating_the_simulated_colour_cameras_keypoints():
    from mocap.markerless.fusion.triangulation import triangulate
    scenario = scenarios.build("wide_area_lab", SEED)
    cameras = [c.camera for c in scenario.cameras]
    errors = []
    for k, frame in enumerate(scenario.run(with_cameras=True)):
        if k % 5:
            continue
        px = np.full((len(cameras), 27, 2), np.nan)
        confidence = np.zeros((len(cameras), 27))
        for c, camera in enumerate(scenario.cameras):
            for person in frame.images[camera.name].people:
                if camera.truth_id(person.person_id) == scenario.subject_id:
                    px[c], confidence[c] = person.keypoints_px, person.confidence
        result = triangulate(cameras, px, confidence)
        errors.append(np.linalg.norm(result.positions_m - frame.truth[scenario.subject_id], axis=1))
    # measured (seed 0, every frame): median 2.6 cm, mean 3.1 cm, two views (the cameras sit side by side)
    assert np.nanmedian(errors) < 0.04
