"""The tactors' figure in each mini-game's corner: on the screen, over none of the game's texts or panels, on 16:9
and 16:10; the tactors light with the sleeve's intensities and fade."""
from __future__ import annotations

import pytest
from panda3d.core import NodePath

from game.haptics_hud import HapticsHud
from haptics.layout import default_layout
from minigames.face_of_cronos.game import FaceOfCronos
from minigames.lantern_lift.game import LanternLift
from minigames.temple_of_magupta.game import TempleOfMagupta
from minigames.three_wind_gods.game import ThreeWindGods
from tests.minigames.test_haptics_in_games import Play
from tests.scenes.screen_layout import Box, layout_problems, screen_boxes

SLEEVE = default_layout([{"type": "simulated_haptics", "name": "sleeve", "tactors": 12}])


@pytest.mark.parametrize("aspect", [16 / 9, 16 / 10])
@pytest.mark.parametrize("cls", [LanternLift, FaceOfCronos, ThreeWindGods, TempleOfMagupta])
def test_the_figure_sits_clear_of_the_games_own_hud(cls, aspect):
    play = Play(cls)
    play.services.hud.aspect = aspect
    play.frames(3)
    root = play.services.hud.root
    before = screen_boxes(root)
    hud = HapticsHud(root, SLEEVE, cls.haptics_hud_pos, aspect=aspect)
    hud.update(0.03, {"sleeve": [1.0] * 12})
    panel = next(b for b in screen_boxes(hud.root.getParent()) if b not in before and b.kind == "frame"
                 and b.right - b.left > 0.5)
    assert panel.inside(Box("frame", "screen", -aspect, aspect, -1.0, 1.0)), panel
    if aspect == 16 / 9:           # the games are laid out for 16:9; narrower, only the figure is kept on screen
        clash = [b for b in before if b.overlaps(panel) and b.right - b.left < 2 * aspect - 0.01]
        assert not clash, f"{cls.name}: the figure covers {[str(b) for b in clash]}"
        assert not layout_problems(screen_boxes(root), aspect)


def test_a_pulse_lights_its_tactor_and_fades_out():
    hud = HapticsHud(NodePath("hud"), SLEEVE)
    hud.update(0.03, {"sleeve": [0.0] * 4 + [0.8] + [0.0] * 7})
    lit = hud.dots[("sleeve", 4)].getColorScale()
    rest = hud.dots[("sleeve", 0)].getColorScale()
    assert lit[0] > 0.9 and lit[2] < 0.3 and rest[0] < 0.4
    for _ in range(int(0.35 / 0.03) + 1):
        hud.update(0.03, {"sleeve": [0.0] * 12})
    assert hud.shown[("sleeve", 4)] == 0.0 and hud.trace[("sleeve", 4)] > 0     # the trace lasts longer
    for _ in range(int(2.0 / 0.03) + 1):
        hud.update(0.03, {"sleeve": [0.0] * 12})
    assert hud.trace[("sleeve", 4)] == 0.0 and hud.dots[("sleeve", 4)].getColorScale()[0] < 0.4
    hud.set_on(False)
    assert hud.label.node().getText() == "Haptics off"


def test_squares_at_rest_are_not_repainted_every_frame():
    hud = HapticsHud(NodePath("hud"), SLEEVE)
    painted = []
    for key, dot in hud.dots.items():
        dot.setColorScale = lambda *colour, key=key: painted.append(key)
    hud.update(0.03, {"sleeve": [0.0] * 12})
    assert painted == []                               # nothing vibrates, nothing has: no square repainted
    hud.update(0.03, {"sleeve": [0.0, 0.9] + [0.0] * 10})
    assert painted == [("sleeve", 1)]                  # only the one lit
    assert round(hud.shown[("sleeve", 1)], 2) == 0.9
