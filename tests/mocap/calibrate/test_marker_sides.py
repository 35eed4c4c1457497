"""A marker of the next part that kept still with a segment lies past the joint; skin sliding on a whole segment
does not put its markers there."""
import numpy as np

from mocap.calibrate.marker_sides import across_joints, unplaced
from mocap.calibrate.rigid import rigid_shape
from mocap.calibrate.scoring import turn_reach_mm
from mocap.skeleton import Marker, Segment, Skeleton

FRAMES = 600
RNG = np.random.default_rng(11)
ELBOW = np.zeros(3)
WRIST = np.array([0.0, 0.0, -250.0])
# The wrist flexes for the first half of the trial and is held still for the second.
WRIST_RAD = np.where(np.arange(FRAMES) < FRAMES // 2, 0.8 * np.sin(np.linspace(0, 12, FRAMES)), 0.0)
REACH_MM = turn_reach_mm(2.5)


def about_wrist(offset_mm: np.ndarray) -> np.ndarray:
    """(frames, 3): a point of the hand, ``offset_mm`` from the wrist, as the wrist turns about x."""
    c, s = np.cos(WRIST_RAD), np.sin(WRIST_RAD)
    y = c * offset_mm[1] - s * offset_mm[2]
    z = s * offset_mm[1] + c * offset_mm[2]
    return WRIST + np.stack([np.full(FRAMES, offset_mm[0]), y, z], axis=1)


def on_forearm(position_mm: list[float], skin_mm: float) -> np.ndarray:
    """(frames, 3): a forearm marker sliding on the skin along the bone by up to ``skin_mm`` as the wrist turns,
    with the cameras' noise."""
    slide = skin_mm * np.tanh(WRIST_RAD / 0.6)
    return np.asarray(position_mm) + slide[:, None] * [0, 0, -1.0] + RNG.normal(0, 0.5, (FRAMES, 3))


def forearm_skeleton(tracks: list[np.ndarray]) -> Skeleton:
    """The skeleton the assembly builds: the forearm's shape from its tracks and both joints, in the reference
    pose, markers relative to the elbow; the hand hangs at the wrist."""
    points = np.stack(tracks + [np.tile(ELBOW, (FRAMES, 1)), np.tile(WRIST, (FRAMES, 1))], axis=1)
    shape = rigid_shape(points, 0)
    elbow, wrist = shape[-2], shape[-1]
    markers = [Marker(f"forearm_l_{k + 1}", p - elbow) for k, p in enumerate(shape[:-2])]
    return Skeleton([Segment("upper_arm_l", None, None, [Marker("upper_arm_l_1", np.array([30.0, 0, 150]))]),
                     Segment("forearm_l", "upper_arm_l", np.array([0.0, 0, -300]), markers),
                     Segment("hand_l", "forearm_l", wrist - elbow, [Marker("hand_l_1", np.array([0.0, 0, -70]))])])


def test_a_hand_marker_seen_only_while_the_wrist_was_still_lies_past_the_wrist() -> None:
    hand_back = about_wrist(np.array([0.0, 20.0, -60.0])) + RNG.normal(0, 0.5, (FRAMES, 3))
    hand_back[: FRAMES // 2] = np.nan      # seen only while the wrist was still: rigid with the forearm then
    forearm = [on_forearm([30, 0, -80], 6.0), on_forearm([-25, 10, -170], 6.0), on_forearm([0, 30, -120], 6.0)]
    found = across_joints(forearm_skeleton(forearm + [hand_back]), REACH_MM)
    assert [(m.segment, m.marker, m.neighbour, m.distal) for m in found] == [("forearm_l", "forearm_l_4", "hand_l",
                                                                            True)]
    assert 50 < found[0].past_mm < 70
    assert found[0].joint_segment == "hand_l"       # the joint crossed is the hand's own: the wrist


def test_skin_sliding_by_the_same_amount_on_a_whole_forearm_is_not_taken_for_a_crossing() -> None:
    """A wrist-bar marker at the joint, sliding 6 mm on the skin with the wrist's turn: on the joint's axis, so
    its side is not judged; the forearm's other markers lie between its joints."""
    forearm = [on_forearm([30, 0, -80], 6.0), on_forearm([-25, 10, -170], 6.0), on_forearm([25, 0, -255], 6.0)]
    assert across_joints(forearm_skeleton(forearm), REACH_MM) == []


def test_an_upper_arm_marker_on_the_forearm_lies_before_the_elbow() -> None:
    upper = on_forearm([20, 0, 70], 0.0)          # above the elbow: the upper arm's side
    forearm = [on_forearm([30, 0, -80], 6.0), on_forearm([-25, 10, -170], 6.0), upper]
    found = across_joints(forearm_skeleton(forearm), REACH_MM)
    assert [(m.marker, m.neighbour, m.distal, m.joint_segment) for m in found] == [
        ("forearm_l_3", "upper_arm_l", False, "forearm_l")]


def test_a_marker_never_seen_with_three_of_its_segments_points_has_no_place() -> None:
    """Seen only with one of its segment's markers (the other two hidden then), it cannot be carried into the
    segment's shape, so the skeleton has no position for it and its fit was never measured."""
    first, second, third = (on_forearm([30, 0, -80], 6.0), on_forearm([-25, 10, -170], 6.0),
                            on_forearm([0, 30, -120], 6.0))
    stray = on_forearm([10, -30, -200], 0.0)
    first[FRAMES // 2:] = np.nan
    second[FRAMES // 2:] = np.nan
    stray[: FRAMES // 2] = np.nan
    shape = rigid_shape(np.stack([first, second, third, stray], axis=1), 0)
    markers = [Marker(f"forearm_l_{k + 1}", p) for k, p in enumerate(shape)]
    skeleton = Skeleton([Segment("forearm_l", None, None, markers)])
    assert unplaced(skeleton) == [("forearm_l", "forearm_l_4")]
    assert across_joints(skeleton, REACH_MM) == []       # a root has no bone axis to judge


def test_the_refusal_names_the_part_and_the_joint_in_words_before_its_first_semicolon() -> None:
    """The calibration table shows a refusal to its first semicolon: the part and the joint, not a marker's id."""
    from mocap.calibrate.scoring import _misplaced_markers
    hand_back = about_wrist(np.array([0.0, 20.0, -60.0])) + RNG.normal(0, 0.5, (FRAMES, 3))
    hand_back[: FRAMES // 2] = np.nan
    forearm = [on_forearm([30, 0, -80], 6.0), on_forearm([-25, 10, -170], 6.0), on_forearm([0, 30, -120], 6.0)]
    (problem,) = _misplaced_markers(forearm_skeleton(forearm + [hand_back]), REACH_MM)
    first = problem.split(";")[0]
    assert first.startswith("a marker of the left forearm lies ") and first.endswith(" mm past the left wrist")
    assert len(first) <= 70 and "forearm_l_4 lies where the left hand is" in problem
