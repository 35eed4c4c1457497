"""Starting the game: without a display, with a bad patient ID, with a corrupt or newer profile."""

import json

import pytest

from tests.conftest import run_game


def test_without_a_display_it_says_to_use_headless(tmp_path):
    result = run_game("--data-dir", str(tmp_path), env_extra={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--headless" in lines[0]


def test_a_bad_patient_id_is_a_clear_error(tmp_path):
    result = run_game("--headless", "--patient", "../x", "--data-dir", str(tmp_path))
    assert result.returncode == 2 and "pseudonym" in result.stderr


@pytest.mark.parametrize("content,problem", [("schema: 1\ncounts: [broken\n", ".previous"),
                                             ("schema: 9\npatient: demo\n", "newer Magupta")])
def test_a_corrupt_or_newer_profile_is_refused_and_kept(tmp_path, content, problem):
    patient = tmp_path / "patients" / "demo"
    patient.mkdir(parents=True)
    (patient / "profile.yaml").write_text(content)
    result = run_game("--headless", "--autoplay", "--data-dir", str(tmp_path), "--seconds", "20")
    assert result.returncode == 2
    assert "profile.yaml" in result.stderr and problem in result.stderr
    assert (patient / "profile.yaml").read_text() == content


@pytest.mark.autoplay
def test_seconds_counts_game_time_with_autoplay(tmp_path):
    """A scripted run's budget is game time on its stepped clock: a slow machine plays the same run, slower."""
    result = run_game("--headless", "--autoplay", "--data-dir", str(tmp_path), "--seconds", "3")
    assert result.returncode == 0, result.stderr[-2000:]
    session = next((tmp_path / "patients" / "demo" / "sessions").iterdir())
    events = [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]
    stopped = next(e for e in events if e["kind"] == "stopped")
    assert 3.0 < stopped["game_s"] < 3.1 and abs(stopped["t_s"] - stopped["game_s"]) < 0.1
