"""The app in this process, headless, driven frame by frame through the same controls a person uses.

Panda3D allows one ShowBase per process, so one app serves the whole module; every test starts on
the ship through legal moves. The tests play one session in order (a later one reads the tablets an earlier
one unlocked), so under xdist they stay together on one worker.
"""
import textwrap

import numpy as np
import pytest
import yaml

from game.app import AppOptions
from host import build_app

CRASHY = """
from game.minigame_api import MiniGame

class Crashy(MiniGame):
    name = "Crashy"
    description = "fails after half a second"
    rationale = "tests that a broken game never stops the others"
    signals = ("gait.speed_kmh",)

    def start(self, services):
        super().start(services)
        self.t = 0.0
        services.rewards.collect("coin", reason="before the crash")

    def update(self, dt_s):
        self.t += dt_s
        if self.t > 0.5:
            raise ZeroDivisionError("on purpose")

minigame = Crashy
"""

FAILS_TO_START = """
from game.minigame_api import MiniGame

class FailsToStart(MiniGame):
    name = "Fails to start"
    description = "raises in start()"
    rationale = "tests that a game broken from the first frame still lets the player go on"
    signals = ("gait.speed_kmh",)

    def start(self, services):
        super().start(services)
        raise KeyError("no such asset")

    def update(self, dt_s):
        pass

minigame = FailsToStart
"""

# Whole mini-games played frame by frame on the default rig: minutes of game time, so with the slow tier.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("app_in_process")]


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    root = tmp_path_factory.mktemp("app")
    extra = root / "extra_games"
    (extra / "crashy").mkdir(parents=True)
    (extra / "crashy" / "__init__.py").write_text(textwrap.dedent(CRASHY))
    (extra / "fails_to_start").mkdir()
    (extra / "fails_to_start" / "__init__.py").write_text(textwrap.dedent(FAILS_TO_START))
    (extra / "broken").mkdir()
    (extra / "broken" / "__init__.py").write_text("import not_a_module_anywhere\n")
    instance = build_app(AppOptions(headless=True, data_dir=root / "data", resolution=(640, 360),
                                    minigame_dirs=[extra], fixed_dt_s=1 / 30))
    yield instance
    instance.quit()
    instance.base.destroy()


def step(app, frames=1):
    for _ in range(frames):
        app.base.taskMgr.step()


def press(app, action, frames=2):
    app.controls.inject(action)
    step(app, frames)


def choose(app, menu, key):
    for _ in range(len(menu.keys) + 1):
        if menu.keys[menu.index] == key:
            break
        press(app, "down")
    press(app, "select")


def to_ship(app):
    app.controls.release_all()
    app.simulator.plug()
    for _ in range(10):
        if app.flow.state == "Ship":
            return
        if app.flow.state == "Results":
            choose(app, app.scene.menu, "ship")
        elif app.flow.state == "MiniGame":
            press(app, "back")
        else:
            press(app, "back")
    assert app.flow.state == "Ship"


def start_game(app, game_id):
    to_ship(app)
    choose(app, app.scene.menu, "island")
    assert app.flow.state == "Island"
    press(app, "map")
    assert app.scene.map_open
    choose(app, app.scene.travel_menu, game_id)
    assert not app.scene.map_open
    app.controls.hold("up")
    for _ in range(150):
        step(app)
        if app.flow.state == "MiniGame":
            break
    app.controls.hold("up", False)
    assert app.flow.state == "MiniGame" and app.scene.game_id == game_id


def test_a_broken_folder_is_a_visible_notice_and_the_rest_runs(app):
    assert "crashy" in app.minigames and "lantern_lift" in app.minigames and "broken" not in app.minigames
    assert any("broken" in n and "ModuleNotFoundError" in n for n in app.notices.all)


def test_an_illegal_transition_is_refused_without_a_crash(app):
    to_ship(app)
    assert not app.flow.go("Results")
    assert app.flow.state == "Ship"
    step(app, 3)


