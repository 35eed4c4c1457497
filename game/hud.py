"""HUD widgets sized for a projector: big text, high contrast, menus for keys and mouse, bars.

Coordinates are Panda3D's ``aspect2d``: y runs from -1 (bottom) to +1 (top), x from -aspect to +aspect.
The screen is 2 units high, so a text scale of 0.065 is about 3 % of the screen height: nothing a patient
must read is smaller than :data:`MIN_TEXT`.

The top of every screen is the title bar (:meth:`Hud.title`, from :data:`TITLE_BAR_BOTTOM` up): the title,
and under it the band where notices appear (:data:`NOTICE_BAND`, drawn by `game.notices.NoticeBoard`).
A scene's own content stays below :data:`CONTENT_TOP`, so a notice never covers it.

Every text goes through `game.units.on_screen`: ``"59 deg"`` is drawn ``59°``, ``"12 uV"`` ``12 µV``. The font
is the bundled DejaVu Sans Condensed (`use_game_font`): lining figures a patient reads at a glance, and the
glyphs ° µ × → that Panda3D's built-in font lacks in part.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path

from direct.gui.DirectGui import DGG, DirectButton, DirectFrame
from direct.gui.DirectGuiBase import DirectGuiWidget
from direct.gui.OnscreenText import OnscreenText
from panda3d.core import (
    CullBinManager,
    DynamicTextFont,
    Filename,
    Geom,
    GeomNode,
    GeomTriangles,
    GeomVertexData,
    GeomVertexFormat,
    GeomVertexWriter,
    NodePath,
    Point3,
    SamplerState,
    TextNode,
    TextProperties,
    TransparencyAttrib,
)

import assets
from game.body_pointer import BodyPointer, ButtonRect, PointerState
from game.units import on_screen

MIN_TEXT = 0.065      # ~3.3 % of the screen height
BODY_TEXT = 0.075
TITLE_TEXT = 0.13
NOTICE_TEXT = 0.066
TITLE_BAR_BOTTOM = 0.71          # the title bar spans from here to the top of the screen
TITLE_Y = 0.87                   # the title's baseline
NOTICE_Y = 0.745                 # a notice's baseline, under the title
NOTICE_BAND = (0.72, 0.81)       # (bottom, top) of the notices' line: inside the title bar, under the title
CONTENT_TOP = 0.70               # a scene's own texts and panels stay below this
FONT_PATH = Path(assets.__file__).parent / "fonts" / "DejaVuSansCondensed.ttf"
WHITE = (1, 1, 1, 1)
YELLOW = (1, 0.9, 0.25, 1)
GREY = (0.72, 0.72, 0.72, 1)
PANEL = (0.02, 0.04, 0.08, 0.78)
HIGHLIGHT = (0.95, 0.72, 0.1, 1)
BUTTON = (0.12, 0.2, 0.32, 0.92)
RED, AMBER, GREEN = (0.9, 0.2, 0.15, 1), (0.95, 0.75, 0.1, 1), (0.2, 0.8, 0.3, 1)
_ALIGN = {"left": TextNode.ALeft, "center": TextNode.ACenter, "right": TextNode.ARight}


@cache
def game_font() -> DynamicTextFont:
    """The game's font, loaded once (no window needed). Rendered as Panda3D renders its own font: 40 texels per
    unit, doubled and filtered down, plain linear filtering (the software renderer's mipmaps leave stray pixels)."""
    if not FONT_PATH.is_file():
        raise FileNotFoundError(f"the game's font is missing: {FONT_PATH} (restore assets/fonts/ from the checkout)")
    font = DynamicTextFont(Filename.fromOsSpecific(str(FONT_PATH)))
    font.setPixelsPerUnit(40)
    font.setScaleFactor(2)
    font.setMinfilter(SamplerState.FT_linear)
    font.setMagfilter(SamplerState.FT_linear)
    font.setLineHeight(1.05)    # DejaVu's own 1.16 spreads wrapped lines more than the layouts were made for
    return font


def use_game_font() -> DynamicTextFont:
    """Make the game's font the default of every text (HUD, buttons, 3D labels); idempotent."""
    font = game_font()
    TextProperties.setDefaultFont(font)
    DGG.setDefaultFont(font)
    return font


class Text(OnscreenText):
    """OnscreenText that rebuilds its glyphs only when the text really changes: HUDs set their counters
    every frame, and regenerating unchanged text is the costliest thing they would do. Units are drawn with
    their glyphs (`game.units.on_screen`)."""

    def setText(self, text: str) -> None:
        if text != getattr(self, "_shown_text", None):
            self._shown_text = text
            super().setText(on_screen(text))


class Hud:
    """Widgets on one 2D layer; ``clear()`` removes them all (a scene's exit)."""

    def __init__(self, parent: NodePath, aspect: float) -> None:
        use_game_font()
        self.root = parent.attachNewNode("hud")
        self.aspect = aspect

    def text(self, text: str, pos: tuple[float, float], scale: float = BODY_TEXT, fg=WHITE, align: str = "center",
             wordwrap: float | None = None, parent: NodePath | None = None) -> Text:
        label = Text(text="", pos=pos, scale=max(scale, MIN_TEXT), fg=fg, shadow=(0, 0, 0, 1),
                     align=_ALIGN[align], wordwrap=wordwrap, parent=parent or self.root, mayChange=True)
        label.setText(text)
        return label

    def title(self, text: str) -> Text:
        """The title bar: the title, and room under it for the notices (:data:`NOTICE_BAND`)."""
        self.panel(-self.aspect, self.aspect, TITLE_BAR_BOTTOM, 1.0, colour=(0, 0, 0, 0.55))
        return self.text(text, (0, TITLE_Y), scale=TITLE_TEXT, fg=YELLOW)

    def panel(self, left: float, right: float, bottom: float, top: float, colour=PANEL,
              parent: NodePath | None = None) -> DirectFrame:
        frame = DirectFrame(frameColor=colour, frameSize=(left, right, bottom, top), parent=parent or self.root)
        frame.setTransparency(True)
        return frame

    def menu(self, items: Sequence[tuple[str, str]], on_select: Callable[[str], None] | None = None,
             pos: tuple[float, float] = (0.0, 0.3), width: float = 1.3, scale: float = 0.085,
             horizontal: bool = False) -> Menu:
        """Big buttons, one under the other, or side by side (``horizontal``; ``pos`` is then the row's centre and
        ``width`` each button's)."""
        return Menu(self.root, items, on_select, pos, width, scale, horizontal)

    def bar(self, pos: tuple[float, float], size: tuple[float, float], colour=GREEN, vertical: bool = True) -> Bar:
        return Bar(self.root, pos, size, colour, vertical)

    def clear(self) -> None:
        destroy_widgets(self.root)
        self.root.removeNode()


def destroy_widgets(root: NodePath) -> None:
    """Destroy every DirectGUI widget under ``root``. Removing the node alone is not enough: DirectGUI keeps each
    widget in its registry and each button's command bound to its owner, so a scene's menus (and through them the
    scene) would live on after the scene is gone (the soak measured it, visit after visit)."""
    if root.isEmpty():
        return
    for widget in list(DirectGuiWidget.guiDict.values()):
        # A widget destroyed as a child of one destroyed earlier in this loop has no frameStyle left.
        if hasattr(widget, "frameStyle") and not widget.isEmpty() and (widget == root or root.isAncestorOf(widget)):
            widget.destroy()


class Menu:
    """A list of big buttons, vertical or in a row. Arrows move the highlight (Up/Down always, Left/Right too in a
    row), Enter chooses; the mouse clicks.

    ``update(controls)`` returns the chosen key on the frame it is chosen (or None). ``update(controls, pointer,
    dt_s)`` also lets the body choose (`game.body_pointer.BodyPointer`): the button the raised arm points at is
    highlighted, a cursor dot shows where it points and a ring around it fills over the dwell time; a full ring
    returns the key as Enter would. Keys and the mouse work as before, pointer or not.
    """

    GAP = 0.06       # between the buttons of a row

    def __init__(self, parent: NodePath, items: Sequence[tuple[str, str]], on_select, pos, width, scale,
                 horizontal: bool = False) -> None:
        self.keys = [k for k, _ in items]
        self.index = 0
        self.on_select = on_select
        self.horizontal = horizontal
        self._clicked: str | None = None
        self.root = parent.attachNewNode("menu")
        self.root.setPos(pos[0], 0, pos[1])
        self.buttons = []
        self.space = parent            # the layer the pointer's coordinates are in (the Hud's root: aspect2d's)
        self.marks: PointerMarks | None = None      # the cursor and the dwell ring, made on the first pointer frame
        self._rings: dict[int, tuple[float, float, float]] = {}
        self._pointer: BodyPointer | None = None
        #: what the body pointer did on the last frame (None: no pointer)
        self.pointer_state: PointerState | None = None
        #: how the last choice was made: "keys", "mouse" or "body" (None: nothing chosen yet)
        self.chosen_by: str | None = None
        row_height = scale * 1.75
        #: distance from the first row's centre to below the last row (to size a panel around the menu)
        self.height = row_height * 0.6 if horizontal else row_height * 1.12 * (len(items) - 1) + row_height * 0.6
        first_x = -(len(items) - 1) * (width + self.GAP) / 2
        for i, (key, label) in enumerate(items):
            where = (first_x + i * (width + self.GAP), 0, 0) if horizontal else (0, 0, -i * row_height * 1.12)
            button = DirectButton(
                parent=self.root, text=on_screen(label), text_scale=scale, text_fg=WHITE, text_shadow=(0, 0, 0, 1),
                text_align=TextNode.ACenter, frameSize=(-width / 2, width / 2, -0.45 * row_height, 0.55 * row_height),
                frameColor=BUTTON, relief=DGG.FLAT, pos=where, pressEffect=True,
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

    def button_rects(self) -> list[ButtonRect]:
        """Each button's box in the Hud's coordinates (``aspect2d``), for the body pointer."""
        rects = []
        for key, button in zip(self.keys, self.buttons, strict=True):
            left, right, bottom, top = button["frameSize"]
            centre = self.space.getRelativePoint(button, Point3((left + right) / 2, 0, (bottom + top) / 2))
            scale = button.getScale(self.space)
            rects.append(ButtonRect(key, centre.x, centre.z, (right - left) / 2 * scale.x,
                                    (top - bottom) / 2 * scale.z))
        return rects

    def ring_place(self, index: int) -> tuple[float, float, float]:
        """(x, z, radius) of button ``index``'s dwell ring in the menu's coordinates: in the wider of the two spaces
        beside its label, as large as the button's height allows, so the ring never covers the words; outside the
        button's left end when the label leaves no room."""
        if index not in self._rings:
            button = self.buttons[index]
            left, right, bottom, top = button["frameSize"]
            x, _, z = button.getPos(self.root)
            # The label lives in the button's state graph, beside the button's node: measure it there.
            state = button.stateNodePath[0]
            bounds = button.component("text0").getTightBounds(state)
            text_left, text_right = (bounds[0].x, bounds[1].x) if bounds else (0.0, 0.0)
            half_height = (top - bottom) / 2
            centre_z = z + (top + bottom) / 2
            room, side = max((text_left - left, -1), (right - text_right, 1))
            radius = min(1.12 * half_height, room / 2 - 0.012)
            if radius >= RING_MIN_RADIUS:
                centre_x = x + (left + room / 2 if side < 0 else right - room / 2)
            else:
                radius = 1.12 * half_height
                centre_x = x + left - 0.015 - radius
            self._rings[index] = (centre_x, centre_z, radius)
        return self._rings[index]

    def _point(self, pointer: BodyPointer, dt_s: float) -> str | None:
        """Run the body pointer over this menu's buttons; the key its dwell chose on this frame, if any."""
        if pointer is not self._pointer:
            pointer.reset()                 # a menu of its own: nothing hovered from the one before
            self._pointer = pointer
        state = pointer.update(self.button_rects(), dt_s)
        self.pointer_state = state
        if self.marks is None:
            self.marks = PointerMarks(self.root)
        where = ring = None
        if state.active and state.cursor is not None:
            where = self.root.getRelativePoint(self.space, Point3(state.cursor[0], 0, state.cursor[1]))
            if state.hovered in self.keys:
                ring = self.ring_place(self.keys.index(state.hovered))
        self.marks.show(state, where, ring)
        if state.hovered is not None and state.hovered in self.keys:
            index = self.keys.index(state.hovered)
            if index != self.index:
                self.index = index
                self._paint()
        return state.selected if state.selected in self.keys else None

    def update(self, controls, pointer: BodyPointer | None = None, dt_s: float = 0.0) -> str | None:
        if not self.keys:
            return None
        pointed = self._point(pointer, dt_s) if pointer is not None else None
        moved = False
        back, forward = ("up", "left"), ("down", "right")
        for action in back if self.horizontal else back[:1]:
            if controls.consume(action):
                self.index, moved = (self.index - 1) % len(self.keys), True
        for action in forward if self.horizontal else forward[:1]:
            if controls.consume(action):
                self.index, moved = (self.index + 1) % len(self.keys), True
        if moved:
            self._paint()
        chosen = None
        if controls.consume("select"):
            chosen, self.chosen_by = self.keys[self.index], "keys"
        elif self._clicked:
            chosen, self._clicked, self.chosen_by = self._clicked, None, "mouse"
            self._paint()
        elif pointed:
            chosen, self.chosen_by = pointed, "body"
        if chosen and self.on_select:
            self.on_select(chosen)
        return chosen

    def destroy(self) -> None:
        destroy_widgets(self.root)
        self.root.removeNode()


RING_INNER_FRACTION = 0.55               # the dwell ring's hole, of its radius: a thick, bold ring
RING_MIN_RADIUS = 0.035                   # a ring smaller than this beside a label goes outside the button
RING_TRACK = (0, 0, 0, 0.8)               # the unfilled part: dark on any background
RING_FILL = (1, 1, 1, 1)                  # the filled part: white on the dark track
DOT_RADIUS, DOT_RIM = 0.024, 0.036        # the cursor: a white dot in a black rim
RING_STEPS = 72                           # the fill is redrawn when it grows by 1/72 (5 degrees)


def annulus(name: str, inner: float, outer: float, fraction: float, colour, segments: int = 72) -> NodePath:
    """A flat ring (or a part of it, clockwise from 12 o'clock, ``fraction`` of the full turn) in the x-z plane,
    as triangles: drawn the same by every renderer, the software one included (a thick line is not)."""
    data = GeomVertexData(name, GeomVertexFormat.getV3c4(), Geom.UHStatic)
    vertex, rgba = GeomVertexWriter(data, "vertex"), GeomVertexWriter(data, "color")
    steps = max(1, round(segments * min(1.0, max(0.0, fraction))))
    for i in range(steps + 1):
        angle = 2 * math.pi * fraction * i / steps
        for radius in (inner, outer):
            vertex.addData3(radius * math.sin(angle), 0, radius * math.cos(angle))
            rgba.addData4(*colour)
    triangles = GeomTriangles(Geom.UHStatic)
    for i in range(steps):
        a = 2 * i
        triangles.addVertices(a, a + 1, a + 3)
        triangles.addVertices(a, a + 3, a + 2)
    geom = Geom(data)
    geom.addPrimitive(triangles)
    node = GeomNode(name)
    node.addGeom(geom)
    path = NodePath(node)
    path.setTwoSided(True)
    return path


class PointerMarks:
    """Where the body points (a white dot in a black rim) and the dwell's progress: a ring on the hovered button,
    in the room beside its label, that fills clockwise from 12 o'clock (white on a dark track: it reads on the
    highlighted button and on the dark panel alike). Drawn over the menu; nothing when the pointer is inactive."""

    def __init__(self, parent: NodePath) -> None:
        self.root = parent.attachNewNode("pointer")
        if CullBinManager.getGlobalPtr().findBin("gui-popup") >= 0:
            self.root.setBin("gui-popup", 100)        # over every button and panel
        self.root.setTransparency(TransparencyAttrib.MAlpha)
        self.root.setDepthTest(False)
        self.root.setDepthWrite(False)
        self.ring = self.root.attachNewNode("ring")     # unit radius, scaled to the button
        annulus("ring-track", RING_INNER_FRACTION - 0.1, 1.1, 1.0, RING_TRACK).reparentTo(self.ring)
        self.dot = self.root.attachNewNode("dot")
        annulus("dot-rim", 0.0, DOT_RIM, 1.0, (0, 0, 0, 1), segments=24).reparentTo(self.dot)
        annulus("dot-centre", 0.0, DOT_RADIUS, 1.0, (1, 1, 1, 1), segments=24).reparentTo(self.dot)
        self.fill: NodePath | None = None
        self.filled_steps = -1
        self.root.hide()

    @property
    def progress_shown(self) -> float:
        """The fraction of the ring drawn filled (0..1)."""
        return max(0, self.filled_steps) / RING_STEPS

    def show(self, state: PointerState, cursor: Point3 | None, ring: tuple[float, float, float] | None) -> None:
        """``cursor``: the dot, in the menu's coordinates (None: the pointer is not pointing, hide everything);
        ``ring``: (x, z, radius) of the hovered button's ring, None when nothing is hovered."""
        if cursor is None:
            self.root.hide()
            return
        self.root.show()
        self.dot.setPos(cursor.x, 0, cursor.z)
        if ring is None:
            self.ring.hide()
            steps = 0
        else:
            self.ring.show()
            self.ring.setPos(ring[0], 0, ring[1])
            self.ring.setScale(ring[2])
            steps = int(state.progress * RING_STEPS)
        if steps != self.filled_steps:
            if self.fill is not None:
                self.fill.removeNode()
            self.fill = annulus("ring-fill", RING_INNER_FRACTION, 1.0, steps / RING_STEPS, RING_FILL,
                                segments=RING_STEPS) if steps else None
            if self.fill is not None:
                self.fill.reparentTo(self.ring)
            self.filled_steps = steps
        self.dot.reparentTo(self.root)          # the dot over the ring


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
