"""The group analysis (7.5.1.4) on a generated cohort whose true effects the tests know: the effect that is there
is found with its sign and size, none is found where there is none (false positives counted over fixed seeds),
the Wilcoxon pre/post and the impaired subgroup come out as built."""
from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from profiles.cohort import CohortSpec, Effects, plan_cohort, plan_outcomes, plan_rows, write_cohort
from profiles.history import STUDY_MEASURES, SessionRow, session_rows
from profiles.session_log import read_events
from profiles.store import ProfileStore
from profiles.study import (
    StudyPatient,
    analyse,
    analyse_measure,
    build_study,
    load_patients,
    mixed_model,
    observations,
    sidak,
    walk_test_kmh,
    wilcoxon_pre_post,
)
from tests.profiles.test_report import assert_pages_tidy, pages  # noqa: F401  (pages is a fixture)

EFFECTS = Effects()                       # walking +0.25 km/h a week, reach none, rotation +3 deg a week
STUDY_NAMES = {"temple_of_magupta": {"mean_speed_kmh"},
               "face_of_cronos": {"mean_reach_left_m", "mean_reach_right_m", "mean_reach_left_above_shoulder_m",
                                  "mean_reach_right_above_shoulder_m", "reaches_left", "reaches_right"},
               "three_wind_gods": {"mean_flexion_arc_deg", "mean_rotation_arc_deg", "mean_lateral_arc_deg",
                                   "movements_flexion", "movements_rotation", "movements_lateral"}}


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    data = tmp_path_factory.mktemp("cohort")
    return data, write_cohort(data)


@pytest.fixture(scope="module")
def result(cohort):
    data, written = cohort
    return analyse(load_patients(ProfileStore(data), written.patients))


def by_measure(result, name):
    return next(m for m in result.measures if m.measure == name)


def test_the_cohort_is_written_as_the_game_writes_its_sessions(cohort):
    data, written = cohort
    store = ProfileStore(data)
    assert written.patients == [f"C-{n:02d}" for n in range(1, 11)]
    folders = sorted((store.folder("C-01") / "sessions").iterdir())
    assert len(folders) == len(written.plans[0].sessions)
    meta = json.loads((folders[0] / "session.json").read_text())
    assert meta["schema"] == 1 and meta["patient"] == "C-01" and meta["state"] == "closed"
    assert datetime.fromisoformat(meta["started"]) == written.plans[0].sessions[0].started
    events = read_events(folders[0])
    assert events[0]["kind"] == "session_start" and events[-1]["kind"] == "session_end"
    ends = [e for e in events if e["kind"] == "minigame_end"]
    assert len(ends) == 9                                             # each game three times (7.5.1.3)
    for end in ends:
        assert {"t_s", "patient", "game", "success", "aborted", "active_s", "sensor_lost_s", "measures",
                "award"} <= set(end)
        assert STUDY_NAMES[end["game"]] <= set(end["measures"])
    assert any(e["kind"] == "baseline_update" for f in folders for e in read_events(f))
    cut = folders[2]                                                  # cut off by a "crash"
    assert json.loads((cut / "session.json").read_text())["state"] == "open"
    assert not (cut / "summary.json").exists() and read_events(cut)[-1]["kind"] != "session_end"
    rows = session_rows(store.folder("C-01") / "sessions")
    assert [r.closed for r in rows].count(False) == 1
    profile = store.load("C-01")
    assert {e["instrument"] for e in profile.outcomes} >= {"walk_6min_m", "pdi", "pain_vas_cm", "sus"}
    with pytest.raises(FileExistsError, match="exist already"):
        write_cohort(data)


def test_the_effect_that_is_there_is_found_with_its_sign_and_size(result):
    walking = by_measure(result, "walking_speed_kmh")
    assert [w.n for w in walking.weeks] == [10, 10, 10, 10]
    assert walking.model.significant and walking.model.p < 0.001
    first_last = next(c for c in walking.model.pairwise if (c.week_a, c.week_b) == (1, 4))
    assert first_last.difference == pytest.approx(3 * EFFECTS.walking_kmh_per_week, abs=0.2)
    assert first_last.p_sidak < 0.05
    assert walking.model.trend_per_week == pytest.approx(EFFECTS.walking_kmh_per_week, abs=0.06)
    assert walking.weeks[-1].mean - walking.weeks[0].mean == pytest.approx(0.75, abs=0.2)
    rotation = by_measure(result, "crom_rotation_deg")
    assert rotation.model.significant
    assert rotation.model.trend_per_week == pytest.approx(EFFECTS.rotation_deg_per_week, abs=2.0)


def test_no_effect_is_found_where_there_is_none(result):
    for arm in ("reach_left_m", "reach_right_m"):
        reach = by_measure(result, arm)
        assert not reach.model.significant, (arm, reach.model.p)
        assert abs(reach.model.trend_per_week) < 0.01
        assert not any(c.p_sidak < 0.05 for c in reach.model.pairwise)
        assert reach.model.notes == []                      # fitted in SD units: no false "boundary" warning


