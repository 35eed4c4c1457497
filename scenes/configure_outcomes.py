"""The Configure screen's clinical outcomes: the study's instruments (reference 7.5.1.4), typed and dated.

On the left the instruments (`profiles.outcomes.INSTRUMENTS`), each with how many entries it has; on the right
the chosen instrument's entries, newest first, with their dates and phases and the change from the pre- to the
post-test. Enter opens a new entry (`scenes.configure_outcome_form.OutcomeForm`): the date (today's unless typed,
YYYY-MM-DD), pre- or post-test (Left/Right), for a questionnaire the answers item by item or the total, then the
score. The entry goes through `Profile.add_outcome`, which checks every item, the score's range and the date; a
refusal shows its message and stores nothing, an accepted entry is logged in the profile's history and saved.
"""
from __future__ import annotations

import datetime as _dt

from game.hud import GREEN, GREY, HIGHLIGHT, WHITE, YELLOW, destroy_widgets
from profiles.outcomes import INSTRUMENTS, OutcomeError, pre_post
from scenes.configure_fields import FieldError
from scenes.configure_goals import ERROR, PANEL_TOP, ROW_BAND, fit_to_screen, move_row
from scenes.configure_outcome_form import MODE_LABELS, PHASE_LABELS, OutcomeForm

WHO = "the therapist, typed on the Configure screen"
ROW_TEXT = 0.075
ROW_STEP = 0.089
FIRST_ROW_Y = 0.43
SHOWN_ENTRIES = 6
ITEMS_PER_LINE = 10
SHORT_PHASE = {"pre": "pre-test", "post": "post-test", "": ""}
HINT_LIST = ("Up/Down instrument    Enter new entry    Esc back", "")
HINT_FORM = ("Up/Down row    Left/Right change the choice    Digits, . and - to type    Backspace delete",
             "Enter next row / keep the item / save the entry    Esc cancel")


def _number(value: float) -> str:
    return f"{value:g}"


def change_line(instrument: str, entries: list[dict]) -> str:
    """'Pre-test 30, post-test 22: -8 (better)' for the latest pre and post values, or what is missing."""
    pre, post = pre_post(entries).get(instrument, (None, None))
    if pre is None and post is None:
        return ""
    if pre is None or post is None:
        return f"Pre-test {'-' if pre is None else _number(pre)}, post-test {'-' if post is None else _number(post)}"
    change = post - pre
    better = INSTRUMENTS[instrument].better
    verdict = "no change" if change == 0 else \
        ("better" if (change > 0) == (better == "higher") else "worse")
    return f"Pre-test {_number(pre)}, post-test {_number(post)}: {change:+g} ({verdict})"


