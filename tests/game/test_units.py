"""Units on screen: the glyphs for the ASCII units of names and files, and a font that has every one of them."""
import doctest

from panda3d.core import DynamicTextGlyph

import game.units
from game.hud import FONT_PATH, game_font
from game.units import DISPLAY, on_screen, quantity


def test_the_module_examples_hold():
    assert doctest.testmod(game.units).failed == 0


def test_names_and_words_that_merely_contain_a_unit_are_left_alone():
    text = "rotation_deg and degrees, uVolt, the kmh_limit"
    assert on_screen(text) == text


def test_numbers_with_units_read_as_a_person_writes_them():
    assert quantity(151.0, "deg") == "151°"
    assert quantity(0.0, "uV") == "0 µV"
    assert quantity(4.35, "kmh") == "4.35 km/h"
    assert quantity(1234.6, "m") == "1235 m"          # never 1.23e+03
    assert quantity(3, "reaches") == "3 reaches"      # a unit the table does not know stays as written


def test_the_bundled_font_has_every_glyph_the_screens_use():
    """A missing glyph is drawn as an empty box: Panda3D hands back its plain placeholder instead of a glyph."""
    font = game_font()
    used = set("".join(DISPLAY.values())) | set("×→…") | set("0123456789")
    missing = [ch for ch in sorted(used) if not isinstance(font.getGlyph(ord(ch)), DynamicTextGlyph)]
    assert not missing, f"{FONT_PATH.name} lacks {missing}"
    assert not isinstance(font.getGlyph(0xE000), DynamicTextGlyph)   # the check itself can fail


def test_the_font_is_redistributable_and_its_licence_travels_with_it():
    licence = (FONT_PATH.parent / "LICENSE").read_text()
    assert FONT_PATH.name in licence and "Bitstream" in licence and "Permission is hereby granted" in licence
