"""The group analysis of a pilot study, as reference 7.5.1.4 did it, over the patients' own session logs.

- Per study week (week 1 is each patient's first ISO week) the group mean and SD of each game measure:
  walking speed, reach height left and right, the neck's rotation arc (CROM). A patient's value of a week
  is the mean of that week's sessions (study measures only: sessions with only the older ``best_*``
  measures are left out and counted).
- The mixed model for repeated measures, week as the within-subject factor: statsmodels' MixedLM with a
  random intercept per patient and week as a categorical fixed effect (REML). The overall test of week is
  the Wald F test of the week terms, its denominator degrees of freedom by the between-within rule (the
  observations less the patients less the week terms: (n-1)(k-1) when every patient has every week, which
  is the repeated-measures ANOVA's), since statsmodels has no Satterthwaite's as SPSS used. Post-hoc: every
  pair of weeks, t tests of the model's contrasts, Sidak-adjusted for the number of pairs.
- Wilcoxon signed-rank pre/post (scipy) for the 6-minute walk test, PDI and pain VAS.
- The impaired subgroup by the study's threshold: walking <= 4.2 km/h on the 6MWT pre-test (distance m /
  360 s x 3.6), analysed again on its own; for CROM, as in the study, every patient under the healthy
  151.7 degrees in week 1 counts as impaired.

    python -m profiles study C-01 C-02 C-03 --out study.html      # or study.pdf; key figures as JSON on stdout

>>> round(walk_test_kmh(420), 2)
4.2
>>> round(sidak(0.01, 6), 4)
0.0585
"""
from __future__ import annotations

import math
import statistics
import sys
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from scipy import stats

from mocap.parameters.study import CLINICAL_PROGRESS, weekly_means
from profiles.history import MEASURES, STUDY_MEASURES, SessionRow, session_rows, session_value, week_numbers
from profiles.outcomes import INSTRUMENTS, pre_post
from profiles.report import (
    SHORT_LABELS,
    Chart,
    Document,
    Heading,
    PageBreak,
    Table,
    Text,
    axis_unit,
    fmt,
    legend_below,
    render,
    unit_text,
)
from profiles.store import ProfileStore

ALPHA = 0.05
WALK_TEST_S = 360.0                    # the 6-minute walk test
IMPAIRED_WALKING_KMH = 4.2             # 7.5.2.3: an impaired walking velocity on the 6MWT pre-test [67]
HEALTHY_ROTATION_DEG = 151.7           # 7.5.2.5: healthy cervical axial rotation, left to right [137]
OUTCOMES = ("walk_6min_m", "pdi", "pain_vas_cm")


def walk_test_kmh(distance_m: float) -> float:
    """The 6-minute walk test's distance as a mean speed."""
    return distance_m / WALK_TEST_S * 3.6


def sidak(p: float, comparisons: int) -> float:
    """Sidak's adjustment of one p value for ``comparisons`` tests."""
    return min(1.0, 1.0 - (1.0 - p) ** comparisons)


@dataclass
class StudyPatient:
    patient: str
    alias: str
    rows: list[SessionRow]
    outcomes: list[dict]                # as Profile.outcomes


def load_patients(store: ProfileStore, ids: Iterable[str]) -> list[StudyPatient]:
    """Each patient's profile and sessions; a missing or unreadable profile raises ProfileError naming it."""
    patients = []
    for patient in ids:
        profile = store.load(patient)
        patients.append(StudyPatient(patient, profile.alias, session_rows(store.folder(patient) / "sessions"),
                                     list(profile.outcomes)))
    return patients


@dataclass
class Observations:
    measure: str
    values: list[tuple[str, int, float]]     # (patient, study week, the patient's mean of that week)
    sessions: int                            # sessions that measured it (study measure)
    older_left_out: int                      # sessions with only the older measure, not analysed


