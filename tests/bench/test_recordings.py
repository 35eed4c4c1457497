"""The benchmarks find the real recordings through MAGUPTA_RECORDINGS, and say so when they are not given."""
from bench import RECORDINGS_SKIPPED, recordings_mocap
from bench.tracking import real_recordings

SKIPPED = {"skipped": "set MAGUPTA_RECORDINGS to a folder of recordings"}


def test_without_the_variable_the_real_recordings_are_skipped(monkeypatch):
    monkeypatch.delenv("MAGUPTA_RECORDINGS", raising=False)
    assert recordings_mocap() is None
    assert real_recordings() == SKIPPED == RECORDINGS_SKIPPED


def test_a_missing_folder_is_skipped_too(monkeypatch, tmp_path):
    monkeypatch.setenv("MAGUPTA_RECORDINGS", str(tmp_path / "nowhere"))
    assert real_recordings() == SKIPPED
    monkeypatch.setenv("MAGUPTA_RECORDINGS", str(tmp_path))          # there, but without mocap/
    assert real_recordings() == SKIPPED


def test_the_mocap_folder_under_the_variable_is_used(monkeypatch, tmp_path):
    (tmp_path / "mocap").mkdir()
    monkeypatch.setenv("MAGUPTA_RECORDINGS", str(tmp_path))
    assert recordings_mocap() == tmp_path / "mocap"
    assert real_recordings() == {}           # a folder with none of the recordings: nothing to compare