def test_walking_into_a_symbol_starts_the_game_and_esc_ends_it_keeping_artifacts(app):
    start_game(app, "lantern_lift")
    before = dict(app.inventory.counts)
    app.controls.hold("reach_left")
    step(app, 60)
    app.controls.hold("reach_left", False)
    step(app, 60)
    assert app.scene.game.lit == 1
    press(app, "back")
    assert app.flow.state == "Results"
    assert app.scene.result.aborted and not app.scene.result.success
    assert app.inventory.counts.get("shell", 0) >= before.get("shell", 0) + 1
    saved = yaml.safe_load(app.store.path("demo").read_text())
    assert saved["inventory"]["counts"] == app.inventory.counts


def test_retry_from_results_restarts_the_same_game(app):
    start_game(app, "lantern_lift")
    press(app, "back")
    choose(app, app.scene.menu, "retry")
    assert app.flow.state == "MiniGame" and app.scene.game_id == "lantern_lift"
    assert app.scene.game.lit == 0


def test_a_lost_sensor_pauses_the_game_clock_and_it_resumes(app):
    start_game(app, "lantern_lift")
    step(app, 5)
    game = app.scene.game
    app.simulator.unplug()
    step(app, 20)                     # 0.67 s: past the 0.5 s limit
    paused_at = game.time_left_s
    step(app, 30)
    assert game.time_left_s == paused_at
    assert "Sensor lost" in app.scene.status.getText() and "left wrist height" in app.scene.status.getText()
    app.simulator.plug()
    step(app, 10)
    assert game.time_left_s < paused_at
    assert app.scene.status.getText() == ""


def test_pause_key_stops_and_resumes(app):
    start_game(app, "lantern_lift")
    game = app.scene.game
    press(app, "pause")
    frozen = game.time_left_s
    step(app, 10)
    assert game.time_left_s == frozen
    press(app, "pause")
    step(app, 5)
    assert game.time_left_s < frozen


def test_a_game_that_crashes_ends_with_a_notice_and_keeps_its_artifacts(app):
    coins = app.inventory.counts.get("coin", 0)
    start_game(app, "crashy")
    step(app, 30)
    assert app.flow.state == "Results"
    assert any("Crashy stopped: ZeroDivisionError in update()" in n for n in app.notices.all)
    assert app.inventory.counts["coin"] == coins + 1
    to_ship(app)


def test_finishing_the_game_shows_the_reward_on_the_ship(app):
    app.settings["lantern_lift"] = {"lanterns": 2, "hold_s": 0.0}
    start_game(app, "lantern_lift")
    for _ in range(2):
        app.controls.hold("reach_right")
        step(app, 50)
        app.controls.hold("reach_right", False)
        step(app, 40)
    step(app, 60)
    assert app.flow.state == "Results" and app.scene.result.success
    award = app.scene.award
    assert award.artifacts.get("coin") == 2 and award.artifacts.get("jade") == 1
    choose(app, app.scene.menu, "ship")
    assert app.flow.state == "Ship"
    texts = [n.node().getText() for n in app.scene.hud.root.findAllMatches("**/+TextNode")]
    assert "You brought back" in texts
    del app.settings["lantern_lift"]


def test_out_of_range_settings_are_clamped_with_a_notice(app):
    app.settings["lantern_lift"] = {"lanterns": 500}
    start_game(app, "lantern_lift")
    assert app.scene.game_services.params["lanterns"] == 20
    assert any("500" in n for n in app.notices.all)
    del app.settings["lantern_lift"]
    to_ship(app)


def test_configure_saves_the_therapists_setting(app):
    to_ship(app)
    choose(app, app.scene.menu, "configure")
    choose(app, app.scene.menu, "lantern_lift")
    assert app.scene.editor is not None
    press(app, "right")
    press(app, "right")
    press(app, "select")
    assert app.settings["lantern_lift"]["lanterns"] == 8
    stored = yaml.safe_load(app.store.path("demo").read_text())
    assert stored["minigame_settings"]["lantern_lift"]["lanterns"] == 8
    assert any(h["what"] == "settings.lantern_lift" for h in stored["history"])
    press(app, "back")
    assert app.flow.state == "Ship"
    del app.settings["lantern_lift"]
    app.save_settings()


