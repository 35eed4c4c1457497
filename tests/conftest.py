"""Shared test helpers. Tests never need a display, hardware or network beyond loopback."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"

# The haptic outputs of every test (and of the games they start) look for `python -m haptics stop` in a folder of
# their own: a stop flag left on this machine must not silence the tests, and a test's flag must not reach a user.
os.environ.setdefault("MAGUPTA_HAPTICS_RUN_DIR", tempfile.mkdtemp(prefix="magupta-haptics-tests-"))


def run_game(*args: str, timeout_s: float = 1800, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``main.py`` in a fresh process (Panda3D allows one ShowBase per process). ``timeout_s`` only catches
    a hung process; a scripted run's own budget is ``--seconds`` of game time."""
    env = dict(os.environ, **(env_extra or {}))
    return subprocess.run([sys.executable, str(ROOT / "main.py"), *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout_s)


def fake_distribution(root: Path, name: str, entry_points: str, package: str = "", source: str = "") -> None:
    """An installed-looking distribution under ``root`` (put ``root`` on sys.path to activate it)."""
    if package:
        (root / package).mkdir()
        (root / package / "__init__.py").write_text(source)
    dist = root / f"{name.replace('-', '_')}-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(entry_points)


#: Game seconds a scripted run may last before it is stopped: a stall guard on the stepped clock, not a speed test
#: (the whole tour is about 330 game seconds, whatever the machine's speed).
AUTOPLAY_BUDGET_GAME_S = "900"


@dataclass
class AutoplayRun:
    """The outputs of one headless scripted run: its process result, screenshots and data folder."""
    result: subprocess.CompletedProcess
    shots: Path
    data: Path

    def events(self) -> list[dict]:
        session = next((self.data / "patients" / "demo" / "sessions").iterdir())
        return [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]


@pytest.fixture(scope="session")
def full_autoplay(tmp_path_factory) -> AutoplayRun:
    """The whole tour on the default rig, run once for every test that checks it (mark them ``autoplay``: xdist
    keeps a file on one worker, so the run is not repeated)."""
    root = tmp_path_factory.mktemp("autoplay")
    shots, data = root / "shots", root / "data"
    result = run_game("--headless", "--autoplay", "--screenshots", str(shots), "--data-dir", str(data),
                      "--seconds", AUTOPLAY_BUDGET_GAME_S, timeout_s=3600)
    return AutoplayRun(result, shots, data)


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not present: {SHARED_DATA} (a fresh clone has no ../shared)")
    return SHARED_DATA
