"""The Menu with a body pointer, without a window: the hovered button is highlighted, the dwell ring fills beside
its label and a full ring returns the key as Enter does; keys and the mouse work as before."""
from panda3d.core import NodePath

from game.body_pointer import BodyPointer, standing
from game.controls import Controls
from game.hud import Hud
from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock

DT_S = 1 / 30
ASPECT = 16 / 9


def press(controls, action):
    controls.inject(action)
    controls.begin_frame()


def setup(dwell_s=1.0):
    clock = SteppedClock()
    bus = SignalBus(clock)
    hud = Hud(NodePath("aspect2d"), ASPECT)
    menu = hud.menu([("retry", "Play again"), ("island", "Back to the island"), ("ship", "Sail to the ship")],
                    pos=(0, -0.85), width=0.82, scale=0.07, horizontal=True)
    pointer = BodyPointer(bus, "virtual_hand", "either", dwell_s, ASPECT)
    return clock, bus, hud, menu, pointer


def publish(clock, bus, values):
    clock.advance(DT_S)
    for name, value in values.items():
        bus.publish(name, value)


def test_the_buttons_are_where_they_are_drawn():
    _, _, _, menu, _ = setup()
    rects = {r.key: r for r in menu.button_rects()}
    assert rects["retry"].x < rects["island"].x == 0.0 < rects["ship"].x
    assert abs(rects["island"].y - (-0.85 + 0.0061)) < 0.01 and 0.05 < rects["ship"].half_height < 0.07


def test_pointing_at_a_button_highlights_it_fills_the_ring_and_chooses_it():
    clock, bus, _, menu, pointer = setup(dwell_s=1.0)
    controls = Controls()
    publish(clock, bus, standing())
    menu.update(controls, pointer, DT_S)
    rect = next(r for r in menu.button_rects() if r.key == "ship")
    values = standing(hand_m=pointer.hand_for((rect.x, rect.y), "right"))
    chosen, progress = [], []
    for _ in range(round(1.5 / DT_S)):
        publish(clock, bus, values)
        key = menu.update(controls, pointer, DT_S)
        chosen += [key] if key else []
        progress.append(menu.marks.progress_shown)
    assert chosen == ["ship"] and menu.chosen_by == "body"
    assert menu.keys[menu.index] == "ship"                      # highlighted as the arrows would
    assert max(progress) > 0.9
    ring_x, _, radius = menu.ring_place(menu.index)
    assert radius >= 0.05 and ring_x < rect.x - 0.25            # beside "Sail to the ship", not over it
    assert not menu.marks.root.isHidden()


def test_keys_and_the_mouse_still_work_with_a_pointer():
    clock, bus, _, menu, pointer = setup()
    controls = Controls()
    publish(clock, bus, standing())                             # arms down: the pointer is inactive
    press(controls, "right")
    menu.update(controls, pointer, DT_S)
    press(controls, "select")
    assert menu.update(controls, pointer, DT_S) == "island" and menu.chosen_by == "keys"
    menu._click("retry")
    controls.begin_frame()
    assert menu.update(controls, pointer, DT_S) == "retry" and menu.chosen_by == "mouse"
    assert menu.marks.root.isHidden()


def test_without_a_pointer_nothing_is_drawn():
    _, _, _, menu, _ = setup()
    controls = Controls()
    press(controls, "select")
    assert menu.update(controls) == "retry"
    assert menu.marks is None and menu.pointer_state is None
