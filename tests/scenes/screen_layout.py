"""What a screen shows, as boxes: every text and every frame of the 2D layer, in ``aspect2d`` units, and the checks
a projector screen must pass (no text over another, none leaving the screen or half over a panel's edge, nothing
in the notices' band). No window is needed: text and frames have their geometry without one.

    boxes = screen_boxes(aspect2d)
    assert_readable(aspect2d, aspect=16 / 9)            # raises AssertionError naming the elements that collide
"""
from __future__ import annotations

from dataclasses import dataclass

from panda3d.core import NodePath, PGItem, Point3, TextNode

from game.hud import NOTICE_BAND

EPS = 0.004       # a touch is not an overlap (glyph boxes of adjacent lines may meet)


@dataclass(frozen=True)
class Box:
    kind: str            # "text" | "frame"
    label: str           # the text, or the frame's node name
    left: float
    right: float
    bottom: float
    top: float
    notice: bool = False  # part of the notice board

    def overlaps(self, other: Box, eps: float = EPS) -> bool:
        return (min(self.right, other.right) - max(self.left, other.left) > eps
                and min(self.top, other.top) - max(self.bottom, other.bottom) > eps)

    def inside(self, other: Box, eps: float = EPS) -> bool:
        return (self.left >= other.left - eps and self.right <= other.right + eps
                and self.bottom >= other.bottom - eps and self.top <= other.top + eps)

    def __str__(self) -> str:
        return (f"{self.kind} {self.label[:50]!r} [{self.left:.3f}..{self.right:.3f}] x "
                f"[{self.bottom:.3f}..{self.top:.3f}]")


def _transformed(node: NodePath, root: NodePath, left: float, right: float, bottom: float, top: float):
    mat = node.getMat(root)
    corners = [mat.xformPoint(Point3(x, 0, z)) for x in (left, right) for z in (bottom, top)]
    xs, zs = [c.x for c in corners], [c.z for c in corners]
    return min(xs), max(xs), min(zs), max(zs)


def _under_notices(node: NodePath) -> bool:
    return any(node.getAncestor(i).getName() == "notices" for i in range(node.getNumNodes()))


def _visible(node: NodePath) -> bool:
    """Shown, and not faded out (the product of the alpha scales from here up)."""
    if node.isHidden():
        return False
    alpha = 1.0
    for i in range(node.getNumNodes()):
        ancestor = node.getAncestor(i)
        if ancestor.hasColorScale():
            alpha *= ancestor.getColorScale()[3]
    return alpha > 0.01


def screen_boxes(root: NodePath) -> list[Box]:
    """Every visible, non-empty text and every visible frame under ``root`` (the 2D layer)."""
    boxes: list[Box] = []
    for node in root.findAllMatches("**/+TextNode"):
        text = node.node().getText()
        if not text.strip() or not _visible(node):
            continue
        bounds = node.getTightBounds(root)
        if bounds is None:
            continue
        low, high = bounds
        boxes.append(Box("text", text, low.x, high.x, low.z, high.z, _under_notices(node)))
    for node in root.findAllMatches("**/+PGItem"):
        if not _visible(node):
            continue
        item: PGItem = node.node()
        notice = _under_notices(node)
        style = item.getFrameStyle(item.getState())
        left, right, bottom, top = item.getFrame()
        frame = None
        if style.getType() != style.T_none and style.getColor()[3] > 0.01 and right > left and top > bottom:
            frame = Box("frame", node.getName(), *_transformed(node, root, left, right, bottom, top), notice)
            boxes.append(frame)
        # A button's label and a frame's image live in its state's own scene graph, beside the item: measure there.
        state = item.getStateDef(item.getState())
        for image in state.findAllMatches("**/+GeomNode"):
            if image.isHidden():
                continue
            bounds = image.getTightBounds(state)
            if bounds is not None:
                low, high = bounds
                image_box = Box("frame", f"image of {node.getName()}",
                                *_transformed(node, root, low.x, high.x, low.z, high.z), notice)
                if frame is None or not (image_box.inside(frame) and frame.inside(image_box)):
                    boxes.append(image_box)      # not just the frame's own card again
        for label in state.findAllMatches("**/+TextNode"):
            text: TextNode = label.node()
            if not text.getText().strip():
                continue
            bounds = label.getTightBounds(state)
            if bounds is None:
                continue
            low, high = bounds
            boxes.append(Box("text", text.getText(), *_transformed(node, root, low.x, high.x, low.z, high.z),
                             notice))
    return list(dict.fromkeys(boxes))      # an image may be found twice (its node and its geometry's)