def observations(patients: Sequence[StudyPatient], measure: str) -> Observations:
    spec = MEASURES[measure]
    values, sessions, older = [], 0, 0
    for patient in patients:
        weeks: dict[int, list[float]] = {}
        for row, week in zip(patient.rows, week_numbers(patient.rows), strict=True):
            found = session_value(row, spec)
            if found is None or week is None:
                continue
            if found.older:
                older += 1
                continue
            sessions += 1
            weeks.setdefault(week, []).append(found.value)
        values += [(patient.patient, week, statistics.fmean(v)) for week, v in sorted(weeks.items())]
    return Observations(measure, values, sessions, older)


@dataclass
class WeekSummary:
    week: int
    n: int
    mean: float
    sd: float | None
    low: float
    high: float


def week_summaries(values: Sequence[tuple[str, int, float]]) -> list[WeekSummary]:
    weeks: dict[int, list[float]] = {}
    for _, week, value in values:
        weeks.setdefault(week, []).append(value)
    means = {week: (mean, sd) for week, mean, sd, _ in weekly_means([(w, v) for _, w, v in values])}
    return [WeekSummary(week, len(v), round(means[week][0], 4),
                        round(means[week][1], 4) if math.isfinite(means[week][1]) else None,
                        round(min(v), 4), round(max(v), 4)) for week, v in sorted(weeks.items())]


@dataclass
class Pairwise:
    week_a: int
    week_b: int
    difference: float                  # week_b - week_a, the model's estimate
    se: float
    t: float
    p: float
    p_sidak: float


@dataclass
class MixedModel:
    patients: int
    observations: int
    weeks: list[int]
    f: float
    df_num: int
    df_den: int
    p: float
    group_variance: float              # between patients
    residual_variance: float
    pairwise: list[Pairwise]
    trend_per_week: float              # the slope of a second model with week as a number (not in the study)
    trend_se: float
    trend_p: float
    converged: bool
    notes: list[str] = field(default_factory=list)

    @property
    def significant(self) -> bool:
        return self.p < ALPHA


def _fit(endog: np.ndarray, exog: np.ndarray, groups: np.ndarray, notes: list[str]):
    from statsmodels.regression.mixed_linear_model import MixedLM  # imported here: it takes a second to load

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = MixedLM(endog, exog, groups).fit(reml=True)
    for warning in caught:
        text = str(warning.message).splitlines()[0]
        if text not in notes:
            notes.append(text)
    return result


