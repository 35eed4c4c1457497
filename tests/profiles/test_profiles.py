"""Profiles: baseline rules, corrupt and future files, the CLI, and reports from a multi-week history."""
import json
import re
import zipfile
from datetime import datetime, timedelta, timezone

import pytest
import yaml

from profiles.__main__ import main as cli
from profiles.errors import ProfileError
from profiles.history import session_rows
from profiles.profile import Profile
from profiles.report import build_report, first_clinical_progress
from profiles.store import ProfileStore


def test_baselines_move_only_beyond_the_minimum_difference_and_every_change_is_logged():
    profile = Profile.new("P-1")
    assert profile.update_baseline("cervical_rotation_deg", 60.0, why="first")          # none yet: set
    assert not profile.update_baseline("cervical_rotation_deg", 74.0, why="a good day")  # 14 deg < 15
    assert profile.update_baseline("cervical_rotation_deg", 76.0, why="real progress")
    profile.min_difference["cervical_rotation_deg"] = 5.0                                # therapist's choice
    assert profile.update_baseline("cervical_rotation_deg", 82.0, why="with a finer threshold")
    whats = [h["what"] for h in profile.history]
    assert whats.count("baseline.cervical_rotation_deg") == 3
    assert profile.history[-1]["old"] == 76.0 and profile.history[-1]["new"] == 82.0


def test_goals_from_baseline_percent_typed_or_captured():
    profile = Profile.new("P-2")
    profile.set_baseline("walking_speed_kmh", 4.0, why="measured")
    assert profile.goal("walking_speed_kmh") == pytest.approx(4.4)                       # 10 % above
    profile.set_goal("walking_speed_kmh", 5.0, why="typed by the therapist")
    assert profile.goal("walking_speed_kmh") == 5.0
    assert profile.values()["goal.reach_height_m"] == pytest.approx(1.85 * 1.05, abs=0.01)
    with pytest.raises(KeyError, match="known"):
        profile.set_goal("jump_height_m", 1.0, why="?")


@pytest.mark.parametrize("content,problem", [
    ("schema: 1\npatient: P-3\nbaselines: [1]\n", "baselines"),
    ("schema: 1\npatient: P-3\nbaselines: {jump_m: 1}\n", "unknown parameters"),
    ("schema: 1\npatient: ../evil\n", "patient"),
    ("schema: 3\npatient: P-3\n", "newer Magupta"),
    ("patient: P-3\n", "no schema"),
    ("schema: 1\npatient: P-3\nhistory: {}\n", "history"),
    ("schema: 1\npatient: [unclosed\n", "unreadable"),
    ("schema: 1\npatient: P-9\n", "belongs to patient"),
    ("", "no schema"),
])
def test_bad_profiles_are_refused_and_left_alone(tmp_path, content, problem):
    store = ProfileStore(tmp_path)
    store.folder("P-3").mkdir(parents=True)
    store.path("P-3").write_text(content)
    with pytest.raises(ProfileError, match=problem):
        store.load("P-3")
    assert store.path("P-3").read_text() == content
    with pytest.raises(ProfileError):
        store.load_or_create("P-3")
    assert store.path("P-3").read_text() == content


