"""What each mini-game asks of ``services.haptics``, over scripted signals: the games run on their real HUD, shapes
and avatar (no window), with a recorder behind the `HapticsApi` in place of the host's service."""
from __future__ import annotations

import math

import pytest
from panda3d.core import NodePath

from assets import shapes
from game.avatar import Avatar, load_skeleton
from game.hud import Hud
from game.minigame_api import HapticsApi, MiniGameServices, MovementLog, RewardCollector
from input_plugins.bus import BusReader, SignalBus
from input_plugins.clock import SteppedClock
from minigames.face_of_cronos.game import FaceOfCronos
from minigames.lantern_lift.game import LanternLift
from minigames.temple_of_magupta.game import TempleOfMagupta
from minigames.three_wind_gods.game import ThreeWindGods
from minigames.three_wind_gods.rules import AXES
from tests.minigames import game_stubs

DT_S = 1 / 30


class Recorder:
    """Stands in for the host's feedback: every request, in order."""

    enabled = True
    directions = ("distal", "proximal", "flex", "up", "down", "medial", "lateral")

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def contact(self, segment, point_m, normal, intensity):
        self.calls.append(("contact", segment, tuple(point_m), tuple(normal), intensity))

    def touchable(self, node, intensity=1.0, name=""):
        self.calls.append(("touchable", node, name, intensity))

    def guide(self, segment, target_position_m=None, target_rotation=None):
        self.calls.append(("guide", segment, target_position_m))

    def stop_guiding(self, segment=None):
        self.calls.append(("stop_guiding", segment))

    def saltation(self, direction, speed_m_s):
        self.calls.append(("saltation", direction, speed_m_s))

    def cue(self, name):
        self.calls.append(("cue", name))

    def of(self, kind: str) -> list[tuple]:
        return [c for c in self.calls if c[0] == kind]


class Play:
    """One game on scripted signals: ``signals`` are published every frame, ``say`` speaks a command."""

    def __init__(self, cls, params=None, haptics_on: bool = True) -> None:
        self.clock = SteppedClock()
        self.bus = SignalBus(self.clock)
        self.world = NodePath("world")
        self.recorder = Recorder()
        api = HapticsApi()
        if haptics_on:
            api.bind(self.recorder)
        rewards = game_stubs.rewards()
        self.game = cls()
        values = {name: p.default for name, p in cls.parameters.items()} | (params or {})
        self.avatar = Avatar(self.world, load_skeleton())
        self.services = MiniGameServices(
            bus=BusReader(self.bus), hud=Hud(NodePath("aspect2d"), 16 / 9), audio=game_stubs.Quiet(),
            avatar=self.avatar, rewards=rewards, log=MovementLog(), params=values, world=self.world,
            camera=NodePath("camera"), shapes=shapes, haptics=api)
        self.signals: dict[str, object] = {}
        self.game.start(self.services)

    def say(self, word: str) -> None:
        self.bus.publish("speech.command", word)

    def frames(self, count: int) -> None:
        for _ in range(count):
            self.clock.advance(DT_S)
            for name, value in self.signals.items():
                self.bus.publish(name, value)
            self.game.update(DT_S)


def test_lantern_lift_cues_the_line_crossed_and_each_lantern_lit():
    play = Play(LanternLift, {"hold_s": 0.2})
    line = play.game.counter.target_m
    play.signals = {"reach.left.height_m": 1.0, "reach.right.height_m": 1.0}
    play.frames(10)
    assert not play.recorder.of("cue") and not play.recorder.of("guide")      # at rest: nothing to feel
    play.signals["reach.left.height_m"] = line - 0.3                  # on its way up: guided to the line
    play.frames(3)
    guides = play.recorder.of("guide")
    assert guides and {g[1] for g in guides} == {"forearm_l"}
    assert guides[-1][2][2] == pytest.approx(play.avatar.root.getZ(play.world) + line - 0.27)
    play.recorder.calls.clear()
    play.signals["reach.left.height_m"] = line + 0.1
    play.frames(3)
    assert ("stop_guiding", "forearm_l") in play.recorder.calls and not play.recorder.of("guide")
    assert play.recorder.of("cue") == [("cue", "range_reached")]       # the moment the line is crossed
    play.frames(20)
    assert play.recorder.of("cue") == [("cue", "range_reached"), ("cue", "success")]   # held: a lantern lit
    assert play.game.lit == 1
    play.signals["reach.left.height_m"] = 1.0
    play.frames(10)
    assert len(play.recorder.of("cue")) == 2                            # once per crossing, not per frame


