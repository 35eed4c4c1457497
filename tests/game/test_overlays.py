"""The Tab panel's one-line readings: a webcam frame or a 4×4 matrix on the bus never floods the panel."""
from game.overlays import _format


def test_each_kind_of_value_reads_on_one_short_line():
    assert _format(1.234) == "1.23"
    assert _format((0.1, 0.2, 0.3)) == "(0.10, 0.20, 0.30)"
    assert _format({"image": object(), "K": [], "dist": [], "frame": 3}) == "4 entries"
    assert _format([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) == "4×4 matrix"
    long = _format("x" * 200)
    assert len(long) == 40 and long.endswith("...")
    assert _format("left") == "left"