def mixed_model(values: Sequence[tuple[str, int, float]]) -> MixedModel | str:
    """The repeated-measures mixed model of ``values`` (patient, week, value), or why it cannot be fitted."""
    patients = sorted({p for p, _, _ in values})
    weeks = sorted({w for _, w, _ in values})
    if len(weeks) < 2:
        return "needs at least two weeks"
    if len(patients) < 2:
        return "needs at least two patients"
    q = len(weeks) - 1
    df_den = len(values) - len(patients) - q
    if df_den < 1:
        return f"too few observations ({len(values)}) for {len(patients)} patients and {len(weeks)} weeks"
    endog = np.array([v for _, _, v in values], dtype=float)
    # Fitted in units of the values' SD: statsmodels judges "on the boundary" by a variance under 0.01 in the
    # data's own units, which metres always are; estimates are scaled back below.
    unit = float(np.std(endog)) or 1.0
    endog = endog / unit
    groups = np.array([patients.index(p) for p, _, _ in values])
    exog = np.zeros((len(values), 1 + q))
    exog[:, 0] = 1.0                                     # the intercept is the first week
    for row, (_, week, _) in enumerate(values):
        if week != weeks[0]:
            exog[row, weeks.index(week)] = 1.0
    notes: list[str] = []
    result = _fit(endog, exog, groups, notes)
    beta = np.asarray(result.fe_params, dtype=float) * unit
    cov = np.asarray(result.cov_params(), dtype=float)[:1 + q, :1 + q] * unit ** 2
    week_beta, week_cov = beta[1:], cov[1:, 1:]
    wald = float(week_beta @ np.linalg.solve(week_cov, week_beta))
    f = wald / q
    p = float(stats.f.sf(f, q, df_den))
    # Post-hoc: week_b - week_a is beta_b - beta_a (the first week's beta is 0).
    pairs = list(combinations(range(len(weeks)), 2))
    pairwise = []
    for a, b in pairs:
        contrast = np.zeros(1 + q)
        if a:
            contrast[a] -= 1.0
        contrast[b] += 1.0
        estimate = float(contrast @ beta)
        se = float(math.sqrt(contrast @ cov @ contrast))
        t = estimate / se if se > 0 else math.inf
        p_raw = float(2 * stats.t.sf(abs(t), df_den))
        pairwise.append(Pairwise(weeks[a], weeks[b], round(estimate, 4), round(se, 4), round(t, 3), p_raw,
                                 sidak(p_raw, len(pairs))))
    trend = _fit(endog, np.column_stack([np.ones(len(values)), [w for _, w, _ in values]]), groups, notes)
    slope, slope_se = float(trend.fe_params[1]) * unit, float(trend.bse_fe[1]) * unit
    slope_p = float(2 * stats.t.sf(abs(slope / slope_se), len(values) - len(patients) - 1)) if slope_se > 0 else 0.0
    return MixedModel(len(patients), len(values), weeks, round(f, 3), q, df_den, p,
                      round(float(np.asarray(result.cov_re).ravel()[0]) * unit ** 2, 6),
                      round(float(result.scale) * unit ** 2, 6),
                      pairwise, round(slope, 4), round(slope_se, 4), slope_p, bool(result.converged), notes)


@dataclass
class MeasureAnalysis:
    measure: str
    label: str
    unit: str
    weeks: list[WeekSummary]
    model: MixedModel | None
    model_note: str                    # why there is no model, when there is none
    sessions: int
    older_left_out: int
    patients_progressed: int           # last week >= first week + 15 %
    patients_compared: int
    per_patient: dict[str, dict[int, float]]


def analyse_measure(patients: Sequence[StudyPatient], measure: str) -> MeasureAnalysis:
    obs = observations(patients, measure)
    fitted = mixed_model(obs.values)
    per_patient: dict[str, dict[int, float]] = {}
    for patient, week, value in obs.values:
        per_patient.setdefault(patient, {})[week] = round(value, 4)
    compared = [(w[min(w)], w[max(w)]) for w in per_patient.values() if len(w) > 1 and w[min(w)] > 0]
    spec = MEASURES[measure]
    return MeasureAnalysis(measure, spec.label, spec.unit, week_summaries(obs.values),
                           fitted if isinstance(fitted, MixedModel) else None,
                           fitted if isinstance(fitted, str) else "", obs.sessions, obs.older_left_out,
                           sum(last >= first * (1 + CLINICAL_PROGRESS) for first, last in compared), len(compared),
                           per_patient)


@dataclass
class PrePost:
    instrument: str
    label: str
    unit: str
    better: str
    n: int                             # patients with both a pre- and a post-test
    pre_mean: float | None
    pre_sd: float | None
    post_mean: float | None
    post_sd: float | None
    median_change: float | None
    statistic: float | None
    p: float | None
    note: str = ""


