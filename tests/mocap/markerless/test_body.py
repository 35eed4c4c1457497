"""MarkerlessBody against the simulator's truth: the skeleton it calibrates, the signals it gives (walking speed,
reach heights, hand positions, head angles) with noise, the measures it must not make up, and what happens when
joints go missing, jump, or the person is lost and found."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.markerless.body import FACE, MEASURES, SEGMENTS, MarkerlessBody
from mocap.markerless.body_truth import SimulatedJoints
from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose
from mocap.skeleton import skeleton_from_dict
from mocap.track.model import TrackingModel

RATE_HZ = 30.0
S = SimulatedJoints.state
# What a Kinect v2 gives (no face points, no heels) and what COCO-17 gives (no spine, neck, hands, heels, toes).
KINECT_MISSING = ("nose", "eye_l", "eye_r", "ear_l", "ear_r", "heel_l", "heel_r")
COCO_MISSING = ("spine_mid", "neck", "head", "pelvis", "hand_l", "hand_r", "heel_l", "heel_r", "foot_l", "foot_r")


def play(person, states, body=None, missing=(), start_frame=0):
    """Feed the states through the body at 30 Hz; (values per frame, exact joints per frame)."""
    body = body or MarkerlessBody(rate_hz=RATE_HZ)
    out, truth = [], []
    for k, state in enumerate(states, start=start_frame):
        truth.append(person.truth(state, 1 / RATE_HZ))
        out.append(body.update(k / RATE_HZ, person.observe(truth[-1], missing)))
    return out, np.array(truth)


def game_m(lab):
    """Lab metres (x forward, y left, z up) to the game's axes (x right, y forward, z up)."""
    return np.stack([-lab[..., 1], lab[..., 0], lab[..., 2]], axis=-1)


def reach_states(plan=(("l", 90), ("r", 130), ("l", 170))):
    states = [S()] * 60
    for side, top in plan:
        for k in range(90):
            e = top * np.sin(np.pi * k / 90) ** 2
            states.append(S(elevation_left_deg=e if side == "l" else 0.0,
                            elevation_right_deg=e if side == "r" else 0.0))
    return states


def head_states(amplitudes=(("flexion", 35.0), ("lateral", 40.0), ("rotation", 70.0))):
    states = [S()] * 60
    t = np.arange(180) / RATE_HZ
    for axis, amplitude in amplitudes:
        states += [S(**{f"{axis}_deg": float(v)}) for v in amplitude * np.sin(2 * np.pi * t / 3.0)]
    return states + [S()] * 10


def angle_errors(out, states, axis):
    estimate = np.array([v.get(f"head.{axis}_deg", np.nan) for v in out])
    truth = np.array([s.head_deg[axis] for s in states])
    return (estimate - truth)[60:]


# --- the skeleton ---------------------------------------------------------------------------------------------
def test_the_calibrated_skeleton_has_the_bone_names_and_the_persons_lengths():
    person = SimulatedJoints.from_seed(4, noise_m=0.01)
    body = MarkerlessBody(rate_hz=RATE_HZ)
    out, _ = play(person, [S()] * 90, body)
    docs = [v["mocap.skeleton"] for v in out if "mocap.skeleton" in v]
    assert len(docs) == 1                                   # built once, then held
    assert not any(v["mocap.tracking"] for v in out[:59])   # nothing made up while calibrating
    skeleton = skeleton_from_dict(docs[0])
    assert skeleton.template == "full_body"
    assert [s.name for s in skeleton.segments] == list(SEGMENTS)
    assert skeleton.segments[0].parent is None and skeleton.segment("lower_torso").parent == "upper_torso"
    truth = person.subject.body
    for name in ("upper_arm_l", "forearm_r", "thigh_l", "shank_r"):
        true_mm = np.linalg.norm(truth.segments[truth.index(name)].bone_m) * 1000
        child = next(s for s in skeleton.segments if s.parent == name)
        assert np.linalg.norm(child.offset_mm()) == pytest.approx(true_mm, rel=0.03), name
    pois = {p.name for p in skeleton.points_of_interest}
    assert {"heel_l", "heel_r", "wrist_l", "shoulder_r", "ankle_l", "neck"} <= pois
    TrackingModel.from_skeleton(skeleton)                   # trackable: every marker has a place
    json.dumps(docs[0])                                     # crosses the wire


