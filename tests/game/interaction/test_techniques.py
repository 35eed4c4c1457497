"""The techniques' geometry (VirtualHand, Go-Go's extension, Aperture's cone, HOMER's ray and manipulation), their
manipulation, and bad input: NaN positions hover nothing and never raise, unknown names and parameters are refused."""
import math

import numpy as np
import pytest

from game.interaction import TECHNIQUES, BodyFrame, Target, make_technique, torso_m
from game.interaction.techniques import Aperture, GoGo, Homer, VirtualHand

HEAD = np.array([0.0, 0.0, 1.6])
SHOULDER = np.array([0.2, 0.0, 1.45])


def body(hand, t=0.0, head=HEAD, shoulder=SHOULDER):
    return BodyFrame(head_m=head, shoulder_m=shoulder, hand_m=np.asarray(hand, float), time_s=t)


def target(key, centre, radius=0.05):
    return Target(key, np.asarray(centre, float), radius)


# --- VirtualHand ------------------------------------------------------------------------------------------------
def test_virtual_hand_hovers_the_sphere_the_hand_is_in_plus_its_tolerance():
    vh = VirtualHand(tolerance_m=0.02, smoothing=False)
    button = target("b", SHOULDER + [0, 0.4, 0], 0.05)
    assert vh.hovered(body(SHOULDER + [0, 0.4, 0.06]), [button]) == "b"        # 1 cm outside: within tolerance
    assert vh.hovered(body(SHOULDER + [0, 0.4, 0.08]), [button]) is None       # 3 cm outside
    np.testing.assert_allclose(vh.cursor(body(SHOULDER + [0, 0.4, 0.08])), SHOULDER + [0, 0.4, 0.08])


def test_virtual_hand_picks_the_target_it_is_deepest_in():
    vh = VirtualHand(smoothing=False)
    a, b = target("a", SHOULDER + [0, 0.40, 0], 0.05), target("b", SHOULDER + [0, 0.48, 0], 0.05)
    assert vh.hovered(body(SHOULDER + [0, 0.43, 0]), [a, b]) == "a"           # 2 cm inside a, on b's surface
    assert vh.hovered(body(SHOULDER + [0, 0.46, 0]), [a, b]) == "b"           # within a's tolerance, inside b


def test_a_scaled_virtual_hand_is_scaled_about_the_shoulder():
    vh = VirtualHand(scale=2.0, smoothing=False)
    np.testing.assert_allclose(vh.cursor(body(SHOULDER + [0, 0.3, 0.1])), SHOULDER + [0, 0.6, 0.2])
    np.testing.assert_allclose(vh.hand_for(body(SHOULDER), SHOULDER + [0, 0.6, 0.2]), SHOULDER + [0, 0.3, 0.1])


# --- Go-Go --------------------------------------------------------------------------------------------------------
def test_gogo_is_a_plain_hand_within_two_thirds_of_the_arm_and_quadratic_beyond():
    gogo = GoGo(arm_length_m=0.6, k_per_m=10.0, smoothing=False)
    assert gogo.threshold_m == pytest.approx(0.4)
    assert gogo.virtual_distance_m(0.3) == 0.3
    assert gogo.virtual_distance_m(0.5) == pytest.approx(0.5 + 10.0 * 0.1 ** 2)
    assert gogo.virtual_distance_m(0.6) == pytest.approx(0.6 + 10.0 * 0.2 ** 2)
    for r_v in (0.2, 0.45, 1.0, 3.0):
        assert gogo.virtual_distance_m(gogo.real_distance_m(r_v)) == pytest.approx(r_v)


def test_gogo_extends_along_the_shoulder_to_hand_direction():
    gogo = GoGo(arm_length_m=0.6, k_per_m=10.0, smoothing=False)
    direction = np.array([0.0, 0.8, 0.6])
    cursor = gogo.cursor(body(SHOULDER + 0.55 * direction))
    np.testing.assert_allclose(cursor, SHOULDER + (0.55 + 10 * 0.15 ** 2) * direction)
    near = gogo.cursor(body(SHOULDER + 0.3 * direction))
    np.testing.assert_allclose(near, SHOULDER + 0.3 * direction)


def test_gogo_k_defaults_to_reaching_full_reach_at_full_extension():
    gogo = GoGo(arm_length_m=0.6, full_reach_m=2.5)
    assert gogo.virtual_distance_m(0.6) == pytest.approx(2.5)
    far = target("far", SHOULDER + [0, 2.5, 0], 0.1)
    assert gogo.hovered(body(SHOULDER + [0, 0.6, 0]), [far]) == "far"
    assert make_technique("virtual_hand").hovered(body(SHOULDER + [0, 0.6, 0]), [far]) is None


def test_gogo_from_the_torso():
    gogo = GoGo(arm_length_m=0.6, k_per_m=10.0, origin="torso", smoothing=False)
    torso = torso_m(body(SHOULDER))
    cursor = gogo.cursor(body(torso + [0, 0.5, 0]))
    np.testing.assert_allclose(cursor, torso + [0, 0.5 + 10 * 0.1 ** 2, 0])


