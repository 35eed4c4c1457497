"""Short notices (a broken mini-game, a clamped parameter, a lost device), one at a time, in their own band.

The band (`game.hud.NOTICE_BAND`) lies inside the title bar, under the title, where no scene puts content, so a
notice never covers what the patient is doing. A notice stays a few seconds of game time (the frame's ``dt``,
so a stepped run fades it as a live one does), fades out, and the next waiting one follows. A notice too long
for one line is shown in parts, one after the other, at full size. A scene change clears the board: a notice
belongs to the scene it was posted in (what matters after a game, a new baseline, the results screen shows
itself), except the ones posted while the game starts, which the first scene shows::

    board = NoticeBoard(aspect2d, aspect=16 / 9)
    board.post("New baseline: neck rotation 59 deg")   # drawn "... 59°"
    board.update(dt_s)                                   # every frame
    board.scene_changed()                                # on every scene's enter (scenes.base.Scene)

``all`` keeps every notice of the session (the session summary lists them).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from direct.gui.DirectGui import DirectFrame
from direct.gui.OnscreenText import OnscreenText
from panda3d.core import NodePath, TextNode

from game.hud import NOTICE_BAND, NOTICE_TEXT, NOTICE_Y, game_font, use_game_font
from game.units import on_screen

FADE_S = 0.6              # the last part of a notice's time, over which it fades out
BASE_S = 2.5              # every notice stays this long ...
PER_CHARACTER_S = 0.04    # ... plus reading time for its length ...
LONGEST_S = 5.5           # ... but never longer than this
MAX_WAITING = 6           # a flood of notices keeps only the newest this many waiting
KEPT_NOTICES = 200        # the summary of a session keeps its last this many notices
MARGIN = 0.1              # between the band's text and the screen's sides
COLOUR = (1, 0.85, 0.3, 1)
BACKING = (0.3, 0.08, 0.02, 0.92)


def notice_seconds(text: str) -> float:
    """How long a notice (part) stays on screen, fading included.

    >>> notice_seconds("Input hydra is back"), notice_seconds("x" * 200)
    (3.26, 5.5)
    """
    return round(min(LONGEST_S, BASE_S + PER_CHARACTER_S * len(text)), 3)


def split_to_width(text: str, width: float, scale: float = NOTICE_TEXT) -> list[str]:
    """``text`` in parts that each fit ``width`` (aspect2d units) at ``scale`` in the game's font, split between
    words; a part says it continues ("…") so the reader waits for the next."""
    measure = TextNode("measure")
    measure.setFont(game_font())

    def fits(part: str) -> bool:
        measure.setText(part)
        return measure.getWidth() * scale <= width

    parts: list[str] = []
    line = ""
    for word in text.split():
        candidate = f"{line} {word}" if line else word
        if fits(candidate + " …") or not line:
            line = candidate
        else:
            parts.append(line + " …")
            line = word
    if line:
        parts.append(line)
    return parts


@dataclass
class _Shown:
    text: str
    remaining_s: float
    label: OnscreenText
    backing: DirectFrame


class NoticeBoard:
    def __init__(self, parent: NodePath, aspect: float) -> None:
        use_game_font()
        self.root = parent.attachNewNode("notices")
        self.root.setBin("gui-popup", 50)
        self.aspect = aspect
        self.width = 2 * (aspect - MARGIN)
        # The session's last notices, for its summary (each is also written to the session log when posted);
        # bounded, so a session left running for days does not keep them all.
        self.all: deque[str] = deque(maxlen=KEPT_NOTICES)
        self.waiting: deque[str] = deque()
        self.shown: _Shown | None = None
        self._scenes = 0

    def post(self, text: str) -> None:
        self.all.append(text)
        self.waiting.extend(split_to_width(on_screen(text), self.width))
        while len(self.waiting) > MAX_WAITING:
            self.waiting.popleft()
        if self.shown is None:
            self._show_next()

    def scene_changed(self) -> None:
        """A new scene: drop what the last one posted (the notices of the game's start stay for the first)."""
        self._scenes += 1
        if self._scenes > 1:
            self.waiting.clear()
            self._hide()

    def update(self, dt_s: float) -> None:
        if self.shown is None:
            return
        self.shown.remaining_s -= dt_s
        if self.shown.remaining_s <= 0:
            self._hide()
            self._show_next()
        elif self.shown.remaining_s < FADE_S:
            self.shown.label.setAlphaScale(self.shown.remaining_s / FADE_S)
            self.shown.backing.setAlphaScale(self.shown.remaining_s / FADE_S)

    @property
    def showing(self) -> str | None:
        """The text on screen now (None: the band is empty)."""
        return self.shown.text if self.shown else None

    def _show_next(self) -> None:
        if not self.waiting:
            return
        text = self.waiting.popleft()
        bottom, top = NOTICE_BAND
        label = OnscreenText(text=text, parent=self.root, scale=NOTICE_TEXT, fg=COLOUR, shadow=(0, 0, 0, 1),
                             align=TextNode.ACenter, pos=(0, NOTICE_Y), mayChange=True)
        half = label.textNode.getWidth() * NOTICE_TEXT / 2 + 0.04
        backing = DirectFrame(parent=self.root, frameColor=BACKING, frameSize=(-half, half, bottom, top))
        backing.setTransparency(True)
        label.reparentTo(backing)          # drawn over its backing
        self.shown = _Shown(text, notice_seconds(text), label, backing)

    def _hide(self) -> None:
        if self.shown is not None:
            self.shown.label.destroy()
            self.shown.backing.destroy()
            self.shown = None
