"""Mini-games are found in folders and entry points; broken ones are skipped with a notice naming the file."""
import shutil
import sys
import textwrap

from game.discovery import BUILTIN_DIR, discover
from tests.conftest import fake_distribution

GOOD = """
from game.minigame_api import MiniGame, Parameter

class Good(MiniGame):
    name = "{name}"
    description = "d"
    rationale = "r"
    signals = ("gait.speed_kmh",)
    parameters = {{"laps": Parameter(int, 3, "Laps", range=(1, 9))}}

    def update(self, dt_s):
        self.finish(True)

minigame = Good
"""


def make_game(root, folder, source):
    path = root / folder
    path.mkdir(parents=True)
    (path / "__init__.py").write_text(textwrap.dedent(source))
    return path


def test_the_builtin_example_is_found():
    report = discover([BUILTIN_DIR], use_entry_points=False)
    assert "lantern_lift" in report.games
    assert report.notices == []


def test_a_new_folder_is_discovered(tmp_path):
    make_game(tmp_path, "walk_on", GOOD.format(name="Walk on"))
    report = discover([tmp_path], use_entry_points=False)
    assert report.games["walk_on"].cls.name == "Walk on"


def test_the_example_copied_under_another_name_is_its_own_game(tmp_path):
    shutil.copytree(BUILTIN_DIR / "lantern_lift", tmp_path / "torch_raise")
    report = discover([BUILTIN_DIR, tmp_path], use_entry_points=False)
    assert {"lantern_lift", "torch_raise"} <= set(report.games)
    assert report.games["torch_raise"].cls is not report.games["lantern_lift"].cls


def test_broken_games_are_skipped_and_the_rest_still_load(tmp_path):
    make_game(tmp_path, "a_good", GOOD.format(name="Good"))
    make_game(tmp_path, "syntax", "def broken(:\n")
    make_game(tmp_path, "raises", "raise RuntimeError('boom')\n")
    make_game(tmp_path, "no_attr", "x = 1\n")
    make_game(tmp_path, "bad_signal", GOOD.format(name="S").replace("gait.speed_kmh", "gait.sped_kmh"))
    make_game(tmp_path, "bad_param", GOOD.format(name="P").replace("3, \"Laps\"", "30, \"Laps\""))
    make_game(tmp_path, "no_name", GOOD.format(name=""))
    (tmp_path / "not_a_game").mkdir()
    report = discover([tmp_path], use_entry_points=False)
    assert list(report.games) == ["a_good"]
    text = "\n".join(report.notices)
    for folder in ("syntax", "raises", "no_attr", "bad_signal", "bad_param", "no_name", "not_a_game"):
        assert str(tmp_path / folder) in text, folder
    assert "SyntaxError" in text and "RuntimeError: boom" in text and "minigame = " in text
    assert "gait.sped_kmh" in text and "outside range" in text


def test_a_missing_folder_is_a_notice(tmp_path):
    report = discover([tmp_path / "nowhere"], use_entry_points=False)
    assert report.games == {} and "does not exist" in report.notices[0]


def test_entry_points_add_games_and_broken_ones_are_skipped(tmp_path, monkeypatch):
    fake_distribution(tmp_path, "kite-game", "[magupta.minigames]\nkite = kite_game:Good\n"
                      "ghost = kite_game_missing:Nothing\n", "kite_game", textwrap.dedent(GOOD.format(name="Kite")))
    monkeypatch.syspath_prepend(str(tmp_path))
    report = discover([BUILTIN_DIR])
    assert report.games["kite"].cls.name == "Kite"
    assert report.games["kite"].origin == "entry point kite"
    assert any("ghost" in n and "ModuleNotFoundError" in n for n in report.notices)
    sys.modules.pop("kite_game", None)
