"""Worlds: each a lab's description, deterministic per seed, delivering the rate, length, markers, ghosts and
occlusions it promises, its marker sets on the right bones, and soft tissue that slides but stays bounded."""
import numpy as np
import pytest

from mocap.simulate.marker_sets import build_marker_set
from mocap.simulate.trial import GHOST
from mocap.simulate.worlds import REPORT_SEEDS, TUNING_SEEDS, WORLDS, World, world_trial

SECONDS = 3.0
MARKERS = {"thesis36": 36, "plugin_gait": 39, "clusters": 52, "sparse": 30}


@pytest.fixture(scope="module", params=sorted(WORLDS))
def drawn(request):
    return WORLDS[request.param], world_trial(request.param, TUNING_SEEDS[0], seconds=SECONDS)


def test_seed_sets_are_disjoint_from_each_other_and_from_the_other_benchmarks():
    assert not set(TUNING_SEEDS) & set(REPORT_SEEDS)
    used_elsewhere = set(range(1, 81)) | set(range(100, 800)) | set(range(1000, 1010))
    assert not (set(TUNING_SEEDS) | set(REPORT_SEEDS)) & used_elsewhere


def test_worlds_span_the_marker_sets_rates_and_lengths_labs_use():
    assert {w.marker_set for w in WORLDS.values()} == set(MARKERS)
    assert {60.0, 100.0, 120.0, 200.0} <= {w.rate_hz for w in WORLDS.values()}
    lengths = [w.seconds for w in WORLDS.values()]
    assert min(lengths) == 10.0 and max(lengths) == 60.0
    assert max(w.proportion_jitter for w in WORLDS.values()) >= 0.15
    assert min(w.height_range_m[0] for w in WORLDS.values()) < 1.2


def test_a_world_is_the_same_trial_for_the_same_seed_and_another_for_another(drawn):
    world, trial = drawn
    again = world_trial(world, TUNING_SEEDS[0], seconds=SECONDS)
    assert np.array_equal(trial.points_mm, again.points_mm, equal_nan=True)
    other = world_trial(world, TUNING_SEEDS[1], seconds=SECONDS)
    assert other.body.height_m != trial.body.height_m


def test_a_second_take_keeps_the_subject_and_suit_but_not_the_motion(drawn):
    world, trial = drawn
    take = world_trial(world, TUNING_SEEDS[0], seconds=SECONDS, take=1)
    assert take.body.height_m == trial.body.height_m
    assert np.array_equal(take.layout.local_m, trial.layout.local_m)
    assert not np.allclose(take.joint_centres_mm[-1], trial.joint_centres_mm[-1])


def test_trial_has_the_worlds_rate_length_and_marker_count(drawn):
    world, trial = drawn
    assert trial.rate_hz == world.rate_hz
    assert trial.points_mm.shape[0] == round(SECONDS * world.rate_hz)
    assert len(trial.layout.names) == MARKERS[world.marker_set]
    assert world_trial(world, TUNING_SEEDS[0]).points_mm.shape[0] == round(world.seconds * world.rate_hz)


def test_occlusion_and_ghosts_come_at_the_worlds_rates(drawn):
    world, trial = drawn
    hidden = np.isnan(trial.markers_mm[:, :, 0]).mean()
    assert hidden == pytest.approx(world.occlusion_fraction, abs=0.03)
    frames = trial.points_mm.shape[0]
    lives = trial.ghost_frames
    static = lives[lives == frames] if world.static_reflections else lives[:0]
    transient = lives[lives < frames] if world.static_reflections else lives
    assert len(static) == world.static_reflections
    expected = world.ghosts_per_s * SECONDS
    assert abs(len(transient) - expected) <= 4 * np.sqrt(expected) + 1          # a Poisson count
    low, high = (s * world.rate_hz for s in world.ghost_life_s)
    assert ((transient >= max(1, int(low))) & (transient <= high + 1)).all()
    assert (trial.identity == GHOST).sum() == lives.sum()     # every ghost frame reaches the point cloud


