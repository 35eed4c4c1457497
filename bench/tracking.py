"""Skeleton tracking against the simulator's ground truth (issue 7's goals), and on the real recordings.

Every simulated subject is tracked with its true skeleton (`mocap.simulate.truth`), so tracking is judged apart
from calibration. Measured:

- **labelling** under SOMA-style corruption (at most 5 markers hidden and 3 ghosts per frame, every trajectory
  broken by the shuffled channels): F1, precision, recall, identity swaps per 10 000 marker-frames;
- **joint angles**: RMSE of every joint's rotation at 1 mm noise without soft tissue or occlusion; and over 0.5 s
  dropouts of an inner segment (both forearms' markers hidden, four times a trial), with the random layout and
  with three markers on each hand;
- **time per frame** on one thread (median, p99), against a straightforward baseline timed in the same run:
  per-frame least-squares inverse kinematics (`scipy.optimize.least_squares`) on markers whose labels are given;
- **walking speed** from 1 to 6 km/h: bias and SD of the last 10 strides; **head angles** per frame and the
  peak of each movement, with a head band (4 markers on the head and on the upper torso) and with the random
  layout; **reach height** per reach, against the true wrist maximum;
- **real recordings**: calibrate on the first part with the file's labels, track the rest with labels hidden
  (channels shuffled every frame), and check the tracker's labels against the file's.

- **calibrated skeletons, the user's path**: subjects of two worlds the tracker was not tuned on
  (`mocap.simulate.worlds`: the thesis suit in a clinic at 60 Hz, 36 markers; CAST-style plates at 100 Hz,
  52 markers; report seeds only), calibrated by `mocap.calibrate.pipeline.calibrate` from their first take and
  tracked on a second 30 s take through `TrackingSession.feed` (tracker and movement parameters, as
  `python -m mocap track` and the game run it): ms per frame median and p99 (wall, and CPU by `time.process_time`)
  against the per-frame least-squares IK baseline timed in the same run on the same skeleton, and labelling F1 on
  the world's own take and under the SOMA corruption above.

``MAGUPTA_TRACKING_SUBJECTS`` sets how many subjects the labelling and angle figures use (default 10);
``MAGUPTA_TRACKING_CALIBRATED`` how many calibrated subjects per world (default 1; a refused calibration is
skipped, counted, and the next report seed tried, at most three per subject wanted).
"""
from __future__ import annotations

import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from bench import RECORDINGS_SKIPPED, recordings_mocap
from mocap.io import PointData, read_points
from mocap.parameters.head import head_angles_deg
from mocap.simulate.markers import Artefacts, soma_corruption
from mocap.simulate.score import LabelScore, angle_between_deg
from mocap.simulate.trial import shuffle_channels, simulate_trial
from mocap.simulate.truth import truth_posture, truth_skeleton
from mocap.track import kernels
from mocap.track.model import TrackingModel
from mocap.track.session import TrackingSession
from mocap.track.tracker import Tracker

CLEAN = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0, ghosts_per_s=0.0, jump_probability=0.0)
LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.0)
HEAD_BAND = {"head": 4, "upper_torso": 4}


def _round(value, digits=4):
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


def _track(trial, skeleton=None):
    skeleton = skeleton or truth_skeleton(trial.body, trial.layout)
    model = TrackingModel.from_skeleton(skeleton)
    tracker = Tracker(model)
    frames, ms = [], []
    for points in trial.points_mm:
        started = time.perf_counter()
        frames.append(tracker.step(points))
        ms.append((time.perf_counter() - started) * 1000)
    return model, skeleton, tracker, frames, ms


def _marker_index(model, trial) -> list[int]:
    return [trial.layout.names.index(n) for n in model.marker_names]


def _angle_errors(model, skeleton, trial, frames) -> np.ndarray:
    world, _ = truth_posture(trial, skeleton)
    errors = [angle_between_deg(f.relative[1:], model.relative_from_world(w)[1:])
              for f, w in zip(frames, world, strict=True)]
    return np.array(errors)