# --- Aperture ------------------------------------------------------------------------------------------------------
def test_aperture_cone_widens_as_the_hand_comes_closer_to_the_eye():
    aperture = Aperture(aperture_radius_m=0.05, smoothing=False, tolerance_m=0.0)
    forward = np.array([0.0, 1.0, 0.0])
    off_axis = target("off", HEAD + 2.0 * forward + [0.25, 0, 0], 0.05)     # 7.1° off, 1.4° in size
    assert math.degrees(aperture.half_angle_rad(body(HEAD + 0.6 * forward))) == pytest.approx(4.76, abs=0.01)
    assert aperture.hovered(body(HEAD + 0.6 * forward), [off_axis]) is None
    assert aperture.hovered(body(HEAD + 0.3 * forward), [off_axis]) == "off"  # 9.5° half-angle


def test_aperture_picks_the_smallest_angle_relative_to_angular_size_then_the_nearest():
    aperture = Aperture(aperture_radius_m=0.2, max_half_angle_deg=30, smoothing=False, tolerance_m=0.0)
    hand = body(HEAD + [0, 0.5, 0])
    small_on_axis = target("small", HEAD + [0.02, 2.0, 0], 0.02)            # 0.57° off, 0.57° in size: 1.0
    big_off_axis = target("big", HEAD + [0.15, 2.0, 0], 0.3)                # 4.3° off, 8.6° in size: 0.5
    assert aperture.hovered(hand, [small_on_axis, big_off_axis]) == "big"
    far_twin, near_twin = target("far", HEAD + [0, 3.0, 0], 0.1), target("near", HEAD + [0, 1.5, 0], 0.05)
    assert aperture.hovered(hand, [far_twin, near_twin]) == "near"          # both on the axis: the nearest
    assert aperture.hovered(hand, [target("behind", HEAD - [0, 1.0, 0], 0.1)]) is None


def test_aperture_cursor_sits_on_the_axis_at_the_hovered_targets_distance():
    aperture = Aperture(smoothing=False)
    t = target("t", HEAD + [0, 2.0, 0], 0.1)
    frame = body(HEAD + [0, 0.5, 0])
    assert aperture.hovered(frame, [t]) == "t"
    np.testing.assert_allclose(aperture.cursor(frame), HEAD + [0, 2.0, 0])


# --- HOMER ----------------------------------------------------------------------------------------------------------
def test_homer_ray_selects_the_first_target_it_enters():
    homer = Homer(smoothing=False, tolerance_m=0.0)
    hand = body(SHOULDER + [0, 0.5, 0])
    near, far = target("near", SHOULDER + [0, 1.5, 0.03], 0.05), target("far", SHOULDER + [0, 2.5, 0], 0.3)
    assert homer.hovered(hand, [far, near]) == "near"
    assert homer.hovered(hand, [target("aside", SHOULDER + [0.2, 1.5, 0], 0.05)]) is None
    assert homer.hovered(hand, [target("behind", SHOULDER + [0, 0.2, 0], 0.05)]) is None   # between shoulder, hand
    assert homer.hovered(hand, [far, near]) == "near"
    np.testing.assert_allclose(homer.cursor(hand), SHOULDER + [0, 1.5, 0], atol=0.01)


def test_homer_ray_from_the_head():
    homer = Homer(origin="head", smoothing=False, tolerance_m=0.0)
    hand = HEAD + np.array([0.1, 0.5, -0.1])
    along = target("along", HEAD + 4 * (hand - HEAD), 0.05)
    assert homer.hovered(body(hand), [along]) == "along"


def test_homer_manipulation_scales_the_objects_distance_with_the_hands_from_the_torso():
    homer = Homer(smoothing=False)
    torso = torso_m(body(SHOULDER))
    forward = np.array([0.0, 1.0, 0.0])
    thing = target("thing", torso + 3.0 * forward, 0.1)
    homer.grab(body(torso + 0.3 * forward), thing)                 # ratio 10
    np.testing.assert_allclose(homer.manipulate(body(torso + 0.3 * forward, t=0.1)), thing.centre_m)
    np.testing.assert_allclose(homer.manipulate(body(torso + 0.45 * forward, t=0.2)), torso + 4.5 * forward)
    sideways = np.array([math.sin(0.3), math.cos(0.3), 0.0])
    np.testing.assert_allclose(homer.manipulate(body(torso + 0.3 * sideways, t=0.3)), torso + 3.0 * sideways)
    homer.release()
    assert not homer.holding


