"""Which measures the running rig delivers (`game.markerless_measures`): a marker rig all of them, a markerless
root what its ``markerless.measures`` says; a game's signals mapped to their measures; a broken value trusted to
switch nothing off. The module's usage examples run too."""
from __future__ import annotations

import doctest

import game.markerless_measures as measures
from game.markerless_measures import MEASURES, is_markerless, notice_line, rig_measures, unmeasured
from input_plugins.bus import SignalBus
from tests.game.markerless_feed import publish, three_cells


def test_the_module_examples_run():
    assert doctest.testmod(measures).failed == 0


def test_a_marker_rig_measures_everything():
    bus = SignalBus(clock=lambda: 0.0)
    bus.publish("head.rotation_deg", 3.0)
    assert rig_measures(bus.value) == {m: None for m in MEASURES}
    assert not is_markerless(bus.value)
    assert unmeasured(bus.value, ("head.rotation_deg", "gait.speed_kmh", "reach.left.height_m")) == {}


def test_a_markerless_rig_says_which_it_cannot_and_why():
    bus = SignalBus(clock=lambda: 0.0)
    publish(bus, three_cells(measures={"gait.speed_kmh": "no ankle or heel seen", "head.rotation": "no ear seen"}))
    assert is_markerless(bus.value)
    table = rig_measures(bus.value)
    assert table["gait.speed_kmh"] == "no ankle or heel seen" and table["reach"] is None
    missing = unmeasured(bus.value, ("head.flexion_deg", "head.rotation_deg", "gait.speed_kmh", "emg.x.rms_uv"))
    assert missing == {"head.rotation_deg": "no ear seen", "gait.speed_kmh": "no ankle or heel seen"}
    assert notice_line(missing) == ("Not measured by this rig: neck rotation (no ear seen); walking speed "
                                    "(no ankle or heel seen)")
    assert notice_line({}) == ""


def test_a_broken_measures_value_switches_nothing_off_and_a_new_measure_is_kept():
    assert rig_measures({"markerless.measures": "all broken"}.get) == {m: None for m in MEASURES}
    table = rig_measures({"markerless.measures": {"hand.grip": "no hands seen", "reach": ""}}.get)
    assert table["hand.grip"] == "no hands seen" and table["reach"] is None
