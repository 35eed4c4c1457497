"""The game's measures from the wide-area rig against the marker rig, on the same simulated motions (issue 21,
the honest table): reach height, head angles, walking speed.

One simulated subject (`mocap.simulate.trial.simulate_trial`: a random body, overhead reaches / head movements /
treadmill walking at 3 km/h) is seen at once by

- the **marker rig**: its simulated optical markers (1 mm noise, 2 % occlusion, ghosts, as ``bench.tracking``) at
  60 Hz, tracked with its true skeleton (`mocap.track.session.TrackingSession`);
- the **wide-area rig** (``rigs/wide-area-simulated.yaml``): the subject's canonical joints on the treadmill at the
  origin facing +x, seen at 30 Hz by its three simulated Kinect v2 (3 m in front, at y = -3.75, -1.25, 1.25 m,
  1.3 m high, looking back), merged by the filtered fuser (the rig's) or the thesis's merge, the patient picked on
  the treadmill (`PatientSelector`) and turned into the game's signals by `mocap.markerless.body.MarkerlessBody`
  (exactly what ``markerless_root`` does, in one process);
- ``truth_joints``: `MarkerlessBody` fed the subject's exact joints (no sensor, no merge): the body model's own share
  of the error.

Against the simulator's truth, as ``bench.tracking`` scores the marker rig: each detected reach's height against
the true wrist maximum, head flexion / lateral flexion / rotation per frame against the true head-to-torso angles,
and the walking speed (mean of the last accepted strides, and the last published value) against the belt's.
"""
from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose

RIG_SENSORS = (("kinect_a", -3.75), ("kinect_b", -1.25), ("kinect_c", 1.25))    # rigs/wide-area-simulated.yaml
SENSOR_X_M, SENSOR_HEIGHT_M = 3.0, 1.3
MOTION_SECONDS = {"reach": 24.0, "head": 18.0, "walk": 30.0}
QUICK_SECONDS = {"reach": 8.0, "head": 9.0, "walk": 14.0}
WALK_KMH = 3.0
AXES = ("flexion", "lateral", "rotation")


def _bar(iterable: Iterable[Any], desc: str, total: int | None = None) -> Any:
    return tqdm(iterable, desc=f"markerless measures: {desc}", total=total, file=sys.stderr, leave=False)


def _round(value: Any, digits: int = 4) -> float | None:
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


def rig_sensors(seed: int) -> list[Any]:
    from mocap.markerless.simulate.depth_sensor import SensorPose, SimulatedDepthSensor
    return [SimulatedDepthSensor(name, SensorPose((SENSOR_X_M, y, SENSOR_HEIGHT_M), yaw_deg=180.0),
                                 seed=1000 * seed + k + 1) for k, (name, y) in enumerate(RIG_SENSORS)]


def truth_joints(trial: Any) -> np.ndarray:
    """(frames, J, 3) m: the trial's subject's canonical joints (its own frame: at the origin, facing +x)."""
    from mocap.markerless.simulate.world import body_joints_m
    from mocap.simulate.motion import pose
    centres_m, rotations = pose(trial.body, trial.motion)
    return body_joints_m(trial.body, centres_m, rotations)


class _Logs:
    """Every `MovementParameters` a `MarkerlessBody` used (it builds a new one with a new skeleton): their logs."""

    def __init__(self) -> None:
        self.seen: list[Any] = []

    def note(self, parameters: Any) -> None:
        if parameters is not None and all(parameters is not p for p in self.seen):
            self.seen.append(parameters)

    def reaches(self) -> list[Any]:
        return [r for p in self.seen for r in p.reach_log]

    def steps(self) -> list[Any]:
        return [s for p in self.seen for s in p.gait.steps if s.accepted]

    def speed_kmh(self) -> float | None:
        return self.seen[-1].gait.speed_kmh if self.seen else None


