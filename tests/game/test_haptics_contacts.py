"""Augmentation of objects by Panda3D collision: a touchable object meeting the avatar's body becomes tactor
commands on that segment, from the object's side; a resting touch is renewed at the rate limit, not per frame; in
the Temple of Magupta a stone falling on the explorer is felt. Headless (plain NodePaths, no window), the output
stepped on a stepped clock: no thread, no wall clock."""
from __future__ import annotations

import tempfile

import pytest
from panda3d.core import NodePath

from assets import shapes
from game.avatar import Avatar, load_skeleton
from game.haptics_contacts import BodyContacts, touchable
from game.haptics_service import CONTACT_RENEW_S, HapticsService
from game.minigame_api import HapticsApi, MiniGameServices, MovementLog
from haptics.rig_output import output_from_config
from input_plugins.bus import BusReader, SignalBus
from input_plugins.clock import SteppedClock
from minigames.temple_of_magupta.game import TempleOfMagupta
from profiles.profile import Profile
from tests.minigames import game_stubs

SLEEVE = [{"type": "simulated_haptics", "name": "sleeve", "tactors": 12}]
DT_S = 1 / 30
FOREARM_R = {4, 5, 6, 7, 8, 9, 10, 11}          # the sleeve's two rings on the right forearm


class Scene:
    paused = ended = False
    game = None


class Rig:
    """The host's feedback on the simulated sleeve, the body in a world; ``frame`` is one game frame."""

    def __init__(self) -> None:
        self.now_s = 10.0
        self.output = output_from_config(SLEEVE, "rigs/test.yaml", clock=lambda: self.now_s,
                                               run_folder=tempfile.mkdtemp())
        self.rows: list[tuple] = []
        self.service = HapticsService(self.output, Profile.new("P-0042"), record=lambda *row: self.rows.append(row),
                                      clock=lambda: self.now_s)
        self.output.start(thread=False)
        self.submitted: list = []          # every command the service asked for (the output merges a renewal
        submit = self.output.submit        # of a pulse still on into it: haptics.csv has the touch's first)
        self.output.submit = lambda commands: (self.submitted.extend(commands), submit(commands))[1]
        self.world = NodePath("world")
        self.avatar = Avatar(self.world, load_skeleton())
        self.scene = Scene()
        self.api = HapticsApi()
        self.api.bind(self.service.enter_game("temple_of_magupta", self.avatar, self.world))

    def frame(self, dt_s: float = DT_S) -> None:
        self.service.frame(dt_s, self.scene)
        self.output.step()
        self.now_s += dt_s

    def augmentation(self) -> list[tuple]:
        return [row for row in self.rows if row[5] == "augmentation"]


def _box_beside_the_forearm(rig: Rig, overlap_m: float = 0.01) -> NodePath:
    """A 0.3 m box to the right of the hanging right forearm, overlapping it by ``overlap_m``."""
    box = shapes.box(0.3, 0.3, 0.3, (0.6, 0.5, 0.4))
    box.reparentTo(rig.world)
    elbow = rig.avatar.joint("forearm_r").getPos(rig.world)
    box.setPos(elbow.x + 0.042 + 0.15 - overlap_m, elbow.y, elbow.z - 0.33)      # beside the forearm only
    return box


def test_a_box_touching_the_forearm_buzzes_the_forearm_tactors_on_its_side():
    rig = Rig()
    box = _box_beside_the_forearm(rig)
    rig.api.touchable(box, name="crate")
    rig.frame()
    assert rig.service.contacts is not None
    rig.output.step()
    touched = rig.augmentation()
    assert touched and {row[2] for row in touched} <= FOREARM_R
    # The box pushes inwards (towards -x): the outside of the hanging forearm, the back (4, 8), feels it.
    assert {row[2] for row in touched} <= {4, 8}
    assert all(0 < row[3] <= 1.0 and row[4] > 100 for row in touched)


