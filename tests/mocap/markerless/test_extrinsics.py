"""Extrinsics between two cells from a person walking through both views, against the known truth."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.markerless.extrinsics import ExtrinsicsError, estimate_extrinsics, fit_rigid, paired_points
from mocap.markerless.joints import INDEX, JOINTS

from .fusion.synthetic import Sensor, Walker, run


def recording(frames, sensor):
    times, positions, confidence = [], [], []
    for t, _, messages in frames:
        people = messages[sensor].people
        if people:
            times.append(t)
            positions.append(people[0].positions_m)
            confidence.append(people[0].confidence)
    return np.array(times), np.array(positions), np.array(confidence)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6])
def test_from_a_walk_within_4_cm_and_2_degrees(seed):
    sensors = [Sensor(f"k{k}", (x, 3.0, 1.3), -np.pi / 2, seed=seed * 10 + k, extrinsic_error=(0.0, 0.0))
               for k, x in enumerate((-1.25, 1.25))]
    # a slow walk on a slanted path, so the views share more than a straight line (as a calibration walk would)
    frames = run(sensors, {1: Walker((-2.5, -0.5), 0.25, 0.5, 0.0, 10.0)}, 10.0)
    ta, pa, ca = recording(frames, 0)
    tb, pb, cb = recording(frames, 1)
    true = Rotation.from_euler("z", 35 + seed, degrees=True)
    shift = np.array([2.5, -0.4, 0.05])
    # B reports in its own axes (p_lab = R p_b + t), at half A's rate (interpolation aligns it)
    pb_own = true.inv().apply((pb - shift).reshape(-1, 3)).reshape(pb.shape)
    tb, pb_own, cb = tb[::2], pb_own[::2], cb[::2]
    rng = np.random.default_rng(seed)
    swap = rng.random(len(tb)) < 0.1                                 # left/right confusions, confidently reported
    for a, b in (("wrist_l", "wrist_r"), ("knee_l", "knee_r")):
        pb_own[swap, INDEX[a]], pb_own[swap, INDEX[b]] = pb_own[swap, INDEX[b]], pb_own[swap, INDEX[a]].copy()
        cb[swap, INDEX[a]] = cb[swap, INDEX[b]] = 1.0
    # the synthetic sensor's joints are all equally noisy: no steadiness prior (the simulated Kinect's test uses it)
    fit = estimate_extrinsics(ta, pa, ca, tb, pb_own, cb, joint_weights=np.ones(len(JOINTS)))
    angle_error = np.degrees((Rotation.from_matrix(fit.rotation) * true.inv()).magnitude())
    # measured (seeds 1-6): 1.6-3.6 cm and 0.3-0.8°: the sensors' noise at 3-4 m is 4-6 cm per joint, and B's
    # origin lies 3 m from the data, so 0.7° of rotation error is already 3.6 cm of translation error there
    assert np.linalg.norm(fit.translation_m - shift) < 0.04 and angle_error < 2.0
    assert fit.pairs > 200 and fit.inliers < fit.pairs and 0 < fit.rms_m < 0.2
    assert np.allclose(fit.to_json()["rotation"], fit.rotation, atol=1e-8)
    print(seed, f"extrinsics error {np.linalg.norm(fit.translation_m - shift):.4f} m {angle_error:.3f} deg, "
          f"rms {fit.rms_m:.4f} m, {fit.inliers}/{fit.pairs} inliers")


def test_pairs_need_both_cells_at_the_time_and_no_long_gap():
    ta = np.array([0.0, 0.1, 0.2, 1.0])
    tb = np.array([0.05, 0.15, 0.9, 1.1])
    pa = np.zeros((4, len(JOINTS), 3))
    pb = np.ones((4, len(JOINTS), 3))
    c = np.ones((4, len(JOINTS)))
    b, a, joint = paired_points(ta, pa, c, tb, pb, c, max_gap_s=0.15)
    assert len(b) == len(JOINTS)                                     # only t = 0.1 lies between close B frames


def test_too_little_overlap_says_what_to_record():
    with pytest.raises(ExtrinsicsError, match="walking through the overlap"):
        fit_rigid(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.c_[np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)]
    with pytest.raises(ExtrinsicsError, match="on a line"):
        fit_rigid(line, line)


def test_a_calibration_walk_within_3_cm_and_2_degrees():
    """The calibration procedure (`scenarios.calibration_walk`: figure-eights over the overlap of a neighbouring
    pair) on the simulated Kinects, in their own frames, against the true relative pose."""
    scenarios = pytest.importorskip("mocap.markerless.simulate.scenarios")
    seed = scenarios.TUNING_SEEDS[1]
    pair = scenarios.three_sensors(seed, frame="sensor")[:2]
    scenario = scenarios.calibration_walk(seed, sensors=pair, seconds_per_pair=24.0)
    tracks = {s.name: ([], [], []) for s in pair}
    for frame in scenario.run():
        for s in pair:
            people = frame.messages[s.name].people
            if people:
                for part, value in zip(tracks[s.name], (frame.time_s, people[0].positions_m, people[0].confidence),
                                       strict=True):
                    part.append(value)
    a, b = (tuple(np.array(v) for v in tracks[s.name]) for s in pair)
    truth = np.linalg.inv(pair[0].sensor_to_lab) @ pair[1].sensor_to_lab
    errors = {}
    for offsets in (True, False):
        fit = estimate_extrinsics(*a, *b, joint_offsets=offsets)
        angle = np.degrees((Rotation.from_matrix(fit.rotation) * Rotation.from_matrix(truth[:3, :3]).inv()).magnitude())
        errors[offsets] = (float(np.linalg.norm(fit.translation_m - truth[:3, 3])), float(angle))
    # measured (seed 1): 0.8 cm, 0.14° from each joint's motion; 0.7 cm, 0.26° from the joints' places (tuning seeds
    # 0-7, both pairs: 0.90 cm mean, max 1.74 cm, 0.18° mean, max 0.30°; from the places: 1.71 cm, max 4.15, 0.47°)
    assert errors[True][0] < 0.03 and errors[True][1] < 2.0, errors
    assert errors[True][1] <= errors[False][1] + 0.05, errors
