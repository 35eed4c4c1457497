"""Every haptics test (and doctest run from here) gets a run folder of its own: an emergency-stop flag left on
this machine by ``python -m haptics stop`` must not silence the tests, nor a test's flag a running game."""
import pytest

from haptics.safety import RUN_DIR_ENV


@pytest.fixture(autouse=True)
def private_run_dir(tmp_path, monkeypatch):
    folder = tmp_path / "haptics-run"
    monkeypatch.setenv(RUN_DIR_ENV, str(folder))
    return folder
