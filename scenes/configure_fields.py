"""Typed fields of the Configure screen and the ranges a typed goal or threshold must lie in.

A field keeps the characters typed into it; :meth:`Field.number` reads them as a number inside a range,
or raises :class:`FieldError` with the sentence the screen shows ("2.5.1 is not a number ...")::

    field = Field(allowed="0123456789.")
    for key in ("1", "2", "0"):
        field.type(key)
    field.number(10, 200, "The goal of Neck rotation", "deg")      # 120.0
    Field("250").number(10, 200, "The goal of Neck rotation", "deg")
    # FieldError: The goal of Neck rotation must lie between 10 and 200°; 250° was not kept

>>> limits("cervical_rotation_deg", "goal")
(10.0, 200.0)
>>> with_unit(120.0, "deg"), with_unit(4.2, "km/h"), with_unit(2.5, "uV")
('120°', '4.2 km/h', '2.5 µV')
>>> Field("4.2.1").number(0.5, 8.0, "The goal", "km/h")
Traceback (most recent call last):
...
scenes.configure_fields.FieldError: 4.2.1 is not a number; type digits with one decimal point, e.g. 4.2
"""
from __future__ import annotations

import math

from profiles.parameters import PARAMETERS

NUMBER_CHARS = "0123456789."
SIGNED_CHARS = NUMBER_CHARS + "-"
DATE_CHARS = "0123456789-"
MAX_CHARS = 10


class FieldError(ValueError):
    """A typed value that is not a number or lies outside its range; the message is what the screen shows."""


#: How each unit is written on screen (the profile keeps the ASCII unit names).
UNIT_GLYPHS = {"deg": "°", "uV": "µV"}


def unit_text(unit: str) -> str:
    return UNIT_GLYPHS.get(unit, unit)


def with_unit(value: float, unit: str) -> str:
    """``value`` with its unit as a reader writes it: 120°, 4.2 km/h, 2.5 µV, 10 %."""
    shown = unit_text(unit)
    number = f"{value:g}"
    if not shown:
        return number
    return f"{number}{shown}" if shown == "°" else f"{number} {shown}"


#: parameter -> (lowest goal, highest goal, largest minimum difference). A goal outside these is a typing slip,
#: not a patient: walking 0.5-8 km/h (a brisk walk is ~6), a wrist reached 0.8-2.6 m above the floor, the neck's
#: arcs from side to side (schema 2) up to the healthy extremes (rotation ~180°, flexion-extension ~150°, lateral
#: flexion ~100°, reference 7.5.1.4), trapezius RMS levels up to 100 µV. The minimum difference may be 0 (every
#: better session becomes the baseline) and at most what day-to-day variation could plausibly be.
GOAL_LIMITS: dict[str, tuple[float, float, float]] = {
    "walking_speed_kmh": (0.5, 8.0, 2.0),
    "reach_height_left_m": (0.8, 2.6, 0.5),
    "reach_height_right_m": (0.8, 2.6, 0.5),
    "cervical_flexion_deg": (10.0, 180.0, 60.0),
    "cervical_rotation_deg": (10.0, 200.0, 60.0),
    "cervical_lateral_deg": (10.0, 120.0, 60.0),
    "emg_rest_uv": (0.5, 100.0, 20.0),
    "emg_relax_threshold_uv": (0.5, 100.0, 20.0),
}
#: Parameters added later without an entry above are bounded by their unit.
UNIT_LIMITS: dict[str, tuple[float, float, float]] = {
    "km/h": (0.5, 8.0, 2.0), "m": (0.3, 3.0, 0.5), "deg": (1.0, 200.0, 60.0), "uV": (0.5, 100.0, 20.0),
}
#: The goal percentage sets the default goal above (or, negative, below) the baseline.
PERCENT_LIMITS = (-50.0, 100.0)


def limits(name: str, kind: str) -> tuple[float, float]:
    """The range of ``kind`` ("goal", "percent" or "min_difference") for parameter ``name``."""
    if kind == "percent":
        return PERCENT_LIMITS
    spec = PARAMETERS[name]
    low, high, most = GOAL_LIMITS.get(name) or UNIT_LIMITS.get(spec.unit) or (0.0, max(10.0, spec.default * 10), 0.0)
    if kind == "goal":
        return (low, high)
    if kind == "min_difference":
        return (0.0, most or (high - low) / 2)
    raise KeyError(f"no typed field {kind!r}; use goal, percent or min_difference")


class Field:
    """The characters typed into one field. ``allowed`` are the characters it takes; a dash only comes first."""

    def __init__(self, text: str = "", allowed: str = NUMBER_CHARS, max_chars: int = MAX_CHARS,
                 replace: bool = False) -> None:
        self.text = text
        self.allowed = allowed
        self.max_chars = max_chars
        #: the text is a proposal (today's date): the first character typed replaces it, Backspace edits it
        self.replace = replace

    def type(self, key: str) -> bool:
        """Apply one key (a character or ``backspace``); True if the text changed."""
        replace, self.replace = self.replace, False
        if key == "backspace":
            if not self.text:
                return False
            self.text = self.text[:-1]
            return True
        if replace and len(key) == 1 and key in self.allowed:
            self.text = ""
        if len(key) != 1 or key not in self.allowed or len(self.text) >= self.max_chars:
            return False
        if key == "-" and self.allowed == SIGNED_CHARS and self.text:
            return False          # a sign goes first; a date's dashes go anywhere
        self.text += key
        return True

    def number(self, low: float, high: float, what: str, unit: str = "") -> float:
        """The text as a number within ``low..high``; raises :class:`FieldError` saying what to type instead."""
        text = self.text.strip()
        if not text:
            raise FieldError(f"{what}: nothing was typed; type a number from {low:g} to {with_unit(high, unit)}")
        try:
            value = float(text)
        except ValueError:
            raise FieldError(f"{text} is not a number; type digits with one decimal point, e.g. 4.2") from None
        if not math.isfinite(value):
            raise FieldError(f"{text} is not a number; type digits with one decimal point, e.g. 4.2")
        if not low <= value <= high:
            raise FieldError(f"{what} must lie between {low:g} and {with_unit(high, unit)}; "
                             f"{with_unit(value, unit)} was not kept")
        return value
