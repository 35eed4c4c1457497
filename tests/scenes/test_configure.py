"""The Configure screen, driven as the therapist drives it: key events through Panda3D's messenger (the path a
window's key presses take), frame by frame, without a window. What is checked is what lands in the profile, its
history and its file, and what the screen says.

Typed goals and thresholds (G goal, P goal %, M minimum difference), and clinical outcomes typed item by item or
as the total, with the date and pre- or post-test.
"""
from __future__ import annotations

import datetime as dt
import itertools
import math

import pytest
import yaml
from direct.showbase.DirectObject import DirectObject
from direct.showbase.MessengerGlobal import messenger
from panda3d.core import NodePath, PGTop

from game.avatar import load_skeleton
from game.controls import Controls
from game.discovery import BUILTIN_DIR, discover
from game.notices import NoticeBoard
from game.scene_services import SceneServices
from input_plugins.bus import SignalBus
from profiles.parameters import PARAMETERS
from profiles.session_log import SessionLog
from profiles.store import ProfileStore
from scenes.configure import ConfigureScene
from scenes.configure_fields import GOAL_LIMITS, limits

PATIENT = "P-0042"
FRAME_S = 1 / 30


class Flow:
    def __init__(self) -> None:
        self.went: list[str] = []

    def go(self, state: str, **_) -> None:
        self.went.append(state)


class Sounds:
    """The scene's audio (no sound device here): which sounds it asked for."""

    def __init__(self) -> None:
        self.played: list[str] = []

    def play(self, name: str) -> None:
        self.played.append(name)


class Screen:
    """The Configure scene on a 2D layer of ``aspect``, its keys sent as key events."""

    def __init__(self, tmp_path, aspect: float = 16 / 9, minigames=None) -> None:
        self.store = ProfileStore(tmp_path / "data")
        self.profile = self.store.load_or_create(PATIENT, alias="Sailor")
        self.store.save(self.profile)
        self.keyboard = DirectObject()           # stands in for the window: Controls listens to its key events
        self.controls = Controls()
        self.controls.bind(self.keyboard)
        self.aspect2d = NodePath(PGTop("aspect2d"))
        self.flow = Flow()
        self.sounds = Sounds()
        self.session = SessionLog.open(tmp_path / "data", PATIENT)
        self.services = SceneServices(
            render=NodePath("render"), aspect2d=self.aspect2d, camera=NodePath("camera"), aspect=aspect,
            set_background=lambda *rgba: None, skeleton=load_skeleton(), controls=self.controls, flow=self.flow,
            bus=SignalBus(), bus_reader=None, quit=lambda: None, profile=self.profile, store=self.store,
            save_profile=lambda: self.store.save(self.profile), inventory=None, rules=None,
            settings=self.profile.minigame_settings, results=self.profile.last_results, session=self.session,
            record_movement=lambda *_: None, audio=self.sounds, notices=NoticeBoard(self.aspect2d, aspect),
            minigames=minigames or {}, calibration=None, scripted=True)
        self.scene = ConfigureScene(self.services)
        self.scene.enter()
        self.frame()

    def frame(self) -> None:
        self.controls.begin_frame()
        self.scene.update(FRAME_S)

    def press(self, *keys: str) -> None:
        """Each key pressed and released, one frame each."""
        for key in keys:
            messenger.send(key)
            messenger.send(f"{key}-up")
            self.frame()

    def type(self, text: str) -> None:
        self.press(*text)

    def choose(self, key: str) -> None:
        menu = self.scene.menu
        while menu.keys[menu.index] != key:
            self.press("arrow_down")
        self.press("enter")

    def to_row(self, key: str) -> None:
        while self.scene.keys[self.current_row()] != key:
            self.press("arrow_down")

    def current_row(self) -> int:
        panel = self.scene.baselines or self.scene.outcomes
        return panel.row

    def texts(self) -> list[str]:
        """Every text on screen now."""
        return [t.node().getText() for t in self.visible_text_nodes()]

    def visible_text_nodes(self):
        return [t for t in self.scene.hud.root.findAllMatches("**/+TextNode")
                if not t.isHidden() and t.node().getText().strip()]

    def says(self, fragment: str) -> bool:
        return any(fragment in text for text in self.texts())

    def saved(self) -> dict:
        return yaml.safe_load(self.store.path(PATIENT).read_text())

    def close(self) -> None:
        self.scene.exit()
        self.keyboard.ignoreAll()
        self.session.close()


@pytest.fixture
def screen(tmp_path):
    s = Screen(tmp_path)
    yield s
    s.close()


def open_goals(screen: Screen, row: str) -> None:
    screen.choose("baselines")
    assert screen.scene.baselines is not None
    screen.to_row(row)