def test_a_truncated_profile_is_refused_and_the_previous_version_is_there(tmp_path):
    store = ProfileStore(tmp_path)
    profile = store.load_or_create("P-4", alias="Sailor")
    profile.set_baseline("walking_speed_kmh", 3.0, why="one")
    store.save(profile)
    text = store.path("P-4").read_text()
    store.path("P-4").write_text(text[: len(text) // 3])
    with pytest.raises(ProfileError):
        store.load("P-4")
    previous = yaml.safe_load((store.folder("P-4") / "profile.yaml.previous").read_text())
    assert previous["patient"] == "P-4"


def make_history(store, patient="P-7", weeks=4, per_week=2):
    """Sessions over ``weeks`` weeks with steadily better walking, reaching and neck movement."""
    profile = store.load_or_create(patient, alias="Sailor")
    profile.set_baseline("walking_speed_kmh", 3.2, why="first session")
    store.save(profile)
    start = datetime(2026, 11, 2, 10, tzinfo=timezone.utc)
    n = 0
    for week in range(weeks):
        for k in range(per_week):
            n += 1
            when = start + timedelta(days=7 * week + 3 * k)
            folder = store.folder(patient) / "sessions" / when.strftime("%Y%m%dT%H%M%SZ")
            folder.mkdir(parents=True)
            (folder / "session.json").write_text(json.dumps({"started": when.isoformat(), "state": "closed"}))
            events = [
                {"kind": "minigame_end", "game": "temple_of_magupta", "aborted": False,
                 "measures": {"mean_speed_kmh": round(3.2 + 0.12 * n, 2)}},
                {"kind": "minigame_end", "game": "face_of_cronos", "aborted": False,
                 "measures": {"best_left_m": 1.7 + 0.02 * n, "best_right_m": 1.75 + 0.02 * n,
                              "mean_relax_s": 3 - 0.1 * n}},
                {"kind": "minigame_end", "game": "three_wind_gods", "aborted": False,
                 "measures": {"best_flexion_deg": 30 + 2 * n, "best_rotation_deg": 50 + 3 * n,
                              "best_lateral_deg": 20 + n, "smooth_movements": n}},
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
    assert [r.closed for r in rows].count(False) == 1
    assert rows[0].plays["temple_of_magupta"] == 2 and rows[0].games["temple_of_magupta"]["mean_speed_kmh"] == 3.32


def test_the_15_percent_mark():
    assert first_clinical_progress([(1, 3.0), (2, 3.3), (3, 3.46), (4, 3.6)]) == 3
    assert first_clinical_progress([(1, 3.0), (2, 3.1)]) is None
    assert first_clinical_progress([]) is None


def test_html_report_from_a_multi_week_history(tmp_path):
    store = ProfileStore(tmp_path)
    profile = make_history(store)
    out = build_report(profile, store.folder("P-7") / "sessions", tmp_path / "report.html")
    text = out.read_text()
    assert text.count("<img") == 4 and "Walking velocity" in text
    assert text.count("<tr>") >= 8 + 1 + 8 and "cut off" in text and "2026-W48" in text
    assert "Sailor" in text and "P-7" in text and "baseline.walking_speed_kmh" in text
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', text)
    import base64
    (tmp_path / "walking.png").write_bytes(base64.b64decode(images[0]))
    assert (tmp_path / "walking.png").stat().st_size > 10_000


def test_pdf_report(tmp_path):
    store = ProfileStore(tmp_path)
    profile = make_history(store, weeks=2)
    out = build_report(profile, store.folder("P-7") / "sessions", tmp_path / "report.pdf")
    data = out.read_bytes()
    assert data.startswith(b"%PDF") and data.count(b"/Type /Page") >= 5


def test_cli_list_show_export_report_delete(tmp_path, capsys):
    store = ProfileStore(tmp_path)
    make_history(store)
    assert cli(["--data-dir", str(tmp_path), "list"]) == 0
    assert "P-7\tSailor\t8 sessions" in capsys.readouterr().out
    assert cli(["--data-dir", str(tmp_path), "show", "P-7"]) == 0
    assert "walking_speed_kmh: 3.2" in capsys.readouterr().out
    archive = tmp_path / "P-7.zip"
    assert cli(["--data-dir", str(tmp_path), "export", "P-7", str(archive)]) == 0
    names = zipfile.ZipFile(archive).namelist()
    assert "P-7/profile.yaml" in names and sum(n.endswith("events.jsonl") for n in names) == 8
    assert cli(["--data-dir", str(tmp_path), "report", "P-7", "--out", str(tmp_path / "r.html")]) == 0
    assert cli(["--data-dir", str(tmp_path), "delete", "P-7"]) == 2          # not without --yes
    assert store.exists("P-7")
    assert cli(["--data-dir", str(tmp_path), "delete", "P-7", "--yes"]) == 0
    assert not store.folder("P-7").exists()
    assert cli(["--data-dir", str(tmp_path), "show", "P-7"]) == 2
    assert "does not exist" in capsys.readouterr().err
