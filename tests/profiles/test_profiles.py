"""Profiles: baseline rules, goals, corrupt and future files. (Reports: test_report.py; the CLI: test_cli.py.)"""

import pytest
import yaml

from profiles.errors import ProfileError
from profiles.profile import Profile
from profiles.store import ProfileStore


def test_baselines_move_only_beyond_the_minimum_difference_and_every_change_is_logged():
    profile = Profile.new("P-1")
    assert profile.update_baseline("cervical_rotation_deg", 60.0, why="first")          # none yet: set
    assert not profile.update_baseline("cervical_rotation_deg", 80.0, why="a good day")  # 20 deg < 21
    assert profile.update_baseline("cervical_rotation_deg", 82.0, why="real progress")
    profile.min_difference["cervical_rotation_deg"] = 5.0                                # therapist's choice
    assert profile.update_baseline("cervical_rotation_deg", 88.0, why="with a finer threshold")
    whats = [h["what"] for h in profile.history]
    assert whats.count("baseline.cervical_rotation_deg") == 3
    assert profile.history[-1]["old"] == 82.0 and profile.history[-1]["new"] == 88.0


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
