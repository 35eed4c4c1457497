"""A newcomer's path: copy the example into a new folder under another name and play it headless."""
import json
import shutil

import pytest

from game.discovery import BUILTIN_DIR
from tests.conftest import AUTOPLAY_BUDGET_GAME_S, run_game


@pytest.mark.autoplay
def test_a_copied_example_plays_headless(tmp_path):
    games = tmp_path / "my_games"
    shutil.copytree(BUILTIN_DIR / "lantern_lift", games / "torch_raise")
    source = (games / "torch_raise" / "game.py").read_text()
    (games / "torch_raise" / "game.py").write_text(source.replace('name = "Lantern Lift"', 'name = "Torch Raise"'))
    shots, data = tmp_path / "shots", tmp_path / "data"
    result = run_game("--headless", "--autoplay", "--minigames-dir", str(games), "--play", "torch_raise",
                      "--screenshots", str(shots), "--data-dir", str(data), "--seconds", AUTOPLAY_BUDGET_GAME_S)
    assert result.returncode == 0, result.stderr[-3000:]
    assert any(p.name.startswith("minigame_torch_raise-end") for p in shots.glob("*.png"))
    session = next((data / "patients" / "demo" / "sessions").iterdir())
    events = [json.loads(line) for line in (session / "events.jsonl").read_text().splitlines()]
    ends = [e for e in events if e["kind"] == "minigame_end"]
    assert [e["game"] for e in ends] == ["torch_raise"]
    assert ends[0]["success"] is True
    reaches = [e for e in events if e["kind"] == "movement" and e["game"] == "torch_raise"]
    assert len(reaches) == 6 and all(r["peak_height_m"] > 1.85 for r in reaches)