def markerless_run(trial: Any, joints: np.ndarray, seed: int, fuser: str) -> dict[str, Any]:
    """The wide-area rig (or, ``fuser="truth_joints"``, the exact joints) on the trial at 30 Hz: per frame the
    values, and the body's logs."""
    from mocap.markerless.body import MarkerlessBody
    from mocap.markerless.fusion import FilteredFuser, ThesisFuser
    from mocap.markerless.fusion.patient import PatientSelector
    rate = 30.0
    step = max(1, int(round(trial.rate_hz / rate)))
    sensors = rig_sensors(seed) if fuser != "truth_joints" else []
    merge: Any = FilteredFuser(rate_hz=rate) if fuser == "filtered" else ThesisFuser() if fuser == "thesis" else None
    selector = PatientSelector()
    body = MarkerlessBody(rate_hz=rate)
    logs = _Logs()
    values: list[dict[str, Any]] = []
    for f in _bar(range(0, len(joints), step), f"wide-area rig ({fuser})", total=len(range(0, len(joints), step))):
        time_s = f / trial.rate_hz
        if merge is None:
            patient: PersonPose | None = PersonPose(0, joints[f].copy(), np.ones(len(JOINTS)))
        else:
            truth = {0: joints[f]}
            messages = [s.observe(time_s, truth) for s in sensors]
            patient = selector.select(time_s, merge.update(time_s, messages))
        values.append(body.update(time_s, patient))
        logs.note(body.parameters)
    return {"frames": list(range(0, len(joints), step)), "values": values, "logs": logs}


def marker_run(trial: Any) -> dict[str, Any]:
    from mocap.simulate.truth import truth_skeleton
    from mocap.track.session import TrackingSession
    skeleton = truth_skeleton(trial.body, trial.layout)
    session = TrackingSession(skeleton)
    values = []
    for k, points in enumerate(_bar(trial.points_mm, "marker rig")):
        values.append(session.feed(k / trial.rate_hz, points)[1])
    return {"frames": list(range(len(values))), "values": values, "session": session, "skeleton": skeleton}


def _reach_errors(reaches: list[Any], wrist_z_m: dict[str, np.ndarray], rate_hz: float) -> list[float]:
    errors = []
    for r in reaches:
        s = "l" if r.side == "left" else "r"
        z = wrist_z_m[s]
        window = slice(int(r.start_s * rate_hz), min(len(z), int(r.peak_s * rate_hz) + int(0.5 * rate_hz)))
        if window.stop > window.start:
            errors.append(r.height_mm / 1000.0 - float(np.max(z[window])))
    return errors


def _summary_reach(errors: list[float], expected: int) -> dict[str, Any]:
    e = np.array(errors)
    return {"reaches": len(e), "reaches_made": expected,
            "height_abs_error_m_mean": _round(np.mean(np.abs(e))) if len(e) else None,
            "height_abs_error_m_max": _round(np.max(np.abs(e))) if len(e) else None,
            "height_bias_m": _round(np.mean(e)) if len(e) else None}


def _head_truth(trial: Any, session: Any, skeleton: Any) -> np.ndarray:
    """(frames, 3) the true head-to-torso angles (flexion, lateral, rotation) as `bench.tracking` computes them."""
    from mocap.parameters.head import head_angles_deg
    from mocap.simulate.truth import truth_posture
    world, _ = truth_posture(trial, skeleton)
    model = session.model
    torso, head = model.index("upper_torso"), model.index("head")
    return np.array([head_angles_deg(world[k][torso], world[k][head], session.parameters.axes)
                     for k in range(len(world))])


def _head_errors(run: dict[str, Any], truth: np.ndarray) -> dict[str, Any]:
    seen = np.array([[v.get(f"head.{a}_deg", np.nan) for a in AXES] for v in run["values"]], dtype=float)
    error = seen - truth[run["frames"]]
    out: dict[str, Any] = {"frames": len(error)}
    for k, axis in enumerate(AXES):
        e = error[:, k][np.isfinite(error[:, k])]
        out[axis] = ({"rmse_deg": _round(np.sqrt(np.mean(e ** 2)), 2), "bias_deg": _round(np.mean(e), 2),
                      "available_share": _round(len(e) / len(error), 3)} if len(e) else
                     {"rmse_deg": None, "bias_deg": None, "available_share": 0.0})
    return out