def wilcoxon_pre_post(patients: Sequence[StudyPatient], instrument: str) -> PrePost:
    pairs = [pre_post(p.outcomes).get(instrument, (None, None)) for p in patients]
    both = [(pre, post) for pre, post in pairs if pre is not None and post is not None]
    spec = INSTRUMENTS[instrument]
    pre_values, post_values = [b[0] for b in both], [b[1] for b in both]

    def mean_sd(values: list[float]) -> tuple[float | None, float | None]:
        if not values:
            return None, None
        return round(statistics.fmean(values), 3), round(statistics.stdev(values), 3) if len(values) > 1 else None

    pre_m, pre_s = mean_sd(pre_values)
    post_m, post_s = mean_sd(post_values)
    result = PrePost(instrument, spec.label, spec.unit, spec.better, len(both), pre_m, pre_s, post_m, post_s,
                     round(statistics.median(b - a for a, b in both), 3) if both else None, None, None)
    if len(both) < 2:
        result.note = f"needs pre- and post-tests of at least two patients ({len(both)} have both)"
    elif all(a == b for a, b in both):
        result.note = "no patient changed"
    else:
        test = stats.wilcoxon(post_values, pre_values)
        result.statistic, result.p = round(float(test.statistic), 3), round(float(test.pvalue), 4)
    return result


@dataclass
class Subgroup:
    name: str
    rule: str
    patients: list[str]
    unknown: list[str]                 # patients the rule cannot classify (no 6MWT pre-test, no week 1)
    analysis: MeasureAnalysis | None


def walking_impaired(patients: Sequence[StudyPatient]) -> tuple[list[str], list[str]]:
    """(patients walking <= 4.2 km/h on the 6MWT pre-test, patients without a pre-test)."""
    impaired, unknown = [], []
    for patient in patients:
        pre = pre_post(patient.outcomes).get("walk_6min_m", (None, None))[0]
        if pre is None:
            unknown.append(patient.patient)
        elif walk_test_kmh(pre) <= IMPAIRED_WALKING_KMH + 1e-9:
            impaired.append(patient.patient)
    return impaired, unknown


@dataclass
class StudyResult:
    patients: list[StudyPatient]
    measures: list[MeasureAnalysis]
    outcomes: list[PrePost]
    subgroups: list[Subgroup]


def analyse(patients: Sequence[StudyPatient], progress: Callable[[str], None] | None = None) -> StudyResult:
    """The whole analysis; ``progress`` is told each step (the CLI moves a tqdm bar with it)."""
    step = progress or (lambda _: None)
    measures = []
    for measure in STUDY_MEASURES:
        step(measure)
        measures.append(analyse_measure(patients, measure))
    outcomes = []
    for instrument in OUTCOMES:
        step(instrument)
        outcomes.append(wilcoxon_pre_post(patients, instrument))
    step("subgroups")
    impaired, unknown = walking_impaired(patients)
    chosen = [p for p in patients if p.patient in impaired]
    subgroups = [Subgroup("impaired walking", f"walking \u2264 {IMPAIRED_WALKING_KMH} km/h on the 6-minute walk test "
                          "pre-test (distance m / 360 s \u00d7 3.6)", impaired, unknown,
                          analyse_measure(chosen, "walking_speed_kmh") if chosen else None)]
    rotation = next(m for m in measures if m.measure == "crom_rotation_deg")
    crom_impaired = sorted(p for p, weeks in rotation.per_patient.items()
                           if 1 in weeks and weeks[1] <= HEALTHY_ROTATION_DEG)
    crom_unknown = sorted(p.patient for p in patients if 1 not in rotation.per_patient.get(p.patient, {}))
    chosen = [p for p in patients if p.patient in crom_impaired]
    subgroups.append(Subgroup("impaired CROM", f"rotation arc \u2264 {HEALTHY_ROTATION_DEG}\u00b0 (healthy) in week 1",
                              crom_impaired, crom_unknown, analyse_measure(chosen, "crom_rotation_deg")
                              if chosen else None))
    return StudyResult(list(patients), measures, outcomes, subgroups)


