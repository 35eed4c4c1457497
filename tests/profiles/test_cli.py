"""python -m profiles: list, show, export, report, delete; outcomes typed in; the study; the generated cohort."""
from __future__ import annotations

import json
import zipfile

import pytest
import yaml

from profiles.__main__ import main as cli
from profiles.store import ProfileStore
from tests.profiles.test_report import make_history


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
    assert (tmp_path / "r.html").read_text().count("<img") == 6
    assert cli(["--data-dir", str(tmp_path), "report", "P-7", "--out", str(tmp_path / "r.txt")]) == 2
    assert ".pdf or .html" in capsys.readouterr().err
    assert cli(["--data-dir", str(tmp_path), "delete", "P-7"]) == 2          # not without --yes
    assert store.exists("P-7")
    assert cli(["--data-dir", str(tmp_path), "delete", "P-7", "--yes"]) == 0
    assert not store.folder("P-7").exists()
    assert cli(["--data-dir", str(tmp_path), "show", "P-7"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_outcomes_typed_in_are_validated_stored_atomically_and_listed(tmp_path, capsys):
    store = ProfileStore(tmp_path)
    store.load_or_create("P-8", alias="Heron")
    base = ["--data-dir", str(tmp_path), "outcome", "P-8"]
    assert cli([*base, "walk_6min_m", "--value", "445", "--date", "2026-10-01", "--phase", "pre"]) == 0
    assert json.loads(capsys.readouterr().out)["value"] == 445.0
    answers = "3 4 2 4 3 4 3 3 4 3".split()
    assert cli([*base, "sus", "--items", *answers, "--date", "2026-11-02", "--phase", "post"]) == 0
    assert json.loads(capsys.readouterr().out)["value"] == 82.5
    profile = store.load("P-8")
    assert [(e["instrument"], e["phase"]) for e in profile.outcomes] == [("walk_6min_m", "pre"), ("sus", "post")]
    assert (store.folder("P-8") / "profile.yaml.previous").exists()       # written by the atomic save
    assert profile.history[-1]["what"] == "outcome.sus"
    assert cli([*base, "--list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert listed == ["2026-10-01\tpre\twalk_6min_m\t445 m\t6-minute walk test",
                      "2026-11-02\tpost\tsus\t82.5\tSystem Usability Scale"]


@pytest.mark.parametrize("arguments,message", [
    (["walk_6min_m", "--value", "-3"], "runs 0-1200 m"),
    (["pain_vas_cm", "--value", "12", "--phase", "post"], "runs 0-10 cm"),
    (["sus", "--items", "3", "4"], "has 10 items; 2 were given"),
    (["sus", "--items", *["5"] * 10], "item 1 is 5; answers run 0-4"),
    (["pdi", "--value", "20", "--date", "01.10.2026"], "write it as YYYY-MM-DD"),
    (["grip_kg", "--value", "30"], "unknown instrument 'grip_kg'"),
    (["walk_6min_m", "--items", "300"], "is one measured value: give the value"),
    (["walk_6min_m"], "give the score with --value V"),
    ([], "name the instrument"),
    (["pdi", "--value", "3", "--list"], "--list shows the outcomes"),
])
def test_bad_outcomes_exit_2_naming_the_fix_and_leave_the_profile_alone(tmp_path, capsys, arguments, message):
    store = ProfileStore(tmp_path)
    store.load_or_create("P-9")
    before = store.path("P-9").read_text()
    assert cli(["--data-dir", str(tmp_path), "outcome", "P-9", *arguments]) == 2
    assert message in capsys.readouterr().err
    assert store.path("P-9").read_text() == before


def test_an_outcome_for_a_patient_who_does_not_exist_is_refused(tmp_path, capsys):
    assert cli(["--data-dir", str(tmp_path), "outcome", "P-404", "pdi", "--value", "20"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "patients" / "P-404").exists()


def test_value_and_items_together_are_refused_by_the_parser(tmp_path, capsys):
    with pytest.raises(SystemExit) as stopped:
        cli(["--data-dir", str(tmp_path), "outcome", "P-9", "sus", "--value", "80", "--items", "3"])
    assert stopped.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


def test_cohort_then_study_prints_the_key_figures_as_json_and_writes_the_report(tmp_path, capsys):
    data = ["--data-dir", str(tmp_path)]
    assert cli([*data, "cohort", "--patients", "4", "--weeks", "3", "--seed", "5"]) == 0
    ids = capsys.readouterr().out.split()
    assert ids == ["C-01", "C-02", "C-03", "C-04"]
    assert cli([*data, "cohort", "--patients", "4"]) == 2                  # never over existing patients
    assert "exist already" in capsys.readouterr().err
    out = tmp_path / "study.html"
    assert cli([*data, "study", *ids, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    figures = json.loads(captured.out)
    assert figures["report"] == str(out) and figures["patients"] == ids
    walking = figures["measures"]["walking_speed_kmh"]
    assert [w["week"] for w in walking["weeks"]] == [1, 2, 3] and walking["weeks"][0]["n"] == 4
    assert walking["mixed_model"]["df"] == [2, 6]                          # (n-1)(k-1) for 4 patients, 3 weeks
    assert set(figures["outcomes"]) == {"walk_6min_m", "pdi", "pain_vas_cm"}
    assert "study" in captured.err                                          # the tqdm bar
    text = out.read_text()
    assert "Group analysis: 4 patients" in text and text.count("<img") >= 4
    assert yaml.safe_load(ProfileStore(tmp_path).path("C-01").read_text())["alias"] == "Sailor"


def test_a_study_of_an_unknown_or_repeated_patient_is_refused(tmp_path, capsys):
    store = ProfileStore(tmp_path)
    store.load_or_create("P-1")
    assert cli(["--data-dir", str(tmp_path), "study", "P-1", "P-2", "--out", str(tmp_path / "s.html")]) == 2
    assert "P-2" in capsys.readouterr().err
    assert cli(["--data-dir", str(tmp_path), "study", "P-1", "P-1", "--out", str(tmp_path / "s.html")]) == 2
    assert "named twice" in capsys.readouterr().err


def test_report_export_and_study_complete_a_cut_off_session_before_reading(tmp_path, monkeypatch, capsys):
    import profiles.__main__ as main_module

    store = ProfileStore(tmp_path)
    make_history(store)
    completed = []
    monkeypatch.setattr(main_module, "recover_sessions", lambda folder: completed.append(folder) or [])
    data = ["--data-dir", str(tmp_path)]
    assert cli([*data, "report", "P-7", "--out", str(tmp_path / "r.html")]) == 0
    assert cli([*data, "export", "P-7", str(tmp_path / "P-7.zip")]) == 0
    assert cli([*data, "study", "P-7", "--out", str(tmp_path / "s.html")]) == 0
    assert completed == [store.folder("P-7") / "sessions"] * 3