def _recaptured(trial, markers_mm, ghosts, seed):
    points, identity = shuffle_channels(markers_mm, ghosts, np.random.default_rng(seed))
    trial.points_mm, trial.identity, trial.markers_mm = points, identity, markers_mm
    return trial


def _exact(trial):
    from mocap.simulate.markers import marker_positions_mm
    from mocap.simulate.motion import pose
    centres, rotations = pose(trial.body, trial.motion)
    return marker_positions_mm(trial.layout, centres, rotations)


def labelling(subjects: int) -> tuple[dict, list[float]]:
    score, ms, reinit = LabelScore(), [], 0
    for seed in range(subjects):
        trial = simulate_trial(seed=100 + seed, motion="free" if seed % 2 else "gym", seconds=20.0, artefacts=CLEAN)
        markers, ghosts = soma_corruption(_exact(trial), trial.rate_hz, np.random.default_rng(seed))
        trial = _recaptured(trial, markers, ghosts, seed)
        model, _, tracker, frames, times = _track(trial)
        index = _marker_index(model, trial)
        for f, frame in enumerate(frames):
            score.add(frame.labels, trial.identity[f], index)
        ms += times
        reinit += tracker.reinitialisations - 1
    return ({"subjects": subjects, "f1": _round(score.f1), "precision": _round(score.precision),
             "recall": _round(score.recall), "swaps_per_10k_marker_frames": _round(score.swaps_per_10k, 3),
             "marker_frames": score.marker_frames, "re_initialisations_after_the_first": reinit}, ms)


def joint_angles(subjects: int) -> tuple[dict, list[float]]:
    errors, ms = [], []
    for seed in range(subjects):
        trial = simulate_trial(seed=200 + seed, motion="gym", seconds=20.0, artefacts=CLEAN)
        model, skeleton, _, frames, times = _track(trial)
        errors.append(_angle_errors(model, skeleton, trial, frames))
        ms += times
    e = np.concatenate(errors)
    return {"subjects": subjects, "rmse_deg": _round(np.sqrt(np.mean(e ** 2)), 3),
            "median_deg": _round(np.median(e), 3), "p95_deg": _round(np.percentile(e, 95), 3)}, ms


def dropout(subjects: int, fixed_markers: dict[str, int] | None = None) -> dict:
    """Both forearms (inner segments: upper arm above, hand below) hidden for 0.5 s, four times a trial. Scored on
    the four joints the dropout leaves to inverse kinematics (elbows and wrists), and on all joints."""
    during, outside, every = [], [], []
    for seed in range(subjects):
        trial = simulate_trial(seed=300 + seed, motion="free", seconds=20.0, artefacts=CLEAN,
                               fixed_markers=fixed_markers)
        markers = trial.markers_mm.copy()
        hidden = np.zeros(trial.points_mm.shape[0], dtype=bool)
        for start_s in (4.0, 8.0, 12.0, 16.0):
            hidden[int(start_s * 60):int((start_s + 0.5) * 60)] = True
        forearms = np.isin(trial.layout.segment_index, [trial.body.index("forearm_l"), trial.body.index("forearm_r")])
        markers[np.ix_(hidden, forearms)] = np.nan
        trial = _recaptured(trial, markers, [], seed)
        model, skeleton, _, frames, _ = _track(trial)
        errors = _angle_errors(model, skeleton, trial, frames)
        columns = [model.index(n) - 1 for n in ("forearm_l", "forearm_r", "hand_l", "hand_r")]
        during.append(errors[hidden][:, columns])
        outside.append(errors[~hidden][:, columns])
        every.append(errors[hidden])
    d, o, a = np.concatenate(during), np.concatenate(outside), np.concatenate(every)
    return {"subjects": subjects, "forearm_and_hand_rmse_deg_during_dropout": _round(np.sqrt(np.mean(d ** 2)), 3),
            "forearm_and_hand_rmse_deg_otherwise": _round(np.sqrt(np.mean(o ** 2)), 3),
            "all_joints_rmse_deg_during_dropout": _round(np.sqrt(np.mean(a ** 2)), 3),
            "worst_deg_during_dropout": _round(d.max(), 2)}


