"""The scripted patient's watchdog: a run that makes no progress in game time is stopped and says where."""
from types import SimpleNamespace

from game.autoplay import STALL_S, Director


class FakeApp:
    """Just what the director touches: a scene that never changes, controls, screenshots, the session log."""

    def __init__(self) -> None:
        self.minigames: dict = {}
        self.scene = SimpleNamespace(name="progress")
        self.injected: list[str] = []
        self.controls = SimpleNamespace(inject=self.injected.append)
        self.events: list[tuple[str, dict]] = []
        self.session = SimpleNamespace(event=lambda kind, **fields: self.events.append((kind, fields)))
        self.quit_called = False

    def screenshot(self, tag: str) -> str:
        return f"{self.scene.name}-{tag}.png"

    def quit(self) -> None:
        self.quit_called = True


def run_for(director: Director, app: FakeApp, game_s: float, dt_s: float = 1 / 30) -> float:
    """Step the director until it quits or ``game_s`` passes; returns the game time when it stopped."""
    t_s = 0.0
    while t_s < game_s and not app.quit_called:
        director.update(dt_s)
        t_s += dt_s
    return t_s


def test_a_scene_that_never_changes_is_a_stall_after_stall_s_of_game_time():
    app = FakeApp()
    stopped_at_s = run_for(Director(app), app, game_s=STALL_S * 2)
    assert app.quit_called
    assert STALL_S < stopped_at_s < STALL_S + 1.0
    kind, fields = app.events[-1]
    assert kind == "stalled" and fields["scene"] == "progress"


def test_a_scene_that_moves_on_is_no_stall():
    app = FakeApp()
    director = Director(app)
    for _ in range(4):
        app.scene = SimpleNamespace(name="progress")         # a new scene object: progress
        run_for(director, app, game_s=STALL_S * 0.9)
    assert not app.quit_called and not [e for e in app.events if e[0] == "stalled"]
