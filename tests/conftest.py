"""Shared test helpers. Tests never need a display, hardware or network beyond loopback."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"


def run_game(*args: str, timeout_s: float = 600, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``main.py`` in a fresh process (Panda3D allows one ShowBase per process)."""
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


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not present: {SHARED_DATA} (a fresh clone has no ../shared)")
    return SHARED_DATA
