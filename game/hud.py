"""HUD widgets sized for a projector: big text, high contrast, menus for keys and mouse, bars.

Coordinates are Panda3D's ``aspect2d``: y runs from -1 (bottom) to +1 (top), x from -aspect to +aspect.
The screen is 2 units high, so a text scale of 0.065 is about 3 % of the screen height: nothing a patient
must read is smaller than :data:`MIN_TEXT`.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from direct.gui.DirectGui import DGG, DirectButton, DirectFrame
from direct.gui.OnscreenText import OnscreenText
from panda3d.core import NodePath, TextNode

MIN_TEXT = 0.065      # ~3.3 % of the screen height
BODY_TEXT = 0.075
TITLE_TEXT = 0.13
WHITE = (1, 1, 1, 1)
YELLOW = (1, 0.9, 0.25, 1)
GREY = (0.72, 0.72, 0.72, 1)
PANEL = (0.02, 0.04, 0.08, 0.78)
HIGHLIGHT = (0.95, 0.72, 0.1, 1)
BUTTON = (0.12, 0.2, 0.32, 0.92)
RED, AMBER, GREEN = (0.9, 0.2, 0.15, 1), (0.95, 0.75, 0.1, 1), (0.2, 0.8, 0.3, 1)
_ALIGN = {"left": TextNode.ALeft, "center": TextNode.ACenter, "right": TextNode.ARight}


class Text(OnscreenText):
    """OnscreenText that rebuilds its glyphs only when the text really changes: HUDs set their counters
    every frame, and regenerating unchanged text is the costliest thing they would do."""

    def setText(self, text: str) -> None:
        if text != getattr(self, "_shown_text", None):
            self._shown_text = text
            super().setText(text)


class Hud:
    """Widgets on one 2D layer; ``clear()`` removes them all (a scene's exit)."""

    def __init__(self, parent: NodePath, aspect: float) -> None:
        self.root = parent.attachNewNode("hud")
        self.aspect = aspect

    def text(self, text: str, pos: tuple[float, float], scale: float = BODY_TEXT, fg=WHITE, align: str = "center",
             wordwrap: float | None = None, parent: NodePath | None = None) -> OnscreenText:
        return Text(text=text, pos=pos, scale=max(scale, MIN_TEXT), fg=fg, shadow=(0, 0, 0, 1),
                            align=_ALIGN[align], wordwrap=wordwrap, parent=parent or self.root, mayChange=True)

    def title(self, text: str, y: float = 0.84) -> OnscreenText:
        self.panel(-self.aspect, self.aspect, y - 0.08, y + 0.14, colour=(0, 0, 0, 0.55))
        return self.text(text, (0, y), scale=TITLE_TEXT, fg=YELLOW)

    def panel(self, left: float, right: float, bottom: float, top: float, colour=PANEL,
              parent: NodePath | None = None) -> DirectFrame:
        frame = DirectFrame(frameColor=colour, frameSize=(left, right, bottom, top), parent=parent or self.root)
        frame.setTransparency(True)
        return frame

    def menu(self, items: Sequence[tuple[str, str]], on_select: Callable[[str], None] | None = None,
             pos: tuple[float, float] = (0.0, 0.3), width: float = 1.3, scale: float = 0.085) -> Menu:
        return Menu(self.root, items, on_select, pos, width, scale)

    def bar(self, pos: tuple[float, float], size: tuple[float, float], colour=GREEN, vertical: bool = True) -> Bar:
        return Bar(self.root, pos, size, colour, vertical)

    def clear(self) -> None:
        self.root.removeNode()


class Menu:
    """A vertical list of big buttons. Arrows move the highlight, Enter chooses; the mouse clicks.

    ``update(controls)`` returns the chosen key on the frame it is chosen (or None).
    """

    def __init__(self, parent: NodePath, items: Sequence[tuple[str, str]], on_select, pos, width, scale) -> None:
        self.keys = [k for k, _ in items]
        self.index = 0
        self.on_select = on_select
        self._clicked: str | None = None
        self.root = parent.attachNewNode("menu")
        self.root.setPos(pos[0], 0, pos[1])
        self.buttons = []
        row_height = scale * 1.75
        #: distance from the first row's centre to below the last row (to size a panel around the menu)
        self.height = row_height * 1.12 * (len(items) - 1) + row_height * 0.6
        for i, (key, label) in enumerate(items):
            button = DirectButton(
                parent=self.root, text=label, text_scale=scale, text_fg=WHITE, text_shadow=(0, 0, 0, 1),
                text_align=TextNode.ACenter, frameSize=(-width / 2, width / 2, -0.45 * row_height, 0.55 * row_height),
                frameColor=BUTTON, relief=DGG.FLAT, pos=(0, 0, -i * row_height * 1.12), pressEffect=True,
                command=self._click, extraArgs=[key])
            self.buttons.append(button)
        self._paint()

    def _click(self, key: str) -> None:
        self.index = self.keys.index(key)
        self._clicked = key

    def _paint(self) -> None:
        for i, button in enumerate(self.buttons):
            selected = i == self.index
            button["frameColor"] = HIGHLIGHT if selected else BUTTON
            button["text_fg"] = (0, 0, 0, 1) if selected else WHITE
            button.setScale(1.06 if selected else 1.0)

    def index_of(self, key: str) -> int:
        return self.keys.index(key)

    def update(self, controls) -> str | None:
        if not self.keys:
            return None
        moved = False
        if controls.consume("up"):
            self.index, moved = (self.index - 1) % len(self.keys), True
        if controls.consume("down"):
            self.index, moved = (self.index + 1) % len(self.keys), True
        if moved:
            self._paint()
        chosen = None
        if controls.consume("select"):
            chosen = self.keys[self.index]
        elif self._clicked:
            chosen, self._clicked = self._clicked, None
            self._paint()
        if chosen and self.on_select:
            self.on_select(chosen)
        return chosen

    def destroy(self) -> None:
        self.root.removeNode()


class Bar:
    """A filled bar 0..1 with an optional target line (e.g. a muscle's activity, a hand's height)."""

    def __init__(self, parent: NodePath, pos, size, colour, vertical: bool) -> None:
        self.root = parent.attachNewNode("bar")
        self.root.setPos(pos[0], 0, pos[1])
        w, h = size
        self.size, self.vertical = size, vertical
        DirectFrame(parent=self.root, frameColor=(0, 0, 0, 0.7), frameSize=(-0.012, w + 0.012, -0.012, h + 0.012))
        self.fill = DirectFrame(parent=self.root, frameColor=colour, frameSize=(0, w, 0, h))
        self.marker = DirectFrame(parent=self.root, frameColor=WHITE,
                                  frameSize=(-0.03, w + 0.03, -0.008, 0.008) if vertical
                                  else (-0.008, 0.008, -0.03, h + 0.03))
        self.marker.hide()
        self.set(0.0)

    def set(self, fraction: float, colour=None) -> None:
        fraction = min(1.0, max(0.001, fraction))
        if self.vertical:
            self.fill.setScale(1, 1, fraction)
        else:
            self.fill.setScale(fraction, 1, 1)
        if colour is not None:
            self.fill["frameColor"] = colour

    def set_marker(self, fraction: float | None) -> None:
        if fraction is None:
            self.marker.hide()
            return
        self.marker.show()
        fraction = min(1.0, max(0.0, fraction))
        if self.vertical:
            self.marker.setZ(fraction * self.size[1])
        else:
            self.marker.setX(fraction * self.size[0])