# --- typed goals and thresholds ----------------------------------------------------------------------------------
def test_a_typed_goal_is_stored_logged_saved_and_shown(screen):
    open_goals(screen, "cervical_rotation_deg")
    screen.press("g")
    screen.type("142.5")
    assert screen.says("142.5_")                     # what is typed shows as it is typed, with the unit's range
    assert screen.says("(10 to 200°)")
    screen.press("enter")
    profile = screen.profile
    assert profile.goals["cervical_rotation_deg"] == 142.5
    change = profile.history[-1]
    assert change["what"] == "goal.cervical_rotation_deg" and change["new"] == 142.5
    assert change["why"] == "typed by the therapist"
    assert screen.saved()["goals"]["cervical_rotation_deg"] == 142.5
    assert screen.says("the goal of Neck rotation") and screen.says("142.5°")
    # The table is back to its keys: Down moves to the next row again.
    screen.press("arrow_down")
    assert screen.scene.keys[screen.current_row()] == "cervical_lateral_deg"


def test_backspace_corrects_a_slip_before_enter(screen):
    open_goals(screen, "walking_speed_kmh")
    screen.press("g")
    screen.type("47")
    screen.press("backspace")
    screen.type(".6")
    screen.press("enter")
    assert screen.profile.goals["walking_speed_kmh"] == 4.6


@pytest.mark.parametrize(("typed", "reason"), [
    ("250", "must lie between 10 and 200°; 250° was not kept"),
    ("4", "must lie between 10 and 200°; 4° was not kept"),
    ("1.2.3", "1.2.3 is not a number"),
    (".", ". is not a number"),
    ("", "nothing was typed"),
])
def test_a_goal_out_of_range_or_not_a_number_is_refused_and_nothing_is_stored(screen, typed, reason):
    open_goals(screen, "cervical_rotation_deg")
    before_goals, before_history = dict(screen.profile.goals), len(screen.profile.history)
    before_file = screen.store.path(PATIENT).read_text()
    screen.press("g")
    screen.type(typed)
    screen.press("enter")
    assert screen.says(reason)
    assert screen.profile.goals == before_goals and len(screen.profile.history) == before_history
    assert screen.store.path(PATIENT).read_text() == before_file
    # The field stays open to be corrected; Esc leaves it without storing anything either.
    assert screen.scene.baselines.typing is not None
    screen.press("escape")
    assert screen.scene.baselines is not None and screen.scene.baselines.typing is None
    assert screen.says("nothing was changed")
    assert screen.profile.goals == before_goals and len(screen.profile.history) == before_history


def test_letters_and_arrows_do_not_reach_a_typed_value(screen):
    open_goals(screen, "walking_speed_kmh")
    screen.press("g")
    screen.type("5")
    screen.press("arrow_down", "arrow_left", "m", "w")      # w is also the roaming key for "up"
    screen.type(".2")
    screen.press("enter")
    assert screen.profile.goals["walking_speed_kmh"] == 5.2
    assert screen.scene.keys[screen.current_row()] == "walking_speed_kmh"


def test_a_typed_goal_percentage_moves_the_goal_and_is_logged(screen):
    screen.profile.set_baseline("reach_height_left_m", 1.8, why="measured on the ship")
    open_goals(screen, "reach_height_left_m")
    screen.press("p")
    screen.type("12")
    screen.press("enter")
    profile = screen.profile
    assert profile.goal_percent["reach_height_left_m"] == 12.0
    assert profile.goals["reach_height_left_m"] == pytest.approx(1.8 * 1.12)
    percent, goal = profile.history[-2:]
    assert percent["what"] == "goal_percent.reach_height_left_m" and percent["why"] == "typed by the therapist"
    assert goal["what"] == "goal.reach_height_left_m" and "typed by the therapist" in goal["why"]
    saved = screen.saved()
    assert saved["goal_percent"]["reach_height_left_m"] == 12.0
    assert saved["goals"]["reach_height_left_m"] == pytest.approx(2.016)
    assert screen.says("12 %")


def test_a_negative_goal_percentage_sets_the_goal_below_the_baseline(screen):
    screen.profile.set_baseline("emg_rest_uv", 8.0, why="measured on the ship")
    open_goals(screen, "emg_rest_uv")
    screen.press("p")
    screen.type("-25")
    screen.press("enter")
    assert screen.profile.goals["emg_rest_uv"] == 6.0