def layout_problems(boxes: list[Box], aspect: float) -> list[str]:
    """What is wrong with a screen's layout, one line per problem (empty: readable)."""
    screen = Box("frame", "screen", -aspect, aspect, -1.0, 1.0)
    band = Box("frame", "notice band", -aspect, aspect, *NOTICE_BAND)
    texts = [b for b in boxes if b.kind == "text"]
    frames = [b for b in boxes if b.kind == "frame"]
    problems = [f"off the screen: {b}" for b in boxes if not b.inside(screen)]
    for i, a in enumerate(texts):
        for b in texts[i + 1:]:
            if a.overlaps(b):
                problems.append(f"texts overlap: {a}  AND  {b}")
    for text in texts:
        for frame in frames:
            if text.overlaps(frame) and not text.inside(frame):
                problems.append(f"text across a frame's edge: {text}  ACROSS  {frame}")
    for b in boxes:
        if not b.notice and b.overlaps(band) and not band.inside(b):
            problems.append(f"in the notices' band: {b}")
    return problems


def assert_readable(root: NodePath, aspect: float, what: str = "screen") -> list[Box]:
    """Fail with every layout problem of the 2D layer ``root``; return its boxes (for further checks)."""
    boxes = screen_boxes(root)
    problems = layout_problems(boxes, aspect)
    assert not problems, f"{what}: " + "\n  ".join(["layout problems:", *problems])
    return boxes


# --- a scene on its own, without the app or a window -------------------------------------------------------------
class Quiet:
    """Audio for a test: remembers what was played, plays nothing."""

    def __init__(self) -> None:
        self.played: list[str] = []

    def play(self, name: str, volume: float = 1.0) -> None:
        self.played.append(name)

    def ambience(self, name: str | None, volume: float = 0.4) -> None:
        pass


class Events:
    """The session log's ``event`` for a test: kept in a list."""

    def __init__(self) -> None:
        self.events: list[dict] = []

    def event(self, kind: str, **fields) -> None:
        self.events.append({"kind": kind, **fields})


class Moves:
    """The flow for a test: remembers the scenes asked for."""

    def __init__(self) -> None:
        self.requests: list[tuple[str, dict]] = []

    def go(self, state: str, **kwargs) -> bool:
        self.requests.append((state, kwargs))
        return True


def scene_services(aspect: float, profile=None, inventory=None, render=None, aspect2d=None, camera=None,
                   set_background=None):
    """SceneServices with the real profile, rules, mini-games, controls, bus and notice board, drawing under plain
    node paths (or the ones given: a window's, to take a picture)."""
    from game.avatar import load_skeleton
    from game.controls import Controls
    from game.discovery import BUILTIN_DIR, discover
    from game.notices import NoticeBoard
    from game.rewards import Inventory, RewardRules
    from game.scene_services import SceneServices
    from input_plugins.bus import BusReader, SignalBus
    from profiles.profile import Profile

    render = render if render is not None else NodePath("render")
    aspect2d = aspect2d if aspect2d is not None else NodePath("aspect2d")
    profile = profile or Profile.new("P-0042", "Alexandra")
    bus = SignalBus(clock=lambda: 0.0)
    return SceneServices(
        render=render, aspect2d=aspect2d, camera=camera if camera is not None else render.attachNewNode("camera"),
        aspect=aspect, set_background=set_background or (lambda *rgba: None), skeleton=load_skeleton(),
        controls=Controls(), flow=Moves(), bus=bus, bus_reader=BusReader(bus), quit=lambda: None, profile=profile,
        store=None, save_profile=lambda: None, inventory=inventory or Inventory(), rules=RewardRules.load(),
        settings={}, results={}, session=Events(), record_movement=lambda game, kind, fields: None, audio=Quiet(),
        notices=NoticeBoard(aspect2d, aspect), minigames=discover([BUILTIN_DIR]).games, calibration=None,
        scripted=True)
