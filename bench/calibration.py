"""Skeleton calibration against the simulator's ground truth, and on the real recordings with their labels removed.

Random subjects (σ = 1 mm, 8 % occlusion, ghosts) doing a 20 s, 60 Hz, 36-marker gym motion; for each: did the
calibration succeed, are its segments pure (every segment's markers from one body part), are names and parents
right, how far are the joint centres from the truth (median / p95 over frames and joints), how long did it take.
The baseline measured in the same run is the simulation itself (a fixed, comparable workload): the ratio holds on a
noisy machine where seconds do not. ``MAGUPTA_CALIBRATION_SUBJECTS`` sets how many subjects (default 20, seeds
1-20); ``MAGUPTA_CALIBRATION_HELD_OUT`` how many more from seed 61 on, never looked at while building the
calibration (default 20), reported apart as ``held_out``. (Seeds 41-60 were held out until their failures were
studied to make the joints robust to swapped links; from then on they count as looked at.)
Subjects who keep a joint still must be refused with that joint named (``still_joints``).
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bench import RECORDINGS_SKIPPED, recordings_mocap
from bench.real_labels import is_model_output, motion_of_parts, part_of
from mocap.calibrate.pipeline import CalibrationOptions, calibrate
from mocap.io import PointData, read_points
from mocap.simulate.trial import simulate_trial

REAL_FILES = {"nimble_nick_freeform_001.c3d": "y", "pycgm_Test_Movement_trial.c3d": "z",
              "nimble_JA1Gait35.c3d": "z", "pycgm_Test_Static_trial.c3d": "z"}
ROOTED_PARENT = {"upper_torso": None, "lower_torso": "upper_torso", "head": "upper_torso"}


def _truth_marker(trial, fragments, f: int) -> int:
    channel = fragments.source_channel[:, f]
    frames = np.flatnonzero(channel >= 0)
    return Counter(trial.identity[frames, channel[frames]]).most_common(1)[0][0]


# Patients who keep a joint still, on subjects that calibrate when they move every joint (seeds 11-20): the
# calibration must refuse and name the joints.
STILL_CASES = [(11, ("knee_l",)), (12, ("elbow_r",)), (13, ("wrist_l",)), (14, ("shoulder_r",)), (15, ("hip_l",)),
               (16, ("neck",)), (17, ("knee_r", "elbow_l")), (18, ("ankle_l",)), (19, ("waist",)),
               (20, ("wrist_r", "ankle_r"))]


def _still(seed: int, joints: tuple[str, ...]) -> dict:
    trial = simulate_trial(seed=seed, seconds=20.0, still_joints=joints)
    result = calibrate(PointData(Path(f"still{seed}"), trial.rate_hz, [], trial.points_mm))
    return {"seed": seed, "still": list(joints), "reported": result.lacked_motion, "ok": result.ok,
            "named_right": sorted(result.lacked_motion) == sorted(joints), "seconds": round(result.seconds, 2)}


def _subject(seed: int) -> dict:
    started = time.perf_counter()
    trial = simulate_trial(seed=seed, seconds=20.0)
    simulate_s = time.perf_counter() - started
    result = calibrate(PointData(Path(f"subject{seed}"), trial.rate_hz, [], trial.points_mm))
    out = {"seed": seed, "ok": result.ok, "seconds": round(result.seconds, 2), "simulate_s": round(simulate_s, 3),
           "error_mm2": result.summary()["error_mm2"], "problems": result.problems}
    if result.skeleton is None:
        return out
    names = trial.body.names
    truth_parent = {s.name: s.parent for s in trial.body.segments} | ROOTED_PARENT
    parts_of_segment: dict[int, set] = {}
    index_of_marker = []
    for segment_number, segment in enumerate(result.skeleton.segments):
        index_of_marker += [segment_number] * len(segment.markers)
    for f, m in enumerate(result.fragment_marker):
        if m >= 0:
            identity = _truth_marker(trial, result.fragments, f)
            part = names[trial.layout.segment_index[identity]] if identity >= 0 else "ghost"
            parts_of_segment.setdefault(index_of_marker[m], set()).add(part)
    pure = all(len(p) == 1 for p in parts_of_segment.values())
    out["segments"] = len(result.skeleton.segments)
    out["clusters_pure"] = pure
    # One cluster per body part: pure clusters can still split a part in two and lose another.
    parts = [next(iter(p)) for p in parts_of_segment.values() if len(p) == 1]
    out["clustering_correct"] = pure and len(result.skeleton.segments) == 15 and sorted(parts) == sorted(names)
    out["named"] = result.skeleton.template
    # Right names too: each segment's markers come from the part it is named after (left and right included).
    named_right = all(parts_of_segment.get(k) == {s.name}
                      for k, s in enumerate(result.skeleton.segments))
    out["topology_correct"] = (out["clustering_correct"] and result.skeleton.template == "full_body" and named_right
                               and all(truth_parent[s.name] == s.parent for s in result.skeleton.segments))
    errors, length_errors = [], []
    if out["topology_correct"]:
        for name, centres in result.joint_centres_mm.items():
            truth = trial.joint_centres_mm[:, trial.body.index(name if name != "lower_torso" else "upper_torso")]
            e = np.linalg.norm(centres - truth, axis=1)
            errors.append(e[np.isfinite(e)])
        for segment in result.skeleton.segments:
            children = [s for s in trial.body.segments if s.parent == segment.name and s.name != "upper_torso"]
            if segment.parent is not None and len(children) == 1:
                true_length = np.linalg.norm(children[0].offset_m) * 1000
                length_errors.append(abs(segment.length_mm - true_length) / true_length)
        every = np.concatenate(errors)
        out["joint_error_mm"] = {"median": round(float(np.median(every)), 2),
                                 "p95": round(float(np.percentile(every, 95)), 2)}
        out["_joint_errors"] = every           # for the figure over every subject's joints; not printed
        out["segment_length_error_pct"] = round(100 * float(np.max(length_errors)), 2) if length_errors else None
    out["initialisers"] = dict(Counter(j["initialiser"] for j in result.joints))
    out["closed_form_better"] = int(sum(1 for j in result.joints if j["closed_form_cost"] is not None
                                        and j["closed_form_cost"] < j["local_cost"]))
    return out


def _real(name: str, up: str) -> dict:
    path = recordings_mocap() / name
    data = read_points(path)
    # What a tracker would deliver: markers only. The reader already leaves out the channels the file declares
    # to be angles, forces and the like; Plug-in-Gait's bone axes are only recognisable by name.
    cameras_saw = [k for k, label in enumerate(data.labels) if not is_model_output(label)]
    labels = [data.labels[k] for k in cameras_saw]
    data = PointData(data.path, data.rate_hz, labels, data.points_mm[:, cameras_saw], data.units)
    axes = {"x": (1.0, 0, 0), "y": (0, 1.0, 0), "z": (0, 0, 1.0)}
    options = CalibrationOptions(up=axes[up], rigid_mm=REAL_RIGID_MM)
    result = calibrate(data, options)
    out = {"ok": result.ok, "seconds": round(result.seconds, 2), "error_mm2": result.summary()["error_mm2"],
           "markers_in_file": len(labels), "frames": data.frames,
           "segments": len(result.skeleton.segments) if result.skeleton else 0, "problems": result.problems,
           "lacked_motion": result.lacked_motion,
           "warnings": result.warnings[:3]}
    if result.skeleton is None or result.fragment_marker is None:
        return out
    # Labels were hidden from the calibration; here they only judge it. Every marker-frame the calibration put
    # on a segment is counted under the body part its real label names, and under the part it moved with.
    per_label = _marker_frames(result, labels)
    names = [s.name for s in result.skeleton.segments]
    out["agreement"] = agreement(_by_part(per_label, part_of), names)
    motion = motion_of_parts(data.points_mm, labels, REAL_RIGID_MM)
    as_moved = motion.pop("as_moved")
    out["motion_of_parts"] = motion
    out["agreement_as_moved"] = agreement(_by_part(per_label, lambda label: as_moved.get(_bare(label))), names)
    # The same calibration told the real identities: what the clustering reaches when linking frames loses nothing.
    told = calibrate(data, dataclasses.replace(options, use_labels=True))
    if told.skeleton is not None and told.fragment_marker is not None:
        out["agreement_with_true_identities"] = agreement(_by_part(_marker_frames(told, labels), part_of),
                                                          [s.name for s in told.skeleton.segments])
    out["segment_labels"] = {}
    for (segment, label), _ in sorted(per_label.items(), key=lambda item: -item[1]):
        listed = out["segment_labels"].setdefault(names[segment], [])
        if len(listed) < 8 and _bare(label) not in listed:
            listed.append(_bare(label))
    return out


REAL_RIGID_MM = 8.0     # real suits slide on skin more than the simulator's markers do


def _bare(label: str) -> str:
    return label.split(":")[-1].strip()


def _marker_frames(result, labels: list[str]) -> Counter:
    """Marker-frames per (calibrated segment, file label) of a calibration's skeleton markers."""
    segment_of_marker = []
    for number, segment in enumerate(result.skeleton.segments):
        segment_of_marker += [number] * len(segment.markers)
    counts: Counter = Counter()
    for f, m in enumerate(result.fragment_marker):
        if m < 0:
            continue
        channel = result.fragments.source_channel[:, f]
        frames = np.flatnonzero(channel >= 0)
        for c, n in Counter(channel[frames]).items():
            counts[(segment_of_marker[m], labels[c] if c < len(labels) else "?")] += n
    return counts


