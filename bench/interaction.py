"""Body-driven interaction (reference 6.5.2.5) with simulated hands: a Fitts-style selection task per technique, the
pass-over test, and the per-frame cost, each beside a baseline run in the same process.

A simulated standing subject (:mod:`game.interaction.simulated_hand`: minimum-jerk reaches timed by Fitts' law,
endpoint noise that grows with the distance, 8-12 Hz tremor, postural sway, corrections after a visual delay)
points with the right arm from a rest pose (elbow bent, hand before the hip). Selection is by dwell (1.0 s, grace
0.2 s), as the menus select. Measured:

1. **Fitts task** — a target sphere at ``DISTANCES_M`` (0.25-2.5 m from the torso: the first two within the arm's
   reach of a 1.75 m subject, the rest beyond it) and ``RADII_M``, in a random direction ahead (azimuth -20..30°,
   elevation -10..15° from shoulder height), with four distractors of its size 4 radii away (left, right, above,
   below). Per technique: selection time (from the start of the movement to the dwell selection; the median of
   the correct selections), error rate (wrong target, or none within ``TIME_LIMIT_S``), both for the near
   (reachable) and far targets, and ISO 9241-9 effective throughput: per distance × size condition
   ``IDe = log2(Ae / We + 1)`` with ``We = 4.133 SD`` of the selection endpoints (the cursor when the selection
   fired) projected on the task axis (the cursor's start -> the target centre; for the ray techniques the ray's
   point at the target's distance), ``Ae`` the mean projected movement, over the mean pointing time (start to the
   beginning of the hover that selected, i.e. without the fixed dwell); the technique's figure is the mean over the
   conditions with at least 3 selections (MacKenzie's mean of means). Dwell truncates the endpoint spread (every
   endpoint is on the target), so We is small and these throughputs compare techniques with each other, not with
   mouse clicks. Baseline: the same trials seen by a naive "select on first touch" selector (whatever is hovered
   first).
2. **Pass-over** — the hand sweeps, without stopping, across a target on its way to another one: the number of
   selections of the passed-over target made by the dwell selector (must be 0) and by the naive selector.
3. **Per-frame cost** — ``hovered`` + ``cursor`` + the dwell update with 12 targets, µs per frame (median and best
   of repeats), against the bare numpy sphere test of the raw hand in the same run.

Seeds: ``TUNING_SEEDS`` (0-4) were used to choose the simulator's and techniques' defaults; the figures reported
(JSON, docs/interaction.md) are ``REPORT_SEEDS`` (1000-1009) only. ``python -m bench.interaction`` (the lead
registers it as ``interaction``); JSON on stdout, a tqdm bar on stderr.
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from game.interaction import DwellSelector, Target, make_technique, torso_m
from game.interaction.simulated_hand import PointingTrial, SimulatedArm, StandingSubject
from game.interaction.techniques import Aperture, Homer, Technique

TUNING_SEEDS = (0, 1, 2, 3, 4)
REPORT_SEEDS = tuple(range(1000, 1010))
DISTANCES_M = (0.25, 0.45, 0.9, 1.6, 2.5)
RADII_M = (0.03, 0.06, 0.12)
TRIALS_PER_SEED = 2          # per technique and condition
PASSES_PER_SEED = 6          # per technique
TIME_LIMIT_S = 6.0
DWELL_S, GRACE_S = 1.0, 0.2
DISTRACTOR_SPACING = 4.0     # centre to centre, in radii
NEAR_M = 0.45                # targets up to here are within the arm's reach
TECHNIQUE_NAMES = ("virtual_hand", "gogo", "aperture", "homer")
SUBJECT = StandingSubject()


def technique(name: str) -> Technique:
    """The technique as the benchmark runs it: Go-Go given the subject's arm length (as calibration would)."""
    return make_technique(name, arm_length_m=SUBJECT.arm_length_m) if name == "gogo" else make_technique(name)


class FirstTouch:
    """The baseline selector: whatever is hovered first is selected (a click on contact, no dwell)."""

    def __init__(self) -> None:
        self.selected: str | None = None

    def update(self, hovered: str | None, dt_s: float) -> str | None:
        if self.selected is None and hovered is not None:
            self.selected = hovered
            return hovered
        return None


