"""The skeleton tracker against the simulator's truth: labels, angles, losing and finding the body, bad input."""
import numpy as np
import pytest

from mocap.simulate.markers import Artefacts, soma_corruption
from mocap.simulate.score import LabelScore, angle_between_deg
from mocap.simulate.trial import shuffle_channels, simulate_trial
from mocap.simulate.truth import truth_posture, truth_skeleton
from mocap.track.model import TrackingModel
from mocap.track.tracker import INVERSE_KINEMATICS, MEASURED, Tracker

CLEAN = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0, ghosts_per_s=0.0, jump_probability=0.0)


def _track(trial, skeleton=None):
    skeleton = skeleton or truth_skeleton(trial.body, trial.layout)
    model = TrackingModel.from_skeleton(skeleton)
    tracker = Tracker(model)
    return model, skeleton, tracker, [tracker.step(p) for p in trial.points_mm]


def _score(model, trial, frames) -> LabelScore:
    index = [trial.layout.names.index(n) for n in model.marker_names]
    score = LabelScore()
    for f, frame in enumerate(frames):
        score.add(frame.labels, trial.identity[f], index)
    return score


def _angles(model, skeleton, trial, frames) -> np.ndarray:
    world, _ = truth_posture(trial, skeleton)
    return np.array([angle_between_deg(f.relative[1:], model.relative_from_world(w)[1:])
                     for f, w in zip(frames, world, strict=True)])


def test_a_clean_gym_motion_is_labelled_completely_and_its_angles_follow_the_truth():
    trial = simulate_trial(seed=21, motion="gym", seconds=6.0, artefacts=CLEAN)
    model, skeleton, tracker, frames = _track(trial)
    score = _score(model, trial, frames)
    assert score.f1 > 0.999 and score.swaps == 0
    errors = _angles(model, skeleton, trial, frames)
    assert np.sqrt(np.mean(errors ** 2)) < 4.0 and np.median(errors) < 2.5
    assert tracker.reinitialisations == 1                    # the first frame only


def test_noise_free_markers_are_fitted_closely_and_the_smoothing_costs_little():
    trial = simulate_trial(seed=22, motion="free", seconds=2.0,
                           artefacts=Artefacts(noise_sd_mm=0.0, occlusion_fraction=0.0, ghosts_per_s=0.0))
    skeleton = truth_skeleton(trial.body, trial.layout)
    model = TrackingModel.from_skeleton(skeleton)
    exact = Tracker(model, smoothing_mm_per_rad=0.0)
    frames = [exact.step(p) for p in trial.points_mm]
    assert max(f.residual_mm for f in frames) < 0.2          # two Gauss-Newton steps a frame: near enough
    assert _angles(model, skeleton, trial, frames).max() < 1.0
    _, _, _, smoothed = _track(trial, skeleton)
    assert max(f.residual_mm for f in smoothed) < 0.3
    assert _angles(model, skeleton, trial, smoothed).max() < 1.0


def test_soma_style_occlusion_and_ghosts_keep_labels_right():
    trial = simulate_trial(seed=23, motion="free", seconds=10.0, artefacts=CLEAN)
    from mocap.simulate.markers import marker_positions_mm
    from mocap.simulate.motion import pose
    exact = marker_positions_mm(trial.layout, *pose(trial.body, trial.motion))
    markers, ghosts = soma_corruption(exact, trial.rate_hz, np.random.default_rng(4))
    trial.points_mm, trial.identity = shuffle_channels(markers, ghosts, np.random.default_rng(5))
    model, _, _, frames = _track(trial)
    score = _score(model, trial, frames)
    assert score.f1 > 0.99, (score.precision, score.recall)
    assert score.swaps_per_10k <= 2


