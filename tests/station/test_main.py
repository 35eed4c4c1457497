"""python -m station reset-secret prints a new secret once."""
from __future__ import annotations

from pathlib import Path

import pytest

from station.__main__ import main
from station.auth import check_secret, ensure_secret


def test_reset_secret_prints_the_new_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    old = ensure_secret(tmp_path)
    assert main(["reset-secret", "--data-dir", str(tmp_path)]) == 0
    new = capsys.readouterr().out.split("keep it): ")[1].split()[0]
    assert check_secret(tmp_path, new) and old and not check_secret(tmp_path, old)
