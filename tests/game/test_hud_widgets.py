"""A scene's HUD leaves nothing behind: its DirectGUI widgets are destroyed with it, not only unparented."""
import gc
import weakref

from direct.gui.DirectGuiBase import DirectGuiWidget
from panda3d.core import NodePath

from game.hud import Hud


class _Scene:
    """Stands for a scene: its menu's buttons call back into it."""

    def __init__(self, root: NodePath) -> None:
        self.hud = Hud(root, aspect=16 / 9)
        self.menu = self.hud.menu([("again", "Play again"), ("ship", "Back to the ship")], on_select=self.chosen)
        self.hud.panel(-1, 1, -0.5, 0.5)
        self.hud.bar((0.0, 0.0), (0.1, 0.5))

    def chosen(self, key: str) -> None:
        self.last = key


def test_clearing_the_hud_destroys_its_widgets_and_frees_the_scene():
    root = NodePath("aspect2d")
    before = set(DirectGuiWidget.guiDict)
    scene = _Scene(root)
    assert len(set(DirectGuiWidget.guiDict) - before) >= 4
    alive = weakref.ref(scene)
    scene.hud.clear()
    del scene
    gc.collect()
    assert set(DirectGuiWidget.guiDict) - before == set()
    assert alive() is None, "the menu's buttons kept the scene alive"


def test_a_destroyed_menu_takes_only_its_own_buttons():
    root = NodePath("aspect2d")
    hud = Hud(root, aspect=4 / 3)
    keep = hud.menu([("a", "A")])
    gone = hud.menu([("b", "B"), ("c", "C")])
    gone.destroy()
    assert all(not button.isEmpty() for button in keep.buttons)
    assert all(button.guiId in DirectGuiWidget.guiDict for button in keep.buttons)
    assert not any(button.guiId in DirectGuiWidget.guiDict for button in gone.buttons)
    hud.clear()