def test_inventory_reads_unlocked_tablets(app):
    to_ship(app)
    choose(app, app.scene.menu, "inventory")
    assert app.flow.state == "Inventory"
    scene = app.scene
    assert 1 in app.inventory.tablets
    assert "Tablet 1" in scene.reader_title.getText() and len(scene.reader_text.getText()) > 100
    press(app, "right")
    press(app, "back")
    assert app.flow.state == "Ship"


def test_frame_timer_records_every_scene_visited(app):
    summary = app.timer.summary()
    assert {"ship", "island", "minigame_lantern_lift", "results"} <= set(summary)
    assert all(v["frames"] > 0 and v["logic_ms_median"] > 0 for v in summary.values())


def test_help_and_signal_panel_toggle(app):
    to_ship(app)
    press(app, "help")
    assert not app.overlays.help.isHidden()
    press(app, "help")
    assert app.overlays.help.isHidden()
    press(app, "panel")
    step(app, 8)
    text = app.overlays.lines.getText()
    assert "gait.speed_kmh" in text and "km/h" in text
    app.screenshot("signals")
    press(app, "panel")
    assert app.overlays.panel.isHidden()


def test_a_6dof_device_steers_the_island_walk(app):
    to_ship(app)
    choose(app, app.scene.menu, "island")
    scene = app.scene
    start, heading = scene.player_xy.copy(), scene.heading_deg
    for _ in range(30):
        app.bus.publish("pointer.velocity", (0.0, 1.0, 0.0, 0.5, 0.0, 0.0))
        step(app)
    assert scene.heading_deg > heading + 10
    assert float(((scene.player_xy - start) ** 2).sum()) ** 0.5 > 3.0
    press(app, "back")
    assert app.flow.state == "Ship"


def test_temple_voice_changes_lane_and_slow_walking_runs_out_of_time(app):
    app.settings["temple_of_magupta"] = {"time_limit_s": 60, "length_m": 2000}
    start_game(app, "temple_of_magupta")
    game = app.scene.game
    lane = game.run.lanes.index
    app.controls.inject("say_left")              # the simulated patient says "left"
    step(app, 3)
    assert game.run.lanes.index == lane - 1
    press(app, "left")                           # the arrow key is the fallback
    assert game.run.lanes.index == lane - 2
    press(app, "left")                           # the outer lane: refused, no crash
    assert game.run.lanes.index == 0
    step(app, 60 * 30 + 60)                      # the simulated patient ambles at 3 km/h: red zone
    assert app.flow.state == "Results"
    assert not app.scene.result.success and not app.scene.result.aborted
    assert app.scene.result.measures["mean_speed_kmh"] < 3.2
    del app.settings["temple_of_magupta"]
    to_ship(app)


def test_temple_brisk_walking_reaches_the_room(app):
    app.settings["temple_of_magupta"] = {"length_m": 60, "obstacles_per_100m": 0.0}
    start_game(app, "temple_of_magupta")
    app.controls.hold("speed_up")                # the treadmill goes faster: green zone
    for _ in range(60 * 30):
        step(app)
        if app.flow.state == "Results":
            break
    app.controls.hold("speed_up", False)
    assert app.flow.state == "Results" and app.scene.result.success
    assert app.scene.award.artifacts.get("mask") == 1
    assert app.results["temple_of_magupta"]["distance_m"] == 60
    del app.settings["temple_of_magupta"]
    to_ship(app)


def test_cronos_low_reaches_do_not_reach_the_top_but_keep_their_artifacts(app):
    app.simulator.walking_speed_kmh = 0.0       # standing still: an earlier test left the treadmill running
    app.settings["face_of_cronos"] = {"reaches": 3}
    start_game(app, "face_of_cronos")
    game = app.scene.game
    app.controls.inject("say_left")
    step(app, 3)
    assert game.arm == "left"
    for _ in range(3):                          # three half-hearted reaches: about 1.25 m
        app.controls.hold("reach_left")
        step(app, 18)
        app.controls.hold("reach_left", False)
        step(app, 90)
    step(app, 60)
    assert app.flow.state == "Results"
    result = app.scene.result
    assert not result.success and not result.aborted
    assert result.measures["holds"] == 0 and result.measures["climbed_m"] < 6.0
    reaches = [e for e in _events(app) if e.get("movement") == "reach" and e.get("game") == "face_of_cronos"]
    assert len(reaches) >= 3 and all(r["arm"] == "left" and r["max_height_m"] < 1.5 for r in reaches[-3:])
    assert all(len(r["wrist_path_m"]) > 5 for r in reaches[-3:]), \
        [(len(r["wrist_path_m"]), r["max_height_m"]) for r in reaches]
    # The simulated patient co-contracts the other trapezius during a one-arm reach, as patients do.
    assert all(0.05 < r["cocontraction"] < 1.0 for r in reaches[-3:])
    assert 0.0 <= result.measures["rest_time_left"] <= 1.0 and result.measures["mean_cocontraction"] > 0.05
    del app.settings["face_of_cronos"]
    to_ship(app)