def test_a_typed_minimum_difference_changes_when_a_baseline_moves(screen):
    profile = screen.profile
    profile.set_baseline("cervical_rotation_deg", 130.0, why="measured on the ship")
    open_goals(screen, "cervical_rotation_deg")
    screen.press("m")
    screen.type("5")
    screen.press("enter")
    assert profile.min_difference["cervical_rotation_deg"] == 5.0 and profile.threshold("cervical_rotation_deg") == 5
    assert profile.history[-1] == {**profile.history[-1], "what": "min_difference.cervical_rotation_deg",
                                   "old": None, "new": 5.0, "why": "typed by the therapist"}
    assert screen.saved()["min_difference"]["cervical_rotation_deg"] == 5.0
    assert profile.update_baseline("cervical_rotation_deg", 136.0, why="Wind Gods")   # beats it by more than 5
    screen.press("m")
    screen.type("61")
    screen.press("enter")
    assert screen.says("must lie between 0 and 60°")
    assert profile.min_difference["cervical_rotation_deg"] == 5.0


def test_the_two_percent_nudges_remain(screen):
    profile = screen.profile
    open_goals(screen, "walking_speed_kmh")
    goal = profile.goal("walking_speed_kmh")
    screen.press("arrow_right")
    assert profile.goals["walking_speed_kmh"] == pytest.approx(goal + 0.02 * profile.baseline("walking_speed_kmh"))
    assert profile.history[-1]["why"] == "corrected by the therapist"


def test_enter_still_measures_and_esc_goes_back_to_the_menu(screen):
    open_goals(screen, "walking_speed_kmh")
    screen.press("enter")
    assert screen.scene.measuring is not None and screen.scene.measuring.parameter == "walking_speed_kmh"
    screen.press("escape")                        # during the demonstration Esc is ignored until the result
    for _ in range(int(9.5 / FRAME_S)):
        screen.frame()
    assert screen.says("no signal arrived")       # nothing publishes on this bus
    screen.press("escape")
    assert screen.scene.measuring is None and screen.scene.baselines is not None
    screen.press("escape")
    assert screen.scene.baselines is None and not screen.scene.menu.root.isHidden()


def test_a_measured_neck_arc_is_kept_as_the_baseline_and_shown(screen):
    open_goals(screen, "cervical_rotation_deg")
    screen.press("enter")
    bus = screen.services.bus
    while screen.scene.measure_s < 9.2:          # the demonstration, then six seconds of swings left to right
        bus.publish("head.rotation_deg", 55.0 * math.sin(2 * math.pi * screen.scene.measure_s / 2.0))
        screen.frame()
    measured = screen.scene.measuring.result()
    assert measured == pytest.approx(110, abs=3)
    assert screen.says(f"measured {measured:g}°")
    screen.press("enter")
    assert screen.profile.baselines["cervical_rotation_deg"] == measured
    assert screen.saved()["baselines"]["cervical_rotation_deg"] == measured
    assert screen.says(f"{measured:g}°") and not screen.says("130° (default)")


def test_every_parameter_has_a_range_around_its_default():
    low_percent, high_percent = limits("walking_speed_kmh", "percent")
    for name, spec in PARAMETERS.items():
        low, high = limits(name, "goal")
        assert low < spec.default < high, name
        assert 0 <= spec.min_difference <= limits(name, "min_difference")[1], name
        assert low_percent <= spec.goal_percent <= high_percent, name
        assert name in GOAL_LIMITS, f"{name}: give it its own range in scenes/configure_fields.py"


# --- clinical outcomes ---------------------------------------------------------------------------------------------
def open_outcomes(screen: Screen, instrument: str) -> None:
    screen.choose("outcomes")
    assert screen.scene.outcomes is not None
    screen.to_row(instrument)


def test_an_outcome_typed_item_by_item(screen):
    open_outcomes(screen, "sus")
    screen.press("enter")
    assert screen.says(dt.date.today().isoformat())          # the date proposed is today's
    assert screen.says("pre-test")                           # no pre-test yet: this is one
    screen.press("arrow_up", "arrow_up", "arrow_up")         # to the date
    screen.type("2026-11-02")
    screen.press("arrow_down", "arrow_right")                # phase: pre -> post
    assert screen.says("post-test")
    screen.press("arrow_down", "arrow_down")                 # past "entered as: item by item", to the items
    screen.type("3424")                                      # SUS answers run 0-4: one key each
    assert screen.says("the score so far is 32.5")
    screen.press("backspace")                                # takes the last answer back
    screen.type("4343343")
    assert screen.profile.outcomes == []
    screen.press("enter")
    [entry] = screen.profile.outcomes
    assert entry == {"instrument": "sus", "date": "2026-11-02", "phase": "post",
                     "items": [3.0, 4.0, 2.0, 4.0, 3.0, 4.0, 3.0, 3.0, 4.0, 3.0], "value": 82.5}
    assert screen.profile.history[-1]["what"] == "outcome.sus"
    assert "therapist" in screen.profile.history[-1]["why"] and "2026-11-02" in screen.profile.history[-1]["why"]
    assert screen.saved()["outcomes"][0]["value"] == 82.5
    # The list shows it, with its date and phase; the form is closed.
    assert screen.scene.outcomes.form is None
    assert screen.says("2026-11-02") and screen.says("post-test") and screen.says("82.5")
    assert screen.says("Saved: System Usability Scale 82.5")


