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
from typing import NamedTuple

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
    TextPropertiesManager,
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


@cache
def outlined_font() -> DynamicTextFont:
    """The game's font with a black outline round every glyph (the dwell band's label): a letter reads on a bright
    and on a dark background alike, even one the band's edge is crossing. The outline is baked into the glyphs;
    the text colour tints only their inside."""
    game_font()                                 # the same checks and the same clear error when the file is missing
    font = DynamicTextFont(Filename.fromOsSpecific(str(FONT_PATH)))
    font.setPixelsPerUnit(40)
    font.setScaleFactor(2)
    font.setMinfilter(SamplerState.FT_linear)
    font.setMagfilter(SamplerState.FT_linear)
    font.setLineHeight(1.05)
    font.setOutline((0, 0, 0, 1), LABEL_OUTLINE, 0.2)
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
    dt_s)`` also lets the body choose (`game.body_pointer.BodyPointer`): the button the raised arm points at fills
    with a bright band from left to right over the dwell time (its label dark on the band, white on the rest, both
    outlined), a ring beside the label fills with it, and a hollow cursor ring shows where the arm points without
    hiding the letters under it; a full band returns the key as Enter would. The keys' highlight (a solid yellow
    button) never looks like the body's (a framed dark button filling with cyan). Keys and the mouse work as
    before, pointer or not.
    """

    GAP = 0.06       # between the buttons of a row

    def __init__(self, parent: NodePath, items: Sequence[tuple[str, str]], on_select, pos, width, scale,
                 horizontal: bool = False) -> None:
        self.keys = [k for k, _ in items]
        self.labels = [on_screen(label) for _, label in items]
        self.scale = scale
        self.index = 0
        self.on_select = on_select
        self.horizontal = horizontal
        self._clicked: str | None = None
        self.root = parent.attachNewNode("menu")
        self.root.setPos(pos[0], 0, pos[1])
        self.buttons = []
        self.space = parent            # the layer the pointer's coordinates are in (the Hud's root: aspect2d's)
        self.marks: PointerMarks | None = None      # the cursor, the band and the ring, made on the first pointer frame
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
        for i, label in enumerate(self.labels):
            key = self.keys[i]
            where = (first_x + i * (width + self.GAP), 0, 0) if horizontal else (0, 0, -i * row_height * 1.12)
            button = DirectButton(
                parent=self.root, text=label, text_scale=scale, text_fg=WHITE, text_shadow=(0, 0, 0, 1),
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
        beside its label (in a row, reaching into half the gap beside the button), as large as that space allows (up
        to :data:`RING_ROW_SIZE` of the button's half-height in a row, where nothing is above or below;
        :data:`RING_COLUMN_SIZE` in a column, so it stays clear of the neighbours' labels), so the ring never covers
        the words; outside the button's left end when the label leaves no room."""
        if index not in self._rings:
            button = self.buttons[index]
            left, right, bottom, top = button["frameSize"]
            x, _, z = button.getPos(self.root)
            text_left, text_right = self._label_span(index)
            half_height = (top - bottom) / 2
            centre_z = z + (top + bottom) / 2
            room, side = max((text_left - left, -1), (right - text_right, 1))
            largest = (RING_ROW_SIZE if self.horizontal else RING_COLUMN_SIZE) * half_height
            spill = self.GAP / 2 if self.horizontal else 0.0     # in a row it may reach into the gap beside the button
            space = room + spill
            # the track's outer edge is RING_TRACK_OUTER of the radius: that edge stays 0.012 off the label
            radius = min(largest, (space / 2 - 0.012) / RING_TRACK_OUTER)
            if radius >= RING_MIN_RADIUS:
                centre_x = x + (left - spill + space / 2 if side < 0 else right + spill - space / 2)
            else:
                radius = RING_COLUMN_SIZE * half_height
                centre_x = x + left - 0.015 - radius * RING_TRACK_OUTER
            self._rings[index] = (centre_x, centre_z, radius)
        return self._rings[index]

    def _label_span(self, index: int) -> tuple[float, float]:
        """(left, right) of button ``index``'s label in the button's coordinates (0, 0 for an empty label)."""
        button = self.buttons[index]
        # The label lives in the button's state graph, beside the button's node: measure it there.
        bounds = button.component("text0").getTightBounds(button.stateNodePath[0])
        return (bounds[0].x, bounds[1].x) if bounds else (0.0, 0.0)

    def _point(self, pointer: BodyPointer, dt_s: float) -> str | None:
        """Run the body pointer over this menu's buttons; the key its dwell chose on this frame, if any."""
        if pointer is not self._pointer:
            pointer.reset()                 # a menu of its own: nothing hovered from the one before
            self._pointer = pointer
        state = pointer.update(self.button_rects(), dt_s)
        self.pointer_state = state
        hovered = self.keys.index(state.hovered) if state.hovered in self.keys else None
        if hovered is not None and hovered != self.index:
            self.index = hovered
            self._paint()                   # first: the band takes the button's size as painted
        if self.marks is None:
            self.marks = PointerMarks(self.root)
        where = ring = band = None
        if state.active and state.cursor is not None:
            where = self.root.getRelativePoint(self.space, Point3(state.cursor[0], 0, state.cursor[1]))
            if hovered is not None:
                ring = self.ring_place(hovered)
                button = self.buttons[hovered]
                left, right, bottom, top = button["frameSize"]
                band = BandPlace(button, left, right, bottom, top, self.labels[hovered], self.scale)
        self.marks.show(state, where, ring, band)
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
        destroy_widgets(self.root)      # the buttons
        if self.marks is not None:
            self.marks.destroy()        # plain nodes under the root, but the marks' own paths would keep them
        self.root.removeNode()


