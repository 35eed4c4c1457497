"""The screens of the ship, the island, the results, the progress and the inventory, built without a window in the
states a patient meets (a fresh profile, a full one, every tablet, a long summary with every reward), checked by
their on-screen boxes: no text over another or leaving the screen, none across a panel's edge, nothing in the
notices' band; and a notice posted on each keeps to its band.

``SCREENS`` is also what ``bench/``-free tools use to render these states to PNG for a look (see
``tests/scenes/screen_layout.py``)."""
from __future__ import annotations

from collections.abc import Callable

import pytest

from game.hud import NOTICE_BAND
from game.minigame_api import MiniGameResult
from game.rewards import Award, Inventory
from profiles.profile import Profile
from scenes.inventory import InventoryScene
from scenes.island import IslandScene
from scenes.progress import ProgressScene
from scenes.results import ResultsScene
from scenes.ship import ShipScene
from tests.scenes.screen_layout import Box, assert_readable, layout_problems, scene_services, screen_boxes

ASPECTS = {"16:9": 16 / 9, "16:10": 16 / 10}      # 1024x576 and 1920x1080 alike; 1280x800, a common projector


def full_profile() -> Profile:
    """A patient some weeks in: every parameter measured, most improved, one goal reached."""
    profile = Profile.new("P-0042", "Alexandra")
    start = {"walking_speed_kmh": 3.1, "reach_height_left_m": 1.71, "reach_height_right_m": 1.84,
             "cervical_flexion_deg": 82.0, "cervical_rotation_deg": 118.0, "cervical_lateral_deg": 61.0}
    now = {"walking_speed_kmh": 4.35, "reach_height_left_m": 1.93, "reach_height_right_m": 1.84,
           "cervical_flexion_deg": 90.0, "cervical_rotation_deg": 140.0, "cervical_lateral_deg": 58.0}
    for name, value in start.items():
        profile.set_baseline(name, value, "measured in Configure")
    for name, value in now.items():
        profile.set_baseline(name, value, "Temple of Magupta: mean_speed_kmh 4.35")
    profile.set_goal("reach_height_left_m", 1.9, "therapist")
    return profile


def full_inventory() -> Inventory:
    return Inventory(counts={"shell": 127, "coin": 46, "jade": 15, "mask": 8}, bonus_points=227.5,
                     tablets=[1, 2, 3, 4, 5])


def full_award() -> Award:
    return Award("three_wind_gods", {"shell": 14, "coin": 5, "jade": 2, "mask": 1}, 15.0, [5, 6], True)


def long_result(aborted: bool = False) -> MiniGameResult:
    return MiniGameResult(
        success=not aborted, aborted=aborted, artifacts={"shell": 14},
        summary=["You played all 3 melodies through the whole range of each movement.",
                 "12 smooth movements, 1 wrong pipe; your turn covered 151 deg from left to right.",
                 "Mean arcs: nod 97 deg, turn 151 deg, tilt 58 deg.",
                 "The Listener sang with you to the end."],
        measures={"notes_played": 9, "mean_flexion_arc_deg": 97.5, "mean_rotation_arc_deg": 151.0,
                  "mean_lateral_arc_deg": 58.04, "movements_flexion": 4, "smooth_movements": 12})


def wind_gods_profile() -> Profile:
    profile = full_profile()
    profile.set_baseline("cervical_rotation_deg", 151.0, "Three Wind Gods: mean_rotation_arc_deg 151")
    profile.set_baseline("cervical_flexion_deg", 97.5, "Three Wind Gods: mean_flexion_arc_deg 97.5")
    return profile


def _ship_fresh(aspect):
    services = scene_services(aspect)
    return services, ShipScene(services), {}


def _ship_back(aspect):
    services = scene_services(aspect, profile=full_profile(), inventory=full_inventory())
    return services, ShipScene(services), {"award": full_award()}


def _island(aspect):
    services = scene_services(aspect)
    return services, IslandScene(services), {}


def _island_prompt(aspect):
    services = scene_services(aspect)
    return services, IslandScene(services), {"travel_to": "three_wind_gods"}


def _results(aspect, aborted=False, game="three_wind_gods"):
    services = scene_services(aspect, profile=wind_gods_profile(), inventory=full_inventory())
    previous = {"notes_played": 9, "mean_rotation_arc_deg": 118.0, "mean_flexion_arc_deg": 82.0}
    return services, ResultsScene(services), {"game": game, "result": long_result(aborted), "award": full_award(),
                                              "previous": previous}


def _results_short(aspect):
    services = scene_services(aspect)
    result = MiniGameResult(success=False, aborted=False, summary=["0 of 6 lanterns lit before the night fell."],
                            measures={"lanterns_lit": 0, "best_left_m": 1.984, "best_right_m": 1.978})
    return services, ResultsScene(services), {"game": "lantern_lift", "result": result,
                                              "award": Award("lantern_lift", {}, 0.0, [])}


def _progress_empty(aspect):
    services = scene_services(aspect)
    return services, ProgressScene(services), {}