def layout(rng: np.random.Generator, distance_m: float, radius_m: float, key: str = "target") -> list[Target]:
    """The target (first) ``distance_m`` from the torso in a random direction ahead, and its four distractors."""
    azimuth, elevation = np.radians(rng.uniform(-20, 30)), np.radians(rng.uniform(-10, 15))
    forward = np.array([math.sin(azimuth) * math.cos(elevation), math.cos(azimuth) * math.cos(elevation),
                        math.sin(elevation)])
    torso = torso_m(SimulatedArm(rng, SUBJECT).rest_body())
    centre = torso + forward * distance_m
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    offsets = (right, -right, up, -up)
    return [Target(key, centre, radius_m)] + [
        Target(f"{key}_distractor_{i}", centre + DISTRACTOR_SPACING * radius_m * o, radius_m)
        for i, o in enumerate(offsets)]


def _ray_distance(tech: Technique, body: Any, target: Target) -> float | None:
    if isinstance(tech, Aperture):
        return float(np.linalg.norm(target.centre_m - body.head_m))
    if isinstance(tech, Homer):
        return float(np.linalg.norm(target.centre_m - body.hand_m))
    return None


def pointing_trial(name: str, rng: np.random.Generator, distance_m: float, radius_m: float) -> dict[str, Any]:
    """One Fitts trial: what dwell and the naive selector selected, when, and the cursor's start and end."""
    tech = technique(name)
    targets = layout(rng, distance_m, radius_m)
    target = targets[0]
    trial = PointingTrial(SimulatedArm(rng, SUBJECT), tech, target, targets)
    dwell, naive = DwellSelector(DWELL_S, GRACE_S), FirstTouch()
    first = trial.frame()
    start = tech.pointer(first, _ray_distance(tech, first, target))
    selected = end = None
    hover_start_s = naive_s = None
    previous_hover: str | None = None
    while trial.time_s <= TIME_LIMIT_S:
        body = trial.frame()
        hovered = tech.hovered(body, targets)
        if naive.update(hovered, trial.dt_s) is not None:
            naive_s = trial.time_s
        choice = dwell.update(hovered, trial.dt_s)
        if dwell.hovering != previous_hover and dwell.hovering is not None:
            hover_start_s = trial.time_s
        previous_hover = dwell.hovering
        if choice is not None:
            selected, end = choice, tech.cursor(body)
            break
        trial.see(hovered)
    return {"selected": selected, "correct": selected == target.key, "time_s": trial.time_s if selected else None,
            "pointing_s": hover_start_s if selected else None, "start_m": start, "end_m": end,
            "target_m": target.centre_m, "corrections": trial.corrections,
            "naive_selected": naive.selected, "naive_correct": naive.selected == target.key, "naive_s": naive_s}


def effective_throughput(trials: Sequence[dict[str, Any]]) -> float | None:
    """ISO 9241-9 effective throughput (bits/s) of one condition's selections, None with fewer than 3."""
    done = [t for t in trials if t["selected"] is not None]
    if len(done) < 3:
        return None
    dx, moved = [], []
    for t in done:
        axis = t["target_m"] - t["start_m"]
        axis = axis / np.linalg.norm(axis)
        dx.append(float((t["end_m"] - t["target_m"]) @ axis))
        moved.append(float((t["end_m"] - t["start_m"]) @ axis))
    we = 4.133 * float(np.std(dx, ddof=1))
    ae = float(np.mean(np.abs(moved)))
    mt = float(np.mean([t["pointing_s"] for t in done]))
    if we <= 0 or mt <= 0:
        return None
    return math.log2(ae / we + 1.0) / mt