RING_INNER_FRACTION = 0.5                 # the dwell ring's hole, of its radius: a thick, bold ring
RING_TRACK_OUTER = 1.1                    # the dark track's outer edge, of the radius (a rim round the fill)
RING_ROW_SIZE = 1.45                      # the largest ring, of the button's half-height, in a row of buttons ...
RING_COLUMN_SIZE = 1.12                   # ... and in a column (the neighbours' labels are close above and below)
RING_MIN_RADIUS = 0.035                   # a ring smaller than this beside a label goes outside the button
RING_TRACK = (0, 0, 0, 1)                 # the unfilled part: black on any background (opaque: no seams)
RING_FILL = (1, 1, 1, 1)                  # the filled part: white on the dark track
RING_STEPS = 72                           # the fill is redrawn when it grows by 1/72 (5 degrees)
# The cursor: a hollow ring, white between two black rims, so it shows on a light and a dark background and the
# letter under it stays readable through the hole (a filled dot hid it).
CURSOR_HOLE, CURSOR_WHITE, CURSOR_OUTER = 0.036, (0.042, 0.054), 0.060
# The band: the hovered button turns dark, framed in white, and fills with cyan from its left end over the dwell.
# Cyan, not the keys' yellow: a body hover never looks like the keys' highlight, even nearly full.
BAND_BASE = (0.02, 0.03, 0.08, 1)         # the part still to fill: near black
BAND_FILL = (0.3, 0.9, 1.0, 1)            # the filled part: bright cyan
BAND_FRAME = (1, 1, 1, 1)                 # a white frame round the hovered button
BAND_FRAME_WIDTH = 0.014
LABEL_ON_BASE = (1, 1, 1, 1)              # the label's letters over the part still to fill ...
LABEL_ON_FILL = (0, 0, 0, 1)              # ... and over the band, in the plain font (a letter turns once the band
                                          # covers it whole)
LABEL_OUTLINE = 1.2                       # the label's black outline, in the font's pixels (`outlined_font`)
_COVERED = "dwell-covered"                # the text property of the letters the band covers


def luminance(colour) -> float:
    """Relative luminance (WCAG 2) of an RGB(A) colour with 0..1 channels."""
    def linear(c: float) -> float:
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
    r, g, b = (linear(float(c)) for c in colour[:3])
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def contrast(a, b) -> float:
    """WCAG 2 contrast ratio of two colours, 1 (none) .. 21 (black on white); 7 is enough for small print.

        >>> round(contrast(LABEL_ON_FILL, BAND_FILL), 1), round(contrast(LABEL_ON_BASE, BAND_BASE), 1)
        (14.0, 20.0)
    """
    light, dark = sorted((luminance(a), luminance(b)), reverse=True)
    return (light + 0.05) / (dark + 0.05)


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
    return _two_sided(name, data, triangles)