def key_figures(result: StudyResult) -> dict[str, Any]:
    """What the CLI prints as JSON: per measure the weeks and the model's test, per outcome the Wilcoxon."""
    def measure(m: MeasureAnalysis) -> dict[str, Any]:
        out: dict[str, Any] = {"label": m.label, "unit": m.unit, "weeks": [asdict(w) for w in m.weeks],
                               "sessions": m.sessions, "older_left_out": m.older_left_out,
                               "patients_progressed_15pct": f"{m.patients_progressed}/{m.patients_compared}"}
        if m.model:
            out["mixed_model"] = {"F": m.model.f, "df": [m.model.df_num, m.model.df_den], "p": m.model.p,
                                  "significant": m.model.significant,
                                  "trend_per_week": m.model.trend_per_week, "trend_se": m.model.trend_se,
                                  "pairs_significant_sidak": [f"{c.week_a}-{c.week_b}" for c in m.model.pairwise
                                                              if c.p_sidak < ALPHA],
                                  "converged": m.model.converged, "notes": m.model.notes}
        else:
            out["mixed_model"] = {"not_fitted": m.model_note}
        return out

    return {"patients": [p.patient for p in result.patients],
            "measures": {m.measure: measure(m) for m in result.measures},
            "outcomes": {o.instrument: {k: v for k, v in asdict(o).items() if k not in ("instrument", "label")}
                         for o in result.outcomes},
            "subgroups": [{"name": s.name, "rule": s.rule, "patients": s.patients, "unknown": s.unknown,
                           "analysis": measure(s.analysis) if s.analysis else None} for s in result.subgroups]}


def print_progress() -> Callable[[str], None]:
    """A tqdm bar on stderr over the analysis' steps."""
    from tqdm import tqdm

    bar = tqdm(total=len(STUDY_MEASURES) + len(OUTCOMES) + 1, file=sys.stderr, desc="study", leave=False)

    def step(name: str) -> None:
        bar.set_postfix_str(name)
        bar.update(1)
        if bar.n >= bar.total:
            bar.close()

    return step


# --- the study's report (HTML or PDF, the progress report's page layout) ----------------------------------
def _pv(p: float | None) -> str:
    """'0.213' or '< 0.001'."""
    if p is None:
        return "-"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _p(p: float | None) -> str:
    """'p = 0.213' or 'p < 0.001'."""
    return f"p {_pv(p)}" if p is not None and p < 0.001 else f"p = {_pv(p)}"


#: Outcomes in their instrument's resolution: metres walked whole, the rest to a tenth.
def _outcome(value: float | None, unit: str, sign: bool = False) -> str:
    return fmt(value, unit or "count", sign=sign, digits=0 if unit == "m" else 1)


def _mean_sd(mean: float | None, sd: float | None, unit: str, show=fmt) -> str:
    if mean is None:
        return "-"
    return show(mean, unit) + (f" (SD {show(sd, unit).split(' ')[0]})" if sd is not None else "")


def _week_cells(analysis: MeasureAnalysis, weeks: list[int]) -> list[str]:
    by_week = {w.week: w for w in analysis.weeks}
    return [_mean_sd(by_week[w].mean, by_week[w].sd, analysis.unit) + f", n={by_week[w].n}" if w in by_week else "-"
            for w in weeks]


def _model_cell(analysis: MeasureAnalysis) -> str:
    model = analysis.model
    if model is None:
        return f"not fitted: {analysis.model_note}"
    return f"F({model.df_num}, {model.df_den}) = {model.f:.2f}, {_p(model.p)}"