def test_wind_gods_wrong_movements_pass_the_melody_over_and_the_game_is_not_won(app):
    app.settings["three_wind_gods"] = {"levels": 1, "start_length": 1}
    start_game(app, "three_wind_gods")
    game = app.scene.game
    keys = {"flexion": ("head_flex", "head_ext"), "rotation": ("head_rot_left", "head_rot_right"),
            "lateral": ("head_lat_left", "head_lat_right")}
    for _ in range(3000):
        if app.flow.state != "MiniGame":
            break
        step(app, 1)
        if game.finished or game.phase != "play":
            continue
        wrong = next(a for a in keys if a != game.level.expected)
        one_side, other_side = keys[wrong]
        for key, frames in ((one_side, 36), (other_side, 72)):   # through neutral, past every arc
            app.controls.hold(key)
            step(app, frames)
            app.controls.hold(key, False)
        step(app, 60)
    step(app, 60)
    assert app.flow.state == "Results"
    assert not app.scene.result.success
    assert app.scene.result.measures["wrong_pipes"] >= 9
    movements = [e for e in _events(app) if e.get("movement") == "head_movement"]
    fields = {"axis", "arc_deg", "from_deg", "to_deg", "peak_velocity_dps", "log_dimensionless_jerk"}
    assert movements and all(fields <= set(m) for m in movements)
    del app.settings["three_wind_gods"]
    to_ship(app)


def _events(app):
    import json
    return [json.loads(line) for line in (app.session.folder / "events.jsonl").read_text().splitlines()]


def test_a_baseline_is_measured_on_the_ship_and_a_goal_captured(app):
    to_ship(app)
    choose(app, app.scene.menu, "configure")
    choose(app, app.scene.menu, "baselines")
    scene = app.scene
    for _ in range(scene.keys.index("cervical_rotation_deg")):
        press(app, "down")
    press(app, "select")
    assert scene.measuring is not None and scene.measuring.parameter == "cervical_rotation_deg"
    step(app, 95)                                 # the avatar demonstrates for 3 s
    app.controls.hold("head_rot_left")            # then the patient turns the head left (about 60 deg)
    step(app, 30)
    app.controls.hold("head_rot_left", False)
    step(app, 10)
    app.controls.hold("head_rot_right")           # and through neutral to the right: the arc is measured
    step(app, 60)
    app.controls.hold("head_rot_right", False)
    step(app, 90)
    measured = scene.measuring.result()
    # The simulated head turns at 60 deg/s: 1 s left reaches +60, then right it stops at its -80 limit, an arc of
    # 140 deg; what the tracker measures of it is within a few degrees (141.1 or 139.x, by the tests run before).
    assert abs(measured - 140) < 8
    press(app, "select")                          # keep it as the baseline
    profile = app.profile
    assert profile.baselines["cervical_rotation_deg"] == measured
    assert profile.history[-1]["what"] in ("baseline.cervical_rotation_deg", "goal.cervical_rotation_deg")
    goal = profile.goal("cervical_rotation_deg")
    press(app, "right")                           # the therapist corrects the goal for next time
    assert profile.goal("cervical_rotation_deg") > goal
    press(app, "select")                          # measure again, with the therapist's help: a goal
    step(app, 95)
    for side, frames in (("head_rot_left", 35), ("head_rot_right", 70)):
        app.controls.hold(side)
        step(app, frames)
        app.controls.hold(side, False)
    step(app, 180 + 10 - 105)
    press(app, "goal")
    assert profile.history[-1]["what"] == "goal.cervical_rotation_deg"
    assert "captured" in profile.history[-1]["why"]
    saved = yaml.safe_load(app.store.path("demo").read_text())
    assert saved["baselines"]["cervical_rotation_deg"] == measured
    press(app, "back")
    press(app, "back")
    assert app.flow.state == "Ship"