def test_the_contact_direction_comes_from_the_collision_normal():
    world = NodePath("world")
    avatar = Avatar(world, load_skeleton())
    contacts = BodyContacts(world, avatar, ["forearm_r", "upper_arm_r"])
    elbow = avatar.joint("forearm_r").getPos(world)
    right = shapes.box(0.3, 0.3, 0.3, (1, 1, 1))
    right.reparentTo(world)
    right.setPos(elbow.x + 0.18, elbow.y, elbow.z - 0.33)
    touchable(right, name="right")
    [contact] = contacts.step(0.0)
    assert contact.segment == "forearm_r" and contact.name == "right"
    assert contact.normal == pytest.approx((-1.0, 0.0, 0.0), abs=1e-6)           # pushed from the right
    assert contact.point_m[0] == pytest.approx(elbow.x + 0.03, abs=1e-4)
    right.setPos(elbow.x, elbow.y + 0.18, elbow.z - 0.33)                           # now in front of it
    [contact] = contacts.step(1.0)
    assert contact.normal == pytest.approx((0.0, -1.0, 0.0), abs=1e-6)


def test_no_contact_no_command():
    rig = Rig()
    box = _box_beside_the_forearm(rig, overlap_m=-0.05)       # 5 cm clear of the arm
    rig.api.touchable(box)
    for _ in range(30):
        rig.frame()
    assert rig.augmentation() == []
    assert rig.service.contacts.step(rig.now_s) == []


def test_a_resting_contact_is_renewed_at_the_rate_limit_not_per_frame():
    rig = Rig()
    rig.api.touchable(_box_beside_the_forearm(rig))
    frames = 90                                               # 3 s at 30 frames a second
    for _ in range(frames):
        rig.frame()
    touch = [c for c in rig.submitted if c.mode == "augmentation"]
    per_touch = len({c.tactor for c in touch})
    assert len(touch) % per_touch == 0
    assert len(touch) / per_touch == pytest.approx(frames * DT_S / CONTACT_RENEW_S, abs=2)   # about 30, not 90
    assert len(rig.augmentation()) == per_touch               # haptics.csv: one touch, its pulses extended
    levels = []
    for _ in range(15):                                       # still touching: the tactors stay on, no gap
        rig.frame()
        levels.append(max(rig.output.state()["sleeve"][t] for t in (4, 8)))
    assert min(levels) > 0


def test_a_touch_held_off_by_a_pause_or_with_feedback_off_for_the_game_is_not_felt():
    rig = Rig()
    rig.api.touchable(_box_beside_the_forearm(rig))
    rig.scene.paused = True
    for _ in range(10):
        rig.frame()
    assert rig.augmentation() == []
    rig.scene.paused = False
    rig.service.profile.haptics["games"]["temple_of_magupta"] = False
    for _ in range(10):
        rig.frame()
    assert rig.augmentation() == []


def test_the_body_follows_the_pose():
    rig = Rig()
    box = _box_beside_the_forearm(rig, overlap_m=-0.05)
    rig.api.touchable(box)
    rig.frame()
    assert rig.augmentation() == []
    rig.avatar.apply_pose({"upper_arm_r": (0, 0, -12)})     # the arm swings out to the right, into the box
    for _ in range(3):
        rig.frame()
    assert rig.augmentation()


def test_a_rebuilt_body_gets_new_solids():
    rig = Rig()
    rig.api.touchable(_box_beside_the_forearm(rig))
    rig.frame()
    before = len(rig.augmentation())
    assert before
    rig.avatar._build(load_skeleton())                        # what follow() does when the tracked skeleton arrives
    rig.now_s += 1.0
    rig.frame()
    assert len(rig.augmentation()) > before


def _temple(rig: Rig, params: dict) -> tuple[TempleOfMagupta, SignalBus, SteppedClock]:
    clock = SteppedClock()
    bus = SignalBus(clock)
    rewards = game_stubs.rewards()
    game = TempleOfMagupta()
    values = {name: p.default for name, p in TempleOfMagupta.parameters.items()} | params
    services = MiniGameServices(
        bus=BusReader(bus), hud=_hud(), audio=game_stubs.Quiet(), avatar=rig.avatar, rewards=rewards,
        log=MovementLog(), params=values, world=rig.world, camera=NodePath("camera"), shapes=shapes, haptics=rig.api)
    game.start(services)
    rig.scene.game = game
    return game, bus, clock


def _hud():
    from game.hud import Hud
    return Hud(NodePath("aspect2d"), 16 / 9)


