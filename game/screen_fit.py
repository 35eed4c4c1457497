"""The 2D layer fitted to the screen: every screen and mini-game is laid out for 16:9 (x from -16/9 to +16/9 in
``aspect2d`` units); on a narrower screen (16:10, 4:3 projectors) the whole layer is scaled down to the screen's
width and centred, so nothing is cut off at the sides and nothing moves onto something else. On 16:9 and wider
screens it is left as it is (a wider screen only gets more room at the sides).

>>> from panda3d.core import NodePath
>>> layer, aspect = fit_2d_layer(NodePath("aspect2d"), 4 / 3)
>>> round(layer.getScale().x, 3), round(aspect, 3)
(0.75, 1.778)
>>> layer, aspect = fit_2d_layer(NodePath("aspect2d"), 21 / 9)
>>> layer.getScale().x, round(aspect, 3)
(1.0, 2.333)
"""
from __future__ import annotations

from panda3d.core import NodePath

DESIGN_ASPECT = 16 / 9     # what every screen's layout is made for and checked at


def fit_2d_layer(aspect2d: NodePath, screen_aspect: float) -> tuple[NodePath, float]:
    """The node the game's 2D widgets go under, and the aspect they lay themselves out for."""
    layer = aspect2d.attachNewNode("fitted-2d")
    if screen_aspect < DESIGN_ASPECT:
        layer.setScale(screen_aspect / DESIGN_ASPECT)
    return layer, max(screen_aspect, DESIGN_ASPECT)
