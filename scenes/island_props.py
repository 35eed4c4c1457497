"""The island's landmarks, built from procedural shapes: palms, the temple, Cronos' cliff, the wind pipes."""
from __future__ import annotations

import math

from panda3d.core import NodePath, TextNode

from assets import shapes

STONE = (0.72, 0.66, 0.55)
STONE_DARK = (0.45, 0.41, 0.36)
ROCK = (0.52, 0.49, 0.46)
DARK = (0.05, 0.04, 0.04)


def palm(parent: NodePath, x: float, y: float, z: float, height_m: float, lean_deg: float,
         heading_deg: float) -> NodePath:
    tree = parent.attachNewNode("palm")
    tree.setPos(x, y, z)
    tree.setH(heading_deg)
    segment_h = height_m / 5
    node = tree
    for i in range(5):   # a trunk that bends a little more towards the top
        piece = shapes.cylinder(0.28 - i * 0.03, segment_h, (0.55 - i * 0.02, 0.4, 0.25), segments=6)
        piece.reparentTo(node)
        node = piece.attachNewNode("joint")
        node.setZ(segment_h)
        node.setP(lean_deg / 5)
    for k in range(7):
        leaf = shapes.box(0.9, 4.2, 0.08, (0.15, 0.55 + 0.05 * (k % 2), 0.18))
        leaf.reparentTo(node)
        leaf.setH(k * 360 / 7)
        leaf.setP(-25)
        leaf.setY(0)
        leaf.setPos(leaf, 0, 2.0, 0)
    for k in range(3):
        nut = shapes.sphere(0.22, (0.4, 0.3, 0.12), rings=4, segments=6)
        nut.reparentTo(node)
        nut.setPos(0.3 * math.cos(k * 2.1), 0.3 * math.sin(k * 2.1), -0.25)
    return tree


def bush(parent: NodePath, x: float, y: float, z: float, size_m: float) -> None:
    ball = shapes.sphere(size_m, (0.16, 0.48, 0.2), rings=4, segments=7)
    ball.reparentTo(parent)
    ball.setPos(x, y, z + size_m * 0.4)
    ball.setSz(0.7)


def temple(parent: NodePath, x: float, y: float, z: float, heading_deg: float) -> NodePath:
    """A stepped temple in the hill with a dark entrance and a sun mask above it."""
    root = parent.attachNewNode("temple")
    root.setPos(x, y, z)
    root.setH(heading_deg)
    for i, (w, h) in enumerate([(26, 4), (20, 4), (14, 4), (8, 3)]):
        step = shapes.box(w, w, h, STONE if i % 2 == 0 else (0.66, 0.6, 0.5))
        step.reparentTo(root)
        step.setZ(sum(hh for _, hh in [(26, 4), (20, 4), (14, 4), (8, 3)][:i]))
        step.setY(4)
    door = shapes.box(4.0, 0.6, 5.5, DARK)
    door.reparentTo(root)
    door.setPos(0, -9.2, 0)
    for side in (-1, 1):
        pillar = shapes.box(1.2, 1.2, 7.0, STONE_DARK)
        pillar.reparentTo(root)
        pillar.setPos(side * 3.0, -9.6, 0)
    lintel = shapes.box(8.0, 1.6, 1.2, STONE_DARK)
    lintel.reparentTo(root)
    lintel.setPos(0, -9.6, 7.0)
    mask = shapes.cylinder(1.6, 0.3, (1.0, 0.55, 0.1), segments=16)
    mask.reparentTo(root)
    mask.setPos(0, -9.3, 10.0)
    mask.setP(90)
    return root


