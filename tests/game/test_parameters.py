import pytest

from game.parameters import Parameter, resolve

REPS = Parameter(int, 10, "Reaches", unit="reaches", range=(3, 40))
HEIGHT = Parameter(float, 1.8, "Height", unit="m", range=(1.0, 2.5), step=0.05, default_from="goal.reach_height_m")
ARM = Parameter(str, "left", "Arm", choices=("left", "right"))
SOUND = Parameter(bool, True, "Sound")


@pytest.mark.parametrize("value,expected,noticed", [(55, 40, True), (1, 3, True), (12, 12, False),
                                                    ("7", 7, False), ("many", 10, True)])
def test_clamp(value, expected, noticed):
    result, notice = REPS.clamp(value)
    assert result == expected and (notice is not None) == noticed
    if notice:
        assert "Reaches" in notice


def test_steps_stay_in_range():
    value = 39
    for _ in range(5):
        value = REPS.step_value(value, +1)
    assert value == 40
    assert HEIGHT.step_value(1.8, -1) == pytest.approx(1.75)
    assert ARM.step_value("left", 1) == "right" and ARM.step_value("right", 1) == "left"
    assert SOUND.step_value(True, 1) is False


def test_resolve_order_default_then_patient_then_therapist():
    params = {"reps": REPS, "height": HEIGHT}
    values, notices = resolve(params)
    assert values == {"reps": 10, "height": 1.8} and notices == []
    values, _ = resolve(params, patient_values={"goal.reach_height_m": 2.1})
    assert values["height"] == 2.1
    values, _ = resolve(params, stored={"height": 1.5}, patient_values={"goal.reach_height_m": 2.1})
    assert values["height"] == 1.5


def test_a_hand_edited_out_of_range_value_is_clamped_with_a_notice():
    values, notices = resolve({"reps": REPS}, stored={"reps": 400})
    assert values["reps"] == 40
    assert len(notices) == 1 and "400" in notices[0]


@pytest.mark.parametrize("parameter,problem", [
    (Parameter(int, 50, "X", range=(1, 10)), "outside range"),
    (Parameter(int, 5, "X"), "range"),
    (Parameter(list, [], "X"), "type must be"),
    (Parameter(str, "up", "X", choices=("left", "right")), "not one of"),
    (Parameter(int, 5, "", range=(1, 10)), "label"),
    (Parameter(int, 2.5, "X", range=(1, 10)), "not a int"),
])
def test_bad_declarations_are_found(parameter, problem):
    assert any(problem in p for p in parameter.problems())


def test_good_declarations_have_no_problems():
    assert all(not p.problems() for p in (REPS, HEIGHT, ARM, SOUND))
