"""The therapist's view of a markerless rig (reference 5.4.4.1, Fig. 5.6): each cell's stick figure beside the fused
one, coloured by which cell sees which limb.

It lives in the Tab panel (`game.overlays.Overlays`), to the right of the live signals, and only while a markerless
root publishes on the bus (``markerless.cells``, ``markerless.fused``, ``markerless.coverage``). The top row has one
box per cell: the patient as that cell last saw them, each bone in the cell's colour where the cell tracks both its
joints (confidence >= 0.5), dim and thin where it only infers them, absent where it does not see them. Under it, the
fused figure: each limb in the colour of the one cell that sees it, white where several do, red where none does
(the fuser kept or guessed it). Beside the fused figure, the same in words, one row per limb, so the colours need
no legend to be read. Every figure is drawn in the patient's own frame (the fused hips' heading, centred on the
fused pelvis), seen from behind as the avatar is: the patient's left on the left, in every box alike, so a cell
that disagrees shows it as an offset.

Sizes are the HUD's (`game.hud.MIN_TEXT` and up) and the colours are bright on the panel's black: readable on a
projector. Boxes never overlap: the figures are clamped to their box.

>>> from panda3d.core import NodePath
>>> view = MarkerlessView(NodePath("overlay"), left=0.1, right=1.7, bottom=-0.9, top=0.7)
>>> joints = {"shoulder_l": [0.0, 0.2, 1.4, 1.0], "elbow_l": [0.0, 0.25, 1.1, 1.0]}
>>> view.paint({"markerless.cells": {"K1": {"joints": joints, "age_s": 0.0}},
...             "markerless.fused": {"joints": joints, "person": 1},
...             "markerless.coverage": {"arm_l": ["K1"]}})
>>> view.cell_names, view.limb_text["arm_l"]
(['K1'], 'Left arm: K1')
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from direct.gui.DirectGui import DirectFrame
from panda3d.core import (
    Geom,
    GeomNode,
    GeomTriangles,
    GeomVertexData,
    GeomVertexFormat,
    GeomVertexWriter,
    NodePath,
    TextNode,
    TextProperties,
    TextPropertiesManager,
)

from game.hud import MIN_TEXT, RED, WHITE, YELLOW, Text

try:    # the canonical joint set (mocap.markerless.joints); the same pairs here until that module is installed
    from mocap.markerless.joints import BONES, LIMBS
except ImportError:                                      # pragma: no cover - only before the library lands
    BONES = (("pelvis", "spine_mid"), ("spine_mid", "neck"), ("neck", "head"), ("neck", "shoulder_l"),
             ("shoulder_l", "elbow_l"), ("elbow_l", "wrist_l"), ("wrist_l", "hand_l"), ("neck", "shoulder_r"),
             ("shoulder_r", "elbow_r"), ("elbow_r", "wrist_r"), ("wrist_r", "hand_r"), ("pelvis", "hip_l"),
             ("hip_l", "knee_l"), ("knee_l", "ankle_l"), ("ankle_l", "foot_l"), ("pelvis", "hip_r"),
             ("hip_r", "knee_r"), ("knee_r", "ankle_r"), ("ankle_r", "foot_r"))
    LIMBS = {"head": ("head", "nose", "eye_l", "eye_r", "ear_l", "ear_r"), "torso": ("pelvis", "spine_mid", "neck"),
             "arm_l": ("shoulder_l", "elbow_l", "wrist_l", "hand_l"),
             "arm_r": ("shoulder_r", "elbow_r", "wrist_r", "hand_r"),
             "leg_l": ("hip_l", "knee_l", "ankle_l", "heel_l", "foot_l"),
             "leg_r": ("hip_r", "knee_r", "ankle_r", "heel_r", "foot_r")}

SEEN = 0.5                       # confidence from which a cell tracks a joint (NiTE: 1 tracked, 0.5 inferred)
#: one colour per cell, in the order of their names: Okabe-Ito's colour-blind-safe hues, lightened for black
CELL_COLOURS = ((0.35, 0.75, 1.0, 1), (1.0, 0.62, 0.1, 1), (0.85, 0.55, 0.95, 1), (0.3, 0.9, 0.6, 1),
                (0.95, 0.9, 0.3, 1), (1.0, 0.45, 0.35, 1), (0.6, 0.85, 1.0, 1), (0.9, 0.75, 0.55, 1))
SEVERAL = WHITE                  # a limb several cells see, in the fused figure
NONE = (1.0, 0.3, 0.25, 1)       # a limb no cell sees (the fuser kept or inferred it)
DIM = 0.45                       # an inferred bone's brightness, of its cell's colour
PANEL = (0.0, 0.0, 0.0, 0.94)       # near opaque: the figures read over a bright beach
BOX = (0.09, 0.1, 0.14, 1)       # the frame behind each figure: tells the boxes apart on the black
FIGURE_M = 2.0                   # the height a box shows, floor to head room (m)
LIMB_LABELS = {"head": "Head", "torso": "Torso", "arm_l": "Left arm", "arm_r": "Right arm", "leg_l": "Left leg",
               "leg_r": "Right leg"}
LOST_AGE_S = 0.5                 # a cell whose last pose is older than this shows its age in red
_LIMB_OF = {joint: limb for limb, joints in LIMBS.items() for joint in joints}
#: the face's joints: the head's ring stands for them (from behind, their little bones would only clutter it)
FACE = {"nose", "eye_l", "eye_r", "ear_l", "ear_r"}
#: the key to the colours, in phrases joined into as few lines as the column beside the fused figure allows
CAPTION = ("Seen from behind", "bright: tracked", "dim: inferred", "white: several cells", "red: no cell")
ROW_H = 0.085                    # a limb's row beside the fused figure
LINE_H = MIN_TEXT * 1.1          # a caption line


def caption_lines(width: float) -> list[str]:
    """:data:`CAPTION` in lines no wider than ``width`` at the smallest print."""
    lines: list[str] = []
    for phrase in CAPTION:
        joined = f"{lines[-1]}, {phrase}" if lines else phrase
        if lines and text_width(joined, MIN_TEXT) <= width:
            lines[-1] = joined
        else:
            lines.append(phrase)
    return [fit(line, width, MIN_TEXT) for line in lines]


def _joint(joints: Mapping[str, Any], name: str) -> tuple[float, float, float, float] | None:
    """(x, y, z, confidence) of a joint, None when missing, not finite or not seen at all."""
    value = joints.get(name)
    if not isinstance(value, Sequence) or len(value) < 4:
        return None
    try:
        x, y, z, c = (float(v) if v is not None else math.nan for v in value[:4])
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (x, y, z, c)) or c <= 0.0:
        return None
    return x, y, z, c


def body_frame(joints: Mapping[str, Any]) -> tuple[float, float, float, float] | None:
    """(origin x, origin y, left x, left y): the pelvis (or hips') place on the floor and the patient's left, a unit
    vector, from the hips (else the shoulders). None when neither pair is seen.

    >>> body_frame({"hip_l": [0, 0.1, 1, 1], "hip_r": [0, -0.1, 1, 1]})     # facing +x: left is +y
    (0.0, 0.0, 0.0, 1.0)
    """
    for left_name, right_name in (("hip_l", "hip_r"), ("shoulder_l", "shoulder_r")):
        left, right = _joint(joints, left_name), _joint(joints, right_name)
        if left is None or right is None:
            continue
        lx, ly = left[0] - right[0], left[1] - right[1]
        norm = math.hypot(lx, ly)
        if norm < 1e-6:
            continue
        pelvis = _joint(joints, "pelvis")
        ox, oy = (pelvis[0], pelvis[1]) if pelvis else ((left[0] + right[0]) / 2, (left[1] + right[1]) / 2)
        return round(ox, 6), round(oy, 6), round(lx / norm, 6), round(ly / norm, 6)
    return None


def limb_of_bone(parent: str, child: str) -> str:
    """The limb a bone belongs to: the first of LIMBS holding both its joints (the clavicle is the torso's), else
    its child's.

    >>> limb_of_bone("neck", "shoulder_l"), limb_of_bone("shoulder_l", "elbow_l"), limb_of_bone("neck", "head")
    ('torso', 'arm_l', 'head')
    """
    for limb, joints in LIMBS.items():
        if parent in joints and child in joints:
            return limb
    return _LIMB_OF.get(child) or _LIMB_OF.get(parent) or "torso"


def text_width(text: str, scale: float) -> float:
    """How wide ``text`` is drawn at ``scale`` in the game's font (aspect2d units)."""
    from game.hud import game_font
    measure = TextNode("measure")
    measure.setFont(game_font())
    return measure.calcWidth(text) * scale


def fit(text: str, width: float, scale: float) -> str:
    """``text`` cut with "…" so that it fits ``width`` at ``scale`` (never smaller print: a projector's)."""
    if text_width(text, scale) <= width:
        return text
    while text and text_width(text + "…", scale) > width:
        text = text[:-1]
    return text.rstrip() + "…"


class _Quads:
    """Coloured flat triangles in the x-z plane, gathered and made into one node (a thick line is not drawn by
    every renderer; triangles are)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.data = GeomVertexData(name, GeomVertexFormat.getV3c4(), Geom.UHStatic)
        self.vertex = GeomVertexWriter(self.data, "vertex")
        self.rgba = GeomVertexWriter(self.data, "color")
        self.triangles = GeomTriangles(Geom.UHStatic)
        self.count = 0

    def quad(self, corners: Sequence[tuple[float, float]], colour) -> None:
        for x, z in corners:
            self.vertex.addData3(x, 0, z)
            self.rgba.addData4(*colour)
        a = self.count
        self.triangles.addVertices(a, a + 1, a + 2)
        self.triangles.addVertices(a, a + 2, a + 3)
        self.count += 4

    def bar(self, a: tuple[float, float], b: tuple[float, float], half_width: float, colour) -> None:
        dx, dz = b[0] - a[0], b[1] - a[1]
        length = math.hypot(dx, dz)
        if length < 1e-9:
            return
        nx, nz = -dz / length * half_width, dx / length * half_width
        self.quad(((a[0] + nx, a[1] + nz), (a[0] - nx, a[1] - nz), (b[0] - nx, b[1] - nz), (b[0] + nx, b[1] + nz)),
                  colour)

    def square(self, centre: tuple[float, float], half: float, colour) -> None:
        x, z = centre
        self.quad(((x - half, z - half), (x + half, z - half), (x + half, z + half), (x - half, z + half)), colour)

    def ring(self, centre: tuple[float, float], radius: float, width: float, colour, segments: int = 20) -> None:
        for k in range(segments):
            a0, a1 = 2 * math.pi * k / segments, 2 * math.pi * (k + 1) / segments
            inner, outer = radius - width / 2, radius + width / 2
            self.quad(((centre[0] + inner * math.cos(a0), centre[1] + inner * math.sin(a0)),
                       (centre[0] + outer * math.cos(a0), centre[1] + outer * math.sin(a0)),
                       (centre[0] + outer * math.cos(a1), centre[1] + outer * math.sin(a1)),
                       (centre[0] + inner * math.cos(a1), centre[1] + inner * math.sin(a1))), colour)

    def node(self) -> NodePath:
        geom = Geom(self.data)
        geom.addPrimitive(self.triangles)
        node = GeomNode(self.name)
        node.addGeom(geom)
        path = NodePath(node)
        path.setTwoSided(True)
        return path


def _register_colours() -> None:
    """Text styles for the cells' names in the limb rows (\\1mlcellN\\1 ... \\2)."""
    manager = TextPropertiesManager.getGlobalPtr()
    for i, colour in enumerate((*CELL_COLOURS, NONE)):
        name = f"mlcell{i}" if i < len(CELL_COLOURS) else "mlnone"
        if not manager.hasProperties(name):
            props = TextProperties()
            props.setTextColor(*colour)
            manager.setProperties(name, props)


class MarkerlessView:
    """The cells' and the fused figures in the box ``left..right`` x ``bottom..top`` (aspect2d units) under
    ``parent``. ``paint(values)`` redraws from the bus values (``{signal: value}``); ``hide``/``show``."""

    TITLE_H = 0.1
    LABEL_H = 0.085
    GAP = 0.03

    def __init__(self, parent: NodePath, left: float, right: float, bottom: float, top: float) -> None:
        from game.hud import use_game_font
        use_game_font()                 # the font `fit` measures with
        _register_colours()
        self.left, self.right, self.bottom, self.top = left, right, bottom, top
        self.root = parent.attachNewNode("markerless-view")
        DirectFrame(parent=self.root, frameColor=PANEL, frameSize=(left, right, bottom, top)).setTransparency(True)
        self.title = Text(text="", pos=(left + 0.04, top - 0.075), scale=0.07, fg=YELLOW, align=TextNode.ALeft,
                          parent=self.root, mayChange=True)
        self.content = self.root.attachNewNode("content")
        self.cell_names: list[str] = []
        #: what each box shows: figure name ("fused" or a cell) -> [(parent, child, colour)] of its drawn bones
        self.figures: dict[str, list[tuple[str, str, tuple]]] = {}
        #: each box's (left, right, bottom, top), for the layout's own checks
        self.boxes: dict[str, tuple[float, float, float, float]] = {}
        #: the words beside the fused figure: limb -> "Left arm: K1, K2" (no colour codes)
        self.limb_text: dict[str, str] = {}
        self._key: Any = None

    def show(self) -> None:
        self.root.show()

    def hide(self) -> None:
        self.root.hide()

    def isHidden(self) -> bool:   # noqa: N802 - as NodePath's, so the overlay treats both alike
        return self.root.isHidden()

    def destroy(self) -> None:
        from game.hud import destroy_widgets
        destroy_widgets(self.root)
        self.root.removeNode()

    # --- painting ----------------------------------------------------------------------------------------------
    def paint(self, values: Mapping[str, Any]) -> None:
        cells = values.get("markerless.cells")
        cells = cells if isinstance(cells, Mapping) else {}
        fused = values.get("markerless.fused")
        fused = fused if isinstance(fused, Mapping) else {}
        coverage = values.get("markerless.coverage")
        coverage = coverage if isinstance(coverage, Mapping) else {}
        people = values.get("markerless.people")
        key = repr((cells, fused, coverage, people))
        if key == self._key:            # nothing new since the last refresh: nothing rebuilt
            return
        self._key = key
        for child in self.content.getChildren():
            child.removeNode()
        from game.hud import destroy_widgets
        destroy_widgets(self.content)
        names = sorted(str(n) for n in cells)
        # a cell keeps its colour while the rig runs: the order of all the names seen so far
        for name in names:
            if name not in self.cell_names:
                self.cell_names.append(name)
        self.figures, self.boxes, self.limb_text = {}, {}, {}
        fused_joints = fused.get("joints") if isinstance(fused.get("joints"), Mapping) else {}
        frame = body_frame(fused_joints)
        people_text = f", {people} {'person' if people == 1 else 'people'}" if isinstance(people, int) else ""
        width, height = self.right - self.left, self.top - self.bottom
        self.title.setText(fit(f"Markerless rig: {len(names)} {'cell' if len(names) == 1 else 'cells'}"
                               f"{people_text}", width - 0.08, 0.07))
        body_top = self.top - self.TITLE_H
        per_row = max(1, min(4, len(names)))
        rows = max(1, math.ceil(len(names) / per_row))
        fused_w = min(0.62, width * 0.34)
        caption = caption_lines(width - fused_w - 3 * self.GAP)
        # the fused figure's part: the limbs' rows and the caption beside it, each row at least ROW_H
        fused_h = 0.07 + (len(LIMB_LABELS) + 0.6) * ROW_H + len(caption) * LINE_H + 2 * self.GAP
        cells_h = max(0.2, min(0.72, height - self.TITLE_H - fused_h - self.GAP)) / rows if names else 0.0
        box_w = min(0.8, (width - self.GAP * (per_row + 1)) / per_row)     # one or two cells: not stretched wide
        for i, name in enumerate(names):
            row, column = divmod(i, per_row)
            box_left = self.left + self.GAP + column * (box_w + self.GAP)
            box_top = body_top - row * cells_h
            box = (box_left, box_left + box_w, box_top - cells_h + self.GAP, box_top)
            cell = cells[name] if isinstance(cells[name], Mapping) else {}
            joints = cell.get("joints") if isinstance(cell.get("joints"), Mapping) else {}
            age = cell.get("age_s")
            age_text = f"  {float(age):.1f} s" if isinstance(age, (int, float)) and age > LOST_AGE_S else ""
            label = fit(name, box_w - 0.03 - text_width(age_text, MIN_TEXT), MIN_TEXT) + age_text
            self._box(name, box, self._colour(name), label,
                      joints, frame or body_frame(joints), coverage=None,
                      label_fg=RED if age_text else self._colour(name))
        fused_top = body_top - rows * cells_h - self.GAP
        fused_box = (self.left + self.GAP, self.left + self.GAP + fused_w, self.bottom + self.GAP, fused_top)
        person = fused.get("person")
        self._box("fused", fused_box, WHITE, fit("Fused" + (f", person {person}" if person is not None else ""),
                                                 fused_w - 0.03, MIN_TEXT),
                  fused_joints, frame, coverage=coverage, label_fg=WHITE)
        self._limb_rows(coverage, fused_box[1] + self.GAP, fused_top, caption)

    def _colour(self, cell: str) -> tuple:
        index = self.cell_names.index(cell) if cell in self.cell_names else 0
        return CELL_COLOURS[index % len(CELL_COLOURS)]

    def _box(self, name: str, box: tuple[float, float, float, float], colour, label: str,
             joints: Mapping[str, Any], frame, coverage: Mapping[str, Any] | None, label_fg) -> None:
        left, right, bottom, top = box
        self.boxes[name] = box
        backing = DirectFrame(parent=self.content, frameColor=BOX, frameSize=box)
        backing.setTransparency(True)
        Text(text=label, pos=((left + right) / 2, top - 0.065), scale=MIN_TEXT, fg=label_fg, shadow=(0, 0, 0, 1),
             parent=self.content, mayChange=True).setText(label)
        fig_top = top - self.LABEL_H
        scale = (fig_top - bottom - 0.02) / FIGURE_M           # aspect2d units per metre
        centre_x = (left + right) / 2
        half = (right - left) / 2 - 0.015
        origin_x, origin_y, left_x, left_y = frame if frame else (0.0, 0.0, 0.0, 1.0)

        def place(j: tuple[float, float, float, float]) -> tuple[float, float]:
            # seen from behind: the patient's left (+left) is the screen's left
            across = -((j[0] - origin_x) * left_x + (j[1] - origin_y) * left_y)
            x = centre_x + max(-half, min(half, across * scale))
            z = max(bottom + 0.015, min(fig_top, bottom + 0.01 + j[2] * scale))
            return x, z

        quads = _Quads(f"figure-{name}")
        drawn: list[tuple[str, str, tuple]] = []
        thick = max(0.006, 0.022 * scale)
        for parent, child in BONES:
            if child in FACE:
                continue
            a, b = _joint(joints, parent), _joint(joints, child)
            if a is None or b is None:
                continue
            if coverage is None:
                tracked = min(a[3], b[3]) >= SEEN
                bone_colour = colour if tracked else tuple(c * DIM for c in colour[:3]) + (1,)
                width = thick if tracked else thick * 0.5
            else:
                bone_colour = self._coverage_colour(coverage.get(limb_of_bone(parent, child)))
                width = thick
            quads.bar(place(a), place(b), width, bone_colour)
            drawn.append((parent, child, bone_colour))
        head = _joint(joints, "head")
        if head is not None:
            if coverage is None:
                head_colour = colour if head[3] >= SEEN else tuple(c * DIM for c in colour[:3]) + (1,)
            else:
                head_colour = self._coverage_colour(coverage.get("head"))
            quads.ring(place(head), 0.11 * scale, thick * 1.2, head_colour)
        if quads.count:
            quads.node().reparentTo(self.content)
        else:
            Text(text="not seen", pos=(centre_x, (bottom + fig_top) / 2), scale=MIN_TEXT, fg=(0.7, 0.7, 0.7, 1),
                 parent=self.content, mayChange=True).setText("not seen")
        self.figures[name] = drawn

    def _coverage_colour(self, cells: Any) -> tuple:
        seen = [str(c) for c in cells] if isinstance(cells, Sequence) and not isinstance(cells, str) else []
        if not seen:
            return NONE
        if len(seen) > 1:
            return SEVERAL
        return self._colour(seen[0])

    def _limb_rows(self, coverage: Mapping[str, Any], left: float, top: float, caption: list[str]) -> None:
        """One row per limb beside the fused figure: which cells see it, each name in its colour."""
        width = self.right - self.GAP - left
        caption_h = len(caption) * LINE_H + 0.03
        row_h = min(0.095, (top - self.bottom - 0.06 - caption_h) / (len(LIMB_LABELS) + 1.2))
        scale = max(MIN_TEXT, row_h * 0.78)
        y = top - 0.07
        Text(text="Seen by", pos=(left, y), scale=scale, fg=YELLOW, align=TextNode.ALeft, parent=self.content,
             mayChange=True).setText("Seen by")
        for limb, label in LIMB_LABELS.items():
            y -= row_h
            cells = coverage.get(limb)
            seen = [str(c) for c in cells] if isinstance(cells, Sequence) and not isinstance(cells, str) else []
            shown = list(seen)               # as many names as fit on the row, then how many more
            while len(shown) > 1 and text_width(self._row(label, seen, shown), scale) > width:
                shown.pop()
            plain = self._row(label, seen, shown)
            if text_width(plain, scale) > width:        # one name too long for the row: cut it
                shown = [fit(shown[0], width - text_width(self._row(label, seen, []), scale), scale)] if shown \
                    else []
            more = len(seen) - len(shown)
            coded = ", ".join(f"\1mlcell{self.cell_names.index(c) % len(CELL_COLOURS)}\1{c}\2"
                              if c in self.cell_names else c for c in shown) if seen else "\1mlnone\1no cell\2"
            if more:
                coded += f" +{more}"
            self.limb_text[limb] = self._row(label, seen, shown)
            Text(text="", pos=(left, y), scale=scale, fg=WHITE, align=TextNode.ALeft, parent=self.content,
                 mayChange=True).setText(f"{label}: {coded}")
        y = self.bottom + self.GAP + (len(caption) - 1) * LINE_H + 0.02
        for line in caption:
            Text(text="", pos=(left, y), scale=MIN_TEXT, fg=(0.75, 0.75, 0.75, 1), align=TextNode.ALeft,
                 parent=self.content, mayChange=True).setText(line)
            y -= LINE_H

    @staticmethod
    def _row(label: str, seen: list[str], shown: list[str]) -> str:
        if not seen:
            return f"{label}: no cell"
        more = len(seen) - len(shown)
        return f"{label}: {', '.join(shown)}" + (f" +{more}" if more else "")
