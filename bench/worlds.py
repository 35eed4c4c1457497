"""Calibration and tracking on worlds the engine was never tuned on (`mocap.simulate.worlds`), and on the real
recordings with their labels hidden.

    python -m bench.worlds [--seeds report|tuning] [--worlds a,b] [--per-world N] [--track-s S] [--real SET]
                           [--skip N] [--workers 1|2]

Per world (a marker set at a rate: what one kind of lab records), over N subjects:

- **calibration**, scored exactly as `bench.calibration` scores its subjects (its per-subject scoring is reused):
  acceptance, accepted-but-wrong, cluster purity, clustering and topology correct, joint-centre error median and
  p95 (mm); seconds per trial against frames x markers, and the ratio to simulating the same trial (the in-run
  baseline that holds on a loaded machine), with the issue's budget of 25 ms a frame (30 s for 20 s at 60 Hz);
- **tracking with the calibrated skeleton**, the user's path (`python -m mocap track`: the skeleton saved, loaded
  and fed frame by frame to `TrackingSession`) on a second take of the same subject in the same suit, corrupted as
  `bench.tracking` corrupts its trials (`soma_corruption`): labelling F1, ms per frame median and p99, and the same
  trial tracked with the subject's true skeleton as the baseline timed in the same run.

``real``: every recording of ``$MAGUPTA_RECORDINGS/mocap`` (labels hidden; ``--real all``), or those of
`bench.calibration` (default ``--real bench``), or none: accepted or refused, why, and how its segments agree with
the file's labels.

Seeds: ``--seeds tuning`` (`TUNING_SEEDS`, for development) or ``report`` (`REPORT_SEEDS`, the default, for the
report only). ``MAGUPTA_WORLDS_PER_WORLD`` sets the default ``--per-world`` (1); timings are of whatever machine
this runs on (say how loaded it was); compare the ratios.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
from tqdm import tqdm

from bench import RECORDINGS_SKIPPED, recordings_mocap
from bench import calibration as calibration_bench
from mocap.calibrate.outcome import Calibration, CalibrationOptions
from mocap.simulate.markers import soma_corruption
from mocap.simulate.score import LabelScore
from mocap.simulate.trial import shuffle_channels
from mocap.simulate.truth import truth_skeleton
from mocap.simulate.worlds import REPORT_SEEDS, TUNING_SEEDS, WORLDS, WorldTrial, world_trial

BUDGET_MS_PER_FRAME = 25.0     # the goal: 30 s for 20 s at 60 Hz, 60 s for 20 s at 120 Hz
TRACK_S = 8.0                  # the tracked take's length
NOT_A_MARKER = -99             # a skeleton marker the calibration built from a ghost: never right


@contextmanager
def _world_subjects(world: str, taken: dict[str, Any]):
    """Let `bench.calibration._subject` score a world's trial: its simulator draws from the world, and the
    calibration it runs is kept for tracking."""
    real_calibrate = calibration_bench.calibrate

    def simulate(seed: int, **_: Any) -> WorldTrial:
        taken["trial"] = world_trial(world, seed)
        return taken["trial"]

    def calibrate(data: Any, options: CalibrationOptions | None = None) -> Calibration:
        # The stages' progress calls, timed: where a calibration spends its seconds (the options are otherwise
        # the defaults bench.calibration uses).
        stamps: list[tuple[str, float]] = []
        options = options or CalibrationOptions()
        options = dataclasses.replace(options, progress=lambda stage, _: stamps.append((stage, time.perf_counter())))
        started = time.perf_counter()
        taken["result"] = real_calibrate(data, options)
        ended = time.perf_counter()
        marks = [("screening the trial", started)] + stamps + [("end", ended)]
        taken["stage_seconds"] = {stage: round(marks[k + 1][1] - at, 2)
                                  for k, (stage, at) in enumerate(marks[:-1]) if stage != "done"}
        return taken["result"]

    with mock.patch.object(calibration_bench, "simulate_trial", simulate), \
            mock.patch.object(calibration_bench, "calibrate", calibrate):
        yield


def _marker_truth(trial: WorldTrial, result: Calibration) -> dict[str, int]:
    """The simulator's marker behind each calibrated skeleton marker (by name): the identity most of the
    marker-frames of its fragments had."""
    assert result.fragments is not None and result.fragment_marker is not None
    votes: dict[int, Counter] = {}
    for f, m in enumerate(result.fragment_marker):
        if m >= 0:
            frames = int((result.fragments.source_channel[:, f] >= 0).sum())
            votes.setdefault(int(m), Counter())[calibration_bench._truth_marker(trial, result.fragments, f)] += frames
    out = {}
    for m, name in enumerate(result.marker_names):
        identity = votes[m].most_common(1)[0][0] if m in votes else NOT_A_MARKER
        out[name] = int(identity) if identity >= 0 else NOT_A_MARKER
    return out


def _track_once(skeleton, trial: WorldTrial, points: np.ndarray, identity: np.ndarray,
                truth_of: dict[str, int], source: str) -> dict:
    from mocap.track.session import TrackingSession
    session = TrackingSession(skeleton, trial.rate_hz, source=source)
    index = [truth_of.get(name, NOT_A_MARKER) for name in session.model.marker_names]
    score = LabelScore()
    for k, cloud in enumerate(points):
        frame, _ = session.feed(k / trial.rate_hz, cloud)
        if frame is not None:
            score.add(frame.labels, identity[k], index)
    summary = session.summary()
    return {"f1": round(score.f1, 4), "precision": round(score.precision, 4), "recall": round(score.recall, 4),
            "swaps_per_10k": round(score.swaps_per_10k, 2), "ms_median": summary["ms_per_frame"]["median"],
            "ms_p99": summary["ms_per_frame"]["p99"], "labelled_fraction": summary["labelled_fraction"],
            "reinitialisations": summary["reinitialisations"], "frames": summary["frames"],
            "markers": len(session.model.marker_names)}


def _cli_track(skeleton_path: Path, points: np.ndarray, rate_hz: float, folder: Path) -> dict:
    """The user's own path: the take written as an anonymous C3D and tracked by ``python -m mocap track``."""
    import subprocess

    from mocap.io import write_c3d
    take = folder / "take.c3d"
    write_c3d(take, [f"M{c:03d}" for c in range(points.shape[1])], points, rate_hz)
    done = subprocess.run([sys.executable, "-m", "mocap", "track", str(skeleton_path), str(take),
                           "--out", str(folder / "labelled.c3d")], capture_output=True, text=True, check=False,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    if done.returncode != 0:
        return {"ok": False, "returncode": done.returncode, "stderr": done.stderr[-300:]}
    summary = json.loads(done.stdout)
    return {"ok": True, "ms_median": summary["ms_per_frame"]["median"], "ms_p99": summary["ms_per_frame"]["p99"],
            "labelled_fraction": summary["labelled_fraction"], "frames": summary["frames"]}


def _track(world: str, seed: int, trial: WorldTrial, result: Calibration, seconds: float,
           cli: bool = False) -> dict:
    """Track a second take of the subject with the calibrated skeleton, as `python -m mocap track` does, and with
    the true skeleton as the baseline; with ``cli``, also through ``python -m mocap track`` itself."""
    from mocap.skeleton import load_skeleton
    assert result.skeleton is not None
    take = world_trial(world, seed, seconds=seconds, take=1)
    assert take.exact_mm is not None
    rng = np.random.default_rng(seed)
    markers, ghosts = soma_corruption(take.exact_mm, take.rate_hz, rng)
    points, identity = shuffle_channels(markers, ghosts, rng)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "skeleton.yaml"
        result.skeleton.save(path)
        skeleton = load_skeleton(path)
        calibrated = _track_once(skeleton, take, points, identity, _marker_truth(trial, result), str(path))
        by_cli = _cli_track(path, points, take.rate_hz, Path(folder)) if cli else None
    truth = truth_skeleton(take.body, take.layout)
    by_name = {name: k for k, name in enumerate(take.layout.names)}
    baseline = _track_once(truth, take, points, identity, by_name, "truth")
    out = {"calibrated": calibrated, "true_skeleton": baseline,
           "ms_median_over_true_skeleton": round(calibrated["ms_median"] / max(1e-9, baseline["ms_median"]), 2)}
    if by_cli is not None:
        out["python_m_mocap_track"] = by_cli
    return out


def _subject(world: str, seed: int, track_s: float, cli: bool = False) -> dict:
    taken: dict[str, Any] = {}
    with _world_subjects(world, taken):
        row = calibration_bench._subject(seed)
    trial: WorldTrial = taken["trial"]
    result: Calibration = taken["result"]
    frames, markers = trial.points_mm.shape[0], len(trial.layout.names)
    row.update({"frames": frames, "markers": markers, "height_m": round(trial.body.height_m, 3),
                "budget_s": round(BUDGET_MS_PER_FRAME * frames / 1000.0, 1),
                "us_per_marker_frame": round(1e6 * row["seconds"] / (frames * markers), 1),
                "problems": [p[:160] for p in row["problems"][:3]], "lacked_motion": result.lacked_motion,
                "stage_seconds": taken.get("stage_seconds", {})})
    if result.ok and result.skeleton is not None:
        row["tracking"] = _track(world, seed, trial, result, track_s, cli)
    return row


def _world_figures(world: str, rows: list[dict]) -> dict:
    summary = calibration_bench._summarise(rows)
    tracked = [r["tracking"] for r in rows if "tracking" in r]
    out: dict[str, Any] = {**WORLDS[world].summary(), "markers": rows[0]["markers"], "frames": rows[0]["frames"],
                           **summary,
                           "within_time_budget_fraction": round(float(np.mean(
                               [r["seconds"] <= r["budget_s"] for r in rows])), 3),
                           "us_per_marker_frame_median": round(float(np.median(
                               [r["us_per_marker_frame"] for r in rows])), 1)}
    if tracked:
        def pooled(key: str, part: str) -> float:
            return round(float(np.median([t[part][key] for t in tracked])), 4)
        out["tracking"] = {"trials": len(tracked), "f1_median": pooled("f1", "calibrated"),
                           "f1_min": round(float(min(t["calibrated"]["f1"] for t in tracked)), 4),
                           "ms_median": pooled("ms_median", "calibrated"), "ms_p99": pooled("ms_p99", "calibrated"),
                           "true_skeleton_f1_median": pooled("f1", "true_skeleton"),
                           "true_skeleton_ms_median": pooled("ms_median", "true_skeleton"),
                           "true_skeleton_ms_p99": pooled("ms_p99", "true_skeleton")}
        by_cli = [t["python_m_mocap_track"] for t in tracked if "python_m_mocap_track" in t]
        if by_cli:
            out["tracking"]["python_m_mocap_track"] = by_cli[0]
    else:
        out["tracking"] = {"trials": 0, "why": "no calibration was accepted"}
    out["per_trial"] = rows
    return out


def _time_fit(rows: list[dict]) -> dict:
    """Seconds per calibration against frames x markers over every trial: the exponent of a power law (1 is
    linear) and seconds per million marker-frames."""
    work = np.array([r["frames"] * r["markers"] for r in rows], dtype=float)
    seconds = np.array([r["seconds"] for r in rows], dtype=float)
    if len(rows) < 2 or np.ptp(np.log(work)) < 1e-6:
        return {"trials": len(rows)}
    exponent, _ = np.polyfit(np.log(work), np.log(seconds), 1)
    return {"trials": len(rows), "exponent": round(float(exponent), 2),
            "seconds_per_million_marker_frames_median": round(float(np.median(seconds / work * 1e6)), 2)}


def real(which: str) -> dict:
    """The real recordings, labels hidden: calibrated and scored by `bench.calibration`'s agreement."""
    mocap = recordings_mocap()
    if mocap is None or which == "none":
        return dict(RECORDINGS_SKIPPED) if mocap is None else {"skipped": "--real none"}
    if which == "bench":
        names = {n: up for n, up in calibration_bench.REAL_FILES.items() if (mocap / n).exists()}
    else:
        names = {p.name: calibration_bench.REAL_FILES.get(p.name, UP_AXIS.get(p.name, "z"))
                 for p in sorted(mocap.glob("*.c3d"))}
    out = {}
    for name, up in tqdm(names.items(), desc="real recordings", file=sys.stderr, leave=False):
        out[name] = _real_one(mocap / name, up)
    return out


UP_AXIS: dict[str, str] = {}      # recordings that are not Z-up, beyond bench.calibration's list


def _real_one(path: Path, up: str) -> dict:
    from bench.real_labels import is_model_output, part_of
    from mocap.calibrate.pipeline import CalibrationOptions, calibrate
    from mocap.io import MocapInputError, PointData, read_points
    try:
        data = read_points(path)
    except MocapInputError as error:
        return {"ok": False, "unreadable": str(error)}
    cameras_saw = [k for k, label in enumerate(data.labels) if not is_model_output(label)]
    labels = [data.labels[k] for k in cameras_saw]
    data = PointData(data.path, data.rate_hz, labels, data.points_mm[:, cameras_saw], data.units)
    axes = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
    result = calibrate(data, CalibrationOptions(up=axes[up], rigid_mm=calibration_bench.REAL_RIGID_MM))
    out: dict[str, Any] = {"ok": result.ok, "seconds": round(result.seconds, 2), "frames": data.frames,
                           "rate_hz": data.rate_hz, "markers_in_file": len(labels),
                           "us_per_marker_frame": round(1e6 * result.seconds / max(1, data.frames * len(labels)), 1),
                           "error_mm2": result.summary()["error_mm2"],
                           "segments": len(result.skeleton.segments) if result.skeleton else 0,
                           "template": result.skeleton.template if result.skeleton else None,
                           "lacked_motion": result.lacked_motion, "problems": [p[:200] for p in result.problems]}
    if result.skeleton is not None and result.fragment_marker is not None:
        per_label = calibration_bench._marker_frames(result, labels)
        names = [s.name for s in result.skeleton.segments]
        agreement = calibration_bench.agreement(calibration_bench._by_part(per_label, part_of), names)
        out["agreement"] = {k: agreement[k] for k in ("purity", "completeness", "parts_found")
                            if k in agreement} | {"parts_labelled": agreement.get("parts_labelled")}
    return out


def run(seeds: str = "report", worlds: list[str] | None = None, per_world: int | None = None,
        track_s: float = TRACK_S, real_set: str = "bench", skip: int = 0, workers: int = 1) -> dict:
    chosen = worlds or list(WORLDS)
    unknown = [w for w in chosen if w not in WORLDS]
    if unknown:
        raise SystemExit(f"bench.worlds: unknown world {unknown[0]!r}; choose from {', '.join(WORLDS)}")
    pool = REPORT_SEEDS if seeds == "report" else TUNING_SEEDS
    count = per_world if per_world is not None else int(os.environ.get("MAGUPTA_WORLDS_PER_WORLD", "1"))
    started = time.perf_counter()
    out: dict[str, Any] = {"seeds": seeds, "per_world": count, "workers": workers, "worlds": {}}
    every: list[dict] = []
    used = pool[skip:skip + count]          # ``skip``: continue a run on the next seeds of the set
    out["seeds_used"] = [used[0], used[-1]] if used else []
    jobs = [(w, s) for w in chosen for s in used]
    rows_of: dict[str, list[dict]] = {w: [] for w in chosen}
    if workers > 1:
        # Subjects in parallel processes: only the first seed of each world is also tracked by the command line
        # (which subject is the first accepted is not known in advance), and each one's seconds include the other
        # workers' load, as the ratio to simulating the same trial does.
        with ProcessPoolExecutor(max_workers=workers) as executor:
            futures = [executor.submit(_subject, w, s, track_s, s == used[0]) for w, s in jobs]
            for future in tqdm(futures, desc="worlds", file=sys.stderr):
                future.result()
        for (world, _), future in zip(jobs, futures, strict=True):
            rows_of[world].append(future.result())
            every.append(future.result())
    else:
        for world, seed in tqdm(jobs, desc="worlds", file=sys.stderr):
            # The first subject of each world tracked with an accepted skeleton is also tracked by the command line.
            cli = not any("tracking" in r for r in rows_of[world])
            row = _subject(world, seed, track_s, cli)
            rows_of[world].append(row)
            every.append(row)
    for world in chosen:
        if rows_of[world]:
            out["worlds"][world] = _world_figures(world, rows_of[world])
    out["seconds_against_marker_frames"] = _time_fit(every)
    out["goals"] = _goals(out["worlds"])
    out["real"] = real(real_set)
    out["bench_seconds"] = round(time.perf_counter() - started, 1)
    # Plain Python numbers throughout, so that `python -m bench`'s json.dumps takes it as it is.
    plain: dict = json.loads(json.dumps(out, default=_json_default))
    return plain


def _goals(worlds: dict[str, dict]) -> dict:
    """The issue's goals, world by world: which are met."""
    out = {}
    for name, w in worlds.items():
        t = w["tracking"]
        out[name] = {
            "accepted_95pct": w["ok_fraction"] >= 0.95, "none_accepted_wrong": not w["accepted_but_wrong"],
            "joint_median_5mm": w["joint_error_median_mm"] is not None and w["joint_error_median_mm"] <= 5.0,
            "joint_p95_10mm": w["joint_error_p95_mm"] is not None and w["joint_error_p95_mm"] <= 10.0,
            "within_time_budget": w["within_time_budget_fraction"] == 1.0,
            "tracking_ms_median_2": t.get("ms_median") is not None and t["ms_median"] <= 2.0,
            "tracking_ms_p99_6": t.get("ms_p99") is not None and t["ms_p99"] <= 6.0,
            "tracking_f1_0_99": t.get("f1_min") is not None and t["f1_min"] >= 0.99}
    return out


def _json_default(value: object) -> object:
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    raise TypeError(type(value))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.worlds", description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", choices=("report", "tuning"), default="report")
    parser.add_argument("--worlds", default="", help=f"comma-separated, of: {', '.join(WORLDS)} (default: all)")
    parser.add_argument("--per-world", type=int, default=None, help="subjects per world "
                        "(default $MAGUPTA_WORLDS_PER_WORLD or 1)")
    parser.add_argument("--skip", type=int, default=0, help="leave out the first N seeds of the set (to extend "
                        "an earlier run with the next ones)")
    parser.add_argument("--track-s", type=float, default=TRACK_S, help="length of the tracked take, seconds")
    parser.add_argument("--real", choices=("bench", "all", "none"), default="bench",
                        help="real recordings: bench.calibration's, every one, or none")
    parser.add_argument("--workers", type=int, default=1, choices=(1, 2), help="subjects calibrated in parallel "
                        "processes (at most 2: the machine has two cores)")
    args = parser.parse_args(argv)
    worlds = [w.strip() for w in args.worlds.split(",") if w.strip()] or None
    print(json.dumps(run(args.seeds, worlds, args.per_world, args.track_s, args.real, args.skip,
                          args.workers)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