def baseline_ik_ms(frames: int = 240) -> dict:
    """Per-frame least-squares IK with scipy on labelled markers (warm-started from the previous frame)."""
    trial = simulate_trial(seed=400, motion="gym", seconds=frames / 60.0 + 1.0, artefacts=CLEAN)
    skeleton = truth_skeleton(trial.body, trial.layout)
    model = TrackingModel.from_skeleton(skeleton)
    world, origin = truth_posture(trial, skeleton)
    return _least_squares_ik(model, trial.markers_mm[:, _marker_index(model, trial)], world, origin, frames)


def _least_squares_ik(model, labelled_mm, world, origin, frames: int) -> dict:
    """Time scipy's least squares per frame on ``labelled_mm`` (frames, model markers, 3; NaN where hidden), from
    frame 60 on, started at the true pose of frame 60; angle errors against ``world``."""
    start = np.concatenate([origin[60, model.root],
                            Rotation.from_matrix(model.relative_from_world(world[60])).as_rotvec().ravel()])

    def residual(x, seen):
        relative = Rotation.from_rotvec(x[3:].reshape(-1, 3)).as_matrix()
        w, o = model.forward(relative, relative[model.root], x[:3])
        return np.nan_to_num((model.marker_positions(w, o) - seen).ravel())    # a hidden marker pulls nowhere

    x, ms, errors = start, [], []
    for f in range(60, 60 + frames):
        seen = labelled_mm[f]
        began = time.perf_counter()
        x = least_squares(residual, x, args=(seen,), method="lm", max_nfev=200).x
        ms.append((time.perf_counter() - began) * 1000)
        relative = Rotation.from_rotvec(x[3:].reshape(-1, 3)).as_matrix()
        errors.append(angle_between_deg(relative[1:], model.relative_from_world(world[f])[1:]))
    e = np.array(errors)
    return {"frames": frames, "ms_median": _round(np.median(ms), 3), "ms_p99": _round(np.percentile(ms, 99), 3),
            "angle_rmse_deg": _round(np.sqrt(np.mean(e ** 2)), 3), "_ms": ms}