def _summary(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    correct = [t["time_s"] for t in trials if t["correct"]]
    wrong = sum(1 for t in trials if t["selected"] is not None and not t["correct"])
    none = sum(1 for t in trials if t["selected"] is None)
    naive_wrong = sum(1 for t in trials if not t["naive_correct"])
    naive_times = [t["naive_s"] for t in trials if t["naive_correct"]]
    n = len(trials)
    return {
        "trials": n,
        "selection_time_s_median": _round(float(np.median(correct)), 3) if correct else None,
        "error_rate": _round((wrong + none) / n, 3) if n else None,
        "wrong_target": wrong, "no_selection": none,
        "corrections_mean": _round(float(np.mean([t["corrections"] for t in trials])), 2) if n else None,
        "baseline_first_touch": {"error_rate": _round(naive_wrong / n, 3) if n else None,
                                 "selection_time_s_median": _round(float(np.median(naive_times)), 3)
                                 if naive_times else None},
    }


def fitts_task(names: Sequence[str] = TECHNIQUE_NAMES, seeds: Sequence[int] = REPORT_SEEDS,
               distances_m: Sequence[float] = DISTANCES_M, radii_m: Sequence[float] = RADII_M,
               trials_per_seed: int = TRIALS_PER_SEED) -> dict[str, Any]:
    results: dict[str, Any] = {}
    total = len(names) * len(seeds) * len(distances_m) * len(radii_m) * trials_per_seed
    bar = tqdm(total=total, desc="interaction: fitts", file=sys.stderr)
    for name in names:
        by_condition: dict[tuple[float, float], list[dict[str, Any]]] = {}
        for seed in seeds:
            rng = np.random.default_rng([seed, TECHNIQUE_NAMES.index(name) if name in TECHNIQUE_NAMES else 99])
            for distance in distances_m:
                for radius in radii_m:
                    for _ in range(trials_per_seed):
                        by_condition.setdefault((distance, radius), []).append(
                            pointing_trial(name, rng, distance, radius))
                        bar.update()
        everything = [t for ts in by_condition.values() for t in ts]
        near = [t for (d, _), ts in by_condition.items() if d <= NEAR_M for t in ts]
        far = [t for (d, _), ts in by_condition.items() if d > NEAR_M for t in ts]
        throughputs = {f"{d}_m_r{r}_m": effective_throughput(ts) for (d, r), ts in by_condition.items()}
        measured = [v for v in throughputs.values() if v is not None]
        results[name] = {
            "all": _summary(everything), "near": _summary(near), "far": _summary(far),
            "throughput_bits_s": _round(float(np.mean(measured)), 2) if measured else None,
            "throughput_conditions": f"{len(measured)} of {len(throughputs)}",
            "by_distance": {f"{d}_m": _summary([t for (dd, _), ts in by_condition.items() if dd == d for t in ts])
                            for d in distances_m},
            "throughput_by_condition_bits_s": {k: _round(v, 2) for k, v in throughputs.items()},
        }
    bar.close()
    return results


def _apart(a: Target, b: Target) -> bool:
    """At least 2 radii of empty space between them, and neither hides the other from the eye or the shoulder (a
    ray or a cone aimed at the goal must not pass through the other: that would be pointing at it, not passing)."""
    if np.linalg.norm(a.centre_m - b.centre_m) < 4 * a.radius_m:
        return False
    for origin in (SUBJECT.head_m, SUBJECT.shoulder_m):
        va, vb = a.centre_m - origin, b.centre_m - origin
        da, db = float(np.linalg.norm(va)), float(np.linalg.norm(vb))
        angle = math.acos(max(-1.0, min(1.0, float(va @ vb) / (da * db))))
        if angle < math.asin(min(1.0, a.radius_m / da)) + math.asin(min(1.0, b.radius_m / db)) + math.radians(10):
            return False
    return True


def _two_apart(rng: np.random.Generator, distances_m: Sequence[float]) -> tuple[Target, Target]:
    """Two targets of one size that are :func:`_apart` (the size drawn again if 20 tries fail)."""
    while True:
        radius = float(rng.choice(RADII_M))
        passed = layout(rng, float(rng.choice(distances_m)), radius, key="passed")[0]
        for _ in range(20):
            goal = layout(rng, float(rng.choice(distances_m)), radius, key="goal")[0]
            if _apart(passed, goal):
                return passed, goal


def pass_over(names: Sequence[str] = TECHNIQUE_NAMES, seeds: Sequence[int] = REPORT_SEEDS,
              passes_per_seed: int = PASSES_PER_SEED) -> dict[str, Any]:
    """The hand sweeps over target "passed" on its way to target "goal"; who selects "passed"?"""
    results: dict[str, Any] = {}
    bar = tqdm(total=len(names) * len(seeds) * passes_per_seed, desc="interaction: pass-over", file=sys.stderr)
    for name in names:
        passes = touched = dwell_hits = naive_hits = goal_selected = 0
        longest_hover_s = 0.0
        for seed in seeds:
            rng = np.random.default_rng([seed, 7, TECHNIQUE_NAMES.index(name) if name in TECHNIQUE_NAMES else 99])
            for _ in range(passes_per_seed):
                reachable = [d for d in DISTANCES_M if d <= NEAR_M] if name == "virtual_hand" else list(DISTANCES_M)
                passed, goal = _two_apart(rng, reachable)
                tech, arm = technique(name), SimulatedArm(rng, SUBJECT)
                rest = arm.rest_body()
                via = tech.hand_for(rest, passed.centre_m, reach_m=arm.reach_for(passed.centre_m))
                end = tech.hand_for(rest, goal.centre_m, reach_m=arm.reach_for(goal.centre_m))
                dwell, naive = DwellSelector(DWELL_S, GRACE_S), FirstTouch()
                hover_s = 0.0
                was_over = False
                for body in arm.pass_over(via, end):
                    hovered = tech.hovered(body, [passed, goal])
                    hover_s = hover_s + arm.rate_hz ** -1 if hovered == "passed" else 0.0
                    longest_hover_s = max(longest_hover_s, hover_s)
                    was_over |= hovered == "passed"
                    chosen = dwell.update(hovered, 1 / arm.rate_hz)
                    dwell_hits += chosen == "passed"
                    goal_selected += chosen == "goal"
                    naive_hits += naive.update(hovered, 1 / arm.rate_hz) == "passed"
                passes += 1
                touched += was_over
                bar.update()
        results[name] = {"passes": passes, "passes_that_hovered_the_passed_target": touched,
                         "dwell_selections_of_passed_target": dwell_hits,
                         "baseline_first_touch_selections_of_passed_target": naive_hits,
                         "longest_hover_over_passed_target_s": _round(longest_hover_s, 3),
                         "goal_selected_by_dwell": goal_selected}
    bar.close()
    return results


def frame_cost(names: Sequence[str] = TECHNIQUE_NAMES, frames: int = 600, repeats: int = 9) -> dict[str, Any]:
    """µs per frame of hovered + cursor + dwell with 12 targets, beside the bare sphere test of the raw hand."""
    rng = np.random.default_rng(12345)
    targets = [t for d in (0.45, 1.6, 2.5) for t in layout(rng, d, 0.06, key=f"b{d}")[:4]]
    centres = np.array([t.centre_m for t in targets])
    radii = np.array([t.radius_m for t in targets])
    arm = SimulatedArm(rng, SUBJECT)
    bodies = arm.pass_over(arm.subject.rest_hand_m + [0.1, 0.2, 0.2], arm.subject.rest_hand_m + [0.2, 0.3, 0.3])
    bodies = (bodies * (frames // len(bodies) + 1))[:frames]
    bodies = [b.__class__(b.head_m, b.shoulder_m, b.hand_m, i / 60) for i, b in enumerate(bodies)]
    results: dict[str, Any] = {}

    def bare() -> None:
        for body in bodies:
            inside = np.linalg.norm(centres - body.hand_m, axis=1) <= radii
            _ = int(np.argmax(inside)) if inside.any() else None

    baseline = _median_us(bare, repeats, frames)
    for name in names:
        tech, dwell = technique(name), DwellSelector(DWELL_S, GRACE_S)

        def loop(tech: Technique = tech, dwell: DwellSelector = dwell) -> None:
            for body in bodies:
                dwell.update(tech.hovered(body, targets), 1 / 60)
                tech.cursor(body)

        us = _median_us(loop, repeats, frames)
        results[name] = {"us_per_frame_median": _round(us[0], 1), "us_per_frame_best": _round(us[1], 1),
                         "over_baseline": _round(us[0] / baseline[0], 1)}
    results["baseline_bare_sphere_test_us_per_frame_median"] = _round(baseline[0], 2)
    results["baseline_bare_sphere_test_us_per_frame_best"] = _round(baseline[1], 2)
    results["targets"] = len(targets)
    return results


def _median_us(work: Any, repeats: int, frames: int) -> tuple[float, float]:
    """(median, best) µs per frame over ``repeats``: the best is the least disturbed by the machine's other work."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        work()
        times.append((time.perf_counter() - started) / frames * 1e6)
    return float(np.median(times)), float(min(times))


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def run(seeds: Sequence[int] = REPORT_SEEDS, trials_per_seed: int = TRIALS_PER_SEED,
        passes_per_seed: int = PASSES_PER_SEED, distances_m: Sequence[float] = DISTANCES_M,
        radii_m: Sequence[float] = RADII_M, frames: int = 600) -> dict[str, Any]:
    started = time.perf_counter()
    result = {
        "report_seeds": list(seeds), "tuning_seeds": f"{TUNING_SEEDS[0]}-{TUNING_SEEDS[-1]} (not reported here)",
        "subject": {"height_m": SUBJECT.height_m, "arm_length_m": round(SUBJECT.arm_length_m, 3),
                    "near_targets_up_to_m": NEAR_M},
        "dwell_s": DWELL_S, "grace_s": GRACE_S, "time_limit_s": TIME_LIMIT_S,
        "distances_m": list(distances_m), "radii_m": list(radii_m),
        "fitts": fitts_task(seeds=seeds, distances_m=distances_m, radii_m=radii_m, trials_per_seed=trials_per_seed),
        "pass_over": pass_over(seeds=seeds, passes_per_seed=passes_per_seed),
        "frame_cost": frame_cost(frames=frames),
    }
    result["seconds"] = _round(time.perf_counter() - started, 1)
    return result


if __name__ == "__main__":
    import json
    seeds = TUNING_SEEDS if sys.argv[1:] == ["--tuning"] else REPORT_SEEDS
    print(json.dumps(run(seeds=seeds), indent=2))
