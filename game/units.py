"""Units as the screen shows them: files, names and code keep ASCII (``deg``, ``uV``, ``kmh``), the patient reads
``°``, ``µV``, ``km/h``.

Three helpers, for three kinds of text:

>>> display_unit("deg"), display_unit("uV"), display_unit("kmh"), display_unit("reaches")
('°', 'µV', 'km/h', 'reaches')
>>> quantity(59.04, "deg"), quantity(12.34, "uV"), quantity(3.456, "km/h"), quantity(1.879, "m")
('59°', '12.3 µV', '3.46 km/h', '1.88 m')
>>> measure_label("mean_rotation_arc_deg"), measure_label("mean_speed_kmh"), measure_label("reaches_left")
('mean rotation arc (°)', 'mean speed (km/h)', 'reaches left')

and :func:`on_screen`, which the HUD applies to every text it draws, so a line written with ASCII units
anywhere in the game (a mini-game's counter, a notice) still shows the glyphs:

>>> on_screen("Turn 95 / 120 deg, rest below 15 uV (deg/s: 40)")
'Turn 95 / 120°, rest below 15 µV (°/s: 40)'

Panda3D's built-in font has ``°`` and ``µ`` (``tests/game/test_units.py`` checks every glyph used here);
it lacks arrows, so none is used.
"""
from __future__ import annotations

import math
import re

#: ASCII unit (as in files and names) -> what the screen shows. Unknown units ("reaches", "lifts") stay as they are.
DISPLAY: dict[str, str] = {
    "deg": "°", "dps": "°/s", "deg/s": "°/s",
    "uv": "µV", "uV": "µV", "mv": "mV", "mV": "mV",
    "kmh": "km/h", "km/h": "km/h", "m_s": "m/s", "m/s": "m/s",
    "m": "m", "cm": "cm", "mm": "mm", "s": "s", "ms": "ms",
    "pct": "%", "%": "%", "bpm": "bpm", "hz": "Hz", "Hz": "Hz", "n": "N", "N": "N",
}
#: Units written straight after the number (ISO 80000-3: no space before the degree sign).
_NO_SPACE = {"°"}

# Only whole ASCII unit words are rewritten: "degrees", "rotation_deg" or "uVolt" are left alone.
_ON_SCREEN = [
    (re.compile(r"(?<![\w/])deg/s\b"), "°/s"),
    (re.compile(r"(\d) ?deg\b"), r"\1°"),
    (re.compile(r"\(deg\)"), "(°)"),
    (re.compile(r"(?<![\w/])uV\b"), "µV"),
    (re.compile(r"(?<![\w/])kmh\b"), "km/h"),
]


def display_unit(unit: str) -> str:
    """The on-screen form of an ASCII unit; an unknown unit is returned unchanged."""
    return DISPLAY.get(unit, DISPLAY.get(unit.lower(), unit)) if unit else ""


def number(value: float, significant: int = 3) -> str:
    """``value`` to ``significant`` digits, never in exponent form, without trailing zeros.

    >>> number(129.6), number(3.5), number(1.879), number(0.0), number(-0.04)
    ('130', '3.5', '1.88', '0', '-0.04')
    """
    if not math.isfinite(value):
        return "-"
    if value == 0:
        return "0"
    decimals = max(0, significant - 1 - math.floor(math.log10(abs(value))))
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def quantity(value: float, unit: str, significant: int = 3) -> str:
    """A value with its unit as the screen shows it: ``quantity(59.04, "deg")`` is ``59°``."""
    shown = display_unit(unit)
    if not shown:
        return number(value, significant)
    return number(value, significant) + ("" if shown in _NO_SPACE else " ") + shown


def split_unit(name: str) -> tuple[str, str]:
    """A name ending in a unit, split: ``reach_height_left_m`` -> (``reach_height_left``, ``m``); else (name, "")."""
    stem, _, last = name.rpartition("_")
    if stem and (last in DISPLAY or last.lower() in DISPLAY):
        return stem, last
    return name, ""


def measure_label(name: str) -> str:
    """A measure's key as a label, its unit in brackets: ``mean_speed_kmh`` -> ``mean speed (km/h)``."""
    stem, unit = split_unit(name)
    words = stem.replace("_", " ")
    return f"{words} ({display_unit(unit)})" if unit else words


def on_screen(text: str) -> str:
    """Rewrite the ASCII units in a line of screen text as their glyphs (see the module's example)."""
    if "deg" not in text and "uV" not in text and "kmh" not in text:
        return text          # the common case: HUD counters set every frame
    for pattern, replacement in _ON_SCREEN:
        text = pattern.sub(replacement, text)
    return text