def test_the_avatar_draws_hands_head_and_feet_from_the_skeleton():
    pytest.importorskip("panda3d")
    from game.avatar import mocap_segments
    person = SimulatedJoints.from_seed(4, noise_m=0.005)
    out, _ = play(person, [S()] * 61)
    doc = next(v["mocap.skeleton"] for v in out if "mocap.skeleton" in v)
    drawn = {s.name: s for s in mocap_segments(doc)}
    height = person.subject.body.height_m
    assert drawn["hand_l"].length_m == pytest.approx(0.045 * height, rel=0.2)     # wrist to the knuckles
    assert drawn["hand_l"].direction[0] < -0.9 and drawn["hand_r"].direction[0] > 0.9   # along the arms (T-pose)
    assert drawn["foot_l"].direction[1] > 0.9                                     # the feet point forward
    assert drawn["head"].direction[2] > 0.95 and 0.15 < drawn["head"].length_m < 0.3
    assert drawn["upper_torso"].direction[2] > 0.99


def test_the_avatar_posed_from_the_pose_message_puts_its_joints_where_the_persons_are():
    pytest.importorskip("panda3d")
    from panda3d.core import NodePath

    from game.avatar import Avatar, mocap_segments
    person = SimulatedJoints.from_seed(3)
    moving = S(speed_kmh=3.0, elevation_left_deg=120.0, elevation_right_deg=40.0, flexion_deg=20.0,
               rotation_deg=30.0)
    out, truth = play(person, [S()] * 61 + [moving] * 5)
    avatar = Avatar(NodePath("world"), mocap_segments(next(v["mocap.skeleton"] for v in out if "mocap.skeleton" in v)))
    avatar.apply_mocap_pose(out[-1]["mocap.pose"])
    root = np.array(avatar.joint("upper_torso").getPos(avatar.root))
    for joint, segment in (("wrist_l", "hand_l"), ("wrist_r", "hand_r"), ("elbow_l", "forearm_l"),
                           ("ankle_l", "foot_l"), ("knee_r", "shank_r"), ("neck", "head")):
        drawn = np.array(avatar.joint(segment).getPos(avatar.root)) - root
        lab = truth[-1, INDEX[joint]] - truth[-1, INDEX["spine_mid"]]
        assert np.allclose(drawn, game_m(lab), atol=0.005), joint


# --- the signals against the truth ----------------------------------------------------------------------------
@pytest.mark.parametrize(("seed", "speed_kmh", "missing"), [(1, 2.0, ()), (2, 4.0, ()), (1, 3.0, KINECT_MISSING),
                                                           (2, 3.0, COCO_MISSING)])
def test_walking_speed_matches_the_belt(seed, speed_kmh, missing):
    person = SimulatedJoints.from_seed(seed, noise_m=0.01)
    out, _ = play(person, [S(speed_kmh=speed_kmh)] * 450, missing=missing)
    speeds = [v["gait.speed_kmh"] for v in out if "gait.speed_kmh" in v]
    assert speeds and abs(speeds[-1] - speed_kmh) < 0.15


@pytest.mark.parametrize("given", [True, False])
def test_walking_speed_along_a_given_direction_or_the_way_the_person_faces_anywhere_in_the_lab(given):
    heading = 40.0
    person = SimulatedJoints.from_seed(3, noise_m=0.01, heading_deg=heading, position_m=(1.5, -2.0))
    direction = (np.cos(np.radians(heading)), np.sin(np.radians(heading)), 0.0) if given else None
    out, _ = play(person, [S(speed_kmh=3.5)] * 450, MarkerlessBody(rate_hz=RATE_HZ, walking_direction=direction))
    assert abs([v["gait.speed_kmh"] for v in out if "gait.speed_kmh" in v][-1] - 3.5) < 0.15


