"""The characters a therapist types on the Configure screen: digits, a decimal point, a dash, Backspace.

`game.controls.Controls` turns keys into named actions (Enter is ``select``, Esc is ``back``) and knows no
digits, so the number and date fields read the keys themselves here: the same Panda3D key events the
window throws for every key press (and that tests and the autoplay send through the messenger), queued
until the scene takes them once per frame. Enter and Esc stay with the controls.

>>> from direct.showbase.MessengerGlobal import messenger
>>> keys = TypedKeys()
>>> for key in ("4", ".", "2", "backspace", "5"):
...     messenger.send(key)
>>> keys.take()
['4', '.', '2', 'backspace', '5']
>>> messenger.send("7"); keys.take()
['7']
>>> keys.close()
"""
from __future__ import annotations

from direct.showbase.DirectObject import DirectObject

DIGITS = tuple("0123456789")
#: every key the fields read: what may be typed, the edit key, and the letters that open a field
#: (G goal, P goal percentage, M minimum difference on the goals table)
KEYS = (*DIGITS, ".", "-", "backspace", "g", "p", "m")


class TypedKeys(DirectObject):
    """Queues the :data:`KEYS` pressed since the last :meth:`take`; :meth:`close` stops listening."""

    def __init__(self) -> None:
        super().__init__()
        self._queued: list[str] = []
        for key in KEYS:
            self.accept(key, self._press, [key])
            # Held down, a key repeats as the operating system repeats it (a held Backspace clears a field).
            if key == "backspace":
                self.accept(f"{key}-repeat", self._press, [key])

    def _press(self, key: str) -> None:
        self._queued.append(key)

    def inject(self, key: str) -> None:
        """A scripted key press (autoplay): the same queue a real press goes to."""
        if key not in KEYS:
            raise KeyError(f"the Configure fields read no key {key!r}; they read {list(KEYS)}")
        self._queued.append(key)

    def take(self) -> list[str]:
        """The keys pressed since the last call, in order (each is read once)."""
        keys, self._queued = self._queued, []
        return keys

    def close(self) -> None:
        self.ignoreAll()
        self._queued.clear()