def _two_sided(name: str, data: GeomVertexData, triangles: GeomTriangles) -> NodePath:
    """The triangles over ``data`` as a node drawn from both sides (2D marks face either way under aspect2d)."""
    geom = Geom(data)
    geom.addPrimitive(triangles)
    node = GeomNode(name)
    node.addGeom(geom)
    path = NodePath(node)
    path.setTwoSided(True)
    return path


def rectangle(name: str, left: float, right: float, bottom: float, top: float, colour) -> NodePath:
    """A flat filled rectangle in the x-z plane, as two triangles (like `annulus`, for every renderer)."""
    data = GeomVertexData(name, GeomVertexFormat.getV3c4(), Geom.UHStatic)
    vertex, rgba = GeomVertexWriter(data, "vertex"), GeomVertexWriter(data, "color")
    for x, z in ((left, bottom), (right, bottom), (right, top), (left, top)):
        vertex.addData3(x, 0, z)
        rgba.addData4(*colour)
    triangles = GeomTriangles(Geom.UHStatic)
    triangles.addVertices(0, 1, 2)
    triangles.addVertices(0, 2, 3)
    return _two_sided(name, data, triangles)


class BandPlace(NamedTuple):
    """The hovered button, for the band: the button (its place and scale), its frame in its own coordinates, its
    label and the label's scale."""
    button: NodePath
    left: float
    right: float
    bottom: float
    top: float
    label: str
    text_scale: float


def _covered_property() -> str:
    """The name of the text property the band's covered letters are drawn with (registered once)."""
    manager = TextPropertiesManager.getGlobalPtr()
    if not manager.hasProperties(_COVERED):
        covered = TextProperties()
        covered.setTextColor(*LABEL_ON_FILL)
        covered.setFont(game_font())        # black on cyan needs no outline (a black one only smudges the letters)
        manager.setProperties(_COVERED, covered)
    return _COVERED