@pytest.mark.parametrize("seed", [1, 5])
def test_reach_heights_and_hand_positions_match_the_truth(seed):
    plan = (("l", 90), ("r", 130), ("l", 170))
    person = SimulatedJoints.from_seed(seed, noise_m=0.01)
    states = reach_states(plan)
    out, truth = play(person, states)
    for side, s in (("left", "l"), ("right", "r")):
        wrist = truth[:, INDEX[f"wrist_{s}"]]
        hand = np.array([v.get(f"hand.{side}.pos_m", (np.nan,) * 3) for v in out[60:]])
        error_mm = np.linalg.norm(hand - game_m(wrist[60:]), axis=1) * 1000
        assert np.isfinite(error_mm).all() and np.median(error_mm) < 25      # the noise (10 mm a coordinate)
        peaks = [v[f"reach.{side}.peak_m"] for v in out if f"reach.{side}.peak_m" in v]
        true_peaks = [wrist[60 + 90 * k:150 + 90 * k, 2].max() for k, (who, _) in enumerate(plan) if who == s]
        assert len(peaks) == len(true_peaks)
        assert np.abs(np.array(peaks) - true_peaks).max() < 0.04
        assert any(f"reach.{side}.above_shoulder_m" in v for v in out)
    head = np.array([v["head.pos_m"] for v in out[60:]])
    assert np.median(np.linalg.norm(head - game_m(truth[60:, INDEX["head"]]), axis=1)) < 0.02   # the head's centre


def test_head_angles_from_the_face_match_the_truth():
    person = SimulatedJoints.from_seed(2, noise_m=0.01, face_noise_m=0.004)
    states = head_states()
    out, _ = play(person, states)
    for axis in ("flexion", "lateral", "rotation"):
        errors = angle_errors(out, states, axis)
        assert np.isfinite(errors).all()
        # The head's smoothing lags ~0.15 s: up to 150 deg/s here (70 deg at 3 s a cycle), 4-4.5 deg rms.
        assert np.sqrt(np.mean(errors ** 2)) < 5.0, axis
    big = [m for m in (v.get("head.movement") for v in out) if m and abs(m[1]) > 25]
    assert [axis for axis, _ in big] == ["flexion"] * 4 + ["lateral"] * 4 + ["rotation"] * 4
    truth = {"flexion": 35.0, "lateral": 40.0, "rotation": 70.0}
    assert all(abs(abs(peak) - truth[axis]) < 7.0 for axis, peak in big)      # the extremes: no lag there


def test_a_face_unlike_the_template_is_neutral_where_calibration_saw_it():
    """The anatomical neutral is off by the face's difference from the template; the calibration's is not."""
    shift = np.zeros((len(FACE), 3))
    shift[FACE.index("nose"), 2] = -0.025                  # this detector puts the nose 2.5 cm lower
    shift[[FACE.index("ear_l"), FACE.index("ear_r")], 2] = 0.01
    states = head_states((("flexion", 30.0),))
    biased = []
    for neutral in ("anatomical", "calibration"):
        person = SimulatedJoints.from_seed(4, noise_m=0.005, face_noise_m=0.002, face_shift_m=shift)
        out, _ = play(person, states, MarkerlessBody(rate_hz=RATE_HZ, head_neutral=neutral))
        biased.append(abs(float(np.mean(angle_errors(out, states, "flexion")))))
    assert biased[0] > 5.0 and biased[1] < 2.0      # (the head's smoothing lags: a mean error of its own)
    with pytest.raises(ValueError, match="head_neutral"):
        MarkerlessBody(head_neutral="upright")


def test_a_head_without_face_points_gives_no_axial_rotation():
    person = SimulatedJoints.from_seed(2, noise_m=0.005)
    states = head_states()
    out, _ = play(person, states, missing=KINECT_MISSING)
    assert not any(key.startswith("head.rotation") for v in out for key in v)
    assert not any(v.get("head.movement", ("",))[0] == "rotation" for v in out)
    for axis in ("flexion", "lateral"):
        assert np.sqrt(np.nanmean(angle_errors(out, states, axis) ** 2)) < 6.0