def test_a_hidden_forearm_is_filled_in_by_inverse_kinematics():
    trial = simulate_trial(seed=24, motion="free", seconds=6.0, artefacts=CLEAN)
    forearm = trial.body.index("forearm_l")
    markers = trial.markers_mm.copy()
    hidden = slice(150, 180)                                 # 0.5 s
    markers[hidden, trial.layout.segment_index == forearm] = np.nan
    trial.points_mm, trial.identity = shuffle_channels(markers, [], np.random.default_rng(1))
    model, skeleton, _, frames = _track(trial)
    k = model.index("forearm_l")
    # A solution that would spin the hand more than 10 degrees in a frame is refused (the prediction holds then).
    assert sum(f.status[k] == INVERSE_KINEMATICS for f in frames[hidden]) >= 27
    assert all(f.status[model.index("hand_l")] == MEASURED for f in frames[hidden])
    errors = _angles(model, skeleton, trial, frames)[hidden, k - 1]
    assert np.sqrt(np.mean(errors ** 2)) < 5.0                 # the twist no marker sees is the error left


def test_the_body_is_found_again_after_it_leaves_the_volume():
    trial = simulate_trial(seed=25, motion="free", seconds=6.0, artefacts=CLEAN)
    points = trial.points_mm.copy()
    points[120:200] = np.nan                                 # 1.3 s: nobody in view
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    tracker = Tracker(model)
    frames = [tracker.step(p) for p in points]
    assert not any(f.tracking for f in frames[130:200])
    assert tracker.reinitialisations >= 2
    assert all(f.tracking and f.labelled_fraction > 0.9 for f in frames[205:])
    index = [trial.layout.names.index(n) for n in model.marker_names]
    late = LabelScore()
    for f in range(205, len(frames)):
        late.add(frames[f].labels, trial.identity[f], index)
    assert late.precision > 0.99


def test_another_subjects_skeleton_labels_almost_nothing_and_says_so():
    from mocap.track.session import TrackingSession
    trial = simulate_trial(seed=26, motion="free", seconds=2.0, artefacts=CLEAN)
    other = simulate_trial(seed=27, seconds=0.1)
    session = TrackingSession(truth_skeleton(other.body, other.layout))
    for k, points in enumerate(trial.points_mm):
        session.feed(k / 60.0, points)
    summary = session.summary()
    assert summary["labelled_fraction"] < 0.3
    assert "skeleton" in summary["warning"]


def test_garbage_and_nan_frames_are_counted_not_raised():
    from mocap.track.session import TrackingSession
    trial = simulate_trial(seed=28, motion="free", seconds=1.0, artefacts=CLEAN)
    session = TrackingSession(truth_skeleton(trial.body, trial.layout))
    for k, points in enumerate(trial.points_mm):
        session.feed(k / 60.0, points)
        if k == 30:
            assert session.feed(0.5, "not points")[0] is None
            assert session.feed(0.5, [[1, 2]])[0] is None
            session.feed(0.5, np.full((40, 3), np.nan))
    summary = session.summary()
    assert summary["dropped_frames"] == 2 and summary["empty_frames"] == 1
    assert summary["labelled_fraction"] > 0.9


def test_a_layout_of_names_only_cannot_be_tracked():
    from mocap.skeleton import Marker, Segment, Skeleton, SkeletonFileError
    skeleton = Skeleton([Segment("torso", None, None, [Marker("t1", None)])])
    with pytest.raises(SkeletonFileError, match="calibrate"):
        TrackingModel.from_skeleton(skeleton, "layout.yaml")


def test_a_body_of_two_marker_segments_is_found_by_a_joint_and_followed():
    # A sparse set (two markers a segment) has no segment of three for the cloud search to start from: two
    # adjacent segments and the joint they share are the anchor (two markers and the joint fix a segment).
    from mocap.simulate.worlds import TUNING_SEEDS, world_trial
    trial = world_trial("sparse_120hz", TUNING_SEEDS[0], seconds=3.0)
    model = TrackingModel.from_skeleton(truth_skeleton(trial.body, trial.layout))
    assert max(len(m) for m in model.segment_markers) == 2
    tracker = Tracker(model)
    frames = [tracker.step(p) for p in trial.points_mm]
    assert tracker.reinitialisations >= 1
    index = [trial.layout.names.index(n) for n in model.marker_names]
    score = LabelScore()
    for f, frame in enumerate(frames):
        score.add(frame.labels, trial.identity[f], index)
    assert score.precision > 0.99 and score.recall > 0.9, (score.precision, score.recall)
