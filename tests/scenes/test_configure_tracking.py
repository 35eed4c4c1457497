"""Configure > Tracking and measures, driven by keys as the therapist does: on a marker rig every measure is
available; on a markerless rig each one the root cannot deliver says why, live as the rig changes; a measure with
no signal now says so; the table is readable on 16:9, 16:10 and 4:3 and Esc brings the menu back."""
from __future__ import annotations

import pytest

from game.discovery import BUILTIN_DIR, discover
from scenes.configure_tracking import MARKER_RIG, table_rows
from tests.game.markerless_feed import publish, three_cells
from tests.scenes.screen_layout import layout_problems, screen_boxes
from tests.scenes.test_configure import Screen

GAMES = discover([BUILTIN_DIR]).games


@pytest.fixture
def screen(tmp_path):
    s = Screen(tmp_path, minigames=GAMES)
    yield s
    s.close()


def open_tracking(screen) -> None:
    screen.choose("tracking")
    assert screen.scene.tracking is not None


def test_a_marker_rig_measures_everything(screen):
    for name in ("gait.speed_kmh", "reach.left.height_m", "reach.right.height_m", "head.flexion_deg",
                 "head.lateral_deg", "head.rotation_deg"):
        screen.services.bus.publish(name, 1.0)
    open_tracking(screen)
    assert screen.says(MARKER_RIG)
    rows = {key: status for key, _, status, _ in screen.scene.tracking.rows}
    assert rows["head.rotation"] == "Available" and rows["gait.speed_kmh"] == "Available"
    assert rows["trunk"].startswith("Available")
    assert not any(status.startswith("Not available") for status in rows.values())
    assert screen.says("Three Wind Gods")                 # which games read each measure
    screen.press("escape")
    assert screen.scene.tracking is None and not screen.scene.menu.root.isHidden()


def test_a_measure_without_a_signal_now_says_so(screen):
    open_tracking(screen)                                 # nothing on the bus: a rig with no tracker
    rows = {key: status for key, _, status, _ in screen.scene.tracking.rows}
    assert rows["gait.speed_kmh"] == "Measured by this rig, but no signal now"


def test_a_markerless_rig_says_which_measures_it_cannot_deliver_and_why_live(screen):
    bus = screen.services.bus
    publish(bus, three_cells(measures={"gait.speed_kmh": "no ankle or heel seen by any cell"}))
    for name in ("reach.left.height_m", "reach.right.height_m", "head.flexion_deg", "head.lateral_deg",
                 "head.rotation_deg"):
        bus.publish(name, 1.0)
    open_tracking(screen)
    assert screen.says("A markerless rig: 3 cells, 1 person seen")
    assert screen.says("Not available: no ankle or heel seen by any cell")
    rows = {key: status for key, _, status, _ in screen.scene.tracking.rows}
    assert rows["head.rotation"] == "Available"
    # the patient turns away: the root loses the face, and the table follows without reopening
    publish(bus, three_cells(measures={"head.rotation": "no ear, eye or nose seen by any cell"}))
    screen.frame()
    rows = {key: status for key, _, status, _ in screen.scene.tracking.rows}
    assert rows["head.rotation"] == "Not available: no ear, eye or nose seen by any cell"
    assert rows["gait.speed_kmh"] != "Not available: no ankle or heel seen by any cell"


@pytest.mark.parametrize("aspect", [16 / 9, 16 / 10, 4 / 3], ids=["16:9", "16:10", "4:3"])
def test_the_table_is_readable(tmp_path, aspect):
    screen = Screen(tmp_path, aspect=aspect, minigames=GAMES)
    try:
        publish(screen.services.bus, three_cells(measures={
            "gait.speed_kmh": "no ankle or heel seen by any cell: the sensors are too high or the treadmill hides "
                              "the feet",
            "head.rotation": "no ear, eye or nose seen by any cell", "trunk": "no hips seen"}))
        open_tracking(screen)
        problems = layout_problems(screen_boxes(screen.scene.hud.root), aspect)
        assert not problems, "\n".join(problems)
    finally:
        screen.close()


def test_rows_name_the_games_that_read_each_measure():
    from input_plugins.bus import SignalBus
    rows = {key: label for key, label, _, _ in table_rows(SignalBus(clock=lambda: 0.0), GAMES)}
    assert "Temple of Magupta" in rows["gait.speed_kmh"]
    assert "Lantern Lift" in rows["reach"] and "Three Wind Gods" in rows["head.rotation"]


@pytest.mark.parametrize("aspect", [16 / 9, 16 / 10], ids=["16:9", "16:10"])
def test_the_menu_with_its_new_entry_stays_on_the_panel(tmp_path, aspect):
    screen = Screen(tmp_path, aspect=aspect, minigames=GAMES)
    try:
        assert "tracking" in screen.scene.menu.keys
        problems = layout_problems(screen_boxes(screen.scene.hud.root), aspect)
        assert not problems, "\n".join(problems)
    finally:
        screen.close()
