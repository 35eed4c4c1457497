"""A mini-game whose measure the rig cannot deliver says so instead of giving numbers (issue 21, item 5).

On a markerless rig that cannot measure the neck's rotation, Three Wind Gods is not paused as if a sensor were lost:
its rotation pipe stands grey with "not measured" under it, its melodies use the other two pipes, it gives no
rotation arc, and the end screen says why. A game that cannot play without its measure (the Temple without the
walking speed) stops its clock and shows the rig's reason. On a marker rig nothing changes. Bus values are faked
(`tests.game.markerless_feed`); the host is the real `scenes.minigame_scene.MiniGameScene` without a window."""
from __future__ import annotations

from scenes.minigame_scene import MiniGameScene
from tests.game.markerless_feed import publish, three_cells
from tests.scenes.screen_layout import layout_problems, scene_services, screen_boxes

ASPECT = 16 / 9
NO_ROTATION = "no ear, eye or nose seen by any cell"
HEAD = ("head.flexion_deg", "head.rotation_deg", "head.lateral_deg")


def start(game: str, measures: dict | None, signals: tuple[str, ...] = HEAD):
    services = scene_services(ASPECT)
    services.audio.play_at = lambda name, node=None, **_: services.audio.play(name)     # the games' 3D sounds
    services.audio.tone = lambda *_, **__: None
    clock = {"t": 0.0}
    services.bus.clock = lambda: clock["t"]
    if measures is not None:
        publish(services.bus, three_cells(measures=measures))

    def feed():
        for name in signals:
            if measures is None or not any(name.startswith(m) for m, why in measures.items() if why):
                services.bus.publish(name, 0.0)
    feed()
    scene = MiniGameScene(services)
    scene.enter(game=game)

    def frames(n: int) -> None:
        for _ in range(n):
            clock["t"] += 1 / 30
            feed()
            services.controls.begin_frame()
            scene.update(1 / 30)
    return services, scene, frames


def texts(services) -> list[str]:
    return [n.node().getText() for n in services.aspect2d.findAllMatches("**/+TextNode")
            if not n.isHidden() and n.node().getText().strip() and
            all(not n.getAncestor(i).isHidden() for i in range(n.getNumNodes()))]


def test_wind_gods_without_head_rotation_greys_that_pipe_and_plays_on():
    services, scene, frames = start("three_wind_gods", {"head.rotation": NO_ROTATION})
    try:
        frames(60)
        game = scene.game
        assert game.services.unmeasured == {"head.rotation_deg": NO_ROTATION}
        assert not any(t.startswith("Sensor lost") for t in texts(services))     # not a lost sensor ...
        assert not any("cannot measure what" in t for t in texts(services))      # ... nor a stopped game
        assert scene.active_s > 1.5                                               # its clock runs
        assert "Turn\nnot measured" in texts(services)
        assert "rotation" not in game.level.notes                                 # only pipes it can hear
        assert not layout_problems(screen_boxes(services.aspect2d), ASPECT)
        services.controls.inject("back")
        frames(1)
        state, kwargs = services.flow.requests[-1]
        assert state == "Results"
        result = kwargs["result"]
        assert result.summary[0] == f"Not measured by this rig: neck rotation ({NO_ROTATION})"
        assert result.measures["mean_rotation_arc_deg"] is None                  # no number made up
        ended = [e for e in services.session.events if e["kind"] == "minigame_end"][-1]
        assert ended["unmeasured"] == {"head.rotation_deg": NO_ROTATION}
    finally:
        scene.exit()


def test_a_measure_lost_during_the_game_moves_the_rest_of_the_melody():
    services, scene, frames = start("three_wind_gods", {})
    try:
        frames(5)
        assert scene.game.services.unmeasured == {}
        game = scene.game
        game.level.notes[:] = ["rotation"] * len(game.level.notes)
        publish(services.bus, three_cells(measures={"head.rotation": NO_ROTATION}))
        frames(2)
        assert "rotation" not in game.level.notes[game.level.position:]
        assert "Turn\nnot measured" in texts(services)
        publish(services.bus, three_cells(measures={}))                          # the face is seen again
        frames(2)
        assert "Turn" in texts(services) and "Turn\nnot measured" not in texts(services)
    finally:
        scene.exit()


def test_the_temple_without_walking_speed_stops_and_says_why():
    reason = "no ankle or heel seen by any cell"
    services, scene, frames = start("temple_of_magupta", {"gait.speed_kmh": reason}, signals=("gait.speed_kmh",))
    try:
        frames(30)
        assert scene.active_s == 0.0                                               # its clock stopped
        shown = texts(services)
        assert any("This rig cannot measure what Temple of Magupta needs:" in t and reason in t for t in shown)
        assert not any(t.startswith("Sensor lost") for t in shown)
        assert not layout_problems(screen_boxes(services.aspect2d), ASPECT)
        publish(services.bus, three_cells(measures={}))                            # the feet come into view
        services.bus.publish("gait.speed_kmh", 2.0)
        frames(5)
        assert scene.active_s > 0.0
        assert not any("cannot measure what" in t for t in texts(services))
    finally:
        scene.exit()


def test_a_game_never_played_for_want_of_its_measure_gives_no_numbers():
    reason = "no wrist seen by any cell"
    services, scene, frames = start("lantern_lift", {"reach": reason}, signals=())
    try:
        frames(20)
        services.controls.inject("back")
        frames(1)
        result = services.flow.requests[-1][1]["result"]
        assert result.measures == {}
        assert result.summary[0] == f"Not measured by this rig: reach height ({reason})"
    finally:
        scene.exit()


def test_a_marker_rig_changes_nothing():
    services, scene, frames = start("three_wind_gods", None)
    try:
        frames(30)
        assert scene.game.services.unmeasured == {}
        assert "Turn" in texts(services) and not any("not measured" in t for t in texts(services))
        services.controls.inject("back")
        frames(1)
        result = services.flow.requests[-1][1]["result"]
        assert not any("Not measured" in line for line in result.summary)
    finally:
        scene.exit()


def test_a_measure_only_waiting_its_first_seconds_is_not_named_at_the_end():
    waiting = "the head's neutral is not known yet: it is taken while the head rests, looking ahead"
    services, scene, frames = start("three_wind_gods", {"head.rotation": waiting})
    try:
        frames(30)                                                                # one second without rotation
        publish(services.bus, three_cells(measures={}))                          # the neutral is known now
        frames(150)
        services.controls.inject("back")
        frames(1)
        result = services.flow.requests[-1][1]["result"]
        assert not any("Not measured" in line for line in result.summary)
        ended = [e for e in services.session.events if e["kind"] == "minigame_end"][-1]
        assert ended["unmeasured"] == {"head.rotation_deg": waiting}             # the log still has it
    finally:
        scene.exit()