def test_temple_a_stone_falling_on_the_explorer_is_felt_by_collision():
    rig = Rig()
    game, bus, clock = _temple(rig, {"artifacts_per_100m": 0.0, "obstacles_per_100m": 30.0, "length_m": 300})
    stones = [item for item in game.run.course if item.kind == "debris"]
    assert stones and rig.service.contacts.objects == len(stones) + 2          # the stones and the two walls
    for _ in range(60 * 30):
        clock.advance(DT_S)
        bus.publish("gait.speed_kmh", 3.5)
        game.update(DT_S)
        rig.frame()
        if game.run.collisions and rig.augmentation():
            break
    hit = [i for i in stones if i.lane == game.run.lanes.index and i.distance_m <= game.run.distance_m + 0.5]
    assert hit and game.run.collisions
    touched = rig.augmentation()
    assert touched and all(0 <= row[2] < 12 and row[3] > 0 for row in touched)
    # Felt on the upper arm first: the stone comes down on the shoulder (the forearm, lower, a moment later).
    assert touched[0][2] in {0, 1, 2, 3}


def test_tactors_mapped_elsewhere_move_the_body_solids():
    from haptics.layout import TactorLayout, TactorPlacement
    rig = Rig()
    rig.api.touchable(_box_beside_the_forearm(rig))
    assert set(rig.service.contacts._bodies) == {"upper_arm_r", "forearm_r"}
    rig.service.set_layout(TactorLayout([TactorPlacement("sleeve", 0, "upper_torso", (0.11, 0.0, 0.1), "+x")]))
    assert set(rig.service.contacts._bodies) == {"torso"}      # the default skeleton's name for upper_torso
    for _ in range(5):
        rig.frame()
    assert rig.augmentation() == []                            # the box is beside the arm, not the chest


def test_temple_a_refused_lane_change_sways_the_explorer_against_the_wall():
    rig = Rig()
    game, bus, clock = _temple(rig, {"artifacts_per_100m": 0.0, "obstacles_per_100m": 0.0, "length_m": 300})
    for _ in range(game.run.lanes.index):
        bus.publish("speech.command", "right")
        for _ in range(3):
            clock.advance(DT_S)
            bus.publish("gait.speed_kmh", 3.5)
            game.update(DT_S)
            rig.frame()
    for _ in range(30):                                        # glide into the outer lane: nothing touched
        clock.advance(DT_S)
        bus.publish("gait.speed_kmh", 3.5)
        game.update(DT_S)
        rig.frame()
    assert rig.augmentation() == []
    bus.publish("speech.command", "right")                    # once more: refused, the explorer meets the wall
    for _ in range(30):
        clock.advance(DT_S)
        bus.publish("gait.speed_kmh", 3.5)
        game.update(DT_S)
        rig.frame()
    touched = rig.augmentation()
    assert touched and {row[2] for row in touched} <= FOREARM_R | {0, 1, 2, 3}
    # The wall on the right pushes inwards (-x): the outer side of the hanging right arm (dorsal 0, 4, 8).
    assert {row[2] for row in touched} <= {0, 4, 8}
    assert abs(rig.avatar.root.getX(rig.world) - 2.4) < 0.05                   # and back in the lane


def test_a_bone_with_nothing_to_fill_is_not_rebuilt_every_frame():
    """A segment the avatar has but draws nothing for gets no solid, once: step does not redo the build per frame;
    a new body (other joints) is still picked up."""

    class Bare:                                 # an avatar whose forearm joint has no geometry under it
        def __init__(self) -> None:
            self.root = NodePath("bare")
            self.joints = {"forearm_r": self.root.attachNewNode("joint-forearm_r")}

        def names(self) -> list[str]:
            return list(self.joints)

        def joint(self, name: str) -> NodePath:
            return self.joints[name]

    world, avatar = NodePath("world"), Bare()
    avatar.root.reparentTo(world)
    contacts = BodyContacts(world, avatar, ["forearm_r"])
    builds = []
    contacts._build = lambda original=contacts._build: (builds.append(1), original())[1]
    for k in range(10):
        assert contacts.step(k * DT_S) == []
    assert builds == []
    avatar.joints["forearm_r"] = avatar.root.attachNewNode("joint-forearm_r")      # the avatar rebuilt its body
    contacts.step(1.0)
    assert builds == [1]
