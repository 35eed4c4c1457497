"""The body pointer in the whole app, headless, on a stepped clock: the simulated patient raises an arm at "Play
again" and the results screen plays again after the dwell; resting arms and a lost hand choose nothing; the ship's
menu is chosen the same way. Screenshots of both menus with the ring part-filled are saved for a person to look at.

Panda3D allows one ShowBase per process: one app serves the module (the tests run in order on one worker).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from game.app import AppOptions
from host import build_app
from input_plugins.autopilot import Autopilot

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("body_pointer_app")]
DT_S = 1 / 30
RIG = Path(__file__).resolve().parents[2] / "rigs" / "simulated-direct.yaml"
#: where the pictures are kept for a person to look at (MAGUPTA_SHOTS=<folder> copies them there as well)
SHOTS_ENV = "MAGUPTA_SHOTS"


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    root = tmp_path_factory.mktemp("pointer_app")
    instance = build_app(AppOptions(headless=True, data_dir=root / "data", screenshots=root / "shots",
                                    resolution=(1280, 720), fixed_dt_s=DT_S, rig=RIG))
    node = instance.simulator._node              # the simulated patient's node: the test moves its arm
    node.autopilot = Autopilot(node.patient)
    instance.test_autopilot = node.autopilot
    instance.test_shots = root / "shots"
    yield instance
    instance.quit()
    instance.base.destroy()


def step(app, frames=1):
    for _ in range(frames):
        app.base.taskMgr.step()


def keep(app, path):
    """Copy a screenshot where MAGUPTA_SHOTS says (for looking at it), if it says."""
    import os
    folder = os.environ.get(SHOTS_ENV)
    if folder and path is not None:
        Path(folder).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(folder) / Path(path).name)


def to_ship(app):
    app.test_autopilot.stop_pointing()
    for _ in range(12):
        if app.flow.state == "Ship":
            return app.scene
        if app.flow.state == "Results":
            app.flow.go("Ship")
        else:
            app.controls.inject("back")
        step(app, 3)
    raise AssertionError(f"could not get back to the ship from {app.flow.state}")


def to_results(app):
    """The results of a Lantern Lift ended at once (Esc in the game: the legal way there)."""
    to_ship(app)
    assert app.flow.go("Island")
    step(app, 2)
    assert app.flow.go("MiniGame", game="lantern_lift")
    step(app, 5)
    app.controls.inject("back")
    assert run_until(app, lambda: app.flow.state == "Results", 5.0)
    step(app, 3)
    return app.scene


def point_at(app, menu, key, side):
    """Ask the scripted patient to hold ``side``'s wrist where the pointer shows ``key``'s button."""
    rect = next(r for r in menu.button_rects() if r.key == key)
    hand = app.scene.pointer.hand_for((rect.x, rect.y), side)
    shoulder = np.asarray(app.bus.value(f"shoulder.{side}.pos_m"))
    app.test_autopilot.point_at(side, tuple(hand - shoulder))


def run_until(app, condition, seconds):
    for _ in range(int(seconds / DT_S)):
        step(app)
        if condition():
            return True
    return False


def test_the_demo_profile_points_with_a_virtual_hand(app):
    assert app.profile.interaction["technique"] == "virtual_hand"
    step(app, 5)
    assert app.flow.state == "Ship" and app.scene.pointer is not None


def test_resting_arms_choose_nothing(app):
    scene = to_results(app)
    assert not run_until(app, lambda: app.flow.state != "Results", 8.0)
    assert scene.menu.pointer_state is not None and not scene.menu.pointer_state.active
    assert scene.menu.pointer_state.reason == "arm lowered"


def test_pointing_at_play_again_plays_again_after_the_dwell(app):
    scene = to_results(app)
    point_at(app, scene.menu, "retry", "left")
    seen: list[float] = []

    def chosen():
        state = scene.menu.pointer_state
        if state is not None and state.hovered == "retry" and state.selected is None:
            seen.append(state.progress)
            if 0.45 <= state.progress <= 0.6 and not getattr(app, "_shot_results", None):
                app._shot_results = app.screenshot("dwell")
                keep(app, app._shot_results)
        return app.flow.state != "Results"

    assert run_until(app, chosen, 10.0)
    assert app.flow.state == "MiniGame" and app.scene.game_id == "lantern_lift"
    dwell_s = app.profile.interaction["dwell_s"]
    assert len(seen) * DT_S >= dwell_s - 2 * DT_S          # not chosen before the dwell was full
    last = seen[len(seen) - seen[::-1].index(0.0) - 1:]  # the last hover, from its start
    assert max(last) > 0.9 and last == sorted(last)       # the ring filled steadily
    assert app._shot_results is not None and app._shot_results.stat().st_size > 0


def test_a_lost_hand_stops_the_pointer(app):
    scene = to_results(app)
    point_at(app, scene.menu, "ship", "right")
    assert run_until(app, lambda: scene.menu.pointer_state.hovered == "ship", 4.0)
    app.simulator.unplug()
    try:
        assert not run_until(app, lambda: app.flow.state != "Results", 4.0)
        assert not scene.menu.pointer_state.active and scene.menu.pointer_state.reason == "no signal"
        assert scene.menu.marks.root.isHidden()
    finally:
        app.simulator.plug()


def test_the_ships_menu_is_chosen_by_the_body(app):
    scene = to_ship(app)
    step(app, 3)
    point_at(app, scene.menu, "progress", "left")
    shots = []

    def chosen():
        state = scene.menu.pointer_state
        if state is not None and state.hovered == "progress" and 0.45 <= state.progress <= 0.6 and not shots:
            shots.append(app.screenshot("dwell"))
            keep(app, shots[0])
        return app.flow.state != "Ship"

    assert run_until(app, chosen, 12.0)
    assert app.flow.state == "Progress" and shots
    app.test_autopilot.stop_pointing()


def test_the_island_map_leaves_no_menu_behind(app):
    """Opening and closing the island's map destroys its menu's buttons: DirectGUI's registry would otherwise keep
    them, and through their commands the menu and its body pointer (the hour-long soak counted one per map)."""
    import gc
    import weakref

    from direct.gui.DirectGuiBase import DirectGuiWidget
    scene = to_ship(app)
    assert app.flow.go("Island")
    step(app, 3)
    scene = app.scene
    widgets_before = len(DirectGuiWidget.guiDict)
    menus = []
    for _ in range(3):
        scene.open_map()
        step(app, 2)
        menus.append(weakref.ref(scene.travel_menu))
        scene.close_map()
        step(app, 1)
    gc.collect()
    assert len(DirectGuiWidget.guiDict) == widgets_before
    assert all(menu() is None for menu in menus)