def _draw_weeks(ax: Axes, analysis: MeasureAnalysis, colour: str = "#1f5fbf") -> None:
    for patient, weeks in sorted(analysis.per_patient.items()):
        ax.plot(sorted(weeks), [weeks[w] for w in sorted(weeks)], "-", color="#9aa5b1", linewidth=1, alpha=0.7,
                label="one patient" if patient == min(analysis.per_patient) else None)
    xs = [w.week for w in analysis.weeks]
    ax.errorbar(xs, [w.mean for w in analysis.weeks], yerr=[w.sd or 0.0 for w in analysis.weeks], fmt="o-",
                color=colour, linewidth=2.5, markersize=8, capsize=6, label="group mean \u00b1 SD", zorder=3)
    if analysis.measure == "crom_rotation_deg":
        ax.axhline(HEALTHY_ROTATION_DEG, color="#2b8a3e", linestyle="--", linewidth=1.4,
                   label=f"healthy {HEALTHY_ROTATION_DEG}\u00b0")
    ax.set_xticks(xs, [f"week {w}" for w in xs])
    ax.set_ylabel(axis_unit(analysis.unit), fontsize=10)
    ax.tick_params(labelsize=9)
    ax.grid(alpha=0.3)
    ax.set_xlim(min(xs, default=1) - 0.4, max(xs, default=1) + 0.4)
    # The test under the axes, beside the legend: inside them it would cover a patient's line.
    ax.text(0.0, -0.30, "Mixed model, week: " + _model_cell(analysis), transform=ax.transAxes, ha="left",
            va="top", fontsize=10, fontweight="bold")
    legend_below(ax, columns=3)


