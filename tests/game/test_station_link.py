"""The game's side of the therapist's station: the snapshot it publishes and the commands it carries out, on a real
headless app (the default rig, a stepped clock) with a `station.hub.StationHub` and no web server: the server's
side of the hub is played by the test (``hub.submit`` a command, ``hub.replies()`` its answer).

Panda3D allows one ShowBase per process: one app serves the module, and the tests bring it where they need it
through the station's own commands.
"""
from __future__ import annotations

import doctest
import json
import math

import pytest
import yaml

import game.station_commands
import game.station_snapshot
from game.app import AppOptions, MaguptaApp, configure_panda
from game.station_commands import check_value, route_to_minigame
from game.station_link import StationLink
from game.station_snapshot import plottable
from host.build import build_haptics, build_inputs
from station.hub import StationHub

CONTRACT_KEYS = {"time_s", "patient", "scene", "minigame", "signals", "skeleton", "minigames", "haptics",
                 "lost_devices"}


class FakeServer:
    """What the app stops on quit (the real one is `station.server.StationServer`, tested end to end)."""

    def __init__(self) -> None:
        self.stopped = 0

    def stop(self) -> None:
        self.stopped += 1


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The app as `host.build.build_app` makes it with ``--station``, but with a stand-in server."""
    root = tmp_path_factory.mktemp("station_link")
    options = AppOptions(headless=True, data_dir=root / "data", resolution=(640, 360), fixed_dt_s=1 / 30,
                         patient="P-0042", alias="Sailor")
    configure_panda(options)
    from scenes import SCENES
    hub, server = StationHub(), FakeServer()
    app = MaguptaApp(options, build_inputs(options), SCENES, haptics=build_haptics(options), station_hub=hub,
                     station_server=server)
    step(app, 3)
    yield app, hub, server
    app.quit()
    app.base.destroy()


def step(app, frames: int = 1) -> None:
    for _ in range(frames):
        app.base.taskMgr.step()


def command(app, hub, **fields) -> dict:
    """Send one command as the server would (with an id and who), run a frame, return its reply."""
    hub.submit({"id": f"c{hub.stats['commands']}", "by": "Dr Berg", **fields})
    step(app)
    replies = hub.replies()
    assert len(replies) == 1, replies
    return replies[0]


def latest(hub) -> dict:
    sequence, snapshot = hub.latest()
    assert sequence > 0 and snapshot is not None
    return snapshot


def to_ship(app, hub) -> None:
    if app.flow.state == "MiniGame":
        command(app, hub, type="end")
    if app.flow.state == "Results":
        app.flow.go("Ship")
    step(app, 2)
    assert app.flow.state == "Ship"


def running(app, hub, game="lantern_lift"):
    to_ship(app, hub)
    reply = command(app, hub, type="start_minigame", game=game)
    assert reply["ok"], reply
    step(app, 10)
    return app.scene


def test_the_module_examples_hold():
    for module in (game.station_snapshot, game.station_commands):
        assert doctest.testmod(module).failed == 0


def test_the_app_builds_the_link_and_publishes_a_snapshot_with_every_contract_key(setup):
    app, hub, _ = setup
    to_ship(app, hub)
    assert isinstance(app.station, StationLink)
    snapshot = latest(hub)
    assert set(snapshot) == CONTRACT_KEYS
    json.dumps(snapshot, allow_nan=False)          # what the server sends: plain JSON, no NaN
    assert snapshot["patient"] == {"id": "P-0042", "alias": "Sailor"}
    assert snapshot["scene"] == "ship" and snapshot["minigame"] is None
    assert math.isclose(snapshot["time_s"], app.clock(), abs_tol=0.05)


def test_the_signals_carry_their_unit_age_and_lost_state_and_leave_out_the_pose(setup):
    app, hub, _ = setup
    to_ship(app, hub)
    signals = latest(hub)["signals"]
    assert "pose" not in signals
    reach = signals["reach.left.height_m"]
    assert reach["unit"] == "m" and isinstance(reach["value"], float) and not reach["lost"] and reach["age_s"] < 0.5
    hand = signals["hand.right.pos_m"]
    assert len(hand["value"]) == 3 and all(isinstance(v, float) for v in hand["value"])
    assert signals["head.flexion_deg"]["unit"] == "deg"
    # A signal that stopped coming is said to be lost, with its age.
    app.bus.publish("heart.rate_bpm", 72.0, time_s=app.clock() - 10)
    app.bus.publish("test.depth_mm", float("nan"))
    step(app)
    signals = latest(hub)["signals"]
    assert signals["heart.rate_bpm"]["lost"] and signals["heart.rate_bpm"]["age_s"] >= 10
    assert signals["test.depth_mm"] == {**signals["test.depth_mm"], "value": None, "unit": "mm"}


def test_plottable_keeps_numbers_short_lists_and_short_strings_only():
    import numpy as np
    assert plottable(np.float32(1.5)) == 1.5 and plottable(np.int64(3)) == 3 and plottable(True) is True
    assert plottable((1, 2.5, float("inf"))) == [1, 2.5, None]
    assert plottable(np.zeros((2, 2))) is ... and plottable(np.zeros(100)) is ... and plottable("x" * 200) is ...
    assert plottable({"joints": {}}) is ... and plottable(None) is ... and plottable(("a", object())) is ...


def test_the_skeleton_is_the_avatars_joints_in_its_own_frame_with_its_bones(setup):
    app, hub, _ = setup
    to_ship(app, hub)
    skeleton = latest(hub)["skeleton"]
    joints, bones = skeleton["joints"], skeleton["bones"]
    assert set(joints) == set(app.scene.avatar.names())
    assert all(parent in joints and child in joints for parent, child in bones)
    assert len(bones) == len(joints) - 1                 # a tree: every joint but the root has its parent
    # Feet at the bottom, the head on top; a standing adult's size in metres.
    head_z = joints["head"][2]
    feet_z = min(joints["foot_l"][2], joints["foot_r"][2])
    assert 1.2 < head_z - feet_z < 2.2
    # Left is -x, right +x (game axes).
    assert joints["hand_l"][0] < joints["hand_r"][0]


def test_the_minigames_list_their_typed_parameters_with_current_values(setup):
    app, hub, _ = setup
    minigames = {g["id"]: g for g in latest(hub)["minigames"]}
    assert set(minigames) == set(app.minigames)
    lantern = minigames["lantern_lift"]
    assert lantern["name"] == "Lantern Lift"
    parameters = {p["key"]: p for p in lantern["parameters"]}
    lanterns = parameters["lanterns"]
    assert lanterns["type"] == "int" and lanterns["range"] == [2, 20] and lanterns["unit"] == "lifts"
    assert parameters["target_height_m"]["type"] == "float" and parameters["target_height_m"]["step"] == 0.05
    assert all({"key", "label", "type", "unit", "range", "step", "choices", "value"} <= set(p)
               for g in minigames.values() for p in g["parameters"])


def test_haptics_and_lost_devices_are_reported(setup):
    app, hub, _ = setup
    snapshot = latest(hub)
    assert snapshot["haptics"]["available"] == app.haptics.available
    assert set(snapshot["haptics"]["strength"]) == {"augmentation", "guidance", "saltation", "cue"}
    assert snapshot["lost_devices"] == {}
    node = app.graph.nodes[0]
    node.lost, node.last_error = True, "cable pulled"
    try:
        lost = app.station.builder.lost_devices(1.0)
    finally:
        node.lost, node.last_error = False, ""
    assert lost == {node.type_name: "cable pulled"}


def test_snapshots_come_at_most_30_times_a_game_second_each_a_fresh_dict(setup):
    app, hub, _ = setup
    link = app.station
    before, first = hub.latest()
    kept = json.dumps(first, sort_keys=True)
    for _ in range(120):                 # one game second at 120 frames a second
        link.frame(1 / 120)
    after, last = hub.latest()
    assert 29 <= after - before <= 31
    assert last is not first and json.dumps(first, sort_keys=True) == kept   # the old one was never touched


def test_pause_and_resume_a_running_game_from_the_station(setup):
    app, hub, _ = setup
    scene = running(app, hub)
    game = scene.game
    assert latest(hub)["minigame"]["id"] == "lantern_lift"
    reply = command(app, hub, type="pause")
    assert reply == {**reply, "ok": True, "message": "Paused Lantern Lift"}
    frozen = game.time_left_s
    step(app, 15)
    assert game.time_left_s == frozen and latest(hub)["minigame"]["paused"] is True
    assert latest(hub)["minigame"]["remaining_s"] == pytest.approx(frozen, abs=0.01)
    assert command(app, hub, type="pause")["message"] == "Lantern Lift was already paused"
    assert command(app, hub, type="resume")["ok"]
    step(app, 5)
    assert game.time_left_s < frozen and latest(hub)["minigame"]["paused"] is False
    events = [json.loads(line) for line in (app.session.folder / "events.jsonl").read_text().splitlines()]
    assert any(e.get("kind") == "station" and e.get("action") == "pause" and e.get("by") == "Dr Berg" for e in events)


def test_the_remaining_time_is_the_games_time_left_s_the_temples_included(setup):
    """`MiniGame.time_left_s` is the one source: Lantern Lift counts its own down, the Temple's comes from its run,
    and a game without a time limit has None."""
    app, hub, _ = setup
    scene = running(app, hub, game="temple_of_magupta")
    game = scene.game
    assert game.time_left_s == game.run.time_left_s
    shown = latest(hub)["minigame"]
    assert shown["id"] == "temple_of_magupta"
    assert shown["remaining_s"] == pytest.approx(game.time_left_s, abs=0.2)
    assert 0 < shown["remaining_s"] < game.run.time_limit_s           # counting down from the limit
    step(app, 30)                                                      # one game second (fixed 1/30 s frames)
    later = latest(hub)["minigame"]["remaining_s"]
    assert later == pytest.approx(shown["remaining_s"] - 1.0, abs=0.2)
    to_ship(app, hub)
    scene = running(app, hub, game="face_of_cronos")
    assert scene.game.time_left_s is None and latest(hub)["minigame"]["remaining_s"] is None


def test_end_a_game_from_the_station_and_start_another_from_the_results(setup):
    app, hub, _ = setup
    running(app, hub)
    reply = command(app, hub, type="end")
    assert reply["ok"] and app.flow.state == "Results" and app.scene.result.aborted
    step(app)
    assert latest(hub)["scene"] == "results" and latest(hub)["minigame"] is None
    reply = command(app, hub, type="start_minigame", game="lantern_lift")      # Results -> MiniGame directly
    assert reply["ok"] and app.flow.state == "MiniGame" and app.scene.game_id == "lantern_lift"


def test_starting_a_game_is_refused_while_one_runs_or_for_an_unknown_game(setup):
    app, hub, _ = setup
    running(app, hub)
    reply = command(app, hub, type="start_minigame", game="face_of_cronos")
    assert not reply["ok"] and reply["message"] == "Lantern Lift is running: end it before starting another"
    assert app.scene.game_id == "lantern_lift"
    to_ship(app, hub)
    reply = command(app, hub, type="start_minigame", game="no_such_game")
    assert not reply["ok"] and "there is no mini-game 'no_such_game'" in reply["message"]
    assert app.flow.state == "Ship"


def test_pause_resume_and_end_are_refused_outside_a_minigame(setup):
    app, hub, _ = setup
    to_ship(app, hub)
    for kind in ("pause", "resume", "end"):
        reply = command(app, hub, type=kind)
        assert not reply["ok"] and f"no mini-game is running (the game is on the ship screen): nothing to {kind}" \
            == reply["message"]
    assert app.flow.state == "Ship"


def test_a_setting_outside_its_range_or_of_the_wrong_type_is_refused_and_nothing_is_kept(setup):
    app, hub, _ = setup
    to_ship(app, hub)
    history, settings = len(app.profile.history), dict(app.settings.get("face_of_cronos", {}))
    refusals = {
        55: "Number of reaches must lie between 3 and 40 reaches; 55 was not kept",
        "12": "Number of reaches must be a number; '12' was not kept",
        12.5: "Number of reaches must be a whole number; 12.5 was not kept",
        True: "Number of reaches must be a number; True was not kept",
    }
    for value, sentence in refusals.items():
        reply = command(app, hub, type="set_parameters", game="face_of_cronos", values={"reaches": value})
        assert reply == {**reply, "ok": False, "message": sentence}
    # All or nothing: one bad value keeps the good one out too.
    reply = command(app, hub, type="set_parameters", game="face_of_cronos",
                    values={"reaches": 12, "face_height_m": 99.0})
    assert not reply["ok"] and "Height of the rock face must lie between 2 and 30 m; 99 was not kept" in \
        reply["message"]
    reply = command(app, hub, type="set_parameters", game="face_of_cronos", values={"grip": 1})
    assert not reply["ok"] and "Face of Cronos has no setting 'grip'" in reply["message"]
    assert len(app.profile.history) == history and app.settings.get("face_of_cronos", {}) == settings


def test_a_valid_setting_is_saved_with_who_in_the_profiles_history_and_the_session(setup):
    app, hub, _ = setup
    to_ship(app, hub)
    reply = command(app, hub, type="set_parameters", game="lantern_lift", values={"lanterns": 12, "hold_s": 0.5})
    assert reply["ok"] and reply["message"] == "Saved for Lantern Lift: Lanterns to light 12 lifts, Hold above the " \
                                               "line 0.50 s"
    assert app.settings["lantern_lift"]["lanterns"] == 12
    entry = app.profile.history[-1]
    assert entry["what"] == "settings.lantern_lift" and entry["why"] == "from the station by Dr Berg"
    assert entry["new"]["lanterns"] == 12 and entry["new"]["hold_s"] == 0.5
    saved = yaml.safe_load(app.store.path("P-0042").read_text())
    assert saved["minigame_settings"]["lantern_lift"]["lanterns"] == 12
    assert saved["history"][-1]["why"] == "from the station by Dr Berg"
    events = [json.loads(line) for line in (app.session.folder / "events.jsonl").read_text().splitlines()]
    assert any(e.get("kind") == "configuration" and e.get("game") == "lantern_lift" and e.get("by") == "Dr Berg"
               for e in events)
    # The station sees the new value at once (the cached descriptions are rebuilt).
    step(app)
    lantern = next(g for g in latest(hub)["minigames"] if g["id"] == "lantern_lift")
    assert next(p for p in lantern["parameters"] if p["key"] == "lanterns")["value"] == 12
    # The same value again changes nothing and logs nothing.
    history = len(app.profile.history)
    assert command(app, hub, type="set_parameters", game="lantern_lift", values={"lanterns": 12})["message"] == \
        "Lantern Lift: nothing changed"
    assert len(app.profile.history) == history
    # The next start plays with it.
    scene = running(app, hub)
    assert scene.game_services.params["lanterns"] == 12


def test_a_running_games_new_setting_takes_effect_at_its_next_start_and_the_reply_says_so(setup):
    app, hub, _ = setup
    scene = running(app, hub)
    reply = command(app, hub, type="set_parameters", game="lantern_lift", values={"lanterns": 5})
    assert reply["ok"] and "the game running now keeps its settings, they take effect when it starts again" in \
        reply["message"]
    assert scene.game_services.params["lanterns"] != 5 and app.scene is scene
    command(app, hub, type="end")
    assert command(app, hub, type="start_minigame", game="lantern_lift")["ok"]
    assert app.scene.game_services.params["lanterns"] == 5


def test_the_haptic_strength_is_set_within_0_and_1_and_logged_with_who(setup):
    app, hub, _ = setup
    reply = command(app, hub, type="set_haptic_strength", mode="cue", value=0.45)
    assert reply["ok"] and reply["message"].startswith("The cue strength is now 45 %")
    assert app.haptics.strength("cue") == 0.45 and latest(hub)["haptics"]["strength"]["cue"] == 0.45
    entry = app.profile.history[-1]
    assert entry["what"] == "haptics.strength.cue" and entry["new"] == 0.45 and entry["why"] == \
        "from the station by Dr Berg"
    saved = yaml.safe_load(app.store.path("P-0042").read_text())
    assert saved["haptics"]["strength"]["cue"] == 0.45
    for mode, value, sentence in (("cue", 1.5, "the cue strength must lie between 0 and 1; 1.5 was not kept"),
                                  ("cue", "max", "the cue strength must be a number from 0 to 1; 'max' was not kept"),
                                  ("rumble", 0.5, "there is no haptic mode 'rumble'")):
        reply = command(app, hub, type="set_haptic_strength", mode=mode, value=value)
        assert not reply["ok"] and reply["message"].startswith(sentence)
    assert app.haptics.strength("cue") == 0.45


def test_malformed_commands_are_refused_and_counted_and_a_failing_one_never_stops_the_frame(setup, monkeypatch):
    app, hub, _ = setup
    to_ship(app, hub)
    link = app.station
    refused = link.commands.refused
    for bad in ({"type": "jump"}, {"no": "type"}, {"type": 3}, {"type": "set_parameters", "game": "lantern_lift"},
                {"type": "set_parameters", "game": "lantern_lift", "values": [1, 2]}):
        reply = command(app, hub, **bad)
        assert not reply["ok"] and reply["message"]
    hub.submit("not a mapping")            # no id to answer: refused, counted, logged
    hub.submit({"type": "pause"})          # no id either
    step(app)
    assert hub.replies() == [] and link.commands.refused == refused + 7

    def broken() -> None:
        raise OSError("disk full")
    monkeypatch.setattr(app, "save_profile", broken)
    frames = app._frames
    reply = command(app, hub, type="set_parameters", game="lantern_lift", values={"lanterns": 7})
    assert not reply["ok"] and "OSError: disk full" in reply["message"] and link.commands.errors == 1
    assert app._frames == frames + 1       # the frame went on


def test_the_route_to_a_minigame_walks_the_legal_flow():
    assert route_to_minigame("Configure") == ["Ship", "Island"]
    assert route_to_minigame("Inventory") == ["Ship", "Island"]
    assert route_to_minigame("Island") == []


def test_check_value_converts_an_integral_float_for_an_int_setting():
    from game.parameters import Parameter
    assert check_value(Parameter(int, 10, "Reaches", range=(3, 40)), 12.0) == 12
    assert check_value(Parameter(float, 1.0, "Height", range=(0.5, 2.0)), 1) == 1.0
    assert check_value(Parameter(str, "a", "Side", choices=("a", "b")), "b") == "b"
    with pytest.raises(game.station_commands.Refused, match="Side must be one of a, b; 'c' was not kept"):
        check_value(Parameter(str, "a", "Side", choices=("a", "b")), "c")


def test_quitting_the_game_stops_the_station_server(setup):
    app, hub, server = setup
    app.quit()
    assert server.stopped == 1 and app.station.closed
    published = hub.stats["published"]
    app.station.frame(1.0)
    assert hub.stats["published"] == published
