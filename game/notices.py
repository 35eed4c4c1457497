"""Short visible notices under the title bar (a broken mini-game, a clamped parameter, a new baseline)."""
from __future__ import annotations

from direct.gui.OnscreenText import OnscreenText
from panda3d.core import TextNode

NOTICE_SECONDS = 8.0
MAX_SHOWN = 3


class NoticeBoard:
    def __init__(self, parent, aspect: float) -> None:
        self.root = parent.attachNewNode("notices")
        self.root.setBin("gui-popup", 50)
        self.aspect = aspect
        self.all: list[str] = []      # every notice of the session (also written to the session log)
        self._shown: list[tuple[float, OnscreenText]] = []

    def post(self, text: str) -> None:
        self.all.append(text)
        label = OnscreenText(text=text, parent=self.root, scale=0.058, fg=(1, 0.85, 0.3, 1), shadow=(0, 0, 0, 1),
                             bg=(0.25, 0.05, 0.02, 0.9), align=TextNode.ACenter, wordwrap=40, mayChange=True)
        self._shown.append((NOTICE_SECONDS, label))
        while len(self._shown) > MAX_SHOWN:
            self._shown.pop(0)[1].destroy()
        self._layout()

    def _layout(self) -> None:
        # Just under the title bar, newest on top: over a scene's text rather than over its buttons.
        for i, (_, label) in enumerate(reversed(self._shown)):
            label.setPos(0, 0.68 - i * 0.1)

    def update(self, dt_s: float) -> None:
        kept = []
        for remaining, label in self._shown:
            if remaining - dt_s > 0:
                kept.append((remaining - dt_s, label))
            else:
                label.destroy()
        if len(kept) != len(self._shown):
            self._shown = kept
            self._layout()
        else:
            self._shown = kept