def _by_part(per_label: Counter, part: Callable[[str], str | None]) -> Counter:
    counts: Counter = Counter()
    for (segment, label), n in per_label.items():
        counts[(segment, part(label) or "unlabelled")] += n
    return counts


def agreement(counts: dict[tuple[int, str], int], segment_names: list[str]) -> dict:
    """How well calibrated segments match labelled body parts, from marker-frames per (segment, part).

    ``purity``: the share of labelled marker-frames that sit in a segment whose majority part is their own (two
    parts merged into one segment lose the smaller). ``completeness``: the share that sit in the segment holding
    most of their part (a part split over two segments loses the smaller piece). ``parts_found``: parts that are
    the majority of a segment of their own. Unlabelled channels (``*152``) count in neither.

    >>> agreement({(0, "head"): 90, (0, "upper_torso"): 10, (1, "upper_torso"): 100}, ["a", "b"])["purity"]
    0.95
    """
    labelled = {k: n for k, n in counts.items() if k[1] != "unlabelled"}
    total = sum(labelled.values())
    if total == 0:
        return {"purity": None, "completeness": None, "parts_found": 0, "parts": {}}
    by_segment: dict[int, Counter] = {}
    by_part: dict[str, Counter] = {}
    for (segment, part), n in labelled.items():
        by_segment.setdefault(segment, Counter())[part] += n
        by_part.setdefault(part, Counter())[segment] += n
    majority = {segment: c.most_common(1)[0][0] for segment, c in by_segment.items()}
    purity = sum(c[majority[s]] for s, c in by_segment.items()) / total
    completeness = sum(c.most_common(1)[0][1] for c in by_part.values()) / total
    parts = {}
    for part, c in sorted(by_part.items()):
        segment, n = c.most_common(1)[0]
        parts[part] = {"segment": segment_names[segment], "share": round(n / sum(c.values()), 3),
                       "shares_segment_with": sorted(p for p, k in by_segment[segment].items()
                                                     if p != part and k > 0.1 * sum(by_segment[segment].values()))}
    return {"purity": round(purity, 3), "completeness": round(completeness, 3),
            "parts_found": len(set(majority.values())), "parts_labelled": len(by_part), "parts": parts}


