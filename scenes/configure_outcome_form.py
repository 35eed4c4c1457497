"""One clinical outcome being typed: the date, pre- or post-test, and the score as a total or item by item.

The form's rows are the date (today's, until a digit replaces it), the phase, for a questionnaire whether it is
entered as the total or item by item, and the score. Keys reach it already sorted by the panel: typed
characters (`type`), Up/Down (`move`), Left/Right (`choose`) and Enter (`enter`, which says when the entry is
complete). :meth:`entry` gives the arguments of `profiles.profile.Profile.add_outcome`, which validates them.

>>> form = OutcomeForm("sus", today="2026-11-02", phase="post")
>>> form.row_name, form.mode
('items', 'items')
>>> for answer in "3424343343":      # answers of one digit: each key is one answer
...     form.type(answer)
>>> done = form.enter()
>>> done, form.entry()["items"], form.entry()["date"]
(True, [3.0, 4.0, 2.0, 4.0, 3.0, 4.0, 3.0, 3.0, 4.0, 3.0], '2026-11-02')
"""
from __future__ import annotations

from typing import Any

from profiles.outcomes import INSTRUMENTS
from scenes.configure_fields import DATE_CHARS, Field, FieldError

PHASE_LABELS = {"pre": "pre-test, before the training", "post": "post-test, after the training", "": "neither"}
PHASE_ORDER = ("pre", "post", "")
MODE_LABELS = {"items": "item by item", "total": "the total score"}


def item_count(instrument: str) -> int:
    """How many items may be typed: the questionnaire's own count, or the most a CEGEQ subscale takes."""
    return abs(INSTRUMENTS[instrument].items)


class OutcomeForm:
    def __init__(self, instrument: str, today: str, phase: str = "pre") -> None:
        if instrument not in INSTRUMENTS:
            raise KeyError(f"unknown instrument {instrument!r}; known: {sorted(INSTRUMENTS)}")
        self.instrument = instrument
        self.spec = INSTRUMENTS[instrument]
        self.date = Field(today, allowed=DATE_CHARS, replace=True)
        self.phase = phase
        self.mode = "items" if self.spec.items else "total"
        self.value = Field()
        self.items: list[Field] = [self._item_field()]
        self.item = 0                  # the item being typed
        self.rows = ["date", "phase"] + (["mode"] if self.spec.items else [])
        self.row = len(self.rows)      # start on the score: date and phase usually stand as proposed
        self.error = ""                # what the last key was refused for (the panel shows it)

    @property
    def row_names(self) -> list[str]:
        return [*self.rows, "items" if self.mode == "items" else "value"]

    @property
    def row_name(self) -> str:
        return self.row_names[self.row]

    # --- keys ---------------------------------------------------------------------------------------------------
    def type(self, key: str) -> None:
        name = self.row_name
        if name in ("phase", "mode") and key in "0123456789.":
            self.row = len(self.rows)                # a digit on a choice: the score is what is being typed
            name = self.row_name
        if name == "date":
            self.date.type(key)
        elif name == "value":
            self.value.type(key)
        elif name == "items":
            current = self.items[self.item]
            if key == "backspace" and not current.text and self.item > 0:
                self.items.pop()                     # Backspace on an empty item goes back to the one before
                self.item -= 1
                if self.one_key_answers:             # ... and, one key an answer, takes that answer back
                    self.items[self.item].type("backspace")
            elif current.type(key) and self.one_key_answers and key != "backspace":
                self._next_item()                    # answers of one digit: each key is one answer

    @property
    def one_key_answers(self) -> bool:
        """True when every answer is one digit (SUS 0-4, CEGEQ 0-7): typing a digit keeps it and goes on."""
        return self.spec.item_high < 10 and self.spec.item_low >= 0

    def _next_item(self) -> bool:
        """Go to the next item; True when the questionnaire has no more items."""
        if len(self.items) == item_count(self.instrument):
            return True
        self.items.append(self._item_field())
        self.item += 1
        return False

    def _item_field(self) -> Field:
        # One digit per answer where the answers are single digits; else room for the highest answer and a decimal.
        if self.one_key_answers:
            return Field(allowed="0123456789", max_chars=1)
        return Field(max_chars=len(f"{self.spec.item_high:g}") + 2)

    def move(self, direction: int) -> None:
        self.row = (self.row + direction) % len(self.row_names)

    def choose(self, direction: int) -> None:
        """Left/Right on the phase or the way of entering cycle through the choices."""
        if self.row_name == "phase":
            self.phase = PHASE_ORDER[(PHASE_ORDER.index(self.phase) + direction) % len(PHASE_ORDER)]
        elif self.row_name == "mode":
            self.mode = "total" if self.mode == "items" else "items"

    def enter(self) -> bool:
        """Enter: on the date or a choice go to the next row; on an item keep it and go to the next one. True
        when the entry is complete (the score typed, the last item kept, or Enter on an empty item)."""
        self.error = ""
        name = self.row_name
        if name in ("date", "phase", "mode"):
            self.row += 1
            return False
        if name == "value":
            return True
        current = self.items[self.item]
        if not current.text:
            if self.item == 0:
                self.error = "Type the answer to item 1 first (digits, then Enter)"
                return False
            self.items.pop()          # the empty item after the last answer
            self.item -= 1
            return True
        try:
            current.number(self.spec.item_low, self.spec.item_high, f"Item {self.item + 1}")
        except FieldError as exc:
            self.error = f"{exc}; answers run {self.spec.item_low:g} to {self.spec.item_high:g}"
            return False
        return self._next_item()

    # --- the result ---------------------------------------------------------------------------------------------
    def answers(self) -> list[float]:
        """The items typed so far (the one being typed if it is a number)."""
        out = []
        for field in self.items:
            try:
                out.append(float(field.text))
            except ValueError:
                pass
        return out

    def entry(self) -> dict[str, Any]:
        """The arguments of ``Profile.add_outcome``; raises FieldError for a score that is not a number."""
        out: dict[str, Any] = {"instrument": self.instrument, "date": self.date.text, "phase": self.phase}
        if self.mode == "items":
            out["items"] = [float(field.text) for field in self.items if field.text]
        else:
            try:
                out["value"] = float(self.value.text)
            except ValueError:
                raise FieldError(f"{self.value.text or 'nothing'} is not a score; type the number, e.g. 5.9") \
                    from None
        return out

    def item_hint(self) -> str:
        spec = self.spec
        factor = f" times {spec.item_factor:g}" if spec.item_factor != 1 else ""
        count = f"{spec.items}" if spec.items > 0 else f"1 to {-spec.items}"
        keys = "one key each" if self.one_key_answers else "Enter after each"
        return f"{count} answers of {spec.item_low:g} to {spec.item_high:g}, {keys}; the score is their sum{factor}"

    def value_hint(self) -> str:
        unit = f" {self.spec.unit}" if self.spec.unit else ""
        return f"The score: {self.spec.low:g} to {self.spec.high:g}{unit}"

