"""A generated cohort run through the study's protocol (reference 7.5.1.3): its true effects are parameters.

Ten patients play for four weeks, one or two sessions a week, each mini-game three times a session; the
pre-test (6-minute walk test, PDI, pain VAS) comes before the first session, the post-test (the same, and
SUS, CEGEQ, satisfaction and motivation) after the last week. Each patient's level and every session's
day-to-day and run-to-run spread are drawn from the study's own figures (7.5.2); on top of them come the
effects, known exactly: with the defaults walking speed rises 0.25 km/h a week, reach height does not
change, the neck's rotation arc widens 3 degrees a week, the 6MWT gains 30 m and the PDI drops 3 points.
So a test can check that the analysis finds an effect that is there (sign and size) and none that is not.

The sessions are written by :class:`profiles.session_log.SessionLog` itself, with the ``minigame_end``
events the mini-game scene writes (``scenes/minigame_scene.py``) and the measure names of issue 23; the
profile gets its baselines the way the game moves them, and its outcomes through ``Profile.add_outcome``.

    python -m profiles cohort --data-dir /tmp/cohort            # writes C-01 ... C-10
    python -m profiles --data-dir /tmp/cohort study C-01 C-02 ... --out study.html

>>> spec = CohortSpec(patients=2, weeks=2, seed=1)
>>> plans = plan_cohort(spec)
>>> [p.patient for p in plans], sorted({s.week for s in plans[0].sessions})
(['C-01', 'C-02'], [1, 2])
>>> sorted(plans[0].sessions[0].runs)
['face_of_cronos', 'temple_of_magupta', 'three_wind_gods']
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import date, datetime, time, timedelta, timezone
from pathlib import Path
from typing import Any

import numpy as np

from durable import atomic_write_text
from profiles.history import SessionRow
from profiles.outcomes import outcome_entry
from profiles.profile import Profile
from profiles.session_log import SessionLog
from profiles.store import ProfileStore

GAMES = ("temple_of_magupta", "face_of_cronos", "three_wind_gods")
#: What each game's study measure moves in the profile, as the game's baseline_measures do.
BASELINE_MEASURES = {
    "temple_of_magupta": {"mean_speed_kmh": "walking_speed_kmh"},
    "face_of_cronos": {"mean_reach_left_m": "reach_height_left_m", "mean_reach_right_m": "reach_height_right_m"},
    "three_wind_gods": {"mean_flexion_arc_deg": "cervical_flexion_deg",
                        "mean_rotation_arc_deg": "cervical_rotation_deg",
                        "mean_lateral_arc_deg": "cervical_lateral_deg"},
}


#: The goals the therapist sets over the first session's baselines (the study set them per patient).
GOAL_FACTORS = {"walking_speed_kmh": 1.3, "reach_height_left_m": 1.05, "reach_height_right_m": 1.05,
                "cervical_rotation_deg": 1.2, "cervical_flexion_deg": 1.15, "cervical_lateral_deg": 1.15}


@dataclass(frozen=True)
class Effects:
    """The true change: per week of gaming for the game measures, pre -> post for the outcomes."""
    walking_kmh_per_week: float = 0.25
    reach_m_per_week: float = 0.0
    rotation_deg_per_week: float = 3.0
    flexion_deg_per_week: float = 0.0
    lateral_deg_per_week: float = 0.0
    walk_6min_m: float = 30.0
    pdi: float = -3.0
    pain_vas_cm: float = 0.0


@dataclass(frozen=True)
class Spread:
    """Mean and SD between patients, and the SD from day to day and from run to run (7.5.2's figures)."""
    walking_kmh: tuple[float, float] = (3.8, 0.5)
    walking_day_sd: float = 0.15
    walking_run_sd: float = 0.12
    reach_m: tuple[float, float] = (2.05, 0.06)
    reach_arm_sd_m: float = 0.03            # left and right differ this much
    reach_day_sd: float = 0.02
    reach_run_sd: float = 0.02
    shoulder_m: tuple[float, float] = (1.45, 0.05)
    rotation_deg: tuple[float, float] = (129.0, 7.0)
    flexion_deg: tuple[float, float] = (100.0, 10.0)
    lateral_deg: tuple[float, float] = (70.0, 8.0)
    neck_day_sd: float = 5.0                # cervical range varies 12-20 degrees from day to day
    neck_run_sd: float = 4.0
    walk_6min_over_game_kmh: float = 0.6    # the 6MWT pace above the game's (445 m ~ 4.45 km/h against 4.0)
    walk_6min_sd_m: float = 25.0
    walk_6min_retest_sd_m: float = 20.0
    pdi: tuple[float, float] = (27.2, 13.5)
    pdi_retest_sd: float = 4.0
    pain_vas_cm: tuple[float, float] = (5.9, 2.1)
    pain_vas_retest_sd: float = 0.8


@dataclass(frozen=True)
class CohortSpec:
    patients: int = 10
    weeks: int = 4
    runs_per_game: int = 3
    seed: int = 23
    start: date = date(2026, 10, 5)         # a Monday; patients start on different weeks (week 1 is each one's)
    effects: Effects = field(default_factory=Effects)
    spread: Spread = field(default_factory=Spread)
    prefix: str = "C"
    cut_off: bool = True                    # one session of the first patient is cut off by a "crash"


@dataclass
class SessionPlan:
    started: datetime
    week: int
    runs: dict[str, list[dict[str, Any]]]
    cut_off: bool = False


@dataclass
class PatientPlan:
    patient: str
    alias: str
    truth: dict[str, float]                 # the patient's own week-1 levels, and whether walking is impaired
    sessions: list[SessionPlan]
    outcomes: list[dict[str, Any]]          # keyword arguments of Profile.add_outcome
    baselines: dict[str, float]             # what the therapist measured in the first session


ALIASES = ["Sailor", "Heron", "Otter", "Lynx", "Falcon", "Badger", "Marten", "Ibis", "Puffin", "Wren", "Stoat", "Kite"]


def _temple(rng: np.random.Generator, speed_kmh: float) -> dict[str, Any]:
    time_s = float(rng.uniform(150, 240))
    return {"mean_speed_kmh": round(speed_kmh, 2), "green_time_pct": round(float(rng.uniform(40, 85)), 1),
            "collisions": int(rng.integers(0, 4)), "distance_m": round(speed_kmh / 3.6 * time_s, 1),
            "time_used_s": round(time_s, 1)}


def _cronos(rng: np.random.Generator, left_m: float, right_m: float, shoulder_m: float) -> dict[str, Any]:
    reaches = {"left": int(rng.integers(6, 13)), "right": int(rng.integers(6, 13))}
    height = {"left": left_m, "right": right_m}
    measures: dict[str, Any] = {"mean_reach_m": round((left_m * reaches["left"] + right_m * reaches["right"])
                                                      / (reaches["left"] + reaches["right"]), 3)}
    for arm in ("left", "right"):
        measures[f"mean_reach_{arm}_m"] = round(height[arm], 3)
        measures[f"mean_reach_{arm}_above_shoulder_m"] = round(height[arm] - shoulder_m, 3)
        measures[f"reaches_{arm}"] = reaches[arm]
        measures[f"best_{arm}_m"] = round(height[arm] + abs(float(rng.normal(0.03, 0.01))), 3)
    measures.update({"holds": int(rng.integers(4, 9)), "climbed_m": round(float(rng.uniform(2, 6)), 2),
                     "reaches": reaches["left"] + reaches["right"],
                     "mean_relax_s": round(float(rng.uniform(1.5, 3.5)), 2)})
    return measures


def _winds(rng: np.random.Generator, arcs: dict[str, float]) -> dict[str, Any]:
    measures: dict[str, Any] = {}
    for axis, arc in arcs.items():
        measures[f"mean_{axis}_arc_deg"] = round(arc, 1)
        measures[f"movements_{axis}"] = int(rng.integers(5, 11))
    played = sum(measures[f"movements_{a}"] for a in arcs)
    measures.update({"notes_played": played, "smooth_movements": int(played * rng.uniform(0.5, 0.9)),
                     "wrong_pipes": int(rng.integers(0, 3))})
    return measures


def plan_cohort(spec: CohortSpec) -> list[PatientPlan]:
    """Every patient's sessions, measures and outcomes, drawn from ``spec.seed`` (nothing written)."""
    rng = np.random.default_rng(spec.seed)
    s, e = spec.spread, spec.effects
    plans = []
    for index in range(spec.patients):
        patient = f"{spec.prefix}-{index + 1:02d}"
        walking = float(np.clip(rng.normal(*s.walking_kmh), 2.3, 5.5))
        reach = float(rng.normal(*s.reach_m))
        arms = {arm: reach + float(rng.normal(0, s.reach_arm_sd_m)) for arm in ("left", "right")}
        shoulder = float(rng.normal(*s.shoulder_m))
        neck = {"flexion": float(rng.normal(*s.flexion_deg)), "rotation": float(rng.normal(*s.rotation_deg)),
                "lateral": float(rng.normal(*s.lateral_deg))}
        per_week = {"flexion": e.flexion_deg_per_week, "rotation": e.rotation_deg_per_week,
                    "lateral": e.lateral_deg_per_week}
        first_monday = spec.start + timedelta(days=7 * (index % 3))
        sessions = []
        for week in range(1, spec.weeks + 1):
            days = sorted(rng.choice(5, size=int(rng.integers(1, 3)), replace=False).tolist())
            for day in days:
                started = datetime.combine(first_monday + timedelta(days=7 * (week - 1) + day),
                                           time(9 + int(rng.integers(0, 7)), int(rng.integers(0, 60))), timezone.utc)
                gained = week - 1
                day_walk = float(rng.normal(0, s.walking_day_sd))
                day_reach = {a: float(rng.normal(0, s.reach_day_sd)) for a in arms}
                day_neck = {a: float(rng.normal(0, s.neck_day_sd)) for a in neck}
                runs: dict[str, list[dict[str, Any]]] = {g: [] for g in GAMES}
                for _ in range(spec.runs_per_game):
                    runs["temple_of_magupta"].append(_temple(rng, max(0.5, walking + e.walking_kmh_per_week * gained
                                                                      + day_walk + rng.normal(0, s.walking_run_sd))))
                    heights = {a: arms[a] + e.reach_m_per_week * gained + day_reach[a] + rng.normal(0, s.reach_run_sd)
                               for a in arms}
                    runs["face_of_cronos"].append(_cronos(rng, heights["left"], heights["right"], shoulder))
                    runs["three_wind_gods"].append(_winds(rng, {a: neck[a] + per_week[a] * gained + day_neck[a]
                                                                + rng.normal(0, s.neck_run_sd) for a in neck}))
                sessions.append(SessionPlan(started, week, runs))
        if spec.cut_off and index == 0 and len(sessions) > 2:
            sessions[2].cut_off = True
        walk_pre = float(np.clip((walking + s.walk_6min_over_game_kmh) / 3.6 * 360 + rng.normal(0, s.walk_6min_sd_m),
                                 150, 750))
        walk_post = float(np.clip(walk_pre + e.walk_6min_m + rng.normal(0, s.walk_6min_retest_sd_m), 150, 800))
        pdi_pre = float(np.clip(round(rng.normal(*s.pdi)), 3, 66))
        pdi_post = float(np.clip(round(pdi_pre + e.pdi + rng.normal(0, s.pdi_retest_sd)), 0, 70))
        vas_pre = float(np.clip(round(rng.normal(*s.pain_vas_cm), 1), 0.5, 9.8))
        vas_post = float(np.clip(round(vas_pre + e.pain_vas_cm + rng.normal(0, s.pain_vas_retest_sd), 1), 0, 10))
        pre_day = (sessions[0].started.date() - timedelta(days=1)).isoformat()
        post_day = (first_monday + timedelta(days=7 * spec.weeks)).isoformat()
        outcomes = [
            {"instrument": "walk_6min_m", "value": round(walk_pre), "date": pre_day, "phase": "pre"},
            {"instrument": "pdi", "value": pdi_pre, "date": pre_day, "phase": "pre"},
            {"instrument": "pain_vas_cm", "value": vas_pre, "date": pre_day, "phase": "pre"},
            {"instrument": "walk_6min_m", "value": round(walk_post), "date": post_day, "phase": "post"},
            {"instrument": "pdi", "value": pdi_post, "date": post_day, "phase": "post"},
            {"instrument": "pain_vas_cm", "value": vas_post, "date": post_day, "phase": "post"},
            {"instrument": "sus", "items": [int(v) for v in np.clip(rng.normal(3.1, 0.7, 10).round(), 0, 4)],
             "date": post_day, "phase": "post"},
            {"instrument": "satisfaction", "value": float(np.clip(round(rng.normal(7.6, 0.7)), 0, 10)),
             "date": post_day, "phase": "post"},
            {"instrument": "motivation", "value": float(np.clip(round(rng.normal(6.0, 0.8)), 1, 7)),
             "date": post_day, "phase": "post"},
            {"instrument": "motivated_exercise", "value": 1.0, "date": post_day, "phase": "post"},
        ]
        for subscale, items, level in (("enjoyment", 5, 5.5), ("frustration", 4, 1.0), ("environment", 4, 5.5),
                                       ("gameplay", 4, 5.2)):
            answers = [int(v) for v in np.clip(rng.normal(level, 1.0, items).round(), 0, 7)]
            outcomes.append({"instrument": f"cegeq_{subscale}", "items": answers, "date": post_day, "phase": "post"})
        truth = {"walking_kmh": walking, "reach_left_m": arms["left"], "reach_right_m": arms["right"],
                 "rotation_deg": neck["rotation"], "walk_6min_pre_m": round(walk_pre),
                 "impaired_walking": float(round(walk_pre) / 360 * 3.6 <= 4.2)}
        baselines = {"walking_speed_kmh": round(walking - 0.5, 2), "reach_height_left_m": round(arms["left"] - 0.04, 3),
                     "reach_height_right_m": round(arms["right"] - 0.04, 3),
                     "cervical_rotation_deg": round(neck["rotation"] - 8, 1),
                     "cervical_flexion_deg": round(neck["flexion"] - 8, 1),
                     "cervical_lateral_deg": round(neck["lateral"] - 6, 1)}
        plans.append(PatientPlan(patient, ALIASES[index % len(ALIASES)], truth, sessions, outcomes, baselines))
    return plans


def plan_outcomes(plan: PatientPlan) -> list[dict[str, Any]]:
    """The outcomes as the profile keeps them (validated entries), without writing them."""
    return [outcome_entry(e["instrument"], value=e.get("value"), items=e.get("items"), date=e["date"],
                          phase=e["phase"]) for e in plan.outcomes]


def plan_rows(plan: PatientPlan) -> list[SessionRow]:
    """The sessions as :func:`profiles.history.session_rows` reads them back, without writing them."""
    rows = []
    for session in plan.sessions:
        rows.append(SessionRow(Path(f"<{plan.patient} {session.started.isoformat()}>"), session.started,
                               not session.cut_off, {g: r[-1] for g, r in session.runs.items()},
                               {g: len(r) for g, r in session.runs.items()}, session.runs))
    return rows


class _SteppedClock:
    """The session's clock: seconds since the session began, moved on by the writer (never the wall clock)."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def _dated(profile: Profile, since: int, when: datetime) -> None:
    """The profile's history from entry ``since`` on, dated when it happened in the plan (not when written)."""
    for change in profile.history[since:]:
        change["when"] = when.isoformat(timespec="seconds")


def _write_session(folder: Path, plan: PatientPlan, session: SessionPlan, profile: Profile) -> None:
    since = len(profile.history)
    clock = _SteppedClock()
    log = SessionLog(folder, plan.patient, clock=clock)
    log.event("scene", previous="", scene="Ship")
    for game in GAMES:
        for measures in session.runs[game]:
            clock.now_s += 20.0
            log.event("travel", game=game)
            log.event("scene", previous="Island", scene="MiniGame", game=game)
            log.event("minigame_start", game=game, params={})
            active_s = float(measures.get("time_used_s", 180.0))
            clock.now_s += active_s + 5.0
            for measure, parameter in BASELINE_MEASURES[game].items():
                value = measures.get(measure)
                if isinstance(value, (int, float)) and profile.update_baseline(
                        parameter, value, why=f"{game}: {measure} {value:g}"):
                    log.event("baseline_update", parameter=parameter, value=value, game=game)
            log.event("minigame_end", game=game, success=True, aborted=False, active_s=round(active_s, 2),
                      sensor_lost_s=0.0, measures=measures,
                      award={"source": game, "artifacts": {}, "bonus_points": 0.0, "new_tablets": [],
                             "effort_topped_up": False})
            log.event("scene", previous="MiniGame", scene="Results", game=game)
    clock.now_s += 30.0
    log.close({"frames": int(clock.now_s * 60), "points": 0, "tablets": [], "notices": [], "refused_transitions": []})
    _dated(profile, since, session.started + timedelta(seconds=clock.now_s))
    meta_path = folder / "session.json"
    meta = json.loads(meta_path.read_text())
    meta["started"] = session.started.isoformat(timespec="seconds")       # the planned day, not today
    if session.cut_off:                      # as a crash leaves it: still open, no summary, no session_end
        meta["state"] = "open"
        (folder / "summary.json").unlink()
        events = (folder / "events.jsonl").read_text().splitlines(keepends=True)
        (folder / "events.jsonl").write_text("".join(e for e in events if '"session_end"' not in e))
    atomic_write_text(meta_path, json.dumps(meta, indent=2) + "\n", keep_previous=False)


@dataclass
class Cohort:
    spec: CohortSpec
    plans: list[PatientPlan]

    @property
    def patients(self) -> list[str]:
        return [p.patient for p in self.plans]


def write_cohort(data_dir: Path, spec: CohortSpec | None = None) -> Cohort:
    """Write every patient of ``spec`` under ``data_dir`` (profiles, sessions, outcomes); refuses to overwrite."""
    spec = spec or CohortSpec()
    store = ProfileStore(data_dir)
    plans = plan_cohort(spec)
    taken = [p.patient for p in plans if store.folder(p.patient).exists()]
    if taken:
        raise FileExistsError(f"{data_dir}: patients {taken} exist already; write the cohort into an empty "
                              "--data-dir (a generated cohort never overwrites a patient)")
    for plan in plans:
        profile = Profile.new(plan.patient, alias=plan.alias)
        profile.created = plan.sessions[0].started.isoformat(timespec="seconds")
        for parameter, value in plan.baselines.items():
            profile.set_baseline(parameter, value, why="baseline and goal-setting module, first session",
                                 set_goal=False)
            profile.set_goal(parameter, round(value * GOAL_FACTORS[parameter], 3), why="the therapist's goal")
        _dated(profile, 0, plan.sessions[0].started)
        for entry in plan.outcomes:
            since = len(profile.history)
            profile.add_outcome(entry["instrument"], value=entry.get("value"), items=entry.get("items"),
                                date=entry["date"], phase=entry["phase"], who="generated cohort")
            _dated(profile, since, datetime.combine(date.fromisoformat(entry["date"]), time(9), timezone.utc))
        for session in plan.sessions:
            stamp = session.started.strftime("%Y%m%dT%H%M%S000000Z")
            _write_session(store.folder(plan.patient) / "sessions" / stamp, plan, session, profile)
        store.save(profile)
    return Cohort(spec, plans)