def _summarise(rows: list[dict]) -> dict:
    """The benchmark's figures over some subjects (see the module docstring)."""
    pooled = [r.pop("_joint_errors") for r in rows if "_joint_errors" in r]
    seconds = [r["seconds"] for r in rows]
    simulate = [r["simulate_s"] for r in rows]
    joint = [r["joint_error_mm"] for r in rows if "joint_error_mm" in r]
    lengths = [r["segment_length_error_pct"] for r in rows if r.get("segment_length_error_pct") is not None]
    return {
        "subjects": len(rows),
        "ok_fraction": round(np.mean([r["ok"] for r in rows]), 3),
        # What must not happen: a skeleton accepted whose segments, names or parents are wrong.
        "accepted_but_wrong": [r["seed"] for r in rows if r["ok"] and not r.get("topology_correct", False)],
        "refused_but_right": [r["seed"] for r in rows if not r["ok"] and r.get("topology_correct", False)],
        "clusters_pure_fraction": round(np.mean([r.get("clusters_pure", False) for r in rows]), 3),
        "clustering_correct_fraction": round(np.mean([r.get("clustering_correct", False) for r in rows]), 3),
        "topology_correct_fraction": round(np.mean([r.get("topology_correct", False) for r in rows]), 3),
        "joint_error_median_mm": round(float(np.median([j["median"] for j in joint])), 2) if joint else None,
        "joint_error_p95_mm": round(float(np.median([j["p95"] for j in joint])), 2) if joint else None,
        # The stricter reading: the 95th percentile of every joint-frame of every right skeleton, pooled.
        "joint_error_p95_pooled_mm": round(float(np.percentile(np.concatenate(pooled), 95)), 2) if pooled else None,
        "joint_error_p95_worst_subject_mm": round(float(np.max([j["p95"] for j in joint])), 2) if joint else None,
        "segment_length_error_max_pct": round(float(np.max(lengths)), 2) if lengths else None,
        "seconds_median": round(float(np.median(seconds)), 2),
        "seconds_max": round(float(np.max(seconds)), 2),
        "ratio_to_simulation": round(float(np.median(seconds) / np.median(simulate)), 1),
        "closed_form_better_joints": int(sum(r.get("closed_form_better", 0) for r in rows)),
        "initialisers": dict(sum((Counter(r.get("initialisers", {})) for r in rows), Counter())),
    }


