import os
import stat

import pytest

from durable import atomic
from durable.atomic import atomic_write_text
from profiles.datadir import ensure_patient_dir, validate_patient_id
from profiles.errors import ProfileError
from profiles.store import load_mapping, save_mapping


def test_write_keeps_the_previous_version_and_private_modes(tmp_path):
    path = tmp_path / "p" / "inventory.yaml"
    atomic_write_text(path, "one\n")
    atomic_write_text(path, "two\n")
    assert path.read_text() == "two\n"
    assert path.with_name("inventory.yaml.previous").read_text() == "one\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700


def test_a_failed_write_leaves_the_old_file_whole(tmp_path, monkeypatch):
    path = tmp_path / "inventory.yaml"
    atomic_write_text(path, "safe\n")

    def crash(*_):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", crash)
    with pytest.raises(OSError):
        atomic_write_text(path, "half-written\n")
    assert path.read_text() == "safe\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_corrupt_files_are_refused_and_never_overwritten(tmp_path):
    path = tmp_path / "inventory.yaml"
    path.write_text("counts: {shell: [\n")
    with pytest.raises(ProfileError) as error:
        load_mapping(path)
    assert str(path) in str(error.value) and ".previous" in str(error.value)
    assert path.read_text() == "counts: {shell: [\n"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ProfileError):
        load_mapping(path)
    path.write_text("- a list\n")
    with pytest.raises(ProfileError, match="not a mapping"):
        load_mapping(path)


def test_store_round_trip_and_missing_is_empty(tmp_path):
    assert load_mapping(tmp_path / "none.yaml") == {}
    save_mapping(tmp_path / "s.yaml", {"lantern_lift": {"lanterns": 8}})
    assert load_mapping(tmp_path / "s.yaml") == {"lantern_lift": {"lanterns": 8}}


@pytest.mark.parametrize("bad", ["", "../etc", "a/b", "x" * 65, "-start", "Jane Doe"])
def test_patient_ids_must_be_safe_pseudonyms(bad):
    with pytest.raises(ValueError, match="pseudonym"):
        validate_patient_id(bad)


def test_patient_folder_is_private(tmp_path):
    folder = ensure_patient_dir(tmp_path, "P-0042")
    assert folder == tmp_path / "patients" / "P-0042"
    assert stat.S_IMODE(os.stat(folder).st_mode) == 0o700