def test_the_wilcoxon_pre_post_and_the_impaired_subgroup(result, cohort):
    _, written = cohort
    walk = next(o for o in result.outcomes if o.instrument == "walk_6min_m")
    assert walk.n == 10 and walk.p < 0.05 and walk.median_change == pytest.approx(EFFECTS.walk_6min_m, abs=15)
    pain = next(o for o in result.outcomes if o.instrument == "pain_vas_cm")
    assert pain.n == 10 and pain.p >= 0.05                  # no true change in pain
    impaired = [p.patient for p in written.plans if p.truth["walk_6min_pre_m"] / 360 * 3.6 <= 4.2]
    walking_group = result.subgroups[0]
    assert walking_group.name == "impaired walking" and walking_group.patients == impaired and impaired
    assert 0 < len(impaired) < 10 and walking_group.unknown == []
    assert [w.n for w in walking_group.analysis.weeks] == [len(impaired)] * 4
    assert walking_group.analysis.model.significant
    assert walking_group.analysis.weeks[0].mean < by_measure(result, "walking_speed_kmh").weeks[0].mean
    assert result.subgroups[1].patients == written.patients          # every one under 151.7 deg, as in 7.5.2.5


def test_effects_are_recovered_for_every_seed_and_false_positives_stay_near_alpha(record_property):
    """Fixed seeds, so the counts are the same on every run; they are reported, not tuned away."""
    for seed in range(10):
        patients = [StudyPatient(p.patient, p.alias, plan_rows(p), plan_outcomes(p)) for p in
                    plan_cohort(CohortSpec(seed=seed))]
        walking = analyse_measure(patients, "walking_speed_kmh").model
        assert walking.significant and walking.trend_per_week == pytest.approx(0.25, abs=0.07), seed
    null = Effects(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    false_positives, tests = [], 0
    for seed in range(20):
        patients = [StudyPatient(p.patient, p.alias, plan_rows(p), []) for p in
                    plan_cohort(CohortSpec(seed=seed, effects=null))]
        for measure in STUDY_MEASURES:
            tests += 1
            model = mixed_model(observations(patients, measure).values)
            if model.p < 0.05:
                false_positives.append((seed, measure, round(model.p, 4)))
    record_property("false_positives", f"{len(false_positives)} of {tests}: {false_positives}")
    print(f"false positives at alpha 0.05: {len(false_positives)} of {tests}: {false_positives}")
    assert len(false_positives) <= 9          # 80 tests at 5 %: 4 expected, 9 is the binomial's 99.6th percentile


def test_the_mixed_models_f_is_the_repeated_measures_anovas_when_every_patient_has_every_week():
    import pandas as pd
    from statsmodels.stats.anova import AnovaRM

    rng = np.random.default_rng(4)
    values = [(f"P{p}", w, 3.0 + level + 0.1 * w + rng.normal(0, 0.2))
              for p, level in enumerate(rng.normal(0, 0.6, 8)) for w in (1, 2, 3, 4)]
    model = mixed_model(values)
    anova = AnovaRM(pd.DataFrame(values, columns=["patient", "week", "value"]), "value", "patient",
                    within=["week"]).fit().anova_table
    assert (model.df_num, model.df_den) == (3, 21)
    assert model.f == pytest.approx(float(anova["F Value"].iloc[0]), rel=1e-3)
    assert model.p == pytest.approx(float(anova["Pr > F"].iloc[0]), rel=1e-3)


def test_what_cannot_be_analysed_says_why():
    assert mixed_model([("a", 1, 1.0), ("b", 1, 2.0)]) == "needs at least two weeks"
    assert mixed_model([("a", 1, 1.0), ("a", 2, 2.0)]) == "needs at least two patients"
    assert "too few observations" in mixed_model([("a", 1, 1.0), ("b", 2, 2.0)])
    one = StudyPatient("a", "A", [], [{"instrument": "pdi", "value": 20.0, "date": "2026-01-01", "phase": "pre"}])
    assert "at least two patients" in wilcoxon_pre_post([one], "pdi").note
    same = [StudyPatient(n, n, [], [{"instrument": "pdi", "value": 20.0, "date": "2026-01-01", "phase": ph}
                                    for ph in ("pre", "post")]) for n in "ab"]
    assert wilcoxon_pre_post(same, "pdi").note == "no patient changed"


def test_sessions_with_only_the_older_measure_are_left_out_and_counted():
    started = datetime(2026, 10, 5, 10, tzinfo=timezone.utc)
    older = SessionRow(Path("old"), started, True, {}, {}, {"face_of_cronos": [{"best_left_m": 2.0}]})
    newer = SessionRow(Path("new"), started, True, {}, {}, {"face_of_cronos": [{"mean_reach_left_m": 1.9}]})
    found = observations([StudyPatient("a", "A", [older, newer], [])], "reach_left_m")
    assert found.values == [("a", 1, 1.9)] and found.older_left_out == 1 and found.sessions == 1


def test_sidak_and_the_walk_tests_speed():
    assert sidak(0.05, 1) == pytest.approx(0.05)
    assert sidak(0.01, 6) == pytest.approx(1 - 0.99 ** 6)
    assert walk_test_kmh(420) == pytest.approx(4.2)               # the study's threshold: 420 m in 6 minutes


def test_the_study_pdf_is_tidy(tmp_path, pages):  # noqa: F811
    patients = [StudyPatient(p.patient, p.alias, plan_rows(p), plan_outcomes(p))
                for p in plan_cohort(CohortSpec(patients=6, weeks=3, seed=2))]
    out, found = build_study(patients, tmp_path / "study.pdf")
    assert out.read_bytes().startswith(b"%PDF") and len(found.measures) == 4
    assert [len(charts) for _, _, charts in pages].count(2) >= 2
    assert_pages_tidy(pages)
