from game.controls import KEYMAP, PATIENT_ACTIONS, Controls
from game.suggestion import suggest_next


def test_never_played_first_then_fewest_then_oldest():
    history = [{"source": "a"}, {"source": "b"}, {"source": "a"}, {"source": "c"}]
    assert suggest_next(["a", "b", "c", "d"], history) == ("d", "not played yet")
    assert suggest_next(["a", "b", "c"], history)[0] == "b"    # b and c once each; b longer ago
    assert suggest_next([], history) is None


def test_presses_last_one_frame_and_consume_once():
    controls = Controls()
    controls.inject("down")
    controls.begin_frame()
    assert controls.consume("down") and not controls.consume("down")
    controls.begin_frame()
    assert not controls.pressed("down")


def test_held_actions_and_key_events():
    controls = Controls()
    controls.hold("reach_left")
    assert controls.held_set(PATIENT_ACTIONS) == {"reach_left"}
    controls._key_down("arrow_up")
    controls.begin_frame()
    assert controls.pressed("up") and controls.held("up")
    controls._key_up("arrow_up")
    assert not controls.held("up")
    controls.release_all()
    assert not controls.held("reach_left")


def test_no_key_is_bound_to_two_actions_by_accident():
    seen = {}
    for action, keys in KEYMAP.items():
        for key in keys:
            assert key not in seen, f"{key} bound to {seen.get(key)} and {action}"
            seen[key] = action
