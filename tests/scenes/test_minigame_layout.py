"""Every built-in mini-game's screen is readable while it is played: at the start, and after some seconds of play
with the body moving, on 16:9 screens (1024x576, 1920x1080) and on the narrower 16:10 and 4:3 projectors, where the
app fits the whole 2D layer to the screen's width (`game.screen_fit`; issue 23, item 10). The host is the real
`scenes.minigame_scene.MiniGameScene` without a window; the body is a scripted sweep of every signal the game reads
(a hand rising, the head turning, walking), so bars, scales and counters show values, not zeros."""
from __future__ import annotations

import math

import pytest
from panda3d.core import NodePath

from game.screen_fit import fit_2d_layer
from scenes.minigame_scene import MiniGameScene
from tests.scenes.screen_layout import layout_problems, scene_services, screen_boxes

ASPECTS = {"16:9": 16 / 9, "16:10": 16 / 10, "4:3": 4 / 3}
GAMES = ("face_of_cronos", "lantern_lift", "temple_of_magupta", "three_wind_gods")


def _signals(t_s: float) -> dict[str, float]:
    """A body in motion at ``t_s``: each value sweeps its whole range every few seconds."""
    wave = math.sin(2 * math.pi * t_s / 4.0)
    return {"gait.speed_kmh": 3.0 + wave, "reach.left.height_m": 1.4 + 0.6 * wave,
            "reach.right.height_m": 1.4 - 0.6 * wave, "head.flexion_deg": 50 * wave,
            "head.rotation_deg": 70 * wave, "head.lateral_deg": 30 * wave, "emg.trapezius_left.rms_uv": 20 + 10 * wave,
            "emg.trapezius_right.rms_uv": 20 - 10 * wave}


def _problems(screen: NodePath, aspect: float) -> list[str]:
    """The layout's problems in its own (16:9) units, the notices' band included, and whatever of it falls off the
    real screen (``aspect`` wide) once fitted."""
    layer = screen.find("fitted-2d")
    design_aspect = max(aspect, 16 / 9)
    off = [p for p in layout_problems(screen_boxes(screen), aspect) if p.startswith("off the screen")]
    return layout_problems(screen_boxes(layer), design_aspect) + off


@pytest.mark.parametrize("aspect", list(ASPECTS.values()), ids=list(ASPECTS))
@pytest.mark.parametrize("game", GAMES)
def test_the_game_is_readable_while_played(game, aspect):
    screen = NodePath("aspect2d")                       # the window's 2D root, as wide as the screen
    layer, design_aspect = fit_2d_layer(screen, aspect)
    services = scene_services(design_aspect, aspect2d=layer)
    services.audio.play_at = lambda name, node=None, **_: services.audio.play(name)     # the games' 3D sounds
    services.audio.tone = lambda *_, **__: None
    clock = {"t": 0.0}
    services.bus.clock = lambda: clock["t"]

    def feed() -> None:
        for name, value in _signals(clock["t"]).items():
            services.bus.publish(name, value)
    feed()
    scene = MiniGameScene(services)
    scene.enter(game=game)
    try:
        assert not _problems(screen, aspect), f"{game} at the start: " + "\n  ".join(_problems(screen, aspect))
        for _ in range(8 * 30):                      # eight game seconds on the stepped clock
            clock["t"] += 1 / 30
            feed()
            services.controls.begin_frame()
            scene.update(1 / 30)
        problems = _problems(screen, aspect)
        assert not problems, f"{game} after 8 s: " + "\n  ".join(problems)
    finally:
        scene.exit()


def test_a_lost_sensor_is_named_for_people_and_fits_its_panel():
    """Both EMG channels lost in Face of Cronos: the middle panel names them as the catalogue does, wrapped inside
    the panel and the screen (their bus names side by side ran off both edges)."""
    aspect = 16 / 9
    screen = NodePath("aspect2d")
    layer, design_aspect = fit_2d_layer(screen, aspect)
    services = scene_services(design_aspect, aspect2d=layer)
    services.audio.play_at = lambda name, node=None, **_: services.audio.play(name)
    services.audio.tone = lambda *_, **__: None
    clock = {"t": 0.0}
    services.bus.clock = lambda: clock["t"]
    scene = MiniGameScene(services)
    for name, value in _signals(0.0).items():
        services.bus.publish(name, value)
    scene.enter(game="face_of_cronos")
    try:
        for _ in range(10 * 30):                     # the EMG stops; the reach goes on
            clock["t"] += 1 / 30
            for name, value in _signals(clock["t"]).items():
                if not name.startswith("emg."):
                    services.bus.publish(name, value)
            services.controls.begin_frame()
            scene.update(1 / 30)
        shown = scene.status.getText()
        assert shown.startswith("Sensor lost: left upper trapezius EMG, right upper trapezius EMG"), shown
        assert not scene.status_panel.isHidden()
        problems = _problems(screen, aspect)
        assert not problems, "\n  ".join(problems)
    finally:
        scene.exit()