class OutcomesPanel:
    def __init__(self, scene, today: str | None = None) -> None:
        self.scene = scene
        services, hud = scene.services, scene.hud
        self.services = services
        self.today = today or _dt.date.today().isoformat()
        self.keys = list(INSTRUMENTS)
        self.row = 0
        self.form: OutcomeForm | None = None
        self.root = hud.root.attachNewNode("outcomes")
        a = fit_to_screen(self.root, services.aspect)
        left, right = -a + 0.13, a - 0.13
        middle = left + 0.5 * (right - left)
        hud.panel(-a + 0.08, a - 0.08, -0.95, PANEL_TOP, parent=self.root)
        hud.text("Clinical outcomes", (left, 0.55), fg=YELLOW, align="left", parent=self.root)
        self.band = hud.panel(left - 0.02, middle - 0.06, -0.028, 0.064, colour=ROW_BAND, parent=self.root)
        self.rows = [hud.text("", (left + 0.02, FIRST_ROW_Y - ROW_STEP * i), align="left", scale=ROW_TEXT,
                              parent=self.root) for i in range(len(self.keys))]
        self.counts = [hud.text("", (middle - 0.1, FIRST_ROW_Y - ROW_STEP * i), align="right", scale=ROW_TEXT,
                                parent=self.root) for i in range(len(self.keys))]
        x = middle + 0.04
        self.side_title = hud.text("", (x, 0.55), fg=YELLOW, align="left", scale=0.075, parent=self.root)
        self.side_label = hud.text("", (x, FIRST_ROW_Y), fg=YELLOW, align="left", scale=ROW_TEXT, parent=self.root)
        # The form's rows, one line each below the instrument's name.
        self.side = [hud.text("", (x, FIRST_ROW_Y - 0.03 - ROW_STEP * i), align="left", scale=ROW_TEXT,
                              parent=self.root) for i in range(1, 7)]
        # The entries in columns: date, phase, score (right-aligned, so the digits line up).
        self.entry_rows = [tuple(hud.text("", (cx, FIRST_ROW_Y - 0.03 - ROW_STEP * i), align=align,
                                          scale=ROW_TEXT, parent=self.root)
                                 for cx, align in ((x, "left"), (x + 0.52, "left"), (right, "right")))
                           for i in range(1, SHOWN_ENTRIES + 2)]
        self.side_note = hud.text("", (x, FIRST_ROW_Y - 0.06 - ROW_STEP * 8), align="left", scale=0.068,
                                  fg=GREY, wordwrap=(right - x) / 0.068, parent=self.root)
        self.message = hud.text("", (left, -0.63), align="left", scale=0.072, wordwrap=(right - left) / 0.072,
                                parent=self.root)
        self.hints = [hud.text(line, (left, y), align="left", fg=GREY, scale=0.066, parent=self.root)
                      for line, y in zip(HINT_LIST, (-0.8, -0.89), strict=True)]
        self.paint()

    # --- drawing -----------------------------------------------------------------------------------------------
    def paint(self) -> None:
        outcomes = self.services.profile.outcomes
        for i, key in enumerate(self.keys):
            count = sum(e["instrument"] == key for e in outcomes)
            chosen = i == self.row
            self.rows[i].setText(INSTRUMENTS[key].label)
            self.counts[i].setText(str(count) if count else "")
            for text in (self.rows[i], self.counts[i]):
                text["fg"] = HIGHLIGHT if chosen else WHITE
        self.band.setZ(FIRST_ROW_Y - ROW_STEP * self.row)
        if self.form is None:
            self._paint_entries()
        else:
            self._paint_form()

    def _paint_entries(self) -> None:
        key = self.keys[self.row]
        spec = INSTRUMENTS[key]
        entries = [e for e in self.services.profile.outcomes if e["instrument"] == key]
        self.side_title.setText("Entered")
        self.side_label.setText(spec.label)
        for text in self.side:
            text.setText("")
        unit = f" {spec.unit}" if spec.unit else ""
        newest = [e for _, _, e in sorted(((e["date"], i, e) for i, e in enumerate(entries)),
                                          key=lambda t: t[:2], reverse=True)]     # by date, then as entered
        lines = [(e["date"], SHORT_PHASE[e["phase"]], f"{_number(e['value'])}{unit}")
                 for e in newest[:SHOWN_ENTRIES]]
        if not entries:
            lines.append(("none yet: Enter adds one", "", ""))
        elif len(entries) > SHOWN_ENTRIES:
            lines.append((f"... and {len(entries) - SHOWN_ENTRIES} earlier", "", ""))
        for i, columns in enumerate(self.entry_rows):
            for text, value in zip(columns, lines[i] if i < len(lines) else ("", "", ""), strict=True):
                text.setText(value)
        self.side_note.setText(change_line(key, entries))

    def _paint_form(self) -> None:
        form = self.form
        spec = form.spec
        for columns in self.entry_rows:
            for text in columns:
                text.setText("")
        self.side_title.setText("New entry")
        self.side_label.setText(spec.label)
        lines: list[tuple[str, bool]] = []          # (text, whether it is the row being typed into)
        for i, name in enumerate(form.row_names):
            chosen = i == form.row
            marker, cursor = ("> ", "_") if chosen else ("", "")
            if name == "items":
                # Ten answers a line (a CEGEQ subscale takes up to 17), grouped by five to count them at a glance.
                answers = [f.text or "_" for f in form.items]
                for start in range(0, len(answers), ITEMS_PER_LINE):
                    chunk = answers[start:start + ITEMS_PER_LINE]
                    shown = "   ".join(" ".join(chunk[k:k + 5]) for k in range(0, len(chunk), 5))
                    span = f"{start + 1}-{start + len(chunk)}" if len(chunk) > 1 else f"{start + 1}"
                    lines.append((f"{marker}Items {span}: {shown}", chosen))
                continue
            text = {"date": f"Date: {form.date.text}{cursor}",
                    "phase": f"Phase: < {PHASE_LABELS[form.phase]} >",
                    "mode": f"Entered as: < {MODE_LABELS[form.mode]} >",
                    "value": f"Score: {form.value.text}{cursor}{spec.unit and ' ' + spec.unit}"}[name]
            lines.append((marker + text, chosen))
        if form.mode == "items":
            lines.append((f"Item {form.item + 1}: the score so far is "
                          f"{_number(sum(form.answers()) * spec.item_factor)}", False))
        for i, text in enumerate(self.side):
            line, chosen = lines[i] if i < len(lines) else ("", False)
            text.setText(line)
            text["fg"] = HIGHLIGHT if chosen else WHITE
        self.side_note.setText(form.item_hint() if form.mode == "items" else form.value_hint())

    def _say(self, text: str, colour=WHITE) -> None:
        self.message.setText(text)
        self.message["fg"] = colour

    def _set_hints(self, lines) -> None:
        for hint, line in zip(self.hints, lines, strict=True):
            hint.setText(line)

    # --- the form ----------------------------------------------------------------------------------------------
    def _open_form(self) -> None:
        key = self.keys[self.row]
        has_pre = any(e["instrument"] == key and e["phase"] == "pre" for e in self.services.profile.outcomes)
        self.form = OutcomeForm(key, today=self.today, phase="post" if has_pre else "pre")
        self._set_hints(HINT_FORM)
        self._say("")

    def _close_form(self) -> None:
        self.form = None
        self._set_hints(HINT_LIST)

    def _save(self) -> None:
        services, form = self.services, self.form
        try:
            kwargs = form.entry()
            entry = services.profile.add_outcome(kwargs.pop("instrument"), who=WHO, **kwargs)
        except (FieldError, OutcomeError) as exc:
            # Nothing was stored (add_outcome validates before it keeps); the form stays to be corrected.
            if str(exc).startswith("date "):
                form.row = form.row_names.index("date")
            self._say(str(exc), ERROR)
            return
        services.save_profile()
        services.session.event("outcome", **entry)
        services.audio.play("collect")
        unit = f" {form.spec.unit}" if form.spec.unit else ""
        phase = f", {SHORT_PHASE[entry['phase']]}" if entry["phase"] else ""
        self._close_form()
        self._say(f"Saved: {form.spec.label} {_number(entry['value'])}{unit}{phase}, {entry['date']}", GREEN)

    def _update_form(self, typed: list[str]) -> None:
        controls, form = self.services.controls, self.form
        for key in typed:
            form.type(key)
        for action, direction in (("up", -1), ("down", 1)):
            if controls.consume(action):
                form.move(direction)
        for action, direction in (("left", -1), ("right", 1)):
            if controls.consume(action):
                form.choose(direction)
        if controls.consume("back"):
            self._close_form()
            self._say("Cancelled: nothing was stored.", GREY)
        elif controls.consume("select"):
            if form.enter():
                self._save()
            elif form.error:
                self._say(form.error, ERROR)
            else:
                self._say("")

    # --- the frame ---------------------------------------------------------------------------------------------
    def update(self, dt_s: float, typed: list[str]) -> bool:
        """Run one frame; False once Esc has closed the panel."""
        controls = self.services.controls
        if self.form is not None:
            self._update_form(typed)
        else:
            self.row = move_row(controls, self.row, len(self.keys))
            if controls.consume("select"):
                self._open_form()
            elif controls.consume("back"):
                self.close()
                return False
        self.paint()
        return True

    def close(self) -> None:
        destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
        self.root.removeNode()