def study_document(result: StudyResult) -> Document:
    rows = [r for p in result.patients for r in p.rows if r.started]
    dates = sorted(r.started.date() for r in rows if r.started)
    weeks = sorted({w.week for m in result.measures for w in m.weeks})
    doc = Document(f"Magupta group analysis \u00b7 {len(result.patients)} patients")
    add = doc.blocks.append
    add(Heading(f"Group analysis: {len(result.patients)} patients"))
    add(Text("Patients (pseudonym, alias): " + ", ".join(f"{p.patient} ({p.alias})" for p in result.patients),
             size=10.5))
    add(Text(f"Period: {dates[0].isoformat()} to {dates[-1].isoformat()}" if dates else "Period: no sessions",
             size=10.5))
    add(Text(f"Sessions: {sum(len(p.rows) for p in result.patients)}; week 1 is each patient's first ISO week.",
             size=10.5))
    add(Text("As reference 7.5.1.4: per week the group mean and SD of each game measure (a patient's week is the "
             "mean of that week's sessions); a mixed model for repeated measures with week as the within-subject "
             "factor (random intercept per patient, week categorical; the Wald F test of week, denominator df by "
             "the between-within rule), post-hoc comparisons of every pair of weeks with Sidak's adjustment; "
             "Wilcoxon's signed-rank test pre/post for the 6-minute walk test, PDI and pain VAS; alpha 0.05.",
             size=8.5, colour="#333333"))
    add(Heading("Game measures per week", 2))
    body = []
    for m in result.measures:
        body.append([f"{SHORT_LABELS[m.measure]} ({unit_text(m.unit)})", *_week_cells(m, weeks), _model_cell(m),
                     f"{m.patients_progressed} of {m.patients_compared}"])
    add(Table(["measure", *[f"week {w}: mean (SD)" for w in weeks], "mixed model, week", "+15 % first to last week"],
              body, [1.9, *[1.25] * len(weeks), 1.6, 0.95], size=8))
    older = sum(m.older_left_out for m in result.measures)
    if older:
        add(Text(f"{older} session values had only the older measure (best_*) and were left out.", size=8.5))
    add(Heading("Clinical outcomes, pre-test \u2192 post-test (Wilcoxon signed-rank)", 2))
    body = []
    for o in result.outcomes:
        body.append([o.label, str(o.n), _mean_sd(o.pre_mean, o.pre_sd, o.unit, _outcome),
                     _mean_sd(o.post_mean, o.post_sd, o.unit, _outcome), _outcome(o.median_change, o.unit, sign=True),
                     f"{o.statistic:g}" if o.statistic is not None else "-", _pv(o.p) if o.p is not None else o.note,
                     f"{o.better} is better"])
    add(Table(["instrument", "n", "pre-test mean (SD)", "post-test mean (SD)", "median change", "W", "p",
               "direction"], body, [1.8, 0.4, 1.45, 1.45, 1.0, 0.6, 0.9, 0.9], size=8.5))
    add(Heading("Impaired subgroups", 2))
    body = []
    for s in result.subgroups:
        a = s.analysis
        unknown = f"; not classified: {', '.join(s.unknown)}" if s.unknown else ""
        body.append([s.name, s.rule, (", ".join(s.patients) or "none") + unknown,
                     " \u2192 ".join(fmt(w.mean, a.unit) for w in a.weeks) if a else "-",
                     _model_cell(a) if a else "-"])
    add(Table(["subgroup", "rule", "patients", "week means", "mixed model, week"], body, [1.1, 1.9, 1.6, 1.7, 1.5],
              size=8.5))
    add(Text("Reach: the study's one impaired patient differed 23 cm between the arms in week 1; it gave no threshold, "
             "so no reach subgroup is formed here (the per-patient table shows each arm).", size=8.5,
             colour="#333333"))
    add(PageBreak())
    charts = [(m, m.label) for m in result.measures]
    charts += [(s.analysis, f"{s.analysis.label}, {s.name}: {len(s.patients)} patients")
               for s in result.subgroups if s.analysis]
    for analysis, title in charts:
        title = title.replace(analysis.label, SHORT_LABELS[analysis.measure])
        add(Chart(f"{title} ({unit_text(analysis.unit)})", lambda ax, a=analysis: _draw_weeks(ax, a)))
    add(Heading("Post-hoc comparisons of weeks (Sidak-adjusted)", 2))
    body = []
    named = [(m, SHORT_LABELS[m.measure]) for m in result.measures]
    named += [(s.analysis, f"{SHORT_LABELS[s.analysis.measure]}, {s.name}") for s in result.subgroups if s.analysis]
    for m, name in named:
        if m.model is None:
            continue
        digits = {"m": 3, "km/h": 2, "deg": 1}.get(m.unit, 2)
        for c in m.model.pairwise:
            body.append([name, f"{c.week_a} vs {c.week_b}", fmt(c.difference, m.unit, sign=True, digits=digits),
                         fmt(c.se, m.unit, digits=digits).split(" ")[0], f"{c.t:.2f}", _pv(c.p),
                         _pv(c.p_sidak), "yes" if c.p_sidak < ALPHA else "no"])
    add(Table(["measure", "weeks", "difference (later \u2212 earlier)", "SE", "t", "p", "p Sidak", "Sidak p < 0.05"],
              body, [2.2, 0.8, 1.25, 0.7, 0.6, 0.7, 0.7, 0.85], size=8))
    add(Text("Not in the study, for orientation: the change per week of a model with week as a number: "
             + "; ".join(f"{SHORT_LABELS[m.measure]} {fmt(m.model.trend_per_week, m.unit, sign=True, digits=3)} "
                         f"(SE {fmt(m.model.trend_se, m.unit, digits=3).split(' ')[0]}, {_p(m.model.trend_p)})"
                         for m in result.measures if m.model) + ".", size=8.5, colour="#333333"))
    add(Heading("Per patient: weekly means", 2))
    body = []
    for p in result.patients:
        for m in result.measures:
            weeks_of = m.per_patient.get(p.patient, {})
            body.append([f"{p.patient} ({p.alias})", SHORT_LABELS[m.measure],
                         *[fmt(weeks_of[w], m.unit) if w in weeks_of else "-" for w in weeks]])
    add(Table(["patient", "measure", *[f"week {w}" for w in weeks]], body, [1.5, 2.6, *[1.0] * len(weeks)], size=8))
    return doc


def build_study(patients: Sequence[StudyPatient], out: Path,
                progress: Callable[[str], None] | None = None) -> tuple[Path, StudyResult]:
    """Analyse ``patients`` and write the study's report to ``out`` (.html or .pdf); returns (path, result)."""
    result = analyse(patients, progress)
    return render(study_document(result), out), result