HELD_OUT_FROM = 61      # the first seed never looked at while building the calibration


def run() -> dict:
    subjects = int(os.environ.get("MAGUPTA_CALIBRATION_SUBJECTS", "20"))
    rows = [_subject(seed) for seed in range(1, subjects + 1)]
    summary = {**_summarise(rows), "per_subject": rows}
    # Seeds 1-60 have been looked at while the calibration was built; these never were.
    held_out = int(os.environ.get("MAGUPTA_CALIBRATION_HELD_OUT", "20"))
    unseen = [_subject(seed) for seed in range(HELD_OUT_FROM, HELD_OUT_FROM + held_out)]
    if unseen:
        summary["held_out"] = {**_summarise(unseen), "seeds": f"{HELD_OUT_FROM}-{HELD_OUT_FROM + held_out - 1}",
                               "refused": {r["seed"]: r["problems"][0][:120] for r in unseen if r["problems"]}}
    still = [_still(seed, joints) for seed, joints in STILL_CASES]
    summary["still_joints"] = {"named_right_fraction": round(np.mean([r["named_right"] for r in still]), 3),
                               "accepted": [r["seed"] for r in still if r["ok"]], "cases": still}
    mocap = recordings_mocap()
    if mocap is not None:
        summary["real"] = {name: _real(name, up) for name, up in REAL_FILES.items() if (mocap / name).exists()}
    else:
        summary["real"] = dict(RECORDINGS_SKIPPED)
    return summary


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
