"""The Menu with a body pointer, without a window: the hovered button fills with a band from left to right over the
dwell (its label readable on both parts), the dwell ring fills beside its label, the cursor is a hollow ring, and a
full dwell returns the key as Enter does; keys and the mouse work as before."""
from panda3d.core import NodePath

from game.body_pointer import BodyPointer, standing
from game.controls import Controls
from game.hud import (
    BAND_BASE,
    BAND_FILL,
    CURSOR_HOLE,
    HIGHLIGHT,
    LABEL_ON_BASE,
    LABEL_ON_FILL,
    RING_TRACK_OUTER,
    Hud,
    contrast,
)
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


def hold_on(key, seconds, dwell_s=1.0):
    """Point the right arm at ``key`` for ``seconds``; yields (menu, rect, state) every frame."""
    clock, bus, _, menu, pointer = setup(dwell_s=dwell_s)
    controls = Controls()
    publish(clock, bus, standing())
    menu.update(controls, pointer, DT_S)
    rect = next(r for r in menu.button_rects() if r.key == key)
    values = standing(hand_m=pointer.hand_for((rect.x, rect.y), "right"))
    for _ in range(round(seconds / DT_S)):
        publish(clock, bus, values)
        menu.update(controls, pointer, DT_S)
        yield menu, menu.pointer_state


def band_width(menu):
    """The filled band's width, as a fraction of the hovered button's width (0 when not drawn)."""
    marks = menu.marks
    if marks.band.isHidden() or marks.band_fill.isHidden():
        return 0.0
    low, high = marks.band_fill.getTightBounds(marks.band)
    left, right, _, _ = menu.buttons[menu.index]["frameSize"]
    return (high.x - low.x) / (right - left)


def test_the_band_fills_the_hovered_button_as_the_dwell_goes():
    widths, progress = [], []
    for menu, state in hold_on("island", 0.95):
        assert state.hovered in (None, "island") and state.selected is None
        widths.append(band_width(menu))
        progress.append(state.progress)
        if state.hovered == "island":
            low, _ = menu.marks.band_fill.getTightBounds(menu.marks.band)
            assert abs(low.x - menu.buttons[menu.index]["frameSize"][0]) < 1e-6 or widths[-1] == 0.0   # from the left
    assert widths == sorted(widths) and 0.8 < widths[-1] < 1.0
    assert all(abs(w - p) < 1e-6 for w, p in zip(widths, progress, strict=True))
    half = next(i for i, p in enumerate(progress) if p >= 0.5)
    assert 0.5 <= widths[half] < 0.5 + 2 * DT_S


def test_the_label_turns_dark_letter_by_letter_under_the_band():
    covered, texts = [], []
    for menu, _ in hold_on("ship", 0.55):              # a little over half-way: the band's edge within the label
        covered.append(menu.marks.covered)
        texts.append(menu.marks.label.getText())
    label = menu.labels[menu.index]
    assert covered == sorted(covered) and 0 < covered[-1] < len(label)
    assert texts[-1].endswith(label[covered[-1]:]) and label[:covered[-1]] in texts[-1]
    # each part of the label against what it is drawn on; the band against the rest: all well above 7:1
    assert contrast(LABEL_ON_FILL, BAND_FILL) >= 7 and contrast(LABEL_ON_BASE, BAND_BASE) >= 7
    assert contrast(BAND_FILL, BAND_BASE) >= 7


def test_a_body_hover_does_not_look_like_the_keys_highlight():
    assert max(abs(a - b) for a, b in zip(BAND_FILL[:3], HIGHLIGHT[:3], strict=True)) > 0.5
    assert max(abs(a - b) for a, b in zip(BAND_BASE[:3], HIGHLIGHT[:3], strict=True)) > 0.5
    *_, (menu, state) = hold_on("retry", 0.3)
    assert state.hovered == "retry" and not menu.marks.band.isHidden() and menu.marks.band_frame is not None


def test_the_rings_never_cover_a_label_and_the_cursor_is_hollow():
    _, _, hud, row, _ = setup()
    column = hud.menu([("a", "Next: Face of Cronos"), ("b", "Your progress"), ("c", "Quit")], pos=(-1.2, 0.5),
                      width=1.1, scale=0.075)
    for menu in (row, column):
        for i, button in enumerate(menu.buttons):
            x, z, radius = menu.ring_place(i)
            left, right = menu._label_span(i)
            reach = radius * RING_TRACK_OUTER
            centre = x - button.getX(menu.root)
            assert centre + reach <= left or centre - reach >= right, (menu.labels[i], centre, reach, left, right)
    assert row.ring_place(2)[2] > 0.08                  # larger than it was in a row (0.069)
    assert CURSOR_HOLE > 0.03                          # a letter shows through the cursor


def test_destroying_the_menu_removes_the_marks():
    *_, (menu, _) = hold_on("island", 0.5)
    marks = menu.marks
    menu.destroy()
    assert marks.root.isEmpty() and marks.band.isEmpty() and marks.dot.isEmpty()