def test_a_head_orientation_gives_axial_rotation_without_a_face():
    person = SimulatedJoints.from_seed(3, noise_m=0.005, head_orientation=True)
    states = head_states()
    out, _ = play(person, states, missing=KINECT_MISSING)
    errors = angle_errors(out, states, "rotation")
    assert np.isfinite(errors).all() and np.sqrt(np.mean(errors ** 2)) < 3.0


# --- honest measures ------------------------------------------------------------------------------------------
def test_supported_measures_say_what_the_joints_cannot_give():
    body = MarkerlessBody()
    everything = body.supported_measures({name: 1.0 for name in JOINTS})
    assert set(everything) == set(MEASURES) and all(reason is None for reason in everything.values())
    kinect = body.supported_measures({name: 1.0 for name in JOINTS if name not in KINECT_MISSING})
    assert kinect["head.rotation"] and kinect["head.flexion"] is None and kinect["gait.speed_kmh"] is None
    assert body.supported_measures({n: 1.0 for n in JOINTS if n not in KINECT_MISSING},
                                   oriented={"head"})["head.rotation"] is None
    upper_body = body.supported_measures({n: 1.0 for n in JOINTS if not n.startswith(("ankle", "heel", "knee"))})
    assert "walking speed" in upper_body["gait.speed_kmh"]
    weak = body.supported_measures({n: 0.3 for n in JOINTS})        # below the threshold: not seen
    assert all(reason for reason in weak.values())


def test_missing_wrists_and_feet_give_no_numbers_for_them():
    person = SimulatedJoints.from_seed(1, noise_m=0.005)
    out, _ = play(person, [S(speed_kmh=3.0, elevation_left_deg=60.0)] * 300,
                  missing=("wrist_l", "ankle_l", "ankle_r", "heel_l", "heel_r", "foot_l", "foot_r"))
    tracked = [v for v in out if v["mocap.tracking"]]
    assert len(tracked) > 200
    assert not any("hand.left.pos_m" in v or "reach.left.height_m" in v or "gait.speed_kmh" in v for v in out)
    assert all("hand.right.pos_m" in v and "head.pos_m" in v for v in tracked)
    body = MarkerlessBody()
    play(person, [S()] * 90, body, missing=FACE)
    assert body.measures()["head.rotation"] is not None and body.measures()["reach"] is None


def test_random_dropout_and_nonsense_do_not_crash():
    person = SimulatedJoints.from_seed(6, noise_m=0.01, dropout=0.2)
    out, _ = play(person, reach_states((("l", 150),)))
    assert sum(v["mocap.tracking"] for v in out) > 60
    body = MarkerlessBody()
    nothing = PersonPose(1, np.full((len(JOINTS), 3), np.nan), np.zeros(len(JOINTS)))
    assert body.update(0.0, nothing) == {"mocap.tracking": False}
    nan_confidence = PersonPose(1, np.zeros((len(JOINTS), 3)), np.full(len(JOINTS), np.nan))
    assert body.update(0.1, nan_confidence)["mocap.tracking"] is False


# --- lost, found, jumps ---------------------------------------------------------------------------------------
def test_a_person_lost_and_found_keeps_their_skeleton_and_a_new_person_gets_theirs():
    person = SimulatedJoints.from_seed(1, noise_m=0.005)
    body = MarkerlessBody(rate_hz=RATE_HZ)
    out, _ = play(person, [S()] * 90, body)
    assert body.skeletons_built == 1
    lost = [body.update((90 + k) / RATE_HZ, None) for k in range(60)]
    assert not any(v["mocap.tracking"] for v in lost)
    person.person_id = 7                                    # the same person re-acquired under a new id
    first, _ = play(person, [S()], body, start_frame=150)
    assert first[0]["mocap.tracking"] and body.last_frame.reinitialised
    back, _ = play(person, [S()] * 89, body, start_frame=151)
    assert body.skeletons_built == 1 and not any("mocap.skeleton" in v for v in back)
    stranger = SimulatedJoints.from_seed(11, noise_m=0.005)
    assert abs(stranger.subject.body.height_m - person.subject.body.height_m) > 0.12
    stranger.person_id = 8
    new, _ = play(stranger, [S()] * 90, body, start_frame=241)
    assert all(v["mocap.tracking"] for v in new)            # driven by the held skeleton meanwhile
    assert sum("mocap.skeleton" in v for v in new) == 1 and body.skeletons_built == 2