# --- manipulation by the hand techniques ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["virtual_hand", "gogo"])
def test_a_grabbed_object_follows_the_virtual_hand_with_its_grab_offset(name):
    technique = make_technique(name, smoothing=False)
    start = SHOULDER + [0, 0.3, 0]
    thing = target("thing", start + [0.05, 0, 0], 0.05)
    technique.grab(body(start), thing)
    moved = technique.manipulate(body(start + [0, 0, 0.1], t=0.1))
    np.testing.assert_allclose(moved, technique.cursor(body(start + [0, 0, 0.1], t=0.1)) + [0.05, 0, 0])


def test_manipulating_before_grabbing_is_a_clear_error():
    with pytest.raises(RuntimeError, match="grab"):
        make_technique("gogo").manipulate(body(SHOULDER + [0, 0.3, 0]))


# --- smoothing -------------------------------------------------------------------------------------------------------
def test_the_one_euro_filter_steadies_a_trembling_hand():
    rng = np.random.default_rng(3)
    steady, raw = make_technique("homer"), make_technique("homer", smoothing=False)
    centre = SHOULDER + [0, 0.55, 0]
    spread = {"steady": [], "raw": []}
    for i in range(240):
        t = i / 60
        hand = centre + 0.002 * np.sin(2 * np.pi * 10 * t + np.arange(3)) + rng.normal(0, 0.0005, 3)
        if i > 60:
            spread["steady"].append(steady.cursor(body(hand, t)))
            spread["raw"].append(raw.cursor(body(hand, t)))
    assert np.std(spread["steady"], axis=0).max() < 0.4 * np.std(spread["raw"], axis=0).max()


def test_calling_twice_in_one_frame_filters_once():
    technique = make_technique("virtual_hand")
    technique.cursor(body(SHOULDER + [0, 0.3, 0], t=0.0))
    frame = body(SHOULDER + [0, 0.4, 0], t=0.1)
    assert np.array_equal(technique.cursor(frame), technique.cursor(frame))


# --- bad input ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(TECHNIQUES))
@pytest.mark.parametrize("lost", ["head_m", "shoulder_m", "hand_m"])
def test_a_nan_position_hovers_nothing_and_never_raises(name, lost):
    technique = make_technique(name)
    positions = {"head_m": HEAD, "shoulder_m": SHOULDER, "hand_m": SHOULDER + [0, 0.4, 0]}
    good = BodyFrame(**positions, time_s=0.0)
    everything = [target("t", SHOULDER + [0, 0.4, 0], 0.5)]
    assert technique.hovered(good, everything) == "t"
    positions[lost] = np.array([np.nan, 0.0, 1.0])
    bad = BodyFrame(**positions, time_s=0.1)
    assert technique.hovered(bad, everything) is None
    assert np.isnan(technique.cursor(bad)).all()
    assert technique.hovered(good.with_hand(good.hand_m), everything) == "t"      # and it comes back
    technique.grab(good, everything[0])
    np.testing.assert_allclose(technique.manipulate(bad), technique.manipulate(bad))   # stays put


@pytest.mark.parametrize("name", sorted(TECHNIQUES))
def test_unusable_targets_and_degenerate_bodies_are_ignored(name):
    technique = make_technique(name)
    broken = [Target("nan", np.array([np.nan, 1.0, 1.0]), 0.1), Target("inf", np.array([0.0, 1.0, 1.0]), math.inf),
              Target("negative", np.array([0.0, 1.0, 1.0]), -1.0)]
    assert technique.hovered(body(SHOULDER + [0, 0.4, 0]), broken) is None
    assert technique.hovered(body(SHOULDER + [0, 0.4, 0]), []) is None
    technique.hovered(BodyFrame(HEAD, HEAD, HEAD, 1.0), [target("t", HEAD, 0.1)])      # all in one point: no raise


def test_an_unknown_technique_is_refused_with_the_known_names():
    with pytest.raises(ValueError, match="unknown interaction technique 'laser'; known: aperture, gogo, homer, "
                                         "virtual_hand"):
        make_technique("laser")


@pytest.mark.parametrize("name, params, field", [("gogo", {"arm_length_m": -1}, "arm_length_m"),
                                                ("gogo", {"threshold_fraction": 1.5}, "threshold_fraction"),
                                                ("gogo", {"origin": "elbow"}, "origin"),
                                                ("homer", {"origin": "knee"}, "origin"),
                                                ("aperture", {"aperture_radius_m": 0}, "aperture_radius_m"),
                                                ("virtual_hand", {"scale": math.nan}, "scale"),
                                                ("virtual_hand", {"tolerance_m": -0.1}, "tolerance_m"),
                                                ("homer", {"reach": 2}, "its parameters are")])
def test_bad_parameters_are_refused_naming_the_field(name, params, field):
    with pytest.raises(ValueError, match=field):
        make_technique(name, **params)


@pytest.mark.parametrize("name", sorted(TECHNIQUES))
def test_parameters_round_trip_through_make_technique(name):
    technique = make_technique(name, tolerance_m=0.03)
    again = make_technique(name, **technique.parameters())
    assert again.parameters() == technique.parameters() and again.tolerance_m == 0.03