def cliff_of_cronos(parent: NodePath, x: float, y: float, z: float) -> NodePath:
    """A tall rock face looking south with the giant's carved face."""
    root = parent.attachNewNode("cliff")
    root.setPos(x, y, z)
    for i, (dx, w, h, d) in enumerate([(0, 26, 34, 10), (-17, 12, 26, 12), (17, 12, 28, 11), (0, 40, 8, 14)]):
        block = shapes.box(w, d, h, ROCK if i % 2 == 0 else (0.47, 0.45, 0.42))
        block.reparentTo(root)
        block.setPos(dx, 14 + i, 0)
    face = root.attachNewNode("face")
    face.setPos(0, 8.7, 0)
    for side in (-1, 1):
        eye = shapes.box(3.2, 0.6, 1.6, DARK)
        eye.reparentTo(face)
        eye.setPos(side * 4.5, 0, 24)
        brow = shapes.box(5.0, 1.4, 1.0, STONE_DARK)
        brow.reparentTo(face)
        brow.setPos(side * 4.5, -0.2, 26)
    nose = shapes.box(2.4, 2.4, 6.0, (0.5, 0.47, 0.44))
    nose.reparentTo(face)
    nose.setPos(0, -0.8, 16.5)
    mouth = shapes.box(8.0, 0.6, 1.2, DARK)
    mouth.reparentTo(face)
    mouth.setPos(0, 0, 12)
    for k in range(6):   # handholds up the face
        hold = shapes.box(1.0, 0.8, 0.5, (0.75, 0.62, 0.4))
        hold.reparentTo(face)
        hold.setPos(-9 + (k % 2) * 2.5, -0.3, 2 + k * 3.2)
    return root


def wind_pipes(parent: NodePath, x: float, y: float, z: float, heading_deg: float = 0) -> NodePath:
    """The stone structure on the beach with three wind pipes of different heights."""
    root = parent.attachNewNode("wind-pipes")
    root.setPos(x, y, z)
    root.setH(heading_deg)
    base = shapes.box(12, 4, 1.2, STONE)
    base.reparentTo(root)
    for i, height in enumerate((5.0, 6.5, 8.0)):
        column = shapes.cylinder(0.9, height, STONE_DARK if i != 1 else STONE, segments=10)
        column.reparentTo(root)
        column.setPos(-4 + i * 4, 0, 1.2)
        mouth = shapes.cylinder(0.55, 0.2, DARK, segments=10)
        mouth.reparentTo(column)
        mouth.setZ(height)
        ring = shapes.cylinder(1.05, 0.5, (0.85, 0.6, 0.2), segments=10)
        ring.reparentTo(column)
        ring.setZ(height * 0.6)
    return root


def pier(parent: NodePath, x: float, y: float, z: float, heading_deg: float) -> NodePath:
    root = parent.attachNewNode("pier")
    root.setPos(x, y, z)
    root.setH(heading_deg)
    for i in range(10):
        plank = shapes.box(3.0, 0.9, 0.15, (0.55, 0.38, 0.22) if i % 2 else (0.6, 0.42, 0.25))
        plank.reparentTo(root)
        plank.setPos(0, i * 1.0, 0.6)
    for i in range(0, 10, 3):
        for side in (-1, 1):
            post = shapes.cylinder(0.15, 2.5, (0.4, 0.28, 0.16), segments=6)
            post.reparentTo(root)
            post.setPos(side * 1.4, i, -1.2)
    return root


def symbol(parent: NodePath, x: float, y: float, z: float, label: str, colour) -> NodePath:
    """A mini-game symbol: a floating gem over a glowing ring, with its name above."""
    root = parent.attachNewNode(f"symbol-{label}")
    root.setPos(x, y, z)
    ring = shapes.disc(3.0, (1.0, 0.95, 0.6))
    ring.reparentTo(root)
    ring.setZ(0.08)
    ring.setLightOff()
    gem = shapes.octahedron(1.0, colour)
    gem.reparentTo(root)
    gem.setZ(2.4)
    gem.setLightOff()
    text = TextNode(f"label-{label}")
    text.setText(label)
    text.setAlign(TextNode.ACenter)
    text.setTextColor(1, 1, 1, 1)
    text.setShadow(0.06, 0.06)
    text.setShadowColor(0, 0, 0, 1)
    text.setCardColor(0.05, 0.1, 0.2, 0.75)
    text.setCardAsMargin(0.3, 0.3, 0.15, 0.15)
    text.setCardDecal(True)   # draw the text on its card without z-fighting
    text_np = root.attachNewNode(text)
    text_np.setScale(1.3)
    text_np.setZ(4.6)
    text_np.setBillboardPointEye()
    text_np.setLightOff()
    text_np.setDepthOffset(1)
    root.setPythonTag("gem", gem)
    return root
