"""The body line beside a mini-game: heart rate and electrode problems, never stale values."""
from game.body_status import body_status


def test_heart_rate_and_electrode_problems_are_named():
    values = {"heart.rate_bpm": 71.6, "emg.trapezius_left.quality": "ok",
              "emg.trapezius_right.quality": "saturated"}
    assert body_status(values.get, lambda n: n in values) == "Heart 72 bpm    right electrode: saturated"


def test_stale_or_missing_signals_show_nothing():
    values = {"heart.rate_bpm": 71.6, "emg.trapezius_left.quality": "electrode off"}
    assert body_status(values.get, lambda n: False) == ""
    assert body_status({}.get, lambda n: True) == ""