def _walk_summary(steps: list[Any], published: float | None) -> dict[str, Any]:
    speeds = [s.speed_kmh for s in steps][-20:]
    strides = np.array(speeds[: len(speeds) // 2 * 2]).reshape(-1, 2).mean(axis=1) if len(speeds) >= 2 else []
    return {"strides": len(strides), "bias_kmh": _round(np.mean(strides) - WALK_KMH, 3) if len(strides) else None,
            "sd_kmh": _round(np.std(strides), 3) if len(strides) else None,
            "published_kmh": _round(published, 3) if published is not None else None}


def game_measures(seeds: Sequence[int], quick: bool = False,
                  systems: Sequence[str] = ("filtered", "thesis", "truth_joints"),
                  motions: Sequence[str] = ("reach", "head", "walk")) -> dict[str, Any]:
    from mocap.simulate.markers import Artefacts
    from mocap.simulate.trial import simulate_trial
    lab = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.0)
    clean = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.0, ghosts_per_s=0.0, jump_probability=0.0)
    seconds = QUICK_SECONDS if quick else MOTION_SECONDS
    systems = ("filtered",) if quick and len(systems) == 3 else tuple(systems)
    names = ("marker_rig", *(f"wide_area_{s}" if s != "truth_joints" else "markerless_body_on_true_joints"
                             for s in systems))
    reach: dict[str, list[float]] = {n: [] for n in names}
    reaches_made = 0
    head: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    walking: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    for seed in _bar(seeds, "seeds"):
        for motion in motions:
            trial = simulate_trial(seed=seed, motion=motion, seconds=seconds[motion], speed_kmh=WALK_KMH,
                                   artefacts=clean if motion == "head" else lab)
            joints = truth_joints(trial)
            runs = {"marker_rig": marker_run(trial)}
            for system, name in zip(systems, names[1:], strict=True):
                runs[name] = markerless_run(trial, joints, seed, system)
            if motion == "reach":
                reaches_made += max(1, int(seconds["reach"] // 4))
                wrist = {s: joints[:, INDEX[f"wrist_{s}"], 2] for s in ("l", "r")}
                reach["marker_rig"] += _reach_errors(list(runs["marker_rig"]["session"].parameters.reach_log), wrist,
                                                     trial.rate_hz)
                for name in names[1:]:
                    reach[name] += _reach_errors(runs[name]["logs"].reaches(), wrist, trial.rate_hz)
            elif motion == "head":
                truth = _head_truth(trial, runs["marker_rig"]["session"], runs["marker_rig"]["skeleton"])
                for name in names:
                    head[name].append(_head_errors(runs[name], truth))
            else:
                gait = runs["marker_rig"]["session"].parameters.gait
                walking["marker_rig"].append(_walk_summary([s for s in gait.steps if s.accepted], gait.speed_kmh))
                for name in names[1:]:
                    logs = runs[name]["logs"]
                    walking[name].append(_walk_summary(logs.steps(), logs.speed_kmh()))
    return {"seeds": list(seeds), "motions_s": seconds, "walk_kmh": WALK_KMH,
            "rig": "rigs/wide-area-simulated.yaml's three sensors; the subject on the treadmill at the origin",
            "reach": {n: _summary_reach(e, reaches_made) for n, e in reach.items()},
            "head": {n: _pool_head(rows) for n, rows in head.items()},
            "walking": {n: _pool_walk(rows) for n, rows in walking.items()}}


def _pool_head(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """RMSE over the seeds (frame-weighted), the mean bias and the share of frames the measure was given."""
    out: dict[str, Any] = {"frames": sum(r["frames"] for r in rows)}
    for axis in AXES:
        parts = [r[axis] for r in rows if r[axis]["rmse_deg"] is not None]
        if not parts:
            out[axis] = {"rmse_deg": None, "bias_deg": None, "available_share": 0.0}
            continue
        weights = np.array([p["available_share"] * r["frames"] for p, r in
                            zip(parts, [r for r in rows if r[axis]["rmse_deg"] is not None], strict=True)])
        rmse = float(np.sqrt(np.average([p["rmse_deg"] ** 2 for p in parts], weights=weights)))
        out[axis] = {"rmse_deg": _round(rmse, 2), "bias_deg": _round(np.average([p["bias_deg"] for p in parts],
                                                                                weights=weights), 2),
                     "available_share": _round(float(weights.sum()) / max(out["frames"], 1), 3)}
    return out


def _pool_walk(rows: list[dict[str, Any]]) -> dict[str, Any]:
    biases = [r["bias_kmh"] for r in rows if r["bias_kmh"] is not None]
    published = [r["published_kmh"] for r in rows if r["published_kmh"] is not None]
    return {"trials": len(rows), "trials_with_strides": len(biases),
            "abs_bias_kmh_max": _round(max(map(abs, biases)), 3) if biases else None,
            "bias_kmh_mean": _round(np.mean(biases), 3) if biases else None,
            "sd_kmh_max": _round(max(r["sd_kmh"] for r in rows if r["sd_kmh"] is not None), 3) if biases else None,
            "published_kmh": [_round(p, 3) for p in published]}
