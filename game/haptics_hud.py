"""The tactors on screen: a small body figure, seen from behind as the avatar is, with every tactor of the rig's
haptic devices as a square that lights up while it vibrates (the simulated device's picture of what the patient
would feel; with a real device, what was sent).

It sits in a corner of a mini-game's HUD (the game's ``haptics_hud_pos``, else the right edge), on its own dark
panel, about a sixth of the screen's height: the tactors are readable on a projector without covering the game.
A pulse stays lit for :data:`AFTERGLOW_S` after it ends, so a 40 ms saltation pulse is seen at all, and leaves a dim
trace for :data:`TRACE_S` (what was felt a moment ago: a stroke's path stays readable). The label says
"Haptics" or, while feedback is held off (the therapist's F9, the patient's switch, a pause), "Haptics off".

>>> from panda3d.core import NodePath
>>> from haptics.layout import default_layout
>>> hud = HapticsHud(NodePath("hud"), default_layout([{"type": "simulated_haptics", "name": "sleeve"}]))
>>> hud.update(0.1, {"sleeve": [0.0, 0.9] + [0.0] * 10})
>>> round(hud.shown[("sleeve", 1)], 2), hud.shown[("sleeve", 0)]
(0.9, 0.0)
>>> hud.update(0.1, {"sleeve": [0.0] * 12}); round(hud.shown[("sleeve", 1)], 2)      # fading
0.61
"""
from __future__ import annotations

from collections.abc import Mapping

from direct.gui.DirectGui import DirectFrame
from panda3d.core import LineSegs, NodePath

from game.hud import GREY, MIN_TEXT, PANEL, WHITE, Text
from game.units import on_screen

AFTERGLOW_S = 0.35
TRACE_S = 2.0
TRACE = 0.45                            # a trace's brightness, as a share of full
HALF_W, HALF_H = 0.27, 0.37             # the panel around the figure, from its centre
DOT = 0.014                             # half the side of a tactor's square
DOT_STEP = 0.038                        # between the squares of one ring
OFF = (0.32, 0.34, 0.4, 1)              # a tactor at rest: visible on the dark panel, clearly not lit
LIT = (1.0, 0.82, 0.15, 1)              # a tactor at full intensity
OUTLINE = (0.85, 0.88, 0.95, 1)
# The figure, seen from behind (the patient's right on the right), in units of the panel: joints and limbs.
JOINTS = {"head": (0.0, 0.255), "neck": (0.0, 0.2), "shoulder_l": (-0.065, 0.175), "shoulder_r": (0.065, 0.175),
          "elbow_l": (-0.085, 0.025), "elbow_r": (0.085, 0.025), "wrist_l": (-0.1, -0.13),
          "wrist_r": (0.1, -0.13), "hip_l": (-0.05, -0.04), "hip_r": (0.05, -0.04), "knee_l": (-0.06, -0.17),
          "knee_r": (0.06, -0.17), "ankle_l": (-0.065, -0.29), "ankle_r": (0.065, -0.29), "waist": (0.0, -0.04)}
LIMBS = {"upper_arm_l": ("shoulder_l", "elbow_l", 0.30), "upper_arm_r": ("shoulder_r", "elbow_r", 0.30),
         "forearm_l": ("elbow_l", "wrist_l", 0.27), "forearm_r": ("elbow_r", "wrist_r", 0.27),
         "thigh_l": ("hip_l", "knee_l", 0.45), "thigh_r": ("hip_r", "knee_r", 0.45),
         "shank_l": ("knee_l", "ankle_l", 0.43), "shank_r": ("knee_r", "ankle_r", 0.43)}
#: a ring's squares in a row beside the limb, outwards from it: dorsal, radial, volar, ulnar (the sleeve's order)
ACROSS = {"+z": 0, "+x": 1, "-z": 2, "-x": 3, "+y": 0, "-y": 1}


def _along(position: tuple[float, float, float], segment: str) -> float:
    from haptics.layout import bone_axis
    axis = bone_axis(segment)
    return sum(p * a for p, a in zip(position, axis, strict=True))


def dot_position(segment: str, position: tuple[float, float, float], axis: str) -> tuple[float, float]:
    """Where a tactor's square goes on the figure, from the panel's centre.

    A limb's tactors sit in rows beside it at their place along the bone, one row per ring, outwards (to the right
    of a right arm): the dorsal one next to the limb, then radial, volar, ulnar. The trunk's: front cells in the
    inner columns, back cells in the outer ones, the patient's left on the left (seen from behind).

    >>> dot_position("forearm_r", (0.0, -0.135, 0.04), "+z")     # halfway down the right forearm, next to it
    (0.115, -0.052)
    """
    if segment in LIMBS:
        start, end, length_m = LIMBS[segment]
        (x0, y0), (x1, y1) = JOINTS[start], JOINTS[end]
        t = min(1.0, max(0.0, _along(position, segment) / length_m))
        outwards = -1.0 if segment.endswith("_l") else 1.0
        x = x0 + t * (x1 - x0) + outwards * (DOT + 0.009 + ACROSS.get(axis, 0) * DOT_STEP)
        return round(x, 3), round(y0 + t * (y1 - y0), 3)
    if segment == "head":
        return JOINTS["head"]
    x, y, z = position
    column = (1.0 if x >= 0 else 2.0) * DOT_STEP * 0.95 * (-1.0 if y > 0 else 1.0)
    return round(column, 3), round(min(0.15, -0.01 + z * 0.9), 3)