def test_the_cameras_only_add_noise_to_what_the_skin_carries(drawn):
    world, trial = drawn
    seen = np.isfinite(trial.markers_mm[:, :, 0])
    # Jumps (20-80 mm) frame some occlusions; everything else is the noise's few SDs.
    error = np.linalg.norm(trial.markers_mm - trial.exact_mm, axis=2)[seen]
    assert np.percentile(error, 90) < 4 * world.noise_sd_mm


def test_soft_tissue_slides_markers_on_the_bone_within_its_bound(drawn):
    world, trial = drawn
    slide = np.linalg.norm(trial.skin_mm, axis=2)
    if world.soft_tissue_mm == 0:
        assert slide.max() == 0
        return
    plated = trial.plate_of >= 0
    # A plate also turns a few degrees: its markers, up to ~10 cm from its centre, move a little more.
    bound = world.soft_tissue_mm * np.where(plated, 1.6, 1.0)
    assert (slide <= bound[None] + 1e-9).all()
    assert np.percentile(slide.max(axis=0), 50) > 0.3 * world.soft_tissue_mm


def test_soft_tissue_follows_the_joint_angles_not_the_clock():
    trial = world_trial("thesis36_lab_60hz", TUNING_SEEDS[2], seconds=8.0)
    knee = trial.body.index("shank_l")
    first = int(trial.rate_hz)            # the T-pose second: joints at rest, so no slide
    on_shank = np.flatnonzero(trial.layout.segment_index == knee)
    assert np.abs(trial.skin_mm[:first // 2, on_shank]).max() < 0.05 * 6.0
    # The slide of a shank marker is explained by the knee and ankle angles (its drive), linearly to first order.
    from mocap.simulate.soft_tissue import joint_drive
    drive = joint_drive(trial.body, trial.motion, knee)
    x = np.column_stack([drive, np.ones(len(drive))])
    y = trial.skin_mm[:, on_shank[0]]
    fit, *_ = np.linalg.lstsq(x, y, rcond=None)
    explained = 1 - np.var(y - x @ fit) / np.var(y)
    assert explained > 0.7


def test_soft_tissue_leaves_a_cluster_plate_rigid():
    trial = world_trial("clusters_100hz", TUNING_SEEDS[0], seconds=4.0)
    plate = np.flatnonzero(trial.plate_of == 5)
    a, b = trial.exact_mm[:, plate[0]], trial.exact_mm[:, plate[1]]
    assert np.ptp(np.linalg.norm(a - b, axis=1)) < 1e-6
    assert np.abs(trial.skin_mm[:, plate]).max() > 1.0


PIG_SEGMENT = {"LFHD": "head", "C7": "upper_torso", "RBAK": "upper_torso", "LSHO": "upper_torso",
               "RUPA": "upper_arm_r", "LELB": "upper_arm_l", "RWRA": "forearm_r", "LWRB": "forearm_l",
               "RFIN": "hand_r", "LASI": "lower_torso", "RPSI": "lower_torso", "LKNE": "thigh_l",
               "RTIB": "shank_r", "LANK": "shank_l", "RHEE": "foot_r", "LTOE": "foot_l"}


def test_plugin_gait_markers_sit_on_their_landmarks_bones():
    trial = world_trial("plugin_gait_120hz", TUNING_SEEDS[0], seconds=1.0)
    names = trial.layout.names
    for marker, segment in PIG_SEGMENT.items():
        assert trial.body.names[trial.layout.segment_index[names.index(marker)]] == segment, marker
    # Where anatomy puts the landmarks (x forward, y left, z up), placed without error on the T-posed body.
    layout, _ = build_marker_set("plugin_gait", trial.body, np.random.default_rng(0), placement_sd_mm=0.0)
    from mocap.simulate.truth import _tpose_joints
    joints = _tpose_joints(trial.body)
    at = {n: (joints[k] + p) * 1000 for n, k, p in zip(layout.names, layout.segment_index, layout.local_m, strict=True)}
    assert at["LASI"][1] > 0 > at["RASI"][1] and at["LASI"][0] > at["LPSI"][0]
    assert at["LFHD"][2] > at["C7"][2] > at["STRN"][2] > at["LASI"][2] > at["LKNE"][2] > at["LANK"][2]
    assert at["LTOE"][0] > at["LANK"][0] > at["LHEE"][0] and at["LHEE"][2] < at["LANK"][2]
    assert at["LWRA"][0] > at["LWRB"][0] and at["LFIN"][1] > at["LWRA"][1] > at["LELB"][1] > at["LSHO"][1]
    assert at["CLAV"][0] > at["C7"][0] and at["RBAK"][1] < 0
    assert 0 < at["LHEE"][2] < at["LANK"][2]          # on the shoe, above the floor


def test_placement_error_has_the_asked_spread():
    trial = world_trial("plugin_gait_120hz", TUNING_SEEDS[0], seconds=1.0)
    exact, _ = build_marker_set("plugin_gait", trial.body, np.random.default_rng(0), placement_sd_mm=0.0)
    off, _ = build_marker_set("plugin_gait", trial.body, np.random.default_rng(0), placement_sd_mm=10.0)
    assert np.std((off.local_m - exact.local_m) * 1000) == pytest.approx(10.0, rel=0.25)


def test_every_marker_set_instruments_every_bone_and_mirrors_the_sides():
    world = WORLDS["clusters_100hz"]
    trial = world_trial(world, TUNING_SEEDS[0], seconds=1.0)
    for name in MARKERS:
        layout, _ = build_marker_set(name, trial.body, np.random.default_rng(0))
        counts = np.bincount(layout.segment_index, minlength=15)
        assert (counts >= 1).all(), name
        for k, segment in enumerate(trial.body.names):
            if segment.endswith("_l") and name != "thesis36":     # the thesis suit is sewn at random
                assert counts[k] == counts[trial.body.index(segment[:-2] + "_r")], (name, segment)
        spacing = min(np.linalg.norm(layout.local_m[i] - layout.local_m[j]) for i in range(len(layout.names))
                      for j in range(i) if layout.segment_index[i] == layout.segment_index[j])
        assert spacing > 0.03, name       # blobs closer than this merge on a camera


def test_a_world_with_a_wrong_marker_set_or_name_says_what_to_choose():
    with pytest.raises(ValueError, match="marker_set 'vicon' is not one of thesis36"):
        World("bad", "vicon", 60.0, 10.0)
    with pytest.raises(ValueError, match="unknown world 'nowhere'; choose one of thesis36_60hz"):
        world_trial("nowhere", 1)


def test_a_world_trial_goes_through_calibration():
    from mocap.calibrate.pipeline import calibrate
    from mocap.io import PointData
    trial = world_trial("sparse_120hz", TUNING_SEEDS[0], seconds=4.0)
    result = calibrate(PointData("world", trial.rate_hz, [], trial.points_mm))
    assert result.skeleton is not None or result.problems        # an outcome, not a crash
    assert result.fragments is not None
    # The scoring of bench/calibration reads these: every channel's identity is a marker, a ghost or empty.
    assert set(np.unique(trial.identity)) <= set(range(len(trial.layout.names))) | {-1, -2}


def test_command_line_lists_the_worlds_and_writes_a_trial(tmp_path, capsys):
    import json

    from mocap.io import read_points
    from mocap.simulate.worlds import main
    assert main([]) == 0
    assert set(json.loads(capsys.readouterr().out)) == set(WORLDS)
    assert main(["clusters_200hz", "--seed", str(TUNING_SEEDS[0]), "--seconds", "1", "--take", "1",
                 "--out", str(tmp_path / "w")]) == 0
    written = json.loads(capsys.readouterr().out)
    data = read_points(written["c3d"])
    assert data.rate_hz == 200.0 and data.frames == 200 and written["markers"] == 52
    assert main(["atlantis", "--out", str(tmp_path / "x")]) == 2
    assert "unknown world 'atlantis'" in capsys.readouterr().err