def _progress_full(aspect):
    services = scene_services(aspect, profile=full_profile())
    return services, ProgressScene(services), {}


def _inventory(aspect):
    services = scene_services(aspect, inventory=full_inventory())
    return services, InventoryScene(services), {}


SCREENS: dict[str, Callable] = {
    "ship_fresh": _ship_fresh, "ship_back": _ship_back, "island": _island, "island_prompt": _island_prompt,
    "island_map": _island,
    "results": _results, "results_aborted": lambda a: _results(a, aborted=True), "results_short": _results_short,
    "progress_empty": _progress_empty, "progress_full": _progress_full, "inventory": _inventory,
}
FRAMES = {"island_prompt": 2}     # frames to run before looking (the island's prompt is set by its update)
THEN = {"island_map": lambda scene: scene.open_map()}


def build(name: str, aspect: float):
    """The scene ``name`` of :data:`SCREENS`, entered and run for its frames; returns (services, scene)."""
    services, scene, kwargs = SCREENS[name](aspect)
    scene.enter(**kwargs)
    for _ in range(FRAMES.get(name, 0)):
        scene.update(1 / 30)
        services.notices.update(1 / 30)
    THEN.get(name, lambda scene: None)(scene)
    return services, scene


def assert_readable_with_a_notice(services, aspect: float, what: str) -> None:
    """The screen as it is, then with a long notice posted: both readable, the notice inside its band."""
    assert_readable(services.aspect2d, aspect, what)
    services.notices.post("New baseline: neck rotation 151 deg. Skipped mini-game /home/clinic/games/broken: "
                          "ModuleNotFoundError: No module named 'not_a_module_anywhere'")
    boxes = assert_readable(services.aspect2d, aspect, what + " with a notice")
    notice = [b for b in boxes if b.notice and b.kind == "text"]
    assert len(notice) == 1 and notice[0].bottom >= NOTICE_BAND[0] and notice[0].top <= NOTICE_BAND[1], notice
    services.notices.scene_changed()


@pytest.mark.parametrize("aspect", list(ASPECTS.values()), ids=list(ASPECTS))
@pytest.mark.parametrize("name", [n for n in SCREENS if not n.startswith("island")])
def test_the_screen_is_readable_and_leaves_the_notice_band_free(name, aspect):
    services, scene = build(name, aspect)
    try:
        assert_readable_with_a_notice(services, aspect, name)
    finally:
        scene.exit()


@pytest.mark.parametrize("aspect", list(ASPECTS.values()), ids=list(ASPECTS))
def test_every_tablet_fits_the_reader(aspect):
    services, scene = build("inventory", aspect)
    try:
        for index in range(len(scene.tiles)):
            scene.selected = index
            scene._paint()
            assert_readable(services.aspect2d, aspect, f"inventory, tablet {index + 1}")
    finally:
        scene.exit()


@pytest.mark.parametrize("aspect", list(ASPECTS.values()), ids=list(ASPECTS))
def test_the_island_on_arrival_near_a_symbol_and_with_its_map_is_readable(aspect):
    """One island for the three (building its world is the costly part)."""
    services, scene = build("island", aspect)
    try:
        assert_readable_with_a_notice(services, aspect, "island")
        scene.travel("three_wind_gods")
        scene.update(1 / 30)
        assert "walk into the symbol" in scene.prompt.textNode.getText()
        assert_readable_with_a_notice(services, aspect, "island, near a symbol")
        scene.open_map()
        assert_readable_with_a_notice(services, aspect, "island map")
    finally:
        scene.exit()


def test_the_checker_finds_what_it_is_for():
    """The checks fail where they should: two texts over each other, a text off the screen or over a panel's edge,
    a scene's text in the notices' band."""
    a = Box("text", "a", 0.0, 0.5, 0.0, 0.07)
    assert layout_problems([a], 16 / 9) == []
    assert "texts overlap" in layout_problems([a, Box("text", "b", 0.4, 0.9, 0.05, 0.12)], 16 / 9)[0]
    assert "off the screen" in layout_problems([Box("text", "c", 1.7, 1.9, 0.0, 0.07)], 16 / 9)[0]
    assert "across a frame" in layout_problems([a, Box("frame", "panel", 0.3, 1.0, -0.5, 0.5)], 16 / 9)[0]
    assert "notices' band" in layout_problems([Box("text", "d", 0.0, 0.5, 0.7, 0.77)], 16 / 9)[0]
    assert layout_problems([a, Box("frame", "panel", -0.1, 1.0, -0.5, 0.5)], 16 / 9) == []


def test_the_boxes_are_the_texts_on_screen():
    aspect = ASPECTS["16:9"]
    services, scene = build("results_short", aspect)
    try:
        texts = [b.label for b in screen_boxes(services.aspect2d) if b.kind == "text"]
        assert "Lantern Lift" in texts and "Play again" in texts and "best left (m)" in texts
    finally:
        scene.exit()
