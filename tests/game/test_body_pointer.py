"""The body pointer on its own (no window): a still arm on a button chooses it after the dwell, a pass-over or resting
arms never choose, a lost or broken signal makes it inactive without raising, every technique reaches every button."""
import doctest
import math

import numpy as np
import pytest

import game.body_pointer
from game.body_pointer import ENGAGE_BELOW_SHOULDER_M, BodyPointer, ButtonRect, standing
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from profiles.profile import Profile

DT_S = 1 / 30
#: the results screen's row (16:9): Play again, Back to the island, Sail to the ship
ROW = [ButtonRect("retry", -0.88, -0.85, 0.41, 0.061), ButtonRect("island", 0.0, -0.85, 0.41, 0.061),
       ButtonRect("ship", 0.88, -0.85, 0.41, 0.061)]
#: the ship's column at the left of the screen
COLUMN = [ButtonRect(k, -1.12, 0.5 - i * 0.137, 0.55, 0.061)
          for i, k in enumerate(["island", "inventory", "progress", "configure", "quit"])]


class Body:
    """A bus fed by a standing person on a stepped clock; ``frame`` publishes and advances."""

    def __init__(self, technique="virtual_hand", hand="either", dwell_s=1.0):
        self.clock = SteppedClock()
        self.bus = SignalBus(self.clock)
        self.pointer = BodyPointer(self.bus, technique, hand, dwell_s)
        self.values = standing()

    def frame(self, buttons, **hands):
        for side, position in hands.items():
            self.values[f"hand.{side}.pos_m"] = tuple(float(v) for v in position)
        self.clock.advance(DT_S)
        for name, value in self.values.items():
            self.bus.publish(name, value)
        return self.pointer.update(buttons, DT_S)

    def aim(self, key, side, buttons):
        """Where ``side``'s wrist goes for the pointer to show ``key`` (the technique's inverse)."""
        rect = next(b for b in buttons if b.key == key)
        self.frame(buttons)                     # the pointer needs one frame of the body first
        return self.pointer.hand_for((rect.x, rect.y), side)

    def hold(self, buttons, seconds, **hands):
        return [self.frame(buttons, **hands) for _ in range(round(seconds / DT_S))]


def test_the_module_example_holds():
    assert doctest.testmod(game.body_pointer).failed == 0


def test_a_still_arm_on_play_again_chooses_it_after_the_dwell_and_only_once():
    body = Body(dwell_s=1.0)
    hand = body.aim("retry", "left", ROW)
    states = body.hold(ROW, 3.0, left=hand)
    chosen = [(i, s.selected) for i, s in enumerate(states) if s.selected]
    assert [key for _, key in chosen] == ["retry"]                 # held on, it does not choose twice
    assert chosen[0][0] * DT_S == pytest.approx(1.0, abs=2 * DT_S)
    assert all(s.active and s.side == "left" and s.hovered == "retry" for s in states)
    assert states[chosen[0][0] - 1].progress > 0.9


def test_a_pass_over_chooses_nothing():
    """The arm sweeps along the whole row at an ordinary speed, back and forth, without stopping."""
    body = Body(dwell_s=1.0)
    start, end = body.aim("retry", "right", ROW) - [0.15, 0, 0], body.aim("ship", "right", ROW) + [0.15, 0, 0]
    hovered = set()
    for sweep in range(4):
        a, b = (start, end) if sweep % 2 == 0 else (end, start)
        for t in np.linspace(0, 1, round(0.9 / DT_S)):        # 0.55 m in 0.9 s
            state = body.frame(ROW, right=a + (b - a) * t)
            assert state.selected is None
            hovered.add(state.hovered)
    assert {"retry", "island", "ship"} <= hovered              # it did go over every button


@pytest.mark.parametrize("technique", ["virtual_hand", "gogo", "aperture", "homer"])
def test_resting_and_swinging_arms_never_choose(technique):
    """Walking with the arms at the sides, swinging 25 deg, for a minute: the pointer never wakes, whatever the
    cursor would be over."""
    body = Body(technique=technique, dwell_s=0.5)
    for k in range(round(60 / DT_S)):
        swing = math.radians(25) * math.sin(2 * math.pi * 0.9 * k * DT_S)
        hands = {side: (sign * 0.2, 0.6 * math.sin(sign * swing), 1.45 - 0.6 * math.cos(swing))
                 for side, sign in (("left", -1), ("right", 1))}
        state = body.frame(ROW + COLUMN, **hands)
        assert not state.active and state.selected is None and state.reason == "arm lowered"


LOW_IN_FRONT = (0.2, 0.55, 1.45 - ENGAGE_BELOW_SHOULDER_M - 0.02)


