"""The results screen says itself what matters after a game: each new baseline marked in its table (the notice the
game posted does not follow the player here), this time against last time; its menu is a row of three."""
import doctest

import scenes.progress
import scenes.results
from game.minigame_api import MiniGameResult
from game.rewards import Award
from scenes.results import ResultsScene, table_rows
from tests.scenes.screen_layout import scene_services, screen_boxes
from tests.scenes.test_screens_layout import full_award, long_result, wind_gods_profile

ASPECT = 16 / 9


def texts(services) -> list[str]:
    return [b.label for b in screen_boxes(services.aspect2d) if b.kind == "text"]


def rows_marked(services) -> list[str]:
    """The table's labels on the same line as a "new baseline" mark."""
    boxes = [b for b in screen_boxes(services.aspect2d) if b.kind == "text"]
    marks = [b for b in boxes if b.label == "new baseline"]
    return sorted(b.label for b in boxes for m in marks
                  if b.label != "new baseline" and abs(b.bottom - m.bottom) < 0.01 and b.left < -1.0)


def enter(services, **kwargs):
    scene = ResultsScene(services)
    defaults = {"game": "three_wind_gods", "result": long_result(), "award": full_award()}
    scene.enter(**{**defaults, **kwargs})
    return scene


def test_the_module_examples_hold():
    assert doctest.testmod(scenes.results).failed == 0
    assert doctest.testmod(scenes.progress).failed == 0


def test_the_baselines_this_game_just_raised_are_marked_from_the_profile_history():
    services = scene_services(ASPECT, profile=wind_gods_profile())
    scene = enter(services)
    try:
        assert scene.new_baselines == {"mean_rotation_arc_deg": 140.0, "mean_flexion_arc_deg": 90.0}
        assert rows_marked(services) == ["mean flexion arc (°)", "mean rotation arc (°)"]
    finally:
        scene.exit()


def test_the_mini_game_host_may_say_which_baselines_it_set():
    services = scene_services(ASPECT, profile=wind_gods_profile())
    scene = enter(services, new_baselines={"mean_lateral_arc_deg": 61.0})
    try:
        assert rows_marked(services) == ["mean lateral arc (°)"]
    finally:
        scene.exit()


def test_an_aborted_game_or_an_equal_value_from_another_game_marks_nothing():
    services = scene_services(ASPECT, profile=wind_gods_profile())
    scene = enter(services, result=long_result(aborted=True))
    try:
        assert rows_marked(services) == [] and "Game ended" in texts(services)
    finally:
        scene.exit()
    profile = wind_gods_profile()
    profile.set_baseline("cervical_rotation_deg", 151.0, "Configure: measured")   # the same value, set elsewhere
    services = scene_services(ASPECT, profile=profile)
    scene = enter(services)
    try:
        assert rows_marked(services) == ["mean flexion arc (°)"]
    finally:
        scene.exit()


def test_the_table_shows_the_baseline_measures_first_and_only_numbers():
    measures = {"notes": 9, "perfect": True, "mean_speed_kmh": 4.2, "name": "x", "collisions": 3}
    assert table_rows(measures, {"mean_speed_kmh": "walking_speed_kmh"}) == [
        ("mean_speed_kmh", 4.2), ("notes", 9), ("collisions", 3)]


def test_this_time_and_last_time_with_units_in_the_labels():
    services = scene_services(ASPECT)
    result = MiniGameResult(success=True, summary=["You reached the room."],
                            measures={"mean_speed_kmh": 4.236, "collisions": 3})
    scene = enter(services, game="temple_of_magupta", result=result, award=Award("temple_of_magupta", {}, 0.0, []),
                  previous={"mean_speed_kmh": 3.9})
    try:
        shown = texts(services)
        assert {"mean speed (km/h)", "4.24", "3.9", "collisions", "3", "-"} <= set(shown)
    finally:
        scene.exit()


def test_the_menu_is_a_row_that_arrows_and_enter_work():
    services = scene_services(ASPECT)
    scene = enter(services)
    try:
        centres = [b.getX() for b in scene.menu.buttons]
        assert centres == sorted(centres) and len({round(b.getZ(), 6) for b in scene.menu.buttons}) == 1
        services.controls.inject("right")
        services.controls.inject("down")        # the scripted patient presses Down: a row takes it as Right
        services.controls.begin_frame()
        scene.update(1 / 30)
        assert scene.menu.keys[scene.menu.index] == "ship"
        services.controls.inject("select")
        services.controls.begin_frame()
        scene.update(1 / 30)
        assert services.flow.requests[-1][0] == "Ship"
    finally:
        scene.exit()