def test_a_game_that_fails_to_start_goes_to_the_results_with_a_notice(app):
    start_game(app, "fails_to_start")
    step(app, 3)
    assert app.flow.state == "Results"
    assert app.scene.result.aborted
    assert any("Fails to start stopped: KeyError in start()" in n for n in app.notices.all)
    to_ship(app)


def test_calibration_assistant_records_suggests_and_stores_a_skeleton(app, monkeypatch):
    import scenes.calibration as calibration
    monkeypatch.setattr(calibration, "SCRIPTED_TRIALS", 1)
    to_ship(app)
    choose(app, app.scene.menu, "configure")
    choose(app, app.scene.menu, "calibration")
    assert app.flow.state == "Calibration"
    scene = app.scene
    assert "T-pose" in scene.status.getText()
    press(app, "select")
    step(app, 60)
    assert scene.session.recording is not None and "Trial 1 of 1" in scene.status.getText()
    assert sum(not p.isHidden() for p in scene.points) >= 30           # the tracker's points are drawn
    while scene.session.recording is not None:
        step(app, 5)
    scene.session.wait()    # the calibration thread: waited for, so no wall-clock budget decides the test
    assert scene.session.finished
    step(app, 1)        # the calibration thread may finish between two frames: the status is painted on the next
    result = scene.session.results[0]
    assert result.ok, result.problems
    assert "Suggested: trial 1" in scene.status.getText()
    # The suggested skeleton tracks its trial on screen (once tracked, in the background), bone by bone, among the
    # markers it identified. Until its tracking is done the pane says so rather than "what the cameras see".
    if scene.replay is None:
        assert scene.pane_label.getText().startswith("trial 1: tracking its skeleton")
    scene.session.wait_for_replays()
    step(app, 2)
    assert scene.replayed is result
    assert scene.pane_label.getText().startswith("calibrated skeleton, trial 1\nfollows ")
    tracked = scene.session.replay(result)
    assert tracked.labelled_fraction > 0.9
    k = scene.replay_frame
    drawn = sum(not bone.isHidden() for bone in scene.replay.bones)
    assert drawn >= 15 and drawn == sum(np.isfinite(start[k]).all() and np.isfinite(end[k]).all()
                                        for _, start, end in tracked.bones)
    assert sum(not p.isHidden() for p in scene.points) >= 30
    press(app, "select")
    skeleton_file = app.store.folder("demo") / "skeleton.yaml"
    assert skeleton_file.exists() and scene.saved_path == skeleton_file
    stored = yaml.safe_load(app.store.path("demo").read_text())
    assert any(h["what"] == "skeleton" for h in stored["history"])
    press(app, "back")
    assert app.flow.state == "Configure"
    press(app, "back")
    assert app.flow.state == "Ship"


def test_wind_gods_redraw_their_melody_without_leaving_widgets_behind(app):
    """Each drawing of the melody's dots destroys the last one's: detached, they stayed in DirectGUI's registry (the
    hour-long soak counted dozens a game)."""
    from direct.gui.DirectGuiBase import DirectGuiWidget
    app.settings["three_wind_gods"] = {"start_length": 3}
    widgets = []
    for _ in range(2):
        start_game(app, "three_wind_gods")
        game = app.scene.game
        for _ in range(600):
            if game.phase == "play":
                break
            step(app, 1)
        assert game.phase == "play"             # the dots were drawn for the listening, then again for the play
        step(app, 10)
        to_ship(app)
        step(app, 3)
        widgets.append(len(DirectGuiWidget.guiDict))     # on the ship after each game (its notices come and go)
    assert widgets[1] == widgets[0]
    del app.settings["three_wind_gods"]