def test_face_of_cronos_guides_the_chosen_arm_to_the_hold_then_asks_it_to_relax():
    play = Play(FaceOfCronos)
    rest = {f"reach.{a}.height_m": 0.8 for a in ("left", "right")} | {
        f"emg.trapezius_{a}.rms_uv": 6.0 for a in ("left", "right")}
    play.signals = dict(rest)
    play.frames(5)
    assert not play.recorder.of("guide")                       # no arm chosen: nothing to guide
    play.say("right")
    play.frames(5)
    guides = play.recorder.of("guide")
    assert guides and {g[1] for g in guides} == {"forearm_r"}
    elbow = play.avatar.joint("forearm_r").getPos(play.world)
    target = guides[-1][2]
    assert target[2] == pytest.approx(play.avatar.root.getZ(play.world) + play.game.targets_m["right"] - 0.27)
    assert target[2] > elbow.z                                  # up, towards the hold
    # A reach to the hold, then the shoulder stays tense: guidance stops, "relax" comes (again after 3 s).
    for k in range(60):
        play.signals["reach.right.height_m"] = 0.8 + 1.3 * math.sin(math.pi * k / 59)
        play.signals["emg.trapezius_right.rms_uv"] = 60.0
        play.frames(1)
    play.recorder.calls.clear()
    play.signals["reach.right.height_m"] = 0.8
    play.frames(7 * 30)
    assert ("stop_guiding", "forearm_r") in play.recorder.calls and not play.recorder.of("guide")
    relax = [i for i, c in enumerate(play.recorder.calls) if c == ("cue", "relax")]
    assert 2 <= len(relax) <= 3                                  # every 3 s while tense, not every frame
    play.signals["emg.trapezius_right.rms_uv"] = 6.0         # relaxed: the next reach is guided again
    play.recorder.calls.clear()
    play.frames(10)
    assert play.recorder.of("guide") and ("cue", "relax") not in play.recorder.calls


def test_three_wind_gods_cues_the_range_and_strokes_towards_the_next_pipe():
    play = Play(ThreeWindGods, {"start_length": 3, "show_hints": True})
    play.signals = {f"head.{a}_deg": 0.0 for a in AXES}
    notes = list(play.game.level.notes)
    play.frames(int((len(notes) * 1.6 + 1.0) / DT_S))            # the gods play; then it is the patient's turn
    assert play.game.phase == "play"
    strokes = play.recorder.of("saltation")
    assert len(strokes) == 1 and strokes[0][2] == pytest.approx(0.3)
    first = {"flexion": "medial", "rotation": "up", "lateral": "lateral"}[notes[0]]   # from the middle pipe
    assert strokes[0][1] == first
    # The first note played through its range, side to side: the pipe's cue, then a stroke to the next pipe.
    axis = notes[0]
    arc = play.game.ranges[axis]
    for k in range(90):
        play.signals[f"head.{axis}_deg"] = (arc * 0.6) * math.sin(2 * math.pi * k / 90 - math.pi / 2)
        play.frames(1)
    assert ("cue", "range_reached") in play.recorder.calls
    assert play.game.level.position == 1                       # played right: the next pipe is shown
    here, there = axis, notes[1]
    order = {"flexion": 0, "rotation": 1, "lateral": 2}
    want = "up" if here == there else ("lateral" if order[there] > order[here] else "medial")
    assert play.recorder.of("saltation")[-1][1] == want


def test_temple_marks_its_stones_and_walls_touchable_and_fakes_no_contact():
    """The Temple's contacts come from collision (tests/game/test_haptics_contacts.py plays them on the body)."""
    play = Play(TempleOfMagupta, {"artifacts_per_100m": 0.0, "obstacles_per_100m": 30.0, "length_m": 300,
                                  "baseline_kmh": 3.5})
    touchable = play.recorder.of("touchable")
    stones = [item for item in play.game.run.course if item.kind == "debris"]
    assert sorted(c[2] for c in touchable) == sorted(["stone"] * len(stones) + ["wall-left", "wall-right"])
    play.signals = {"gait.speed_kmh": 3.5}
    for _ in range(40 * 30):
        play.frames(1)
        if play.game.run.collisions >= 2:
            break
    assert play.game.run.collisions >= 2 and not play.recorder.of("contact")
    for _ in range(play.game.run.lanes.index + 1):                      # to the left edge, and once more
        play.say("left")
        play.frames(2)
    assert not play.recorder.of("contact")


def test_a_game_with_feedback_off_runs_the_same():
    play = Play(LanternLift, {"hold_s": 0.2}, haptics_on=False)
    play.signals = {"reach.left.height_m": 2.3, "reach.right.height_m": 1.0}
    play.frames(20)
    play.signals["reach.left.height_m"] = 1.0
    play.frames(10)
    assert play.game.lit == 1 and not play.recorder.calls and not play.services.haptics.enabled


def test_the_shared_stubs_give_silent_audio_and_the_temples_reward_kinds():
    quiet = game_stubs.Quiet()
    assert quiet.play("x") is None and quiet.play_at("x", (0, 0, 0)) is None and quiet.tone(440) is None
    assert quiet.ambience("sea", volume=0.2) is None
    collector = game_stubs.rewards()
    assert isinstance(collector, RewardCollector)
    assert set(game_stubs.REWARD_KINDS) == {"shell", "coin", "jade", "mask"}