class HapticsHud:
    """The figure under ``parent`` (a HUD root), centred at ``pos``; ``update`` paints the intensities."""

    DEFAULT_POS = (1.47, 0.05)

    def __init__(self, parent: NodePath, layout, pos: tuple[float, float] = DEFAULT_POS, on: bool = True,
                 aspect: float | None = None) -> None:
        self.root = parent.attachNewNode("haptics-hud")
        x = pos[0]
        if aspect is not None:          # a narrower screen than the game was laid out for: keep it on the screen
            x = max(-aspect + HALF_W + 0.01, min(aspect - HALF_W - 0.01, x))
        self.root.setPos(x, 0, pos[1])
        self.layout = layout
        frame = DirectFrame(parent=self.root, frameColor=PANEL, frameSize=(-HALF_W, HALF_W, -HALF_H, HALF_H))
        frame.setTransparency(True)
        self.label = Text(text="", pos=(0, HALF_H - 0.075), scale=MIN_TEXT, fg=WHITE, shadow=(0, 0, 0, 1),
                          parent=self.root, mayChange=True)
        self._on: bool | None = None
        self._draw_figure()
        self.dots: dict[tuple[str, int], NodePath] = {}
        self.shown: dict[tuple[str, int], float] = {}
        self.trace: dict[tuple[str, int], float] = {}
        self._painted: dict[tuple[str, int], tuple[float, float]] = {}     # (lit, shown) each square shows now
        for placement in layout.placements:
            x, y = dot_position(placement.segment, placement.position, placement.axis)
            dot = DirectFrame(parent=self.root, frameColor=(1, 1, 1, 1), frameSize=(-DOT, DOT, -DOT, DOT),
                              pos=(x, 0, y - 0.045))
            dot.setColorScale(*OFF)
            key = (placement.device, placement.tactor)
            self.dots[key] = dot
            self.shown[key] = self.trace[key] = 0.0
            self._painted[key] = (0.0, 0.0)
        self.set_on(on)

    def _draw_figure(self) -> None:
        lines = LineSegs("haptics-figure")
        lines.setThickness(3.0)
        lines.setColor(*OUTLINE)
        dy = -0.045                                   # the figure sits under the label
        for start, end in (("neck", "waist"), ("shoulder_l", "shoulder_r"), ("hip_l", "hip_r"),
                           *[(a, b) for a, b, _ in LIMBS.values()]):
            (x0, y0), (x1, y1) = JOINTS[start], JOINTS[end]
            lines.moveTo(x0, 0, y0 + dy)
            lines.drawTo(x1, 0, y1 + dy)
        hx, hy = JOINTS["head"]
        import math
        for k in range(17):
            a = 2 * math.pi * k / 16
            point = (hx + 0.035 * math.cos(a), 0, hy + dy + 0.035 * math.sin(a))
            lines.moveTo(*point) if k == 0 else lines.drawTo(*point)
        self.root.attachNewNode(lines.create())

    def set_on(self, on: bool) -> None:
        if on != self._on:
            self._on = on
            self.label.setText(on_screen("Haptics" if on else "Haptics off"))
            self.label["fg"] = WHITE if on else GREY

    def update(self, dt_s: float, state: Mapping[str, list[float]], active: bool = True) -> None:
        """Paint ``state`` (device -> each tactor's intensity now, 0..1), with the afterglow of the pulses past."""
        self.set_on(active)
        fade, trace_fade = dt_s / AFTERGLOW_S, dt_s / TRACE_S
        for key, dot in self.dots.items():
            device, tactor = key
            values = state.get(device) or ()
            now = float(values[tactor]) if tactor < len(values) else 0.0
            shown = max(0.0, min(1.0, max(now, self.shown[key] - fade)))
            trace = max(0.0, 1.0 if now > 0 else self.trace[key] - trace_fade)
            lit = max(0.35 + 0.65 * shown if shown > 0 else 0.0, TRACE * trace)
            self.shown[key], self.trace[key] = shown, trace
            if self._painted[key] == (lit, shown):      # a square at rest (most of them) is not repainted
                continue
            self._painted[key] = (lit, shown)
            o_r, o_g, o_b, o_a = OFF
            dot.setColorScale(o_r + (LIT[0] - o_r) * lit, o_g + (LIT[1] - o_g) * lit, o_b + (LIT[2] - o_b) * lit,
                              o_a + (LIT[3] - o_a) * lit)
            dot.setScale(1.0 + 0.1 * shown)

    def destroy(self) -> None:
        self.root.removeNode()