class PointerMarks:
    """What the body pointer draws over a menu: the cursor (a hollow ring: white between black rims), and on the
    hovered button the dwell's progress twice: a band of cyan filling the button from left to right behind its
    label (the label redrawn over it in the outlined font, black on the band and white on the rest) and a ring in
    the room beside the label, filling clockwise from 12 o'clock. Drawn over the menu; nothing when the pointer is
    inactive. Plain nodes under the menu's root: removing the root frees them all."""

    def __init__(self, parent: NodePath) -> None:
        self.root = parent.attachNewNode("pointer")
        if CullBinManager.getGlobalPtr().findBin("gui-popup") >= 0:
            self.root.setBin("gui-popup", 100)        # over every button and panel (drawn in the order below)
        self.root.setTransparency(TransparencyAttrib.MAlpha)
        self.root.setDepthTest(False)
        self.root.setDepthWrite(False)
        # the band: laid over the hovered button, in the button's own coordinates (its place and highlight scale)
        self.band = self.root.attachNewNode("band")
        self.band_frame: NodePath | None = None
        self.band_base: NodePath | None = None
        self.band_fill = rectangle("band-fill", 0.0, 1.0, 0.0, 1.0, BAND_FILL)   # unit square, scaled to the dwell
        self.band_fill.reparentTo(self.band)
        self.label = TextNode("band-label")
        self.label.setFont(outlined_font())
        self.label.setAlign(TextNode.ACenter)
        self.label.setTextColor(*LABEL_ON_BASE)
        self.label_path = self.band.attachNewNode(self.label)
        self._band_key: tuple | None = None            # the button and frame the band was made for
        self._letter_right: list[float] = []           # each letter's right end, in text units (the label's)
        self.covered = -1                               # how many of the label's letters the band covers
        self.band_fraction = 0.0                        # the part of the button's width filled (0..1)
        # the ring: unit radius, scaled to the button
        self.ring = self.root.attachNewNode("ring")
        annulus("ring-track", RING_INNER_FRACTION - 0.1, RING_TRACK_OUTER, 1.0, RING_TRACK).reparentTo(self.ring)
        self.fill: NodePath | None = None
        self.filled_steps = -1
        # the cursor, over everything
        self.dot = self.root.attachNewNode("cursor")
        annulus("cursor-rim", CURSOR_HOLE, CURSOR_OUTER, 1.0, (0, 0, 0, 1), segments=36).reparentTo(self.dot)
        annulus("cursor-ring", *CURSOR_WHITE, 1.0, (1, 1, 1, 1), segments=36).reparentTo(self.dot)
        self.root.hide()

    def destroy(self) -> None:
        """Remove every node of the marks (the menu's `Menu.destroy` calls it)."""
        for node in (self.fill, self.band_frame, self.band_base, self.band_fill, self.label_path, self.band,
                     self.ring, self.dot, self.root):
            if node is not None and not node.isEmpty():
                node.removeNode()
        self.fill = self.band_frame = self.band_base = None

    @property
    def progress_shown(self) -> float:
        """The fraction of the ring drawn filled (0..1)."""
        return max(0, self.filled_steps) / RING_STEPS

    def show(self, state: PointerState, cursor: Point3 | None, ring: tuple[float, float, float] | None,
             band: BandPlace | None = None) -> None:
        """``cursor``: where the body points, in the menu's coordinates (None: the pointer is not pointing, hide
        everything); ``ring``: (x, z, radius) of the hovered button's ring and ``band`` the hovered button, both
        None when nothing is hovered."""
        if cursor is None:
            self.root.hide()
            return
        self.root.show()
        self.dot.setPos(cursor.x, 0, cursor.z)
        self._show_band(band, state.progress)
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

    def _show_band(self, band: BandPlace | None, progress: float) -> None:
        if band is None:
            self.band.hide()
            self.band_fraction = 0.0
            return
        self.band.show()
        self.band.setTransform(band.button.getTransform(self.root))
        key = (id(band.button), band.left, band.right, band.bottom, band.top, band.label, band.text_scale)
        if key != self._band_key:
            self._make_band(band)
            self._band_key = key
        fraction = min(1.0, max(0.0, float(progress)))
        self.band_fraction = fraction
        width = (band.right - band.left) * fraction
        if width <= 1e-4:
            self.band_fill.hide()
        else:
            self.band_fill.show()
            self.band_fill.setPos(band.left, 0, band.bottom)
            self.band_fill.setScale(width, 1, band.top - band.bottom)
        # a letter turns dark once the band covers it whole (one crossing the edge stays white, outlined)
        edge = (band.left + width) / band.text_scale
        covered = sum(1 for right in self._letter_right if right <= edge) if fraction > 0 else 0
        if covered != self.covered:
            self.covered = covered
            text = band.label
            self.label.setText(f"\1{_covered_property()}\1{text[:covered]}\2{text[covered:]}" if covered else text)

    def _make_band(self, band: BandPlace) -> None:
        """The hovered button's frame and base, and its label's letters measured, for a button newly hovered."""
        for node in (self.band_frame, self.band_base):
            if node is not None:
                node.removeNode()
        edge = BAND_FRAME_WIDTH
        self.band_frame = rectangle("band-frame", band.left - edge, band.right + edge, band.bottom - edge,
                                    band.top + edge, BAND_FRAME)
        self.band_base = rectangle("band-base", band.left, band.right, band.bottom, band.top, BAND_BASE)
        # under the fill and the label: first in the band's children (the bin draws in the scene graph's order)
        self.band_base.reparentTo(self.band, sort=-1)
        self.band_frame.reparentTo(self.band, sort=-2)
        self.label_path.setScale(band.text_scale)
        self.label.setText(band.label)
        half = self.label.calcWidth(band.label) / 2          # centred on the button's middle, as the button's own
        self._letter_right = [self.label.calcWidth(band.label[:i + 1]) - half for i in range(len(band.label))]
        self.covered = -1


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
