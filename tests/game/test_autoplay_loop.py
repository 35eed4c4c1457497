"""``--autoplay-loop``: back on the ship with everything visited, the scripted patient starts the tour again
instead of quitting (the soak benchmark plays it for an hour); without it the tour ends as before."""
from types import SimpleNamespace

from game.autoplay import Director


class Menu:
    def __init__(self, keys: list[str]) -> None:
        self.keys, self.index = keys, 0

    def index_of(self, key: str) -> int:
        return self.keys.index(key)


class FakeApp:
    """The ship at the end of a tour: every mini-game played, inventory, progress and configure visited."""

    def __init__(self) -> None:
        self.minigames = {"lantern_lift": None, "three_wind_gods": None}
        self.scene = SimpleNamespace(name="ship", menu=Menu(["island", "inventory", "progress", "configure"]))
        self.injected: list[str] = []
        self.controls = SimpleNamespace(inject=self.injected.append)
        self.events: list[tuple[str, dict]] = []
        self.session = SimpleNamespace(event=lambda kind, **fields: self.events.append((kind, fields)))
        self.quit_called = False
        self.game_s = 330.0

    def screenshot(self, tag: str) -> str:
        return f"ship-{tag}.png"

    def run_seconds(self) -> float:
        return self.game_s

    def quit(self) -> None:
        self.quit_called = True


def at_the_end_of_a_tour(loop: bool) -> tuple[Director, FakeApp]:
    app = FakeApp()
    director = Director(app, loop=loop)
    director.update(1 / 30)                       # the ship is entered (its 5th visit of the tour)
    director.todo = []
    director.visits.update(ship=5, island=4, minigame=2, results=2, inventory=1, progress=1, configure=1,
                           calibration=1)
    for _ in range(director.dwell + 2):
        director.update(1 / 30)
    return director, app


def test_without_loop_the_tour_ends_on_the_ship():
    director, app = at_the_end_of_a_tour(loop=False)
    assert app.quit_called and director.round == 1
    assert not [e for e in app.events if e[0] == "autoplay_round"]


def test_with_loop_the_tour_starts_again_and_the_round_is_logged():
    director, app = at_the_end_of_a_tour(loop=True)
    assert not app.quit_called
    assert director.round == 2 and director.todo == ["lantern_lift", "three_wind_gods"]
    assert director.visits == {"ship": 1}         # the new round sees every scene for the first time again
    assert app.events[0] == ("autoplay_round", {"round": 1, "game_s": 330.0})
    assert app.injected[-1] == "select"           # the island is the first menu entry: Enter, off on the tour
