"""The three modes of 6.5.2.7 and the layout they work on."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haptics.layout import LayoutError, TactorLayout, default_layout
from haptics.modes.augmentation import contact_commands
from haptics.modes.guidance import GuidanceDof, guidance_commands
from haptics.modes.saltation import (
    DIRECTIONS,
    fit_calibration_factor,
    saltation_commands,
    saltation_interval_ms,
    saltation_schedule,
)

LAYOUT = default_layout([{"type": "vibrotactor_board", "name": "sleeve", "tactors": 12},
                         {"type": "thirdspace_vest", "name": "vest"}])


def test_equation_6_1_and_6_2():
    # three tactors, t_activation = 2 x 50 ms: (0.8 / 0.4 - 3 * 0.1) / 2 = 0.85 s, times the factor
    assert saltation_interval_ms(0.8, 0.4, 50, 2, 3) == pytest.approx(850.0)
    assert saltation_interval_ms(0.8, 0.4, 50, 2, 3, calibration_factor=1.2) == pytest.approx(1020.0)


def test_the_schedule_lasts_the_stroke():
    pulses = saltation_schedule(0.6, 0.3, 60, 3, 4)
    assert len(pulses) == 12 and pulses[-1]["off_ms"] == pytest.approx(2000.0)
    assert [p["tactor"] for p in pulses] == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
    assert all(b["on_ms"] >= a["off_ms"] - 1e-9 for a, b in zip(pulses, pulses[1:], strict=False))


@pytest.mark.parametrize("kwargs, message", [
    ({"speed_m_s": 5.0}, "lower the speed to at most"),
    ({"t_pulse_ms": 10}, "t_pulse_ms 10 must be within 20..200"),
    ({"speed_m_s": -1}, "speed_m_s -1 must be within"),
    ({"tactors": 1}, "a stroke needs two"),
    ({"calibration_factor": 9}, "run it again"),
])
def test_impossible_strokes_say_what_to_change(kwargs, message):
    args = {"arm_length_m": 0.6, "speed_m_s": 0.5, "t_pulse_ms": 100, "pulses_per_tactor": 1, "tactors": 3}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        saltation_interval_ms(**args)


def test_seven_directions_on_the_sleeve():
    assert len(DIRECTIONS) == 7
    for sequence in DIRECTIONS.values():
        assert all(LAYOUT.find("sleeve", t) is not None for t in sequence)
    commands = saltation_commands("sleeve", "flex", 0.6, 0.6, start_s=10.0, t_pulse_ms=50)
    assert [c.tactor for c in commands] == [10, 6, 2] and commands[-1].start_s + 0.05 == pytest.approx(11.0)


def test_calibration_factor_fit():
    assert fit_calibration_factor([(0.2, 0.16), (0.4, 0.32), (0.6, 0.48)]) == pytest.approx(0.8)
    with pytest.raises(ValueError, match="at least two trials"):
        fit_calibration_factor([(0.2, 0.3)])


def test_guidance_picks_the_tactor_on_the_way_and_respects_the_dead_zone():
    dof = GuidanceDof("forearm_r", "position", "x", dead_zone=0.01)
    now = {"forearm_r": (np.zeros(3), np.eye(3))}
    forward = guidance_commands(LAYOUT, [dof], now, {"forearm_r": (np.array([0.05, 0, 0]), None)})
    assert {c.tactor for c in forward if c.intensity} == {5, 9}          # the radial side faces forward
    assert max(c.intensity for c in forward) == pytest.approx(0.04 / 0.09)
    back = guidance_commands(LAYOUT, [dof], now, {"forearm_r": (np.array([-0.2, 0, 0]), None)})
    assert {c.tactor for c in back if c.intensity} == {7, 11}
    turned = {"forearm_r": (np.zeros(3), Rotation.from_euler("y", 90, degrees=True).as_matrix())}
    # the forearm rolled: the dorsal side now faces forward
    assert {c.tactor for c in guidance_commands(LAYOUT, [dof], turned, {"forearm_r": (np.array([0.05, 0, 0]),
                                                                                       None)}) if c.intensity} == {4, 8}


def test_rotation_guidance_about_the_vertical():
    dof = GuidanceDof("upper_arm_r", "rotation", "z", dead_zone=math.radians(5))
    target = Rotation.from_euler("z", 20, degrees=True).as_matrix()      # swing the arm forward
    cmds = guidance_commands(LAYOUT, [dof], {"upper_arm_r": (np.zeros(3), np.eye(3))},
                             {"upper_arm_r": (None, target)}, strength=0.5)
    on = [c for c in cmds if c.intensity]
    assert [c.tactor for c in on] == [1] and on[0].intensity == pytest.approx(0.5 * 15 / 25)


def test_contact_in_world_coordinates():
    rotation = Rotation.from_euler("x", 180, degrees=True).as_matrix()    # the arm upside down
    origin = np.array([0.2, -0.3, 1.4])
    point = origin + rotation @ np.array([0.0, -0.2, 0.04])
    cmds = contact_commands(LAYOUT, point, rotation @ np.array([0, 0, -1.0]), intensity=0.6,
                            segment="forearm_r", pose=(origin, rotation), strength=0.5)
    assert cmds[0].tactor == 8 and cmds[0].intensity == pytest.approx(0.3)
    assert contact_commands(LAYOUT, point, [0, 0, 1], intensity=0.5, segment="head") == []


def test_vest_cells_and_layout_errors():
    vest = LAYOUT.on_segment("upper_torso")
    assert sorted(p.tactor for p in vest) == list(range(8))
    assert {p.axis for p in vest if p.position[0] > 0} == {"+x"}
    with pytest.raises(LayoutError, match=r"x.yaml: haptics layout placements\[0\].tactor -1"):
        TactorLayout.from_dict({"placements": [{"device": "s", "tactor": -1, "segment": "a", "position": [0, 0, 0],
                                                "axis": "+x"}]}, "x.yaml")
    with pytest.raises(LayoutError, match="placed twice"):
        TactorLayout.from_dict({"placements": [LAYOUT.to_dict()["placements"][0]] * 2}, "x.yaml")


def test_a_lost_marker_pulls_nowhere_instead_of_crashing():
    dof = GuidanceDof("forearm_r", "rotation", "z", dead_zone=0.02)
    target = {"forearm_r": (None, Rotation.from_euler("z", 40, degrees=True).as_matrix())}
    for rotation in (np.full((3, 3), np.nan), np.zeros((3, 3)), -np.eye(3)):
        commands = guidance_commands(LAYOUT, [dof], {"forearm_r": (np.zeros(3), rotation)}, target)
        assert commands and all(c.intensity == 0.0 for c in commands)     # the segment's tactors told to stop
    lift = GuidanceDof("forearm_r", "position", "z")
    lost = {"forearm_r": (np.array([0.0, 0.0, np.nan]), np.eye(3))}
    assert all(c.intensity == 0.0 for c in guidance_commands(LAYOUT, [lift], lost, {"forearm_r": ([0, 0, 1], None)}))
    good = {"forearm_r": (np.zeros(3), np.eye(3))}
    assert any(c.intensity > 0 for c in guidance_commands(LAYOUT, [dof], good, target))
    assert all(c.intensity == 0.0 for c in guidance_commands(LAYOUT, [dof], good,
                                                             {"forearm_r": (None, np.full((3, 3), np.inf))}))


def test_a_layout_names_only_the_avatars_segments():
    from haptics.layout import SEGMENTS
    from mocap.simulate.body import _SEGMENTS_BY_HEIGHT
    assert sorted(SEGMENTS) == sorted(row[0] for row in _SEGMENTS_BY_HEIGHT)
    typo = {"placements": [{"device": "sleeve", "tactor": 0, "segment": "forarm_r", "position": [0, 0, 0],
                            "axis": "+z"}]}
    with pytest.raises(LayoutError, match=r"p.yaml: haptics layout placements\[0\].segment 'forarm_r' is not a "
                                          r"segment of the avatar; use one of lower_torso, upper_torso"):
        TactorLayout.from_dict(typo, "p.yaml")