def walking() -> dict:
    out = {}
    for speed in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0):
        trial = simulate_trial(seed=500 + int(speed), motion="walk", seconds=30.0, speed_kmh=speed, artefacts=LAB)
        session = TrackingSession(truth_skeleton(trial.body, trial.layout))
        for k, points in enumerate(trial.points_mm):
            session.feed(k / trial.rate_hz, points)
        gait = session.parameters.gait
        steps = [s.speed_kmh for s in gait.steps if s.accepted][-20:]
        strides = np.array(steps[: len(steps) // 2 * 2]).reshape(-1, 2).mean(axis=1) if len(steps) >= 2 else []
        out[f"{speed:g}_kmh"] = {"strides": len(strides), "bias_kmh": _round(np.mean(strides) - speed, 4),
                                 "sd_kmh": _round(np.std(strides), 4), "published_kmh": _round(gait.speed_kmh, 3),
                                 "rejected_steps": gait.rejected}
    biases = [abs(v["bias_kmh"]) for v in out.values() if v["bias_kmh"] is not None]
    sds = [v["sd_kmh"] for v in out.values() if v["sd_kmh"] is not None]
    out["worst_abs_bias_kmh"], out["worst_sd_kmh"] = _round(max(biases), 4), _round(max(sds), 4)
    return out


def head(layout: dict | None, seeds=(600, 601, 602)) -> dict:
    per_frame, peaks = [], []
    for seed in seeds:
        trial = simulate_trial(seed=seed, motion="head", seconds=18.0, artefacts=CLEAN, fixed_markers=layout)
        skeleton = truth_skeleton(trial.body, trial.layout)
        session = TrackingSession(skeleton)
        world, _ = truth_posture(trial, skeleton)
        model = session.model
        torso, head_k = model.index("upper_torso"), model.index("head")
        truth, seen = [], []
        for k, points in enumerate(trial.points_mm):
            _, values = session.feed(k / 60.0, points)
            truth.append(head_angles_deg(world[k][torso], world[k][head_k], session.parameters.axes))
            seen.append([values.get(f"head.{a}_deg", np.nan) for a in ("flexion", "lateral", "rotation")])
        truth, seen = np.array(truth), np.array(seen)
        per_frame.append(seen - truth)
        for movement in session.parameters.head_log:
            axis = ("flexion", "lateral", "rotation").index(movement.axis)
            window = slice(int(movement.start_s * 60), int(movement.end_s * 60) + 1)
            true_peak = truth[window, axis][np.argmax(np.abs(truth[window, axis]))]
            peaks.append(movement.peak_deg - true_peak)
    e = np.concatenate(per_frame)
    return {"rmse_deg_flexion_lateral_rotation": [_round(v, 3) for v in np.sqrt(np.nanmean(e ** 2, axis=0))],
            "movements": len(peaks), "peak_abs_error_deg_mean": _round(np.mean(np.abs(peaks)), 3),
            "peak_abs_error_deg_max": _round(np.max(np.abs(peaks)), 3)}


def reach(seeds=(700, 701, 702)) -> dict:
    errors, shoulder_errors = [], []
    for seed in seeds:
        trial = simulate_trial(seed=seed, motion="reach", seconds=24.0, artefacts=LAB)
        skeleton = truth_skeleton(trial.body, trial.layout)
        session = TrackingSession(skeleton)
        _, origin = truth_posture(trial, skeleton)
        model = session.model
        for k, points in enumerate(trial.points_mm):
            session.feed(k / 60.0, points)
        for r in session.parameters.reach_log:
            s = "l" if r.side == "left" else "r"
            wrist = origin[:, model.index(f"hand_{s}"), 2]
            window = slice(int(r.start_s * 60), int(r.peak_s * 60) + 30)
            top = int(np.argmax(wrist[window])) + window.start
            errors.append(r.height_mm - wrist[top])
            shoulder_errors.append(r.above_shoulder_mm - (wrist[top] - origin[top, model.index(f"upper_arm_{s}"), 2]))
    return {"reaches": len(errors), "height_abs_error_mm_mean": _round(np.mean(np.abs(errors)), 2),
            "height_abs_error_mm_max": _round(np.max(np.abs(errors)), 2),
            "above_shoulder_abs_error_mm_max": _round(np.max(np.abs(shoulder_errors)), 2)}


def real_recordings() -> dict:
    mocap = recordings_mocap()           # $MAGUPTA_RECORDINGS/mocap
    if mocap is None:
        return dict(RECORDINGS_SKIPPED)
    from mocap.calibrate.pipeline import CalibrationOptions, calibrate
    out = {}
    for name, up in (("nimble_nick_freeform_001.c3d", "y"), ("nimble_JA1Gait35.c3d", "z"),
                     ("pycgm_Test_Movement_trial.c3d", "z")):
        path = mocap / name
        if not path.exists():
            continue
        data = read_points(path)
        half = data.frames // 2
        first = PointData(path, data.rate_hz, data.labels, data.points_mm[:half])
        axes = {"x": (1.0, 0, 0), "y": (0, 1.0, 0), "z": (0, 0, 1.0)}
        result = calibrate(first, CalibrationOptions(use_labels=True, up=axes[up], max_error_mm2=1e9))
        # Tracking is judged here, so the skeleton is tracked even where calibration would refuse it (listed).
        entry = {"frames": int(data.frames), "calibrated_on": half,
                 "calibration_error_below_250_mm2": bool(result.error_mm2 <= 250),
                 "calibration_error_mm2": _round(result.error_mm2, 1), "problems": result.problems[:2]}
        if result.skeleton is None:
            out[name] = entry
            continue
        session = TrackingSession(result.skeleton, data.rate_hz, source=name)
        rng = np.random.default_rng(1)
        right = wrong = 0
        names = session.model.marker_names
        for k in range(half, data.frames):
            order = rng.permutation(data.points_mm.shape[1])     # the labels are hidden: channels shuffled
            frame, _ = session.feed(k / data.rate_hz, data.points_mm[k][order])
            for m, channel in enumerate(frame.labels):
                if channel >= 0:
                    if data.labels[order[channel]] == names[m]:
                        right += 1
                    else:
                        wrong += 1
        summary = session.summary()
        entry.update({"tracked_frames": summary["frames"], "labelled_fraction": summary["labelled_fraction"],
                      "labels_agreeing_with_the_file": _round(right / max(1, right + wrong)),
                      "residual_mm_median": summary["residual_mm"]["median"], "ms_per_frame": summary["ms_per_frame"],
                      "re_initialisations": summary["reinitialisations"]})
        out[name] = entry
    return out


CALIBRATED_WORLDS = ("thesis36_lab_60hz", "clusters_100hz")      # 36 and 52 markers
TRACKED_S = 30.0
BASELINE_FRAMES = 60


def _calibrated_subject(world: str, seed: int):
    """Calibrate take 0 of ``seed`` in ``world`` as a user would; the skeleton (None when refused) and, per
    skeleton marker name, the simulator's marker it was found to be (from the fragments the calibration used)."""
    from mocap.calibrate.pipeline import calibrate
    from mocap.simulate.worlds import world_trial
    trial = world_trial(world, seed, take=0)
    result = calibrate(PointData(Path(f"{world} seed {seed}"), trial.rate_hz, [], trial.points_mm))
    if not result.ok or result.skeleton is None or result.fragments is None or result.fragment_marker is None:
        return None, {}, result
    truth = {}
    for f, m in enumerate(result.fragment_marker):
        if m >= 0:
            channel = result.fragments.source_channel[:, f]
            frames = np.flatnonzero(channel >= 0)
            truth[result.marker_names[m]] = int(Counter(trial.identity[frames, channel[frames]]).most_common(1)[0][0])
    return result.skeleton, truth, result


def _session_run(skeleton, trial, index, cpu_ms=None):
    """Feed every frame through `TrackingSession` (the user's path); ms per frame and the labelling score.
    ``cpu_ms`` (a list) gets each frame's CPU milliseconds (`time.process_time`: what one core spent on it)."""
    session = TrackingSession(skeleton, trial.rate_hz, source="calibrated")
    score = LabelScore()
    for k, points in enumerate(trial.points_mm):
        began = time.process_time()
        frame, _ = session.feed(k / trial.rate_hz, points)
        if cpu_ms is not None:
            cpu_ms.append((time.process_time() - began) * 1000)
        score.add(frame.labels, trial.identity[k], index)
    return session, score


def calibrated_skeletons(per_world: int) -> dict:
    """Tracking with skeletons the project calibrated, on worlds it was not tuned on (report seeds)."""
    from mocap.simulate.worlds import REPORT_SEEDS, world_trial
    out: dict = {}
    for world in CALIBRATED_WORLDS:
        ms, cpu_ms, baseline_ms, f1_own, f1_soma, refused, subjects = [], [], [], LabelScore(), LabelScore(), [], []
        seeds = iter(REPORT_SEEDS)
        tries = 0
        with tqdm(total=per_world, desc=f"calibrated {world}", file=sys.stderr, leave=False) as bar:
            while len(subjects) < per_world and tries < 3 * per_world:
                seed = next(seeds)
                tries += 1
                skeleton, truth, result = _calibrated_subject(world, seed)
                if skeleton is None:
                    refused.append(seed)
                    continue
                trial = world_trial(world, seed, seconds=TRACKED_S, take=1)
                model = TrackingModel.from_skeleton(skeleton)
                index = [truth.get(n, -99) for n in model.marker_names]
                session, score = _session_run(skeleton, trial, index, cpu_ms)
                ms += list(session.milliseconds)
                _merge(f1_own, score)
                # The baseline on the same skeleton and take: scipy's least squares on the true labels.
                labelled = np.full((trial.markers_mm.shape[0], model.markers, 3), np.nan)
                known = [m for m, i in enumerate(index) if i >= 0]
                labelled[:, known] = trial.markers_mm[:, [index[m] for m in known]]
                world_rot, origin = _tracked_pose(model, trial, 60 + BASELINE_FRAMES)
                baseline_ms += _least_squares_ik(model, labelled, world_rot, origin, BASELINE_FRAMES)["_ms"]
                exact = trial.exact_mm if trial.exact_mm is not None else trial.markers_mm
                markers, ghosts = soma_corruption(exact, trial.rate_hz, np.random.default_rng(seed))
                _, score = _session_run(skeleton, _recaptured(trial, markers, ghosts, seed), index)
                _merge(f1_soma, score)
                subjects.append({"seed": seed, "markers": model.markers, "rate_hz": trial.rate_hz,
                                 "calibration_error_mm2": _round(result.error_mm2, 1),
                                 "reinitialisations": session.tracker.reinitialisations})
                bar.update()
        entry = {"subjects": subjects, "refused_calibrations": refused}
        if ms:
            ours = {"median": _round(np.median(ms), 3), "p99": _round(np.percentile(ms, 99), 3), "frames": len(ms)}
            base = {"median": _round(np.median(baseline_ms), 3), "p99": _round(np.percentile(baseline_ms, 99), 3)}
            cpu = {"median": _round(np.median(cpu_ms), 3), "p99": _round(np.percentile(cpu_ms, 99), 3)}
            entry.update({"ms_per_frame_session": ours, "cpu_ms_per_frame_session": cpu,
                          "ms_per_frame_baseline_least_squares_ik": base,
                          "baseline_over_session_median": _round(base["median"] / ours["median"], 2),
                          "f1_own_take": _round(f1_own.f1), "f1_soma": _round(f1_soma.f1),
                          "precision_soma": _round(f1_soma.precision), "recall_soma": _round(f1_soma.recall)})
        out[world] = entry
    return out


def _merge(total: LabelScore, part: LabelScore) -> None:
    total.true_positive += part.true_positive
    total.false_positive += part.false_positive
    total.false_negative += part.false_negative
    total.swaps += part.swaps
    total.marker_frames += part.marker_frames


def _tracked_pose(model, trial, frames: int):
    """The baseline's start and angle reference: the tracker's own posture over the first ``frames`` frames (the
    simulator's posture belongs to another skeleton than the calibrated one)."""
    tracker = Tracker(model)
    posed = [tracker.step(points) for points in trial.points_mm[:frames]]
    return np.array([f.world for f in posed]), np.array([f.origin_mm for f in posed])


def run() -> dict:
    # The tracker's compiled kernels load (or, the first time on a machine, compile) before any frame is timed.
    warm_up_s = kernels.warm_up()
    subjects = int(os.environ.get("MAGUPTA_TRACKING_SUBJECTS", "10"))
    label_figures, label_ms = labelling(subjects)
    angle_figures, angle_ms = joint_angles(subjects)
    ms = np.array(label_ms + angle_ms)
    baseline = baseline_ik_ms()
    baseline.pop("_ms")
    ours = {"ms_median": _round(np.median(ms), 3), "ms_p99": _round(np.percentile(ms, 99), 3), "frames": len(ms)}
    return {
        "labelling_soma": label_figures,
        "joint_angles_clean": angle_figures,
        "inner_segment_dropout_0_5_s": {
            "random_layout": dropout(max(2, subjects // 2)),
            # The layout to sew when forearms get hidden: three markers fix the hand whatever the forearm does.
            "three_marker_hands": dropout(max(2, subjects // 2), fixed_markers={"hand_l": 3, "hand_r": 3})},
        "time_per_frame": {"tracker": ours, "compiled_kernels_warm_up_cpu_s": _round(warm_up_s, 2),
                           "baseline_least_squares_ik": baseline,
                           "baseline_over_tracker_median": _round(baseline["ms_median"] / ours["ms_median"], 2)},
        "walking_speed": walking(),
        "head_angles_head_band": head(HEAD_BAND),
        "head_angles_random_layout": head(None),
        "reach_height": reach(),
        "real_recordings": real_recordings(),
        "calibrated_skeletons_unseen_worlds": calibrated_skeletons(
            int(os.environ.get("MAGUPTA_TRACKING_CALIBRATED", "1"))),
    }
