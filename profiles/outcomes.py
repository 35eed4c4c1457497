"""Clinical outcomes: the study's instruments (reference 7.5.1.4), validated when entered, kept in the profile.

Each entry is one administration of one instrument: its score, the date it was taken, and whether it is
the pre-test (before the weeks of gaming), the post-test (after them) or neither. Questionnaires can be
entered item by item (the score is computed and every item range-checked) or as the total::

    entry = outcome_entry("sus", items=[3, 4, 2, 4, 3, 4, 3, 3, 4, 3], date="2026-11-02", phase="post")
    entry["value"]                      # 82.5: the sum of the ten 0-4 answers x 2.5
    outcome_entry("pain_vas_cm", value=5.9, date="2026-10-01", phase="pre")
    outcome_entry("walk_6min_m", value=-3, date="2026-10-01")      # OutcomeError: 0..1200 m

>>> outcome_entry("sus", items=[4] * 10, date="2026-11-02", phase="post")["value"]
100.0
>>> pre_post([outcome_entry("pdi", value=30, date="2026-10-01", phase="pre"),
...           outcome_entry("pdi", value=22, date="2026-11-01", phase="post")])["pdi"]
(30.0, 22.0)
"""
from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from typing import Any, NamedTuple

PHASES = ("pre", "post", "")


class OutcomeError(ValueError):
    """A value, an item, a date or a phase that the instrument does not allow; the message says the fix."""


class Instrument(NamedTuple):
    label: str
    unit: str
    low: float                  # the score's range
    high: float
    better: str                 # "higher" or "lower": which way is improvement
    items: int = 0              # questionnaire items (0: a single measured value)
    item_low: float = 0.0
    item_high: float = 0.0
    item_factor: float = 1.0    # score = sum of the items x this


#: The instruments of 7.5.1.4. The CEGEQ subscales are the summed scores of their statements (0-7 each);
#: the 17 statements the study used are split unevenly over the four subscales, so a subscale takes from 1 to
#: 17 items and its range follows the items entered; a typed total is checked against all 17.
INSTRUMENTS: dict[str, Instrument] = {
    "sus": Instrument("System Usability Scale", "", 0, 100, "higher", 10, 0, 4, 2.5),
    "pdi": Instrument("Pain Disability Index", "", 0, 70, "lower", 7, 0, 10, 1.0),
    "pain_vas_cm": Instrument("Pain intensity (VAS)", "cm", 0, 10, "lower"),
    "walk_6min_m": Instrument("6-minute walk test", "m", 0, 1200, "higher"),
    "cegeq_enjoyment": Instrument("CEGEQ enjoyment", "", 0, 119, "higher", -17, 0, 7, 1.0),
    "cegeq_frustration": Instrument("CEGEQ frustration", "", 0, 119, "lower", -17, 0, 7, 1.0),
    "cegeq_environment": Instrument("CEGEQ environment", "", 0, 119, "higher", -17, 0, 7, 1.0),
    "cegeq_gameplay": Instrument("CEGEQ game play", "", 0, 119, "higher", -17, 0, 7, 1.0),
    "satisfaction": Instrument("Overall satisfaction", "", 0, 10, "higher"),
    "motivation": Instrument("Motivation (7-point Likert)", "", 1, 7, "higher"),
    "motivated_exercise": Instrument("Motivated to exercise (1 yes, 0 no)", "", 0, 1, "higher"),
}


def _check_date(date: str | None) -> str:
    if date is None or date == "":
        return _dt.date.today().isoformat()
    try:
        day = _dt.date.fromisoformat(str(date))
    except ValueError as exc:
        raise OutcomeError(f"date {date!r} is not a date; write it as YYYY-MM-DD, e.g. 2026-11-02") from exc
    if day > _dt.date.today():
        raise OutcomeError(f"date {day.isoformat()} is in the future; give the day the test was taken")
    return day.isoformat()


def outcome_entry(instrument: str, *, value: float | None = None, items: Sequence[float] | None = None,
                  date: str | None = None, phase: str = "", note: str = "") -> dict[str, Any]:
    """One validated outcome entry (a plain dict, as the profile stores it); raises :class:`OutcomeError`."""
    if instrument not in INSTRUMENTS:
        raise OutcomeError(f"unknown instrument {instrument!r}; use one of {sorted(INSTRUMENTS)}")
    spec = INSTRUMENTS[instrument]
    if phase not in PHASES:
        raise OutcomeError(f"phase {phase!r}: use 'pre' (before the weeks of gaming), 'post' (after) or leave it out")
    if (value is None) == (items is None):
        raise OutcomeError(f"{instrument}: give either the score or the items, not both and not neither")
    entry: dict[str, Any] = {"instrument": instrument, "date": _check_date(date), "phase": phase}
    if items is not None:
        if spec.items == 0:
            raise OutcomeError(f"{instrument} ({spec.label}) is one measured value: give the value")
        answers = [float(a) for a in items]
        if spec.items > 0 and len(answers) != spec.items:
            raise OutcomeError(f"{instrument} has {spec.items} items; {len(answers)} were given")
        if spec.items < 0 and not 1 <= len(answers) <= -spec.items:
            raise OutcomeError(f"{instrument} takes 1 to {-spec.items} items; {len(answers)} were given")
        for number, answer in enumerate(answers, start=1):
            if not spec.item_low <= answer <= spec.item_high:
                raise OutcomeError(f"{instrument} item {number} is {answer:g}; answers run "
                                   f"{spec.item_low:g}-{spec.item_high:g}")
        value = sum(answers) * spec.item_factor
        entry["items"] = answers
    try:
        score = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise OutcomeError(f"{instrument}: {value!r} is not a number") from exc
    if not spec.low <= score <= spec.high:
        unit = f" {spec.unit}" if spec.unit else ""
        raise OutcomeError(f"{instrument} ({spec.label}) is {score:g}{unit}; it runs {spec.low:g}-{spec.high:g}{unit}")
    entry["value"] = round(score, 3)
    if note:
        entry["note"] = str(note)
    return entry


def check_entries(entries: Any, where: str) -> list[dict[str, Any]]:
    """Validate stored entries (as read from a profile); raises OutcomeError naming the entry and the field."""
    if entries is None:
        return []
    if not isinstance(entries, list):
        raise OutcomeError(f"{where}: outcomes must be a list of entries")
    checked = []
    for number, entry in enumerate(entries, start=1):
        if not isinstance(entry, dict):
            raise OutcomeError(f"{where}: outcome {number} is not a mapping")
        try:
            checked.append(outcome_entry(str(entry.get("instrument")), value=entry.get("value"),
                                         date=str(entry.get("date") or ""), phase=str(entry.get("phase") or ""),
                                         note=str(entry.get("note") or "")))
        except OutcomeError as exc:
            raise OutcomeError(f"{where}: outcome {number}: {exc}") from exc
        if "items" in entry:
            checked[-1]["items"] = entry["items"]
    return checked


def pre_post(entries: Sequence[dict[str, Any]]) -> dict[str, tuple[float | None, float | None]]:
    """Per instrument: (the latest pre-test value, the latest post-test value), either None when missing."""
    out: dict[str, tuple[float | None, float | None]] = {}
    for entry in sorted(entries, key=lambda e: e["date"]):
        pre, post = out.get(entry["instrument"], (None, None))
        if entry["phase"] == "pre":
            pre = entry["value"]
        elif entry["phase"] == "post":
            post = entry["value"]
        out[entry["instrument"]] = (pre, post)
    return out