@pytest.mark.parametrize("hand", [(0.2, 0.1, 2.08), (0.85, 0.0, 1.45), LOW_IN_FRONT])
def test_an_arm_overhead_out_to_the_side_or_low_in_front_is_not_pointing(hand):
    body = Body(dwell_s=0.5)
    states = body.hold(ROW + COLUMN, 3.0, right=hand)
    assert not any(s.active or s.selected for s in states)


def test_a_lost_hand_makes_the_pointer_inactive_and_forgets_the_dwell():
    body = Body(dwell_s=1.0)
    hand = body.aim("ship", "right", ROW)
    body.hold(ROW, 0.7, right=hand)
    assert body.pointer.state.progress > 0.5
    for _ in range(round(1.0 / DT_S)):          # the tracker stops: the signals go stale
        body.clock.advance(DT_S)
        state = body.pointer.update(ROW, DT_S)
    assert not state.active and state.reason == "no signal" and state.selected is None
    states = body.hold(ROW, 0.7, right=hand)    # back: the dwell starts again from nothing
    assert not any(s.selected for s in states)


@pytest.mark.parametrize("bad", [None, "up", (1.0, 2.0), (float("nan"), 0.0, 1.0), [[1, 2], [3, 4]], {"x": 1}])
def test_a_broken_signal_never_raises(bad):
    body = Body()
    body.values["hand.right.pos_m"] = bad
    body.values["hand.left.pos_m"] = bad
    state = body.frame(ROW)
    assert not state.active and state.selected is None


def test_the_pointing_arm_is_kept_while_it_points_and_either_arm_can_take_over():
    body = Body(dwell_s=1.0)
    left = body.aim("retry", "left", ROW)
    right = body.aim("ship", "right", ROW)
    states = body.hold(ROW, 0.5, left=left)
    assert states[-1].side == "left"
    states = body.hold(ROW, 0.5, left=left, right=right)       # the other arm rises too: the first one keeps it
    assert {s.side for s in states} == {"left"}
    states = body.hold(ROW, 1.5, right=right, left=(-0.2, 0.05, 0.85))
    assert states[-1].side == "right" and [s.selected for s in states if s.selected] == ["ship"]


def test_a_one_armed_setting_ignores_the_other_arm():
    body = Body(hand="right", dwell_s=0.5)
    body.frame(ROW)
    rect = ROW[0]
    left = body.pointer.plane_point(rect.x, rect.y)
    states = body.hold(ROW, 2.0, left=left)
    assert not any(s.active for s in states)


@pytest.mark.parametrize("technique", ["virtual_hand", "gogo", "aperture", "homer"])
@pytest.mark.parametrize("buttons", [ROW, COLUMN], ids=["row", "column"])
def test_every_technique_reaches_every_button_with_the_arm_on_its_side(technique, buttons):
    for rect in buttons:
        body = Body(technique=technique, dwell_s=0.5)
        side = "left" if rect.x < 0 else "right"
        hand = body.aim(rect.key, side, buttons)
        assert np.linalg.norm(hand - np.array(body.values[f"shoulder.{side}.pos_m"])) < 0.65   # within an arm
        states = body.hold(buttons, 1.5, **{side: hand})
        assert [s.selected for s in states if s.selected] == [rect.key], (technique, rect.key)


def test_the_plane_moves_with_the_body_so_a_bobbing_walk_holds_the_cursor():
    """On the treadmill the whole body bobs 3 cm with every step; the arm held still relative to it keeps the
    cursor on the button."""
    body = Body(dwell_s=1.0)
    offset = body.aim("island", "right", ROW) - np.array(body.values["shoulder.right.pos_m"])
    selected = []
    for k in range(round(2.0 / DT_S)):
        bob = 0.03 * math.sin(2 * math.pi * 1.8 * k * DT_S)
        for name in ("head.pos_m", "shoulder.left.pos_m", "shoulder.right.pos_m"):
            x, y, z = standing()[name]
            body.values[name] = (x, y, z + bob)
        state = body.frame(ROW, right=np.array(body.values["shoulder.right.pos_m"]) + offset)
        assert state.hovered == "island" or k < 2
        selected += [state.selected] if state.selected else []
    assert selected == ["island"]


def test_the_profile_decides_the_technique():
    bus = SignalBus(SteppedClock())
    new = Profile.new("P-1")
    assert BodyPointer.for_profile(bus, new, 16 / 9).technique_name == "virtual_hand"
    old = Profile.from_dict({k: v for k, v in Profile.new("P-2").to_dict().items() if k != "interaction"})
    assert BodyPointer.for_profile(bus, old, 16 / 9) is None          # an old profile: keys as before
    new.interaction = {"technique": "homer", "hand": "left", "dwell_s": 2.0}
    pointer = BodyPointer.for_profile(bus, new, 16 / 9)
    assert (pointer.technique_name, pointer.sides, pointer.dwell.dwell_s) == ("homer", ("left",), 2.0)
    assert BodyPointer.for_profile(bus, object(), 16 / 9) is None
