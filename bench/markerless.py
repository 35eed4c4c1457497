"""Markerless and wide-area tracking (issue 21's goals): fusion, hand-over, speed, the tree in processes,
extrinsics, MediaPipe, KERAAL and the game's measures from the wide-area rig.

Every simulated part draws its scenes from `mocap.markerless.simulate.scenarios`' seeds: fusers, filters and
thresholds were tuned on ``TUNING_SEEDS`` (0-7); only ``REPORT_SEEDS`` (100-119) are reported here. Measured:

1. **walk-through** (5.4.4.2: three simulated Kinect v2 side by side, 2.5 m apart at 1.3 m, a subject walking past
   them at 2.2-2.6 m and handed over twice): per-joint error of the fused subject for the filtered fuser
   (`FilteredFuser`, ours) and the thesis's merge (`ThesisFuser`, the baseline) against the **best single sensor
   over the same frames and joints** (for each seed, the sensor whose own error over the frames it saw the subject
   is lowest; fused and sensor errors on exactly the joint-frames that sensor reported); the largest frame-to-frame
   jump of the fused joints near a hand-over (the fused motion minus the true motion, so walking is not counted:
   within 0.5 s of a change in which sensors see the subject); identity changes of the subject and swaps (one
   global id passing from one real person to another); and, with a therapist walking the other way between the
   sensors and the subject, the frames where the avatar's person (`PatientSelector(anyone=True)`) is not the
   subject. The same with the game's patient on the treadmill of the wide-area lab and the therapist crossing
   (`PatientSelector` on the treadmill region); room to room (5.4.4.2, Fig. 5.8: two rooms, a node each, merged at
   the root) for hand-over across nodes; and, where two colour cameras see the subject, their 2D keypoints
   triangulated against the depth fusion on the same joint-frames.
2. **merge time**: one core, 3 cells × 27 joints, one person, per frame, both fusers, against a plain numpy
   confidence-weighted mean of the same messages (the floor of any merge) timed in the same loop.
   ``python -m mocap.markerless fuse`` as a user runs it (a process, the walk-through's three cells as long CSV):
   wall time and the fused error, ``--method best`` against ``--method thesis``; ``align`` on a calibration walk's
   two cells and ``detect`` on the sample image, timed the same way.
3. **tree over loopback processes**: 8 Kinect-recording cells at 30 Hz, each its own process under one
   `markerless_root` (`input_plugins.devices.markerless`, pyzmq over 127.0.0.1) polled as the game polls it:
   triggers unanswered, frames merged without every cell, cell messages lost, and the latency from the frame's
   first cell message leaving its cell to the root's signals (median, p95, p99); 1 cell timed the same way as the
   baseline (the tree's own floor).
4. **extrinsics**: from a person walking (`mocap.markerless.extrinsics`, each sensor in its own frame): the
   documented calibration walk (`scenarios.calibration_walk`: slow figure-eights over each neighbouring pair's
   overlap of the walk-through's sensors; both pairs scored) and the plain 5.4.4.2 walk-through's short overlap,
   error in cm and degrees against the simulator's true sensor poses; and from a ChArUco board
   (`input_plugins.devices.markerless.charuco_extrinsics`) rendered for the wide-area rig's cameras.
5. **MediaPipe** on ``$MAGUPTA_RECORDINGS/images``: MediaPipe's own expected landmarks of its sample image (median
   normalised error; skipped with the reason when the images or mediapipe are absent).
6. **KERAAL** (``$MAGUPTA_RECORDINGS/kinect``): the Kinect against the optical system (and BlazePose) on the same trial,
   time-aligned (`mocap.markerless.keraal`): the mini-games' measures and positions (bias, RMS, r, peaks).
7. **the game's measures** (`bench.markerless_measures`): the same simulated motions (reaches, head movements,
   treadmill walking) seen by the wide-area rig (three simulated sensors, fused, `MarkerlessBody`) and by the
   marker rig (simulated optical markers, `TrackingSession`), against the simulator's truth.

``python -m bench markerless``; ``python -m bench.markerless --quick`` (one seed, short runs: the smoke test's
setting); ``--tuning`` scores the tuning seeds instead; ``--parts walk,merge`` runs some parts (of `PARTS`).
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from bench import recordings_path
from mocap.markerless.fusion import FilteredFuser, ThesisFuser
from mocap.markerless.fusion.patient import PatientSelector
from mocap.markerless.fusion.views import centre_xy
from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose, PoseMessage
from mocap.markerless.simulate.scenarios import (
    REPORT_SEEDS,
    TUNING_SEEDS,
    room_to_room,
    walk_through,
    wide_area_lab,
)

IMAGES = recordings_path("images")         # the real recordings: set MAGUPTA_RECORDINGS (see bench/__init__.py)
KINECT = recordings_path("kinect")
J = len(JOINTS)
# Each fuser from the frame rate and the sensors' positions (lab axes, as the rig believes them). ``filtered`` is the
# fuser without them (a recording whose sensors' places are unknown); told where the sensors stand, as the rigs' tree
# does from each cell's ``position_m``, it carries a hidden limb's correction along each joint's line of sight.
FUSERS: dict[str, Any] = {
    "filtered": lambda rate_hz, positions: FilteredFuser(rate_hz=rate_hz),
    "thesis": lambda rate_hz, positions: ThesisFuser(),
    "filtered_with_sensor_positions": lambda rate_hz, positions: FilteredFuser(rate_hz=rate_hz,
                                                                               sensor_positions_m=positions)}
BEST, BASELINE = "filtered", "thesis"
SAME_PERSON_M = 0.6            # a fused person within this of a real person's pelvis (floor) is that person
HANDOVER_WINDOW_S = 0.5        # frames this close to a change in which sensors see the subject are "at hand-over"
MIN_SENSOR_FRAMES = 15         # a sensor seeing the subject for less (half a second) is not a "best sensor"
GOALS = {"fused_below_best_sensor_percent": 30.0, "handover_jump_m": 0.10, "identity_swaps": 0,
         "avatar_not_patient_frames": 0, "merge_ms": 1.0, "loopback_lost": 0, "loopback_latency_ms_median": 5.0,
         "extrinsics_cm": 3.0, "extrinsics_deg": 2.0, "mediapipe_median_normalised": 0.005}
PARTS = ("walk", "merge", "loopback", "cli", "triangulation", "extrinsics", "mediapipe", "keraal", "measures")


def _bar(iterable: Iterable[Any], desc: str, total: int | None = None) -> Any:
    return tqdm(iterable, desc=f"markerless: {desc}", total=total, file=sys.stderr, leave=False)


def _round(value: Any, digits: int = 4) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


def _stats(values: Any, digits: int = 4) -> dict[str, Any]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"n": 0, "mean": None, "median": None, "p95": None, "max": None}
    return {"n": int(len(v)), "mean": _round(v.mean(), digits), "median": _round(np.median(v), digits),
            "p95": _round(np.percentile(v, 95), digits), "max": _round(v.max(), digits)}


# --- 1. the walk-through ---------------------------------------------------------------------------------------------
def match_people(people: Sequence[PersonPose], truth: dict[int, np.ndarray]) -> dict[int, int]:
    """Fused global id -> the real person it is (nearest pelvis on the floor within `SAME_PERSON_M`, one to one)."""
    pairs = []
    for person in people:
        centre = centre_xy(person.positions_m, person.confidence)
        if centre is None:
            continue
        for truth_id, joints in truth.items():
            pairs.append((float(np.linalg.norm(centre - joints[INDEX["pelvis"], :2])), int(person.person_id), truth_id))
    out: dict[int, int] = {}
    taken: set[int] = set()
    for distance, gid, truth_id in sorted(pairs):
        if distance <= SAME_PERSON_M and gid not in out and truth_id not in taken:
            out[gid] = truth_id
            taken.add(truth_id)
    return out


def _joint_errors(positions: np.ndarray, confidence: np.ndarray, truth: np.ndarray) -> np.ndarray:
    error = np.linalg.norm(positions - truth, axis=1)
    return np.where((confidence > 0) & np.isfinite(error), error, np.nan)


class _Tree:
    """A node per entry of ``nodes`` merging its sensors, the root merging the nodes (as the rig's tree does)."""

    def __init__(self, make: Any, rate_hz: float, nodes: dict[str, list[str]],
                 positions: dict[str, Any]) -> None:
        self.nodes = {node: (sensors, make(rate_hz, {s: positions[s] for s in sensors})) for node, sensors in
                      nodes.items()}
        self.root = make(rate_hz, {})

    def update(self, time_s: float, messages: Sequence[PoseMessage]) -> list[PersonPose]:
        by_cell = {m.cell: m for m in messages}
        upward = [PoseMessage(node, time_s, 0, fuser.update(time_s, [by_cell[s] for s in sensors if s in by_cell]))
                  for node, (sensors, fuser) in self.nodes.items()]
        return list(self.root.update(time_s, upward))


def record_scenario(scenario: Any, selector_factory: Any = None, tree: bool = False) -> dict[str, Any]:
    """Step a scenario through both fusers (``tree``: the scenario's nodes, each merging its sensors, and a root
    merging the nodes); per frame: the subject's error per sensor and per fuser (J,), the fused subject's joints,
    which sensors see the subject, the id matching, and who the avatar follows."""
    subject = scenario.subject_id
    frames = len(scenario.times_s)
    sensors = [s.name for s in scenario.sensors]
    positions = dict(scenario.sensor_positions_m)
    fusers = {name: (_Tree(make, scenario.rate_hz, scenario.nodes, positions) if tree
                     else make(scenario.rate_hz, positions)) for name, make in FUSERS.items()}
    selectors = {name: selector_factory() for name in fusers} if selector_factory else {}
    out: dict[str, Any] = {
        "sensor_error": {s: np.full((frames, J), np.nan) for s in sensors},
        "sensor_confidence": {s: np.zeros((frames, J)) for s in sensors},
        "fused_error": {f: np.full((frames, J), np.nan) for f in fusers},
        "fused_m": {f: np.full((frames, J, 3), np.nan) for f in fusers},
        "truth_m": np.full((frames, J, 3), np.nan), "seen_by": [], "matches": {f: [] for f in fusers},
        "avatar": {f: [] for f in fusers}, "subject": subject, "rate_hz": scenario.rate_hz, "sensors": sensors,
        "seed": scenario.seed}
    for k, frame in enumerate(_bar(scenario.run(), f"{scenario.name} seed {scenario.seed}", total=frames)):
        truth = frame.truth[subject]
        out["truth_m"][k] = truth
        seen = []
        for sensor in scenario.sensors:
            for person in frame.messages[sensor.name].people:
                if sensor.truth_id(person.person_id) == subject:
                    out["sensor_error"][sensor.name][k] = _joint_errors(person.positions_m, person.confidence, truth)
                    out["sensor_confidence"][sensor.name][k] = person.confidence
                    seen.append(sensor.name)
        out["seen_by"].append(frozenset(seen))
        messages = list(frame.messages.values())
        for name, fuser in fusers.items():
            people = fuser.update(frame.time_s, messages)
            matches = match_people(people, frame.truth)
            out["matches"][name].append(matches)
            for person in people:
                if matches.get(int(person.person_id)) == subject:
                    out["fused_error"][name][k] = _joint_errors(person.positions_m, person.confidence, truth)
                    out["fused_m"][name][k] = np.where(person.confidence[:, None] > 0, person.positions_m, np.nan)
            if selectors:
                chosen = selectors[name].select(frame.time_s, people)
                out["avatar"][name].append(None if chosen is None else matches.get(int(chosen.person_id), -1))
    return out


def accuracy_against_best_sensor(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per seed the best single sensor (lowest mean error over the joint-frames it reported that every fuser also
    gave), and every fuser's error on exactly those joint-frames; pooled over the seeds."""
    pooled: dict[str, list[np.ndarray]] = {"best_sensor": [], **{f: [] for f in FUSERS}}
    by_level: dict[str, dict[str, list[np.ndarray]]] = {level: {k: [] for k in pooled}
                                                        for level in ("tracked", "inferred")}
    per_joint: dict[str, list[np.ndarray]] = {k: [] for k in pooled}
    chosen = []
    for rec in records:
        both = np.all([np.isfinite(rec["fused_error"][f]) for f in FUSERS], axis=0)
        best, best_mean = None, np.inf
        for sensor, errors in rec["sensor_error"].items():
            mask = np.isfinite(errors) & both
            if mask.any(axis=1).sum() >= MIN_SENSOR_FRAMES and errors[mask].mean() < best_mean:
                best, best_mean = sensor, float(errors[mask].mean())
        if best is None:
            continue
        mask = np.isfinite(rec["sensor_error"][best]) & both
        chosen.append(best)
        for key, errors in (("best_sensor", rec["sensor_error"][best]),
                            *((f, rec["fused_error"][f]) for f in FUSERS)):
            pooled[key].append(errors[mask])
            per_joint[key].append(np.where(mask, errors, np.nan))
            level = rec["sensor_confidence"][best]
            by_level["tracked"][key].append(errors[mask & (level >= 0.99)])
            by_level["inferred"][key].append(errors[mask & (level > 0) & (level < 0.99)])
    if not chosen:
        return {"skipped": "no sensor saw the subject long enough"}
    out: dict[str, Any] = {"seeds": len(chosen), "best_sensor_by_seed": chosen,
                           "error_m": {k: _stats(np.concatenate(v)) for k, v in pooled.items()}}
    best_mean = out["error_m"]["best_sensor"]["mean"]
    for f in FUSERS:
        mean = out["error_m"][f]["mean"]
        out[f"{f}_below_best_sensor_percent"] = _round(100.0 * (1.0 - mean / best_mean), 1)
    out["filtered_below_thesis_percent"] = _round(
        100.0 * (1.0 - out["error_m"][BEST]["mean"] / out["error_m"][BASELINE]["mean"]), 1)
    # Split by what the best sensor said of the joint: tracked (1) or inferred (0.5, hidden by the body: 5.4.4.2's
    # far arm and leg); an inferred joint seen by that sensor alone cannot be helped by any merge.
    out["by_best_sensor_confidence"] = {level: {k: _stats(np.concatenate(v))["mean"] for k, v in parts.items()}
                                        | {"joint_frames": int(sum(len(x) for x in parts["best_sensor"]))}
                                        for level, parts in by_level.items()}
    stacked = {k: np.concatenate(v) for k, v in per_joint.items()}
    out["per_joint_mean_m"] = {name: {k: _round(np.nanmean(v[:, j]) if np.isfinite(v[:, j]).any() else np.nan)
                                      for k, v in stacked.items()} for j, name in enumerate(JOINTS)}
    return out


def fused_over_all_frames(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Each fuser over every frame some sensor saw the subject: error, and the share of those frames fused."""
    out = {}
    for f in FUSERS:
        errors, covered, seen = [], 0, 0
        for rec in records:
            for k, by in enumerate(rec["seen_by"]):
                if by:
                    seen += 1
                    row = rec["fused_error"][f][k]
                    covered += bool(np.isfinite(row).any())
                    errors.append(row[np.isfinite(row)])
        out[f] = {"error_m": _stats(np.concatenate(errors) if errors else []),
                  "frames_seen": seen, "frames_fused": covered}
    return out


def handover(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Frame-to-frame jumps of the fused subject beyond the true motion, at hand-over and anywhere; how many
    hand-overs; identity changes and swaps."""
    out: dict[str, Any] = {}
    for f in FUSERS:
        at_handover, anywhere, raw = [], [], []
        handovers = changes = swaps = 0
        worst: dict[str, Any] | None = None
        for rec in records:
            fused, truth, rate = rec["fused_m"][f], rec["truth_m"], rec["rate_hz"]
            seen_by = rec["seen_by"]
            # a hand-over: the set of sensors seeing the subject changes while some sensor sees them before and after
            # (a sensor joining or leaving; the first acquisition and the last loss are not hand-overs)
            change = [k for k in range(1, len(seen_by))
                      if seen_by[k] != seen_by[k - 1] and seen_by[k] and seen_by[k - 1]]
            handovers += len(change)
            near = np.zeros(len(seen_by), dtype=bool)
            window = int(round(HANDOVER_WINDOW_S * rate))
            for k in change:
                near[max(0, k - window): k + window + 1] = True
            step = np.diff(fused, axis=0) - np.diff(truth, axis=0)
            jump = np.linalg.norm(step, axis=2)
            per_frame = np.where(np.isfinite(jump).any(axis=1),
                                 np.max(np.where(np.isfinite(jump), jump, -1.0), axis=1), np.nan)
            raw_step = np.linalg.norm(np.diff(fused, axis=0), axis=2)
            raw.append(np.nanmax(raw_step) if np.isfinite(raw_step).any() else np.nan)
            anywhere.append(per_frame)
            at_handover.append(per_frame[near[1:]])
            if (near[1:] & np.isfinite(per_frame)).any():
                k = int(np.nanargmax(np.where(near[1:], per_frame, np.nan)))
                if worst is None or per_frame[k] > worst["jump_m"]:
                    joint = int(np.argmax(np.where(np.isfinite(jump[k]), jump[k], -1.0)))
                    worst = {"jump_m": _round(per_frame[k]), "seed": rec["seed"], "time_s": _round((k + 1) / rate, 3),
                             "joint": JOINTS[joint], "sensors_before": sorted(seen_by[k]),
                             "sensors_after": sorted(seen_by[k + 1])}
            subject_ids = [next((g for g, t in m.items() if t == rec["subject"]), None) for m in rec["matches"][f]]
            seen_ids = [g for g in subject_ids if g is not None]
            changes += sum(1 for a, b in zip(seen_ids, seen_ids[1:], strict=False) if a != b)
            owner: dict[int, int] = {}
            for matches in rec["matches"][f]:
                for gid, person in matches.items():
                    if owner.setdefault(gid, person) != person:
                        swaps += 1
                        owner[gid] = person
        out[f] = {"handovers": handovers,
                  "jump_beyond_true_motion_m": {"at_handover": _stats(np.concatenate(at_handover)),
                                                "anywhere": _stats(np.concatenate(anywhere))},
                  "worst_at_handover": worst,
                  "largest_raw_step_m": _round(np.nanmax(raw)), "subject_id_changes": changes,
                  "identity_swaps": swaps}
    return out


def avatar(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Frames where the avatar's person is somebody else than the subject, and frames without an avatar while the
    subject was fused."""
    out = {}
    for f in FUSERS:
        wrong = none = frames = 0
        for rec in records:
            for k, who in enumerate(rec["avatar"][f]):
                present = np.isfinite(rec["fused_error"][f][k]).any()
                frames += 1
                if who is not None and who != rec["subject"]:
                    wrong += 1
                elif who is None and present:
                    none += 1
        out[f] = {"frames": frames, "avatar_not_patient_frames": wrong, "frames_without_avatar_while_fused": none}
    return out


def walk(seeds: Sequence[int], lab_seeds: Sequence[int], lab_seconds: float | None = None) -> dict[str, Any]:
    plain = [record_scenario(walk_through(s)) for s in _bar(seeds, "walk-through")]
    crossed = [record_scenario(walk_through(s, bystander=True), lambda: PatientSelector(anyone=True))
               for s in _bar(seeds, "walk-through with a therapist")]

    def lab(seed: int) -> dict[str, Any]:
        scenario = wide_area_lab(seed, bystander=True)
        if lab_seconds:
            scenario.duration_s = lab_seconds
        x, y = (float(v) for v in scenario.world.person(scenario.subject_id).position_m)
        region = ((x - 1.0, x + 1.0), (y - 0.5, y + 0.5))        # the rig's treadmill_m: 1 m by 0.5 m half sizes
        return record_scenario(scenario, lambda: PatientSelector(region_m=region))
    treadmill = [lab(s) for s in _bar(lab_seeds, "wide-area lab with a therapist")]
    rooms = [record_scenario(room_to_room(s), tree=True) for s in _bar(lab_seeds, "room to room")]
    return {"seeds": list(seeds), "scenario": "walk_through (5.4.4.2), report seeds",
            "accuracy_same_frames": accuracy_against_best_sensor(plain),
            "fused_over_all_frames": fused_over_all_frames(plain),
            "handover": handover(plain),
            "with_therapist_crossing": {"handover": handover(crossed), "avatar": avatar(crossed),
                                        "accuracy_same_frames": {
                                            k: v for k, v in accuracy_against_best_sensor(crossed).items()
                                            if k != "per_joint_mean_m"}},
            "wide_area_lab_therapist_crossing": {"seeds": list(lab_seeds), "avatar": avatar(treadmill),
                                                 "handover": handover(treadmill)},
            "room_to_room_two_nodes": {"seeds": list(lab_seeds), "handover": handover(rooms),
                                       "accuracy_same_frames": {k: v for k, v in accuracy_against_best_sensor(
                                           rooms).items() if k != "per_joint_mean_m"}}}


def triangulation_in_overlap(seeds: Sequence[int]) -> dict[str, Any]:
    """The walk-through's colour cameras (one beside each depth sensor, 1280×720, 84°, a 2D detector's noise):
    where two or more see the subject, their keypoints triangulated (`fusion.triangulation`, the Pose2Sim approach)
    against the filtered fuser of the depth sensors on the same joint-frames."""
    from mocap.markerless.fusion.triangulation import triangulate
    tri, fused, views = [], [], []
    for seed in _bar(seeds, "triangulation in the overlaps"):
        scenario = walk_through(seed)
        subject = scenario.subject_id
        fuser = FilteredFuser(rate_hz=scenario.rate_hz)
        cameras = {c.name: c for c in scenario.cameras}
        for frame in scenario.run(with_cameras=True):
            truth = frame.truth[subject]
            people = fuser.update(frame.time_s, list(frame.messages.values()))
            seen = []
            for name, image in frame.images.items():
                for person in image.people:
                    if cameras[name].truth_id(person.person_id) == subject:
                        seen.append((cameras[name].camera, person))
            if len(seen) < 2:
                continue
            result = triangulate([c for c, _ in seen], np.stack([p.keypoints_px for _, p in seen]),
                                 np.stack([p.confidence for _, p in seen]))
            matches = match_people(people, frame.truth)
            mine = next((p for p in people if matches.get(int(p.person_id)) == subject), None)
            if mine is None:
                continue
            e_tri = _joint_errors(result.positions_m, result.confidence, truth)
            e_fused = _joint_errors(mine.positions_m, mine.confidence, truth)
            both = np.isfinite(e_tri) & np.isfinite(e_fused) & (result.views >= 2)
            tri.append(e_tri[both])
            fused.append(e_fused[both])
            views.append(result.views[both])
    if not tri or not np.concatenate(tri).size:
        return {"seeds": list(seeds), "joint_frames": 0}
    return {"seeds": list(seeds), "joint_frames": int(np.concatenate(tri).size),
            "cameras_per_joint_mean": _round(np.concatenate(views).mean(), 2),
            "triangulated_colour_cameras_error_m": _stats(np.concatenate(tri)),
            "filtered_depth_fusion_error_m": _stats(np.concatenate(fused))}


# --- 2. merge time ---------------------------------------------------------------------------------------------------
def merge_messages(frames: int, cells: int = 3, seed: int = 100) -> list[list[PoseMessage]]:
    """A walking person seen whole by ``cells`` cells (27 joints each, 2 cm noise, a tenth of the joints inferred)."""
    scenario = walk_through(seed)
    rng = np.random.default_rng(seed)
    truth = scenario.truth_m[:, 0]
    out = []
    for k in range(frames):
        t = float(k / scenario.rate_hz)
        joints = truth[k % len(truth)]
        messages = []
        for c in range(cells):
            confidence = np.where(rng.random(J) < 0.1, 0.5, 1.0)
            person = PersonPose(1, joints + rng.normal(0, 0.02, (J, 3)), confidence)
            messages.append(PoseMessage(f"cell_{c}", t, k, [person]))
        out.append(messages)
    return out


def _numpy_weighted_mean(messages: Sequence[PoseMessage]) -> np.ndarray:
    positions = np.stack([m.people[0].positions_m for m in messages])
    weights = np.stack([m.people[0].confidence for m in messages])[:, :, None]
    return np.asarray((positions * weights).sum(axis=0) / weights.sum(axis=0))


def merge_time(frames: int = 900, cells: int = 3) -> dict[str, Any]:
    """ms per frame on one core, both fusers and the numpy floor, interleaved frame by frame."""
    from bench.optical import one_core
    data = merge_messages(frames, cells)
    positions = {f"cell_{c}": (0.0, 2.5 * (c - 1), 1.3) for c in range(cells)}
    fusers = {name: make(30.0, positions) for name, make in FUSERS.items()}
    times: dict[str, list[float]] = {**{f: [] for f in fusers}, "numpy_weighted_mean": []}
    with one_core():
        for messages in _bar(data, f"merge time, {cells} cells"):
            for name, fuser in fusers.items():
                started = time.perf_counter()
                fuser.update(messages[0].time_s, messages)
                times[name].append((time.perf_counter() - started) * 1000.0)
            started = time.perf_counter()
            _numpy_weighted_mean(messages)
            times["numpy_weighted_mean"].append((time.perf_counter() - started) * 1000.0)
    warm = frames // 10                   # the first frames build filters and bone estimates
    out: dict[str, Any] = {"cells": cells, "joints": J, "frames": frames - warm}
    for name, values in times.items():
        v = np.array(values[warm:])
        out[name] = {"ms_median": _round(np.median(v), 4), "ms_p99": _round(np.percentile(v, 99), 4),
                     "ms_mean": _round(v.mean(), 4)}
    base = out["numpy_weighted_mean"]["ms_median"]
    for f in fusers:
        out[f]["over_numpy_mean"] = _round(out[f]["ms_median"] / base, 1) if base else None
    return out


# --- 2b. the command line a user fuses recordings with ----------------------------------------------------------------
def cli_fuse(seeds: Sequence[int]) -> dict[str, Any]:
    """``python -m mocap.markerless fuse`` (a process, as a user runs it) on the walk-through's three cells written
    as long CSV, ``--method best`` against ``--method thesis``: wall time, frames, merge ms, the fused error."""
    import subprocess

    from mocap.markerless.csv_io import read_long_csv, write_long_csv
    rows: dict[str, list[dict[str, Any]]] = {"best": [], "thesis": []}
    for seed in _bar(seeds, "python -m mocap.markerless fuse"):
        scenario = walk_through(seed)
        recorded: dict[str, list[tuple[float, np.ndarray, np.ndarray]]] = {s.name: [] for s in scenario.sensors}
        for frame in scenario.run():
            for name, message in frame.messages.items():
                if message.people:
                    person = message.people[0]
                    recorded[name].append((frame.time_s, person.positions_m, person.confidence))
        truth = scenario.truth_m[:, scenario.person_ids.index(scenario.subject_id)]
        with tempfile.TemporaryDirectory() as folder:
            paths = []
            for name, frames in recorded.items():
                path = Path(folder) / f"{name}.csv"
                write_long_csv(path, [f[0] for f in frames], np.array([f[1] for f in frames]).reshape(-1, J, 3),
                               np.array([f[2] for f in frames]).reshape(-1, J))
                paths.append(str(path))
            for method in rows:
                out = Path(folder) / f"fused_{method}.csv"
                started = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "mocap.markerless", "fuse", *paths, "--out", str(out),
                                       "--method", method], capture_output=True, text=True, timeout=600,
                                      cwd=Path(__file__).resolve().parents[1])
                seconds = time.perf_counter() - started
                if done.returncode != 0:
                    rows[method].append({"failed": done.stderr.strip().splitlines()[-1:]})
                    continue
                summary = json.loads(done.stdout.strip().splitlines()[-1])
                fused = read_long_csv(out)
                frames = np.clip(np.round(fused.times_s * scenario.rate_hz).astype(int), 0, len(truth) - 1)
                positions, confidence = fused.people[min(fused.people)]
                error = np.linalg.norm(positions - truth[frames], axis=2)[confidence > 0]
                rows[method].append({"seconds": seconds, "frames": summary["frames"],
                                     "merge_ms_per_frame": summary["merge_ms_per_frame"],
                                     "error_m": float(np.nanmean(error))})
    out: dict[str, Any] = {"seeds": list(seeds), "cells": 3}
    for method, results in rows.items():
        ok = [r for r in results if "failed" not in r]
        out[method] = {"failed": [r["failed"] for r in results if "failed" in r],
                       "wall_s_mean": _round(np.mean([r["seconds"] for r in ok]), 2) if ok else None,
                       "frames_per_run": int(np.mean([r["frames"] for r in ok])) if ok else 0,
                       "merge_ms_per_frame_median": _round(np.median([r["merge_ms_per_frame"] for r in ok]), 3)
                       if ok else None,
                       "fused_error_m_mean": _round(np.mean([r["error_m"] for r in ok])) if ok else None}
    return out


def _run_cli(*args: str) -> tuple[dict[str, Any] | None, float, str]:
    import subprocess
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "mocap.markerless", *args], capture_output=True, text=True,
                          timeout=600, cwd=Path(__file__).resolve().parents[1])
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        return None, seconds, (done.stderr.strip().splitlines() or ["no message"])[-1]
    return json.loads(done.stdout.strip().splitlines()[-1]), seconds, ""


def cli_align(seeds: Sequence[int], seconds: float = 24.0) -> dict[str, Any]:
    """``python -m mocap.markerless align`` (a process) on the calibration walk's first two cells written as long
    CSV, each in its sensor's own frame: wall time and the error against the true transform."""
    from scipy.spatial.transform import Rotation

    from mocap.markerless.csv_io import write_long_csv
    rows = []
    for seed in _bar(seeds, "python -m mocap.markerless align"):
        sensors, recorded = calibration_walk(seed, seconds)
        sensors = sensors[:2]
        with tempfile.TemporaryDirectory() as folder:
            paths = []
            for s in sensors:
                times, positions, confidence = _recording(recorded[s.name])
                path = Path(folder) / f"{s.name}.csv"
                write_long_csv(path, times, positions, confidence)
                paths.append(str(path))
            fit, wall_s, error = _run_cli("align", *paths)
        if fit is None:
            rows.append({"failed": error})
            continue
        rotation, translation = _relative_truth(*sensors)
        offset_m = float(np.linalg.norm(np.array(fit["translation_m"]) - translation))
        rows.append({"wall_s": wall_s, "translation_error_cm": 100.0 * offset_m,
                     "rotation_error_deg": float(np.degrees((Rotation.from_matrix(np.array(fit["rotation"]))
                                                             * Rotation.from_matrix(rotation).inv()).magnitude()))})
    ok = [r for r in rows if "failed" not in r]
    return {"seeds": list(seeds), "failed": [r["failed"] for r in rows if "failed" in r],
            "wall_s_mean": _round(np.mean([r["wall_s"] for r in ok]), 2) if ok else None,
            "translation_error_cm": _stats([r["translation_error_cm"] for r in ok], 3),
            "rotation_error_deg": _stats([r["rotation_error_deg"] for r in ok], 3)}


def cli_detect() -> dict[str, Any]:
    """``python -m mocap.markerless detect`` (a process) on the shared sample image: wall time, people, keypoints."""
    from mocap.markerless.mediapipe_pose import mediapipe_missing
    sample = IMAGES / "mediapipe_samples_pose_test_image.jpg"
    if not sample.is_file():
        return {"skipped": f"the test images are absent ({IMAGES}): set MAGUPTA_RECORDINGS to a folder with images/"}
    missing = mediapipe_missing()
    if missing:
        return {"skipped": f"mediapipe unavailable: {missing}"}
    result, wall_s, error = _run_cli("detect", str(sample))
    if result is None:
        return {"failed": error}
    people = result.get("people", [])
    return {"image": sample.name, "wall_s": _round(wall_s, 2), "people": len(people),
            "coco_keypoints": len(people[0]["keypoints"]) if people else 0}


# --- 3. the tree over loopback processes ----------------------------------------------------------------------------
def loopback(cells: int = 8, seconds: float = 20.0, rate_hz: float = 30.0, poll_hz: float = 250.0) -> dict[str, Any]:
    """A `markerless_root` with ``cells`` Kinect-recording cells, a process each, polled in the graph's thread as
    the game does (`input_plugins.devices.markerless.measure`'s setting, with the p99 and the losses counted)."""
    from input_plugins.bus import SignalBus
    from input_plugins.devices.markerless.measure import tree_of
    from input_plugins.devices.markerless.root import MarkerlessRoot
    from input_plugins.graph import Graph
    from input_plugins.node import Context
    from input_plugins.plugins.bus_sink import BusSink
    with tempfile.TemporaryDirectory() as folder:
        context = Context(bus=SignalBus())
        root = MarkerlessRoot({"tree": tree_of(cells, "recording", Path(folder)), "rate_hz": rate_hz,
                               "processes": True, "world": "none"}, context)
        sink = BusSink({}, context)
        sink.add_input(root)
        graph = Graph([sink], name="bench-markerless")
        started = time.monotonic()
        graph.open()
        if root.lost:
            return {"skipped": f"the tree did not open: {root.last_error}"}
        open_s = time.monotonic() - started
        graph.start(rate_hz=poll_hz)
        try:
            for _ in _bar(range(int(seconds)), f"{cells} cells over loopback at {rate_hz:g} Hz"):
                time.sleep(1.0)
        finally:
            graph.stop()
            latency = np.array(getattr(root, "_latency_ms", []), dtype=float)
            stats = root.stats()
            graph.close()
    children = stats["tree"]["children"]
    triggered, merged = stats["frames_triggered"], stats["frames_merged"]
    received = sum(c["frames"] for c in children)
    unanswered = sum(c["unanswered"] for c in children)
    return {"cells": cells, "rate_hz": rate_hz, "seconds": seconds, "open_s": _round(open_s, 2),
            "frames_triggered": triggered, "frames_merged": merged,
            "frames_merged_without_a_late_cell": stats["tree"]["incomplete"],
            "cell_messages": received, "cell_messages_triggered": cells * triggered,
            # the last frame's answers were still on their way when the tree was stopped: not lost
            "in_flight_at_stop": cells * triggered - received,
            # lost: a trigger never answered (the tree counts the gaps in each cell's answers) or a message that
            # did not decode; a late answer (after the node's wait: the frame merged without it) is not lost
            "messages_lost": unanswered + int(stats["tree"].get("decode_errors", 0)),
            "unanswered_triggers": unanswered, "restarts": sum(c["restarts"] for c in children),
            "latency_ms": {"median": _round(np.median(latency), 3) if len(latency) else None,
                           "p95": _round(np.percentile(latency, 95), 3) if len(latency) else None,
                           "p99": _round(np.percentile(latency, 99), 3) if len(latency) else None},
            # every cell message's own latency (not only the frame's oldest), and where the frame's time goes: the
            # cells' spread (first to last answer), waiting to be read at the root, the root's merge and body
            "message_latency_ms_median": stats.get("message_latency_ms_median"),
            "latency_parts_ms_median": stats.get("latency_parts_ms_median"), "body_errors": stats["body_errors"]}


def tree_over_loopback(cells: int, seconds: float) -> dict[str, Any]:
    ours = loopback(cells, seconds)
    floor = loopback(1, max(2.0, seconds / 4))
    return {f"{cells}_cells": ours, "baseline_1_cell": floor}


# --- 4. extrinsics ---------------------------------------------------------------------------------------------------
def _relative_truth(sensor_a: Any, sensor_b: Any) -> tuple[np.ndarray, np.ndarray]:
    """The true transform taking B's frame to A's (p_A = R p_B + t)."""
    a, b = sensor_a.sensor_to_lab, sensor_b.sensor_to_lab
    relative = np.linalg.inv(a) @ b
    return relative[:3, :3], relative[:3, 3]


def _recording(messages: list[PoseMessage]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times, positions, confidence = [], [], []
    for m in messages:
        if len(m.people) == 1:
            times.append(m.time_s)
            positions.append(m.people[0].positions_m)
            confidence.append(m.people[0].confidence)
    if not times:
        return np.zeros(0), np.zeros((0, J, 3)), np.zeros((0, J))
    return np.array(times), np.array(positions), np.array(confidence)


def calibration_walk(seed: int, seconds_per_pair: float = 24.0) -> tuple[list[Any], dict[str, list[PoseMessage]]]:
    """`mocap.markerless.simulate.scenarios.calibration_walk`: the walk-through's three sensors in their own frames
    and one person walking slow figure-eights over each neighbouring pair's overlap in turn (the documented
    procedure); every sensor's messages over the whole walk."""
    from mocap.markerless.simulate.scenarios import calibration_walk as scenario_of
    scenario = scenario_of(seed, seconds_per_pair=seconds_per_pair)
    messages: dict[str, list[PoseMessage]] = {s.name: [] for s in scenario.sensors}
    for frame in _bar(scenario.run(), f"calibration walk seed {seed}", total=len(scenario.times_s)):
        for name, message in frame.messages.items():
            messages[name].append(message)
    return scenario.sensors, messages


def _extrinsics_error(sensors: list[Any], messages: dict[str, list[PoseMessage]]) -> dict[str, Any]:
    from scipy.spatial.transform import Rotation

    from mocap.markerless.extrinsics import ExtrinsicsError, estimate_extrinsics
    a, b = sensors
    ta, pa, ca = _recording(messages[a.name])
    tb, pb, cb = _recording(messages[b.name])
    rotation, translation = _relative_truth(a, b)
    try:
        fit = estimate_extrinsics(ta, pa, ca, tb, pb, cb)
    except ExtrinsicsError as error:
        return {"failed": str(error)}
    angle = float(np.degrees((Rotation.from_matrix(fit.rotation) * Rotation.from_matrix(rotation).inv()).magnitude()))
    return {"translation_error_cm": 100.0 * float(np.linalg.norm(fit.translation_m - translation)),
            "rotation_error_deg": angle, "rms_m": fit.rms_m, "pairs": fit.pairs, "inliers": fit.inliers}


def extrinsics_from_walks(seeds: Sequence[int], seconds: float = 24.0) -> dict[str, Any]:
    """Each neighbouring pair's transform from the calibration walk (``seconds`` per pair), and the first pair's
    from the plain 5.4.4.2 walk-through, against the true sensor poses."""
    walks, straight = [], []
    for seed in _bar(seeds, "extrinsics from a walk"):
        sensors, messages = calibration_walk(seed, seconds)
        for a, b in zip(sensors, sensors[1:], strict=False):           # each neighbouring pair
            walks.append(_extrinsics_error([a, b], messages))
        # The plain walk-through: the same two sensors' share of a straight walk past them (a short overlap).
        scenario = walk_through(seed, frame="sensor")
        pair = scenario.sensors[:2]
        seen: dict[str, list[PoseMessage]] = {s.name: [] for s in pair}
        for frame in scenario.run():
            for s in pair:
                seen[s.name].append(frame.messages[s.name])
        straight.append(_extrinsics_error(pair, seen))

    def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
        ok = [r for r in rows if "failed" not in r]
        out: dict[str, Any] = {"runs": len(rows), "failed": [r["failed"] for r in rows if "failed" in r]}
        for key in ("translation_error_cm", "rotation_error_deg", "rms_m"):
            out[key] = _stats([r[key] for r in ok], 3)
        out["pairs_median"] = int(np.median([r["pairs"] for r in ok])) if ok else 0
        out["within_goal"] = sum(r["translation_error_cm"] <= GOALS["extrinsics_cm"]
                                 and r["rotation_error_deg"] <= GOALS["extrinsics_deg"] for r in ok)
        return out
    return {"seeds": list(seeds), "calibration_walk_over_the_overlap": summary(walks),
            "straight_walk_through_5442": summary(straight)}


def charuco(seeds: Sequence[int]) -> dict[str, Any]:
    """The wide-area rig's colour cameras (3 m from the treadmill, 1.3 m high) against an upright ChArUco board on
    the treadmill, 3 rendered images each (noise, blur), pose error against the truth."""
    try:
        from input_plugins.aruco.charuco import board_image
        from input_plugins.aruco.render import Look, render_planar
        from input_plugins.devices.markerless.charuco_extrinsics import board_upright, camera_extrinsics, make_board
        from input_plugins.devices.markerless.webcam import camera_to_lab_from_pose
    except ImportError as error:
        return {"skipped": f"ChArUco extrinsics unavailable: {error}"}
    from scipy.spatial.transform import Rotation

    from mocap.optical.cameras import Camera
    # 7 × 5 squares of 150 mm (1.05 × 0.75 m): at 3-4.5 m a board of 100 mm squares is too small for the colour
    # camera's pixels (its 4×4 markers come out at 3 px a bit, and none is found)
    board = make_board(7, 5, square_mm=150.0, marker_mm=110.0)
    board_to_lab = board_upright([0.0, -525.0, 1700.0], 0.0)         # on the treadmill, facing the sensors
    texture, to_board = board_image(board, margin_px=40)
    K = np.array([[1000.0, 0.0, 959.5], [0.0, 1000.0, 539.5], [0.0, 0.0, 1.0]])   # 1080p, ~88° across
    rows = []
    for seed in _bar(seeds, "ChArUco extrinsics"):
        rng = np.random.default_rng([seed, 2101])
        for y in (-3.75, -1.25, 1.25):
            position = np.array([3.0, y, 1.3]) + rng.uniform([-0.2, -0.2, -0.1], [0.2, 0.2, 0.1])
            yaw = float(np.degrees(np.arctan2(-position[1], -position[0]))) + float(rng.uniform(-5, 5))
            pitch = float(rng.uniform(-8, 2))
            cam_to_lab = camera_to_lab_from_pose(position, yaw, pitch)
            R = cam_to_lab[:3, :3].T
            truth = Camera("colour", 1920, 1080, K, np.array([-0.05, 0.01, 0.0, 0.0, 0.0]), R,
                           -R @ cam_to_lab[:3, 3] * 1000.0)
            images = []
            for k in range(3):
                rotation = truth.R @ board_to_lab[:3, :3]
                translation = truth.R @ board_to_lab[:3, 3] + truth.t
                images.append(render_planar(truth, texture, to_board, rotation, translation,
                                            Look(noise_sd=2.0, blur_px=0.5), rng=np.random.default_rng([seed, k])))
            try:
                found = camera_extrinsics(images, Camera("colour", 1920, 1080, K, truth.dist, np.eye(3), np.zeros(3)),
                                          board, board_to_lab)
            except Exception as error:        # a pose the board does not give is a figure too
                rows.append({"failed": f"{type(error).__name__}: {error}"})
                continue
            rows.append({"position_error_cm": float(np.linalg.norm(found.position_mm - truth.centre_mm)) / 10.0,
                         "rotation_error_deg": float(np.degrees((Rotation.from_matrix(found.R)
                                                                 * Rotation.from_matrix(truth.R).inv()).magnitude())),
                         "distance_m": float(np.linalg.norm(position - [0.0, 0.0, 1.3])), "rms_px": found.rms_px})
    ok = [r for r in rows if "failed" not in r]
    return {"cameras": len(rows), "failed": [r["failed"] for r in rows if "failed" in r],
            "position_error_cm": _stats([r["position_error_cm"] for r in ok], 3),
            "rotation_error_deg": _stats([r["rotation_error_deg"] for r in ok], 3),
            "distance_m": _stats([r["distance_m"] for r in ok], 2), "rms_px": _stats([r["rms_px"] for r in ok], 3)}


# --- 5. MediaPipe -----------------------------------------------------------------------------------------------------
def mediapipe_images() -> dict[str, Any]:
    from mocap.markerless.mediapipe_pose import detect_image, mediapipe_missing
    sample = IMAGES / "mediapipe_samples_pose_test_image.jpg"
    expected_file = IMAGES / "mediapipe_samples_pose_test_image_expected_landmarks.json"
    if not (sample.is_file() and expected_file.is_file()):
        return {"skipped": f"the test images are absent ({IMAGES}): set MAGUPTA_RECORDINGS to a folder with images/"}
    missing = mediapipe_missing()
    if missing:
        return {"skipped": f"mediapipe unavailable: {missing}"}
    from mocap.markerless.joints import MEDIAPIPE_33
    expected = np.array(json.loads(expected_file.read_text())["models"]["pose_landmarker_full"], dtype=float)
    started = time.perf_counter()
    result = detect_image(sample)
    seconds = time.perf_counter() - started
    if len(result["people"]) != 1:
        return {"people_found": len(result["people"]), "expected": 1}
    person = result["people"][0]
    found = np.array([person["landmarks"][n][:2] for n in MEDIAPIPE_33]) / [result["width"], result["height"]]
    error = np.linalg.norm(found - expected[:, :2], axis=1)
    body = [MEDIAPIPE_33.index(n) for n in MEDIAPIPE_33
            if n.split("_")[-1] in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")]
    out = {"image": sample.name, "model": "legacy solutions.pose, full (model_complexity=1)",
           "median_normalised_error": _round(np.median(error), 5),
           "body_median_normalised_error": _round(np.median(error[body]), 5),
           "max_normalised_error": _round(error.max(), 5), "landmarks": len(error),
           "detect_image_s_first_call": _round(seconds, 3)}
    others = sorted(p for p in IMAGES.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png") and p != sample)
    out["other_images_people_found"] = {p.name: len(detect_image(p)["people"]) for p in others}
    return out


# --- 6. KERAAL --------------------------------------------------------------------------------------------------------
def keraal() -> dict[str, Any]:
    if not KINECT.is_dir():
        return {"skipped": f"the Kinect recordings are absent ({KINECT}): "
                           "set MAGUPTA_RECORDINGS to a folder with kinect/"}
    from mocap.markerless.keraal import KeraalError, compare_folder
    try:
        comparison = compare_folder(KINECT)
    except KeraalError as error:
        return {"skipped": str(error)}
    rows = comparison.table()
    compact = ("measure", "system", "unit", "frames", "bias", "rms", "r", "peak_reference", "peak_system", "note")
    return {"summary": comparison.summary(),
            "measures": [{k: r[k] for k in compact} for r in rows if not r["measure"].startswith("position.")],
            "positions_rms_after_fit_m": {f"{r['system']}:{r['measure'][len('position.'):]}": r["rms"]
                                          for r in rows if r["measure"].startswith("position.")}}


# --- all --------------------------------------------------------------------------------------------------------------
def goals_met(result: dict[str, Any]) -> dict[str, Any]:
    """Each goal of issue 21 against the figures (None: that part did not run or was skipped)."""
    out: dict[str, Any] = {}
    w = result.get("walk_through")
    if w:
        acc = w["accuracy_same_frames"]
        out["fused_30_percent_below_best_sensor"] = acc.get(f"{BEST}_below_best_sensor_percent", -1) >= 30.0
        out["fused_below_thesis"] = acc.get("filtered_below_thesis_percent", -1) > 0
        jump = w["handover"][BEST]["jump_beyond_true_motion_m"]["at_handover"]["max"]
        out["handover_jump_at_most_10_cm"] = jump is not None and jump <= GOALS["handover_jump_m"]
        out["no_identity_swap"] = (w["handover"][BEST]["identity_swaps"] == 0
                                   and w["with_therapist_crossing"]["handover"][BEST]["identity_swaps"] == 0)
        out["therapist_never_takes_the_avatar"] = (
            w["with_therapist_crossing"]["avatar"][BEST]["avatar_not_patient_frames"] == 0
            and w["wide_area_lab_therapist_crossing"]["avatar"][BEST]["avatar_not_patient_frames"] == 0)
    m = result.get("merge_time")
    if m:
        out["merge_at_most_1_ms"] = {f: m[f]["ms_median"] <= GOALS["merge_ms"] for f in FUSERS}
    loop = result.get("tree_over_loopback")
    if loop:
        ours = next(v for k, v in loop.items() if k.endswith("_cells"))
        if "skipped" not in ours:
            out["loopback_nothing_lost"] = ours["messages_lost"] == 0
            out["loopback_every_frame_complete"] = ours["frames_merged_without_a_late_cell"] == 0
            out["loopback_latency_median_at_most_5_ms"] = (ours["latency_ms"]["median"] or 1e9) <= 5.0
    e = result.get("extrinsics")
    if e:
        walk_fit = e["from_a_walk"]["calibration_walk_over_the_overlap"]
        out["extrinsics_within_3_cm_2_deg"] = walk_fit["within_goal"] == walk_fit["runs"]
    mp = result.get("mediapipe")
    if mp and "median_normalised_error" in mp:
        out["mediapipe_median_at_most_0_005"] = mp["median_normalised_error"] <= GOALS["mediapipe_median_normalised"]
    return out


def run(quick: bool = False, seeds: Sequence[int] = REPORT_SEEDS, parts: Sequence[str] = PARTS) -> dict[str, Any]:
    started = time.perf_counter()
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    seeds = tuple(seeds)[:1] if quick else tuple(seeds)
    result: dict[str, Any] = {"report_seeds": f"{min(seeds)}-{max(seeds)}" if len(seeds) > 1 else list(seeds),
                              "tuning_seeds": f"{TUNING_SEEDS[0]}-{TUNING_SEEDS[-1]} (not reported)",
                              "quick": quick, "goals": GOALS, "cpus": os.cpu_count(),
                              "load_average_1_min_at_start": _round(load[0], 2) if load else None,
                              "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}
    if "merge" in parts:
        result["merge_time"] = merge_time(frames=150 if quick else 900)
    if "loopback" in parts:
        result["tree_over_loopback"] = tree_over_loopback(8, seconds=3.0 if quick else 20.0)
    if "cli" in parts:
        result["command_line_fuse"] = cli_fuse(seeds[:1] if quick else seeds[:3])
        result["command_line_align"] = cli_align(seeds[:1] if quick else seeds[:3], seconds=12.0 if quick else 24.0)
        result["command_line_detect"] = cli_detect()
    if "walk" in parts:
        result["walk_through"] = walk(seeds, seeds[:1] if quick else seeds[:5], lab_seconds=8.0 if quick else None)
    if "triangulation" in parts:
        result["triangulation_in_overlaps"] = triangulation_in_overlap(seeds[:1] if quick else seeds[:10])
    if "extrinsics" in parts:
        result["extrinsics"] = {"from_a_walk": extrinsics_from_walks(seeds[:1] if quick else seeds[:10],
                                                                     seconds=12.0 if quick else 24.0),
                                "charuco": charuco(seeds[:1] if quick else seeds[:3])}
    if "mediapipe" in parts:
        result["mediapipe"] = mediapipe_images()
    if "keraal" in parts:
        result["keraal"] = keraal()
    if "measures" in parts:
        from bench.markerless_measures import game_measures
        result["game_measures"] = game_measures(seeds[:1] if quick else seeds[:2], quick=quick)
    result["goals_met"] = goals_met(result)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    result["load_average_1_min_at_end"] = _round(load[0], 2) if load else None
    result["seconds"] = _round(time.perf_counter() - started, 1)
    return result


def main(argv: Sequence[str]) -> int:
    quick = "--quick" in argv
    seeds = TUNING_SEEDS if "--tuning" in argv else REPORT_SEEDS
    parts: Sequence[str] = PARTS
    if "--parts" in argv:
        parts = argv[argv.index("--parts") + 1].split(",")
        unknown = sorted(set(parts) - set(PARTS))
        if unknown:
            print(f"unknown parts {unknown}; known: {', '.join(PARTS)}", file=sys.stderr)
            return 2
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    print(json.dumps(run(quick, seeds, parts), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