def test_an_outcome_typed_as_the_total_with_todays_date(screen):
    open_outcomes(screen, "pain_vas_cm")
    screen.press("enter")
    screen.type("5.9")
    assert screen.says("Score: 5.9_ cm")
    screen.press("enter")
    [entry] = screen.profile.outcomes
    assert entry == {"instrument": "pain_vas_cm", "date": dt.date.today().isoformat(), "phase": "pre", "value": 5.9}
    # A second entry proposes the post-test, and the change from pre to post is shown.
    screen.press("enter")
    assert screen.says("post-test")
    screen.type("3.1")
    screen.press("enter")
    assert [e["phase"] for e in screen.profile.outcomes] == ["pre", "post"]
    assert screen.says("Pre-test 5.9, post-test 3.1: -2.8 (better)")


def test_a_questionnaire_may_be_typed_as_its_total(screen):
    open_outcomes(screen, "pdi")
    screen.press("enter")
    screen.press("arrow_up", "arrow_right")                  # entered as: the total score
    screen.type("30")                                        # a digit on a choice goes to the score
    screen.press("enter")
    [entry] = screen.profile.outcomes
    assert entry["value"] == 30.0 and "items" not in entry


def test_answers_of_two_digits_take_enter_between_them(screen):
    open_outcomes(screen, "pdi")                             # PDI answers run 0-10
    screen.press("enter")
    for answer in ("10", "3", "0", "7", "2", "5", "1"):
        screen.type(answer)
        screen.press("enter")
    [entry] = screen.profile.outcomes
    assert entry["items"] == [10, 3, 0, 7, 2, 5, 1] and entry["value"] == 28


def test_a_bad_date_is_refused_with_its_reason_and_nothing_is_stored(screen):
    open_outcomes(screen, "walk_6min_m")
    screen.press("enter")
    screen.press("arrow_up", "arrow_up")
    screen.type("2026-13-45")
    screen.press("enter", "enter")                           # past the phase, to the score
    screen.type("412")
    screen.press("enter")
    assert screen.says("date '2026-13-45' is not a date; write it as YYYY-MM-DD")
    assert screen.profile.outcomes == [] and not any(h["what"].startswith("outcome") for h in screen.profile.history)
    assert screen.saved()["outcomes"] == []
    assert screen.scene.outcomes.form.row_name == "date"       # the form waits on the date to be corrected
    screen.press(*["backspace"] * 5)
    screen.type("10-01")
    screen.press("enter", "enter", "enter")
    assert screen.profile.outcomes[0]["date"] == "2026-10-01" and screen.profile.outcomes[0]["value"] == 412


@pytest.mark.parametrize(("instrument", "keys", "reason"), [
    ("walk_6min_m", "1500", "walk_6min_m (6-minute walk test) is 1500 m; it runs 0-1200 m"),
    ("sus", "342", "sus has 10 items; 3 were given"),
    ("pdi", "11", "Item 1 must lie between 0 and 10"),
    ("motivation", "0", "it runs 1-7"),
])
def test_an_outcome_the_instrument_does_not_allow_is_refused(screen, instrument, keys, reason):
    open_outcomes(screen, instrument)
    screen.press("enter")
    screen.type(keys)
    screen.press("enter")
    if screen.scene.outcomes.form.mode == "items" and not screen.says(reason):
        screen.press("enter")                                # Enter on the empty item after the last answer
    assert screen.says(reason)
    assert screen.profile.outcomes == []
    screen.press("escape")
    assert screen.says("nothing was stored") and screen.profile.outcomes == []


