"""The progress report: the study's measures (older ones marked, never mixed), the first page a therapist
files, charts two to an A4 page, tables whose text stays inside its cells, the same content in HTML."""
from __future__ import annotations

import base64
import json
import re
from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest

import mocap.parameters.study as study_module
from profiles import report
from profiles.history import MEASURES, SessionRow, session_rows, session_value, week_numbers
from profiles.report import (
    Document,
    Table,
    Text,
    build_report,
    first_clinical_progress,
    progress_document,
    render,
    weekly_means,
    wrap,
)
from profiles.store import ProfileStore

START = datetime(2026, 11, 2, 10, tzinfo=timezone.utc)      # a Monday


def make_history(store: ProfileStore, patient: str = "P-7", weeks: int = 4, per_week: int = 2,
                 older_until: int = 0):
    """Sessions over ``weeks`` weeks with steadily better walking, reaching and neck movement.

    Sessions up to number ``older_until`` carry only the older ``best_*`` measures, as recorded before the
    study's measures; session 3 was cut off by a crash.
    """
    profile = store.load_or_create(patient, alias="Sailor")
    profile.set_baseline("walking_speed_kmh", 3.2, why="first session")
    profile.set_baseline("cervical_rotation_deg", 100.0, why="first session")
    store.save(profile)
    n = 0
    for week in range(weeks):
        for k in range(per_week):
            n += 1
            when = START + timedelta(days=7 * week + 3 * k)
            folder = store.folder(patient) / "sessions" / when.strftime("%Y%m%dT%H%M%SZ")
            folder.mkdir(parents=True)
            (folder / "session.json").write_text(json.dumps({"started": when.isoformat(), "state": "closed"}))
            if n <= older_until:
                cronos = {"best_left_m": 1.7 + 0.02 * n, "best_right_m": 1.75 + 0.02 * n, "mean_relax_s": 3 - 0.1 * n}
                winds = {"best_flexion_deg": 30 + 2 * n, "best_rotation_deg": 50 + 3 * n, "best_lateral_deg": 20 + n,
                         "smooth_movements": n}
            else:
                cronos = {"mean_reach_left_m": 1.6 + 0.02 * n, "mean_reach_right_m": 1.65 + 0.02 * n,
                          "reaches_left": 8, "reaches_right": 8, "best_left_m": 1.7 + 0.02 * n,
                          "best_right_m": 1.75 + 0.02 * n, "mean_relax_s": 3 - 0.1 * n}
                winds = {"mean_flexion_arc_deg": 60 + 4 * n, "mean_rotation_arc_deg": 100 + 6 * n,
                         "mean_lateral_arc_deg": 40 + 2 * n, "movements_rotation": 6, "smooth_movements": n}
            events = [
                {"kind": "minigame_end", "game": "temple_of_magupta", "aborted": False,
                 "measures": {"mean_speed_kmh": round(3.2 + 0.12 * n, 2)}},
                {"kind": "minigame_end", "game": "face_of_cronos", "aborted": False, "measures": cronos},
                {"kind": "minigame_end", "game": "three_wind_gods", "aborted": False, "measures": winds},
                {"kind": "minigame_end", "game": "temple_of_magupta", "aborted": True, "measures": {}},
            ]
            (folder / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
            if n != 3:                                   # session 3 was cut off by a crash
                (folder / "summary.json").write_text("{}")
    return profile


def test_sessions_read_back_in_order_with_weeks_and_cut_off_marked(tmp_path):
    store = ProfileStore(tmp_path)
    make_history(store)
    rows = session_rows(store.folder("P-7") / "sessions")
    assert len(rows) == 8 and [r.week for r in rows][:3] == ["2026-W45", "2026-W45", "2026-W46"]
    assert week_numbers(rows) == [1, 1, 2, 2, 3, 3, 4, 4]
    assert [r.closed for r in rows].count(False) == 1
    assert rows[0].plays["temple_of_magupta"] == 2 and rows[0].games["temple_of_magupta"]["mean_speed_kmh"] == 3.32
    assert len(rows[0].runs["temple_of_magupta"]) == 1          # the aborted run measured nothing


def test_a_sessions_value_is_the_mean_over_its_runs_weighted_by_what_each_mean_was_taken_over():
    row = SessionRow(Path("s"), START, True, {}, {}, {"face_of_cronos": [
        {"mean_reach_left_m": 2.0, "reaches_left": 9}, {"mean_reach_left_m": 1.9, "reaches_left": 1},
        {"mean_reach_left_m": None, "reaches_left": 0}]})
    assert session_value(row, MEASURES["reach_left_m"]) == (pytest.approx(1.99), False, 2)
    unweighted = SessionRow(Path("s"), START, True, {}, {}, {"temple_of_magupta": [
        {"mean_speed_kmh": 4.0}, {"mean_speed_kmh": 3.0, "time_used_s": 100}]})
    assert session_value(unweighted, MEASURES["walking_speed_kmh"]).value == 3.5     # one run lacks its time
    assert session_value(unweighted, MEASURES["reach_left_m"]) is None


def test_the_older_best_measure_is_read_only_where_the_study_measure_is_missing_and_is_marked():
    both = SessionRow(Path("s"), START, True, {}, {}, {"three_wind_gods": [
        {"mean_rotation_arc_deg": 120.0, "movements_rotation": 4, "best_rotation_deg": 70.0}]})
    assert session_value(both, MEASURES["crom_rotation_deg"]) == (120.0, False, 1)
    old = SessionRow(Path("s"), START, True, {}, {}, {"three_wind_gods": [
        {"best_rotation_deg": 55.0}, {"best_rotation_deg": 61.0}]})
    assert session_value(old, MEASURES["crom_rotation_deg"]) == (61.0, True, 2)   # the session's best


def test_week_numbers_start_at_each_patients_first_iso_week():
    rows = [SessionRow(Path(str(d)), START + timedelta(days=d), True, {}, {}) for d in (6, 7, 20, 27)]
    assert week_numbers(rows) == [1, 2, 3, 4]                   # Sunday, then Monday of the next ISO week
    assert week_numbers([SessionRow(Path("x"), None, True, {}, {})]) == [None]


def test_the_15_percent_mark_and_week_means():
    assert first_clinical_progress([(1, 3.0), (2, 3.3), (3, 3.46), (4, 3.6)]) == 3
    assert first_clinical_progress([(1, 3.0), (2, 3.1)]) is None
    assert first_clinical_progress([]) is None
    means = weekly_means([("a", 1.0), ("b", 2.0), ("a", 3.0)])      # the study module's, as the report uses
    assert means[0] == ("a", 2.0, pytest.approx(1.414, abs=1e-3), 2) and means[1][:2] == ("b", 2.0)
    assert report.weekly_means is study_module.weekly_means
    assert report.first_clinical_progress is study_module.first_clinical_progress


def test_the_first_page_names_the_patient_the_period_the_sessions_and_the_change_per_parameter(tmp_path):
    store = ProfileStore(tmp_path)
    profile = make_history(store)
    profile.add_outcome("walk_6min_m", value=400, date="2026-11-01", phase="pre")
    profile.add_outcome("walk_6min_m", value=452, date="2026-11-30", phase="post")
    profile.add_outcome("pain_vas_cm", value=6.0, date="2026-11-01", phase="pre")
    profile.add_outcome("pain_vas_cm", value=6.5, date="2026-11-30", phase="post")
    profile.add_outcome("sus", items=[3] * 10, date="2026-11-30", phase="post")
    doc = progress_document(profile, session_rows(store.folder("P-7") / "sessions"))
    texts = [b.text for b in doc.blocks if isinstance(b, Text)]
    assert "Patient (pseudonym): P-7     Alias: Sailor" in texts
    assert "Period: 2026-11-02 to 2026-11-26 (25 days, 4 ISO weeks)" in texts
    assert "Sessions: 8 (1 cut off before closing)" in texts
    summary = next(b for b in doc.blocks if isinstance(b, Table))
    walking = summary.rows[0]
    assert walking[0] == "Walking speed" and walking[1] == "3.20 km/h \u2192 3.20 km/h"
    assert walking[3] == "3.38 km/h" and walking[4] == "4.10 km/h"       # week means of sessions 1-2 and 7-8
    assert walking[5] == "+0.72 km/h (+21%)" and walking[8] == "session 6"   # 3.92 >= 3.32 x 1.15
    outcomes = [b for b in doc.blocks if isinstance(b, Table)][1]
    assert outcomes.rows[0] == ["Pain intensity (VAS)", "6 cm (2026-11-01)", "6.5 cm (2026-11-30)",
                                "+0.5 cm, worse"]
    assert outcomes.rows[1] == ["6-minute walk test", "400 m (2026-11-01)", "452 m (2026-11-30)", "+52 m, better"]
    questionnaires = [b for b in doc.blocks if isinstance(b, Table)][2]
    assert questionnaires.rows[0][:2] == ["System Usability Scale", "75 of 0-100 (2026-11-30)"]


def test_older_measures_are_marked_and_the_15_percent_mark_never_mixes_the_two(tmp_path):
    store = ProfileStore(tmp_path)
    profile = make_history(store, older_until=4)
    rows = session_rows(store.folder("P-7") / "sessions")
    table, summary_older = report.summary_table(rows, profile)
    assert not summary_older                                       # every parameter has the study's measure too
    notes = [b.text for b in progress_document(profile, rows).blocks if isinstance(b, Text)]
    assert any(n.startswith("* older measure") and "uses the study's measure alone" in n for n in notes)
    rotation = next(r for r in table.rows if r[0].startswith("Neck rotation"))
    # Weeks 3-4 only (the study's arc), not the older one-sided peaks of weeks 1-2: 100 + 6n for n = 5..8.
    assert rotation[3] == "133.0°" and rotation[4] == "145.0°"
    assert report.first_clinical_progress(report._comparable(report.series(rows, MEASURES["crom_rotation_deg"]))[0]) \
        is None                                                    # 145 over 130 is +11.5 %: not yet
    sessions = report.sessions_table(rows)
    assert sessions.rows[0][7] == "53.0°*" and sessions.rows[4][7] == "130.0°"


def test_html_report_from_a_multi_week_history(tmp_path):
    store = ProfileStore(tmp_path)
    profile = make_history(store, older_until=2)
    out = build_report(profile, store.folder("P-7") / "sessions", tmp_path / "report.html")
    text = out.read_text()
    assert text.count("<img") == len(report.PANELS) and "Walking speed over the Temple" in text
    assert "cut off" in text and "2026-W48" in text and "older measure" in text
    assert "Sailor" in text and "P-7" in text and "Walking speed: baseline" in text
    assert "Period: 2026-11-02 to 2026-11-26" in text
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', text)
    (tmp_path / "walking.png").write_bytes(base64.b64decode(images[0]))
    assert (tmp_path / "walking.png").stat().st_size > 10_000


def _overlap(a, b) -> float:
    width = min(a.x1, b.x1) - max(a.x0, b.x0)
    height = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(0.0, width) * max(0.0, height)


@pytest.fixture
def pages(monkeypatch):
    """Every PDF page as laid out: its size, its texts' boxes and its charts' boxes (display units)."""
    seen = []
    close = report._Pages.close_page

    def spy(self):
        if self.fig is not None:
            self.fig.canvas.draw()
            renderer = self.fig.canvas.get_renderer()
            texts = [(t.get_text(), t.get_window_extent(renderer)) for t in self.fig.texts if t.get_text().strip()]
            charts = [ax.get_tightbbox(renderer) for ax in self.fig.axes]
            seen.append((self.fig.bbox, texts, charts))
        close(self)

    monkeypatch.setattr(report._Pages, "close_page", spy)
    return seen


def test_pdf_pages_charts_two_to_a_page_and_nothing_overlaps_or_leaves_the_page(tmp_path, pages):
    store = ProfileStore(tmp_path)
    profile = make_history(store, weeks=6, older_until=3)
    for n in range(30):                                           # a long history of changes: a table over pages
        profile.set_goal("walking_speed_kmh", 4.0 + n / 100, why=f"typed by the therapist, a long reason {n} " * 2)
    profile.add_outcome("pdi", value=30, date="2026-11-01", phase="pre")
    profile.add_outcome("pdi", value=22, date="2026-12-01", phase="post")
    out = build_report(profile, store.folder("P-7") / "sessions", tmp_path / "report.pdf")
    assert out.read_bytes().startswith(b"%PDF")
    assert len(pages) >= 6
    assert [len(charts) for _, _, charts in pages].count(2) == len(report.PANELS) // 2
    assert_pages_tidy(pages)


def assert_pages_tidy(pages) -> None:
    """Every text inside its page, no two texts overlapping, no text over a chart, no chart over another."""
    for number, (page, texts, charts) in enumerate(pages, start=1):
        for text, box in texts:
            assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, \
                f"page {number}: {text!r} leaves the page"
        for i, (text_a, a) in enumerate(texts):
            for text_b, b in texts[i + 1:]:
                assert _overlap(a, b) < 1.0, f"page {number}: {text_a!r} overlaps {text_b!r}"
            for chart in charts:
                assert _overlap(a, chart) < 1.0, f"page {number}: {text_a!r} overlaps a chart"
        for i, a in enumerate(charts):
            assert a.y0 >= page.y0 and all(_overlap(a, b) < 1.0 for b in charts[i + 1:]), f"page {number}: charts"


def test_a_table_too_wide_for_its_columns_wraps_its_words_inside_them(tmp_path, pages):
    long = "supercalifragilisticexpialidocious-and-more-of-it " * 3
    doc = Document("wrap", [Table(["a", "b", "c"], [[long, "short", long]] * 40, [1, 0.3, 2])])
    render(doc, tmp_path / "wrap.pdf")
    assert len(pages) >= 2                                        # 40 tall rows run over a page, head repeated
    assert sum(text == "a" for text, _ in pages[1][1]) == 1
    for line in wrap(long, 60, 9):
        assert report._width_pt(line, 9) <= 60


def test_a_report_needs_pdf_or_html(tmp_path):
    with pytest.raises(ValueError, match=r"\.pdf or \.html"):
        render(Document("x"), tmp_path / "report.docx")


def test_the_15_percent_mark_is_drawn_only_where_more_is_progress(tmp_path):
    import matplotlib.pyplot as plt

    store = ProfileStore(tmp_path)
    profile = make_history(store)
    rows = session_rows(store.folder("P-7") / "sessions")
    for row, seconds in zip(rows, [2.0, 2.2, 2.5, 2.9, 3.0, 3.1, 3.2, 3.3], strict=True):
        row.runs["face_of_cronos"][0]["mean_relax_s"] = seconds      # relaxing ever slower: not progress
    marks = {}
    for panel in report.PANELS:
        fig, ax = plt.subplots()
        report._draw_panel(ax, rows, profile, panel)
        marks[panel.measures[0]] = [t.get_text() for t in ax.texts].count("+15 %")
        plt.close(fig)
    assert marks["relax_s"] == 0 and marks["walking_speed_kmh"] == 1


#: The measures of one autoplay session of the game (main.py --autoplay, the three study games), as logged.
GAME_SESSION = [{'game': 'temple_of_magupta',
                  'measures': {'mean_speed_kmh': 4.19,
                               'green_time_pct': 100.0,
                               'collisions': 6,
                               'distance_m': 300,
                               'time_used_s': 86.4}},
                 {'game': 'face_of_cronos',
                  'measures': {'mean_reach_left_m': 1.984,
                               'mean_reach_right_m': 1.978,
                               'holds': 10,
                               'mean_reach_left_above_shoulder_m': 0.62,
                               'reaches_left': 5,
                               'best_left_m': 1.984,
                               'mean_reach_right_above_shoulder_m': 0.613,
                               'reaches_right': 5,
                               'best_right_m': 1.978,
                               'mean_reach_m': 1.981,
                               'mean_relax_s': 2.41,
                               'climbed_m': 6.0,
                               'reaches': 10,
                               'mean_cocontraction': 0.319,
                               'rest_time_left': 0.282,
                               'rest_time_right': 0.277}},
                 {'game': 'three_wind_gods',
                  'measures': {'mean_flexion_arc_deg': 109.9,
                               'mean_rotation_arc_deg': 150.3,
                               'mean_lateral_arc_deg': 70.1,
                               'notes_played': 9,
                               'smooth_movements': 2,
                               'wrong_pipes': 1,
                               'movements_flexion': 3,
                               'movements_rotation': 5,
                               'movements_lateral': 2}}]


def test_the_measures_the_game_logs_are_read_as_the_studys():
    row = SessionRow(Path("game"), START, True, {}, {}, {})
    for run in GAME_SESSION:
        row.runs.setdefault(run["game"], []).append(run["measures"])
    values = {key: session_value(row, MEASURES[key]) for key in MEASURES}
    assert all(v is not None and not v.older for v in values.values()), values
    assert values["reach_left_m"].value == GAME_SESSION[1]["measures"]["mean_reach_left_m"]
    assert values["crom_rotation_deg"].value == GAME_SESSION[2]["measures"]["mean_rotation_arc_deg"]