def test_a_joint_that_jumps_is_not_used_and_a_body_that_jumps_starts_afresh():
    person = SimulatedJoints.from_seed(2, noise_m=0.005)
    body = MarkerlessBody(rate_hz=RATE_HZ)
    play(person, [S()] * 70, body)
    values = []
    for k in range(70, 160):
        pose = person.pose(S(), 1 / RATE_HZ)
        if k % 10 == 0:
            pose.positions_m[INDEX["wrist_l"]] += (0.0, 0.0, 0.45)      # a wrong detection, 45 cm up
        values.append(body.update(k / RATE_HZ, pose))
    assert not any("hand.left.pos_m" in v for k, v in enumerate(values, start=70) if k % 10 == 0)
    assert all("hand.left.pos_m" in v for k, v in enumerate(values, start=70) if k % 10)
    assert not any("reach.left.peak_m" in v for v in values)           # no reach made of jumps
    person.offset_m = np.array([2.0, 1.0, 0.0])                         # another body under the same id
    body.update(160 / RATE_HZ, person.pose(S(), 1 / RATE_HZ))
    assert body.last_frame.reinitialised


def test_the_pose_message_is_the_trackers_format():
    person = SimulatedJoints.from_seed(3)
    # (held for three seconds: the head's smoothing takes a step of 20 degrees in one frame, which no head makes,
    # over a second or two)
    out, truth = play(person, [S()] * 60 + [S(elevation_left_deg=90.0, flexion_deg=20.0)] * 90)
    message = out[-1]["mocap.pose"]
    assert set(message) == {"root_m", "joints"} and list(message["joints"]) == list(SEGMENTS)
    json.dumps(message)
    spine = truth[-1, INDEX["spine_mid"]]
    assert np.allclose(message["root_m"], spine, atol=1e-4)
    quat = {name: Rotation.from_quat(q) for name, q in message["joints"].items()}
    # The left arm raised forward: its joint rotation turns the T-pose arm (+y) to point forward (+x).
    assert np.allclose(quat["upper_arm_l"].apply([0, 1.0, 0]), [1.0, 0, 0], atol=0.02)
    flexion, _, _ = quat["head"].as_euler("YXZ", degrees=True)
    assert flexion == pytest.approx(20.0, abs=1.0)


def test_a_patient_nodding_through_calibration_gets_the_neutral_of_their_next_rest():
    """The game's autopilot nods from its first frame: the calibration seconds' mean posture was the neutral
    (-23 degrees of flexion on the wide-area rig). The neutral comes from a rest instead; until then no head angle
    is given and the measures say why."""
    person = SimulatedJoints.from_seed(2, noise_m=0.01, face_noise_m=0.004)
    t = np.arange(120) / RATE_HZ
    states = [S(flexion_deg=float(v)) for v in 50 * np.sin(2 * np.pi * t / 2.0)]      # 4 s of nodding ...
    states += [S()] * 45 + [S(flexion_deg=20.0)] * 60                                    # ... a rest, a held bend
    body = MarkerlessBody(rate_hz=RATE_HZ)
    out, _ = play(person, states, body)
    assert not any("head.flexion_deg" in v for v in out[:120])                # no neutral while nodding ...
    assert body.neutral is not None and "head.flexion_deg" in out[-1]         # ... one from the rest
    assert out[-1]["head.flexion_deg"] == pytest.approx(20.0, abs=2.5)
    pending = MarkerlessBody(rate_hz=RATE_HZ)
    play(person, states[:120], pending)
    assert pending.measures()["head.flexion"] == "the head's neutral is not known yet: it is taken while the head " \
                                                 "rests, looking ahead"