# --- a mini-game's settings --------------------------------------------------------------------------------------
def test_a_mini_games_settings_are_changed_and_saved(tmp_path):
    screen = Screen(tmp_path, minigames=discover([BUILTIN_DIR], use_entry_points=False).games)
    try:
        screen.choose("lantern_lift")
        assert screen.scene.editor is not None and screen.scene.menu.root.isHidden()
        lanterns = screen.scene.editor.values["lanterns"]
        screen.press("arrow_right", "arrow_right")
        assert screen.says(str(lanterns + 2))
        screen.press("enter")
        assert screen.scene.editor is None and not screen.scene.menu.root.isHidden()
        assert screen.profile.minigame_settings["lantern_lift"]["lanterns"] == lanterns + 2
        assert screen.saved()["minigame_settings"]["lantern_lift"]["lanterns"] == lanterns + 2
        screen.choose("lantern_lift")
        screen.press("arrow_left", "escape")                     # Esc: not saved
        assert screen.profile.minigame_settings["lantern_lift"]["lanterns"] == lanterns + 2
    finally:
        screen.close()


# --- readable on a projector -------------------------------------------------------------------------------------
def _boxes(screen: Screen):
    out = []
    for node in screen.visible_text_nodes():
        low, high = node.getTightBounds(screen.aspect2d)
        out.append((node.node().getText(), low.x, high.x, low.z, high.z))
    return out


def _overlaps(boxes, margin=0.004):
    found = []
    for a, b in itertools.combinations(boxes, 2):
        if a[1] < b[2] - margin and b[1] < a[2] - margin and a[3] < b[4] - margin and b[3] < a[4] - margin:
            found.append((a[0], b[0]))
    return found


def _screens(screen: Screen):
    """Every state of the Configure screen a therapist sees, one at a time."""
    for key in screen.scene.menu.keys:              # each entry highlighted, with what it is for beside the menu
        yield f"menu: {key}"
        screen.press("arrow_down")
    screen.choose("baselines")
    yield "baselines"
    screen.to_row("cervical_flexion_deg")
    screen.press("g")
    screen.type("1.2.3")
    screen.press("enter")
    yield "goal refused"
    screen.press("escape", "m")
    screen.type("12")
    screen.press("enter")
    yield "min difference saved"
    screen.press("escape")
    screen.choose("outcomes")
    yield "outcomes"
    screen.to_row("cegeq_enjoyment")
    screen.press("enter")
    screen.type("77777777777777777")
    yield "cegeq form, 17 items"
    screen.press("enter")
    yield "cegeq saved"
    screen.press("enter")
    screen.press("arrow_up", "arrow_up", "arrow_up")
    screen.type("2026-99-01")
    screen.press("enter", "enter", "arrow_right", "enter")
    screen.type("119")
    screen.press("enter")
    yield "bad date"
    screen.press("escape", "escape")
    for game_id in screen.services.minigames:
        screen.choose(game_id)
        yield f"settings of {game_id}"
        screen.press("escape")


@pytest.mark.parametrize("aspect", [16 / 9, 16 / 10, 4 / 3], ids=["16:9 (1024x576, 1920x1080)", "16:10", "4:3"])
def test_nothing_overlaps_and_everything_is_on_screen(tmp_path, aspect):
    games = discover([BUILTIN_DIR], use_entry_points=False).games
    screen = Screen(tmp_path, aspect=aspect, minigames=games)
    try:
        seen = []
        for state in _screens(screen):
            boxes = _boxes(screen)
            assert boxes, state
            assert not _overlaps(boxes), (state, _overlaps(boxes))
            for text, x0, x1, y0, y1 in boxes:
                assert -aspect + 0.08 <= x0 and x1 <= aspect - 0.08 and -0.95 <= y0 and y1 <= 1.0, (state, text)
            seen.append(state)
        assert "bad date" in seen and "cegeq saved" in seen
        assert screen.profile.outcomes[0]["value"] == 119
    finally:
        screen.close()


# --- nothing left behind -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("entry, panel", [("lantern_lift", "editor"), ("baselines", "baselines"),
                                          ("outcomes", "outcomes"), ("interaction", "interaction"),
                                          ("tracking", "tracking"), ("haptics", "haptics")])
def test_opening_and_closing_a_panel_leaves_no_widget_behind(tmp_path, entry, panel):
    """Each panel's frames are destroyed when it closes: removing its node left them in DirectGUI's registry (the
    hour-long soak counted the settings' and the baselines' frames, round after round)."""
    from direct.gui.DirectGuiBase import DirectGuiWidget
    screen = Screen(tmp_path, minigames=discover([BUILTIN_DIR], use_entry_points=False).games)
    try:
        widgets_before = len(DirectGuiWidget.guiDict)
        for _ in range(2):
            screen.choose(entry)
            assert getattr(screen.scene, panel) is not None
            if entry == "haptics":
                screen.press("arrow_right", "arrow_right")      # other pages, built and torn down
            screen.press("escape")
            assert getattr(screen.scene, panel) is None
            assert len(DirectGuiWidget.guiDict) == widgets_before
    finally:
        screen.close()
