"""From fused markerless joints to the game's movement signals: the person's own skeleton and its posture per frame.

`MarkerlessBody` takes one `PersonPose` a frame (canonical `JOINTS`, metres, lab axes x forward, y left, z up) and
gives exactly the bus values the marker tracker gives (see `mocap.parameters.movement`): ``gait.speed_kmh``,
``hand.*``, ``shoulder.*``, ``head.*``, ``reach.*``, ``head.movement``, plus ``mocap.tracking``, ``mocap.pose``
(``{root_m, joints: {segment: quaternion xyzw}}``, as `input_plugins.plugins.tracking.pose_message`) and, on the
frame it is first or newly built, ``mocap.skeleton`` (the skeleton file's dict, which `game.avatar.mocap_segments`
draws).

How:

- **The skeleton.** Over the first ``calibration_s`` seconds the person is seen, every bone's length (medians,
  so a few wrong detections do not matter), the shoulders' and hips' places in the trunk's frame, the head's
  centre, the heel and toe in the foot's frame and the face's shape are collected; then a `mocap.skeleton.Skeleton`
  with the calibrated bone names (template ``full_body``, rooted at ``upper_torso`` as `mocap.simulate.truth`)
  is built and held. The head's neutral (``head_neutral="calibration"``) is its mean posture relative to the trunk
  over frames where the head rests near upright (half a second at least, refined over five), not the calibration
  seconds' mean: a patient nodding through them would shift every head angle; until it is known no head angle is
  given and `measures` says why. What was
  never seen takes Winter's anthropometric fraction of the height the rest gives.
  Its reference pose is the anatomical T-pose facing lab +x; every end segment gets a virtual marker at its distal
  end (hand, head centre, toe) so the avatar draws hands, head and feet. A different person (a new id whose bones
  differ by more than 8 %) gets a new skeleton; the same person back (a new track id) keeps theirs.
- **The posture.** Each segment's world rotation comes from the joints: the trunk (both halves) from its up line
  and the shoulder (hip) line; the head from the face points (with the head-neck line when only a few are seen)
  fitted to the person's face template (Kabsch), else from the sensor's head orientation (its frame matched to
  ours during calibration), else the swing of the neck-to-head line; the head's rotation relative to the trunk is
  then smoothed per clinical axis (a cut-off rising with that axis's speed: a still head is steady within 2-3
  degrees though its face points each wander by a centimetre or two, a moving one lags ~0.15 s); the foot from
  ankle, heel and toe; every other bone by the shortest swing of its reference direction, carried by the trunk, onto
  the observed bone (joints give a limb no twist of its own). A joint not seen, one that moved faster than a body
  can since it was last used, or one whose bone is more than 30 % (8 cm) off its calibrated length (a detector's
  jump) is not used; its segment keeps its last rotation relative to its parent, or, for a foot without foot points,
  stands flat.
- **Axes.** Positions come out in the game's convention from the lab's axes (x forward, y left: the treadmill
  faces lab +x); walking speed is measured along ``walking_direction``, else the way the person faced while
  calibrating (the marker tracker's calibration forward, likewise).
- **Honest measures.** The movement parameters see only what was measured this frame: a wrist not seen gives no
  ``hand.*``/``reach.*``; a head without face points (or an orientation) gives flexion and lateral flexion but no
  ``head.rotation_*``; without ankles or heels there is no walking speed; a joint below ``measure_confidence``
  (a depth sensor's inferred guess) poses the avatar but measures nothing; a reach whose wrist went unseen on
  the way up (above the sensor's view) reports no top. `supported_measures` says which measures
  a set of joints supports, and why not.
- **Lost and found.** ``update(time_s, None)`` (nobody) gives ``mocap.tracking`` False; when the person comes back
  after more than ``LOST_RESET_S``, or the whole body jumps more than ``JUMP_MM`` in a frame (an id swap), the
  movement detectors start afresh (no step or reach across the gap).

>>> import numpy as np
>>> from mocap.markerless.body_truth import SimulatedJoints
>>> person = SimulatedJoints.from_seed(3)
>>> body = MarkerlessBody(rate_hz=30.0)
>>> for k in range(90):                              # three seconds standing, then raising the left arm
...     state = person.state(elevation_left_deg=min(170.0, max(0.0, (k - 45) * 8.0)))
...     values = body.update(k / 30, person.pose(state))
>>> "mocap.skeleton" in values, values["mocap.tracking"]
(False, True)
>>> round(values["hand.left.pos_m"][2], 1) > round(values["head.pos_m"][2], 1)       # the hand above the head
True
>>> body.supported_measures({"ankle_l": 1.0, "ankle_r": 1.0, "shoulder_l": 1.0, "wrist_l": 1.0})["head.rotation"]
'no face points (nose, eyes, ears) or head orientation: axial rotation cannot be measured'
"""
from __future__ import annotations

from collections import deque
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose
from mocap.parameters.head import HeadMovements
from mocap.parameters.movement import HEAD_CENTRE_ABOVE_NECK_MM, MovementParameters
from mocap.poi import ensure_standard_pois
from mocap.skeleton import Marker, PointOfInterest, Segment, Skeleton
from mocap.track.model import TrackingModel
from mocap.track.posture import INVERSE_KINEMATICS, MEASURED, PREDICTED, TrackedFrame

# The calibrated bone names (as mocap.simulate.body), parents first, rooted at the upper torso as the calibration
# (and mocap.simulate.truth) roots it.
SEGMENTS: tuple[str, ...] = ("upper_torso", "lower_torso", "head", "upper_arm_l", "forearm_l", "hand_l",
                             "upper_arm_r", "forearm_r", "hand_r", "thigh_l", "shank_l", "foot_l",
                             "thigh_r", "shank_r", "foot_r")
PARENT: dict[str, str | None] = {
    "upper_torso": None, "lower_torso": "upper_torso", "head": "upper_torso",
    "upper_arm_l": "upper_torso", "forearm_l": "upper_arm_l", "hand_l": "forearm_l",
    "upper_arm_r": "upper_torso", "forearm_r": "upper_arm_r", "hand_r": "forearm_r",
    "thigh_l": "lower_torso", "shank_l": "thigh_l", "foot_l": "shank_l",
    "thigh_r": "lower_torso", "shank_r": "thigh_r", "foot_r": "shank_r"}
SEG = {name: k for k, name in enumerate(SEGMENTS)}
# Bones swung from their parent: segment -> (proximal joint, distal joint, direction in the T-pose).
LIMB_BONES: dict[str, tuple[str, str, tuple[float, float, float]]] = {}
for _s, _sign in (("l", 1.0), ("r", -1.0)):
    LIMB_BONES.update({f"upper_arm_{_s}": (f"shoulder_{_s}", f"elbow_{_s}", (0.0, _sign, 0.0)),
                       f"forearm_{_s}": (f"elbow_{_s}", f"wrist_{_s}", (0.0, _sign, 0.0)),
                       f"hand_{_s}": (f"wrist_{_s}", f"hand_{_s}", (0.0, _sign, 0.0)),
                       f"thigh_{_s}": (f"hip_{_s}", f"knee_{_s}", (0.0, 0.0, -1.0)),
                       f"shank_{_s}": (f"knee_{_s}", f"ankle_{_s}", (0.0, 0.0, -1.0))})
LEVELS: tuple[tuple[str, ...], ...] = (("upper_arm_l", "upper_arm_r", "thigh_l", "thigh_r"),
                                       ("forearm_l", "forearm_r", "shank_l", "shank_r"), ("hand_l", "hand_r"))
# Each segment's proximal joint ("spine" is the waist point: spine_mid, or between pelvis and neck).
PROXIMAL = {"upper_torso": "spine", "lower_torso": "spine", "head": "neck", "foot_l": "ankle_l",
            "foot_r": "ankle_r", **{name: bone[0] for name, bone in LIMB_BONES.items()}}
DISTAL = {"upper_torso": "neck", "lower_torso": "pelvis", "head": "head", "foot_l": "foot_l", "foot_r": "foot_r",
          **{name: bone[1] for name, bone in LIMB_BONES.items()}}
FACE: tuple[str, ...] = ("nose", "eye_l", "eye_r", "ear_l", "ear_r")
# The head is fitted to its face points, with its centre and the neck it turns about when the face is small: a
# depth sensor's face tracker gives three points a few centimetres apart, too close alone to hold flexion steady.
HEAD_POINTS: tuple[str, ...] = (*FACE, "head", "neck")
# The face in the head's frame (metres; origin between the ears, x forward, y left, z up, the Frankfurt plane
# level): tragion, pupils about 1.5 cm above it and 8.5 cm forward, the nose tip 10.5 cm forward and 1 cm below.
# It defines the anatomical neutral (head_neutral="anatomical"); each person's own face is fitted to it.
FACE_TEMPLATE_M = np.array([[0.105, 0.0, -0.01], [0.085, 0.032, 0.015], [0.085, -0.032, 0.015],
                            [0.0, 0.075, 0.0], [0.0, -0.075, 0.0]])
# Winter's fractions of body height for what calibration never saw (as mocap.simulate.body).
DEFAULT_FRACTIONS = {"upper_arm": 0.186, "forearm": 0.146, "hand": 0.09, "thigh": 0.245, "shank": 0.246,
                     "upper_torso": 0.20, "lower_torso": 0.10}
DEFAULT_HEIGHT_M = 1.70
MIN_CONFIDENCE = 0.25      # joints below this are not used (NiTE "inferred" is 0.5; MediaPipe visibility varies) ...
MEASURE_CONFIDENCE = 0.6   # ... and below this they pose the avatar but give no measure (an inferred joint is a
#                            guess: a depth sensor's feet at the edge of its view would bias the walking speed)
MIN_SAMPLES = 8            # a calibrated quantity needs at least this many frames, else the anthropometric default
BONE_TOLERANCE = 0.3       # a joint this far (fraction of the bone) off its calibrated bone length is a jump ...
BONE_TOLERANCE_MM = 80.0   # ... and at least this far
LOST_RESET_S = 1.0         # back after a longer loss: the movement detectors start afresh
JUMP_MM = 500.0            # the waist moving this far in one frame is a new body (an identity swap), not motion
MAX_JOINT_SPEED_MM_S = 4000.0   # a joint faster than this (plus JOINT_JUMP_MM) since it was last used jumped ...
JOINT_JUMP_MM = 60.0
JUMP_FRAMES = 3                 # ... unless it stays there this many frames (then it was real: take it)
NEW_PERSON_DIFFERENCE = 0.08   # a new id whose bones differ by more than this (median relative) is a new skeleton
# The head's rotation relative to the trunk is smoothed, each clinical axis with its own cut-off rising with how
# fast that axis turns (above what the noise alone turns it: HEAD_NOISE_DPS): a depth sensor's three face points a
# few centimetres apart, each one or two centimetres off with an error that wanders over ~0.4 s, turn the fitted
# head by several degrees. Tuned on the wide-area rig (rigs/wide-area-simulated.yaml): at rest 2-3 degrees rms
# (from 4-5 unsmoothed), a nod through +-40 degrees at 60 degrees a second lagging by ~0.15 s.
HEAD_MIN_CUTOFF_HZ = 0.2
HEAD_CUTOFF_PER_DPS = 0.15     # Hz of cut-off per degree a second of the axis's speed ...
HEAD_NOISE_DPS = 15.0          # ... above what the face points' noise alone gives
HEAD_CUTOFF_PER_GAP_DEG = 0.3  # Hz per degree the output trails the steadier smoothing ...
HEAD_NOISE_GAP_DEG = 5.0       # ... beyond what noise alone makes it
HEAD_STILL_CUTOFF_HZ = 0.7     # the speed test's own, steadier smoothing
# The neutral ("calibration"): the mean head posture relative to the trunk over frames where the head stayed
# within HEAD_STILL_DEG on every axis over HEAD_STILL_S (`MarkerlessBody._head_still`) and within NEUTRAL_NEAR_DEG
# of the face template's upright posture: a patient nodding, turning or tilting through the first seconds gives no
# neutral until they rest (the calibration seconds' mean was the neutral before: the game's autopilot nods from the
# start, -23 degrees).
HEAD_SPEED_S = 0.5             # the speed that opens the cut-off: over this long
HEAD_STILL_S = 0.6
HEAD_STILL_DEG = 12.0
HEAD_STILL_SIGMAS = 3.0
NEUTRAL_NEAR_DEG = 25.0
NEUTRAL_REFINE_DEG = 12.0      # later rests refine it only as near as this to the neutral found
NEUTRAL_MIN_FRAMES = 30        # still frames before the head angles are given (a second at 30 Hz) ...
NEUTRAL_MAX_FRAMES = 300       # ... refined over this many (ten seconds), then held
NEUTRAL_PENDING = "the head's neutral is not known yet: it is taken while the head rests, looking ahead"
MEASURES: tuple[str, ...] = ("gait.speed_kmh", "reach", "head.flexion", "head.lateral", "head.rotation", "trunk")

_I3 = np.eye(3)
_HEAD_CENTRE_MM = np.array([0.0, 0.0, HEAD_CENTRE_ABOVE_NECK_MM])   # where the movement parameters put it


# --- small vectorised geometry ----------------------------------------------------------------------------------
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (k, 3) arrays (np.cross is several times slower on small arrays)."""
    return np.asarray(np.einsum("ijk,nj,nk->ni", _EPS, a, b))


def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v / np.maximum(np.sqrt(np.einsum("...i,...i->...", v, v)), 1e-9)[..., None])


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k, 3, 3): the shortest rotations taking unit vectors ``a`` (k, 3) onto unit vectors ``b`` (k, 3)."""
    v = _cross(a, b)
    c = np.einsum("ij,ij->i", a, b)
    k = np.einsum("ijk,nj->nik", _EPS, v)          # the cross-product matrix [v]x
    opposite = c < -0.9999
    out = _I3 + k + (k @ k) / np.where(opposite, 1.0, 1.0 + c)[:, None, None]
    if opposite.any():        # half a turn about any axis across ``a``
        helper = np.where(np.abs(a[opposite, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        across = _unit(_cross(a[opposite], helper))
        out[opposite] = 2 * np.einsum("ki,kj->kij", across, across) - _I3
    return out


def _frames(primary: np.ndarray, secondary: np.ndarray, up_first: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations (columns forward, left, up). Where ``up_first``: up along ``primary``, left along
    ``secondary`` made perpendicular to it (a trunk); else forward along ``primary``, left so (a foot)."""
    p = _unit(primary)
    s = _unit(secondary - np.einsum("ij,ij->i", secondary, p)[:, None] * p)
    t = _cross(p, s)
    out = np.empty((len(p), 3, 3))
    up = up_first[:, None]
    out[:, :, 0] = np.where(up, -t, p)
    out[:, :, 1] = s
    out[:, :, 2] = np.where(up, p, t)
    return out


def _frame(primary: np.ndarray, secondary: np.ndarray, order: str) -> np.ndarray:
    """One rotation as `_frames` ("zy": a trunk, "xy": a foot)."""
    return _frames(primary[None], secondary[None], np.array([order == "zy"]))[0]


_DIAGONAL_TO_SQUARES = np.array([[1.0, 1, -1, -1], [1, -1, 1, -1], [1, -1, -1, 1], [1, 1, 1, 1]]) / 4


def _quaternions(m: np.ndarray) -> np.ndarray:
    """(k, 4) quaternions (x, y, z, w) of (k, 3, 3) rotation matrices (the magnitudes from the diagonal, the
    signs from the off-diagonal: exact for rotations, and cheaper than scipy's per-call checks)."""
    trace = np.ones((len(m), 4))
    trace[:, 1:] = m.reshape(-1, 9)[:, ::4]
    q = np.sqrt(np.maximum(0.0, trace @ _DIAGONAL_TO_SQUARES.T))
    flat = m.reshape(-1, 9)
    q[:, :3] = np.copysign(q[:, :3], flat[:, [7, 2, 3]] - flat[:, [5, 6, 1]])
    return q


def _matrix(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """The rotation matrix of a quaternion (x, y, z, w), normalised first."""
    x, y, z, w = quaternion_xyzw / np.linalg.norm(quaternion_xyzw)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """The chordal mean of (n, 3, 3) rotations: their sum projected back onto the rotations."""
    u, _, vt = np.linalg.svd(rotations.sum(axis=0))
    return np.asarray(u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt)


def _rotvec(m: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, radians) of a rotation matrix."""
    c = max(-1.0, min(1.0, (float(m[0, 0] + m[1, 1] + m[2, 2]) - 1.0) / 2))
    v = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2
    s = float(np.sqrt(v @ v))
    angle = float(np.arctan2(s, c))
    if s < 1e-9:
        return v if c > 0 else _rotvec_half_turn(m)
    return v * (angle / s)


def _rotvec_half_turn(m: np.ndarray) -> np.ndarray:
    w, vectors = np.linalg.eigh((m + m.T) / 2)
    return np.asarray(vectors[:, int(np.argmax(w))] * np.pi)


def _exp(v: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (Rodrigues)."""
    angle = float(np.sqrt(v @ v))
    if angle < 1e-12:
        return _I3.copy()
    x, y, z = v / angle
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.asarray(_I3 + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k))


def _angle_deg(m: np.ndarray) -> float:
    """How far a rotation turns, in degrees."""
    return float(np.degrees(np.arccos(max(-1.0, min(1.0, (float(m[0, 0] + m[1, 1] + m[2, 2]) - 1.0) / 2)))))


def _yxz(m: np.ndarray) -> np.ndarray:
    """Intrinsic y-x-z angles (degrees) of a rotation: m = Ry(a) Rx(b) Rz(c) (the head's clinical order)."""
    b = np.arcsin(max(-1.0, min(1.0, -float(m[1, 2]))))
    return np.degrees(np.array([np.arctan2(m[0, 2], m[2, 2]), b, np.arctan2(m[1, 0], m[1, 1])]))


def _from_yxz(angles_deg: np.ndarray) -> np.ndarray:
    a, b, c = np.radians(angles_deg)
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    ry = np.array([[ca, 0.0, sa], [0.0, 1.0, 0.0], [-sa, 0.0, ca]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cb, -sb], [0.0, sb, cb]])
    rz = np.array([[cc, -sc, 0.0], [sc, cc, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(ry @ rx @ rz)


def _wrapped(deg: np.ndarray) -> np.ndarray:
    return np.asarray((deg + 180.0) % 360.0 - 180.0)


def _det3(m: np.ndarray) -> float:
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return float(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g))


def _kabsch(template: np.ndarray, observed: np.ndarray, weight: np.ndarray,
            scale: bool = False) -> tuple[np.ndarray, float]:
    """The rotation taking ``template`` points onto ``observed`` (weighted, centroids removed) and, when asked,
    the scale."""
    w = weight / weight.sum()
    a = template - w @ template
    b = observed - w @ observed
    u, s, vt = np.linalg.svd(a.T @ (b * w[:, None]))
    v = vt.T
    if _det3(u) * _det3(vt) < 0:
        v[:, 2] = -v[:, 2]
        s[2] = -s[2]
    rotation = v @ u.T
    if not scale:
        return rotation, 1.0
    spread = float((w * (a * a).sum(axis=1)).sum())
    return rotation, float(s.sum() / spread) if spread > 0 else 1.0


def _face_spread_ok(points: np.ndarray) -> bool:
    """Three or more face points that are not in a line fix the head's rotation."""
    if len(points) < 3:
        return False
    return bool(np.linalg.svd(points - points.mean(axis=0), compute_uv=False)[1] > 0.01)


def _yaw_only(rotation: np.ndarray) -> np.ndarray:
    """The heading part of a rotation: its forward axis laid flat on the floor."""
    forward = rotation[:, 0].copy()
    forward[2] = 0.0
    n = float(np.linalg.norm(forward))
    if n < 1e-6:
        return np.eye(3)
    f = forward / n
    return np.array([[f[0], -f[1], 0.0], [f[1], f[0], 0.0], [0.0, 0.0, 1.0]])


# --- the per-frame joints --------------------------------------------------------------------------------------
# The joints, then the trunk's virtual points: "pelvis" (the pelvis joint, else between the hips), "neck" (the
# neck, else between the shoulders) and "spine" (the waist: spine_mid, else between pelvis and neck).
_J = len(JOINTS)
EXTENDED: dict[str, int] = {**INDEX, "pelvis": _J, "neck": _J + 1, "spine": _J + 2}


class _Joints:
    """One frame's usable joints in millimetres (``e``: the joints and the trunk's virtual points; ``ok``)."""

    def __init__(self, person: PersonPose, min_confidence: float, spine_fraction: float) -> None:
        positions = np.asarray(person.positions_m, dtype=float).reshape(_J, 3) * 1000.0
        confidence = np.asarray(person.confidence, dtype=float).reshape(_J)
        confidence = np.where(np.isfinite(confidence), confidence, 0.0)
        e = np.full((_J + 3, 3), np.nan)
        e[:_J] = positions
        ok = np.zeros(_J + 3, dtype=bool)
        ok[:_J] = np.isfinite(positions).all(axis=1) & (confidence >= min_confidence)
        self.e, self.ok, self.p = e, ok, e[:_J]
        self.confidence = np.where(ok[:_J], confidence, 0.0)
        self.head_orientation: np.ndarray | None = None     # the head joint's rotation, where the sensor gives one
        if person.orientations_xyzw is not None:
            q = np.asarray(person.orientations_xyzw, dtype=float).reshape(_J, 4)[INDEX["head"]]
            if np.isfinite(q).all() and float(q @ q) > 0.5 and ok[INDEX["head"]]:
                self.head_orientation = _matrix(q)
        for name, pair in (("pelvis", "hip"), ("neck", "shoulder")):
            k, left, right = INDEX[name], INDEX[f"{pair}_l"], INDEX[f"{pair}_r"]
            if ok[k]:
                e[EXTENDED[name]], ok[EXTENDED[name]] = e[k], True
            elif ok[left] and ok[right]:
                e[EXTENDED[name]], ok[EXTENDED[name]] = (e[left] + e[right]) / 2, True
        pelvis, neck, spine = _J, _J + 1, _J + 2
        if ok[INDEX["spine_mid"]]:
            e[spine], ok[spine] = e[INDEX["spine_mid"]], True
        elif ok[pelvis] and ok[neck]:
            e[spine], ok[spine] = e[pelvis] + spine_fraction * (e[neck] - e[pelvis]), True

    def get(self, name: str) -> np.ndarray | None:
        k = EXTENDED[name]
        return self.e[k] if self.ok[k] else None

    def line(self, base: str) -> np.ndarray | None:
        """Right to left across a pair (shoulders, hips, ears, eyes)."""
        left, right = EXTENDED[f"{base}_l"], EXTENDED[f"{base}_r"]
        return self.e[left] - self.e[right] if self.ok[left] and self.ok[right] else None

    def drop(self, indices: np.ndarray) -> None:
        self.ok[indices] = False
        self.confidence[indices] = 0.0


_UP_FIRST = np.array([True, True])


_FRAME_ORDER = np.array([True, True, False, False])
_ANKLES, _HEELS, _TOES = (np.array([INDEX[f"{j}_l"], INDEX[f"{j}_r"]]) for j in ("ankle", "heel", "foot"))
_DUMMY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def body_frames(joints: _Joints) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray, np.ndarray]:
    """The upper and lower torso's rotations (None without a trunk), both feet's rotations and which feet had
    them, in one go. Trunk: up along neck over waist (waist over pelvis), left along the shoulders (hips; either
    line standing in for the other). Foot: forward heel to toe, left across the plane of ankle, heel and toe."""
    e, ok = joints.e, joints.ok
    ankle, heel, toe = e[_ANKLES], e[_HEELS], e[_TOES]
    along, across = toe - heel, _cross(ankle - heel, toe - heel)
    full = ok[_ANKLES] & ok[_HEELS] & ok[_TOES]
    if full.any():
        full &= np.where(full, np.einsum("ij,ij->i", along, along) > 400.0, False)
        full &= np.where(full, np.einsum("ij,ij->i", across, across) > 1e-6, False)
    pelvis, spine, neck = joints.get("pelvis"), joints.get("spine"), joints.get("neck")
    shoulders, hips = joints.line("shoulder"), joints.line("hip")
    upper_side = shoulders if shoulders is not None else hips
    trunk = spine is not None and neck is not None and upper_side is not None
    primary, secondary = np.empty((4, 3)), np.empty((4, 3))
    if trunk:
        assert spine is not None and neck is not None and upper_side is not None
        upper_up = neck - spine
        lower_up = spine - pelvis if pelvis is not None else upper_up
        if float(lower_up @ lower_up) < 400.0:
            lower_up = upper_up          # a pelvis and a waist on top of each other give no direction
        primary[0], primary[1] = upper_up, lower_up
        secondary[0] = upper_side
        secondary[1] = hips if hips is not None else shoulders
    else:
        primary[:2], secondary[:2] = _DUMMY[1], _DUMMY[0]
    primary[2:] = np.where(full[:, None], along, _DUMMY[0])
    secondary[2:] = np.where(full[:, None], across, _DUMMY[1])
    frames = _frames(primary, secondary, _FRAME_ORDER)
    if not trunk:
        return None, None, frames[2:], full
    return frames[0], frames[1], frames[2:], full


def trunk_frames(joints: _Joints) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The upper and lower torso's rotations (see `body_frames`)."""
    upper, lower, _, _ = body_frames(joints)
    return upper, lower


def foot_frame(joints: _Joints, side: str) -> np.ndarray | None:
    """The foot's rotation from ankle, heel and toe (forward heel to toe, left across their plane)."""
    ankle, heel, toe = joints.get(f"ankle_{side}"), joints.get(f"heel_{side}"), joints.get(f"foot_{side}")
    if ankle is None or heel is None or toe is None:
        return None
    forward, across = toe - heel, _cross((ankle - heel)[None], (toe - heel)[None])[0]
    if float(forward @ forward) < 400.0 or float(across @ across) < 1e-6:
        return None
    return _frame(forward, across, "xy")


# --- calibration ------------------------------------------------------------------------------------------------
class _Calibration:
    """Samples of the person's dimensions over the first seconds; `skeleton` turns their medians into bones."""

    def __init__(self, person_id: int) -> None:
        self.person_id = person_id
        self.frames = 0
        self.samples: dict[str, list[Any]] = {}
        self.face: list[np.ndarray] = []        # (7, 3) HEAD_POINTS in the head frame, NaN where not seen
        self.face_scale: list[float] = []
        self.face_rotation: np.ndarray | None = None    # this frame's head rotation from the face template
        self.heads: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []   # for the neutral

    def add(self, name: str, value: Any) -> None:
        self.samples.setdefault(name, []).append(value)

    def median(self, name: str) -> Any:
        values = self.samples.get(name, [])
        return np.median(np.asarray(values, dtype=float), axis=0) if len(values) >= MIN_SAMPLES else None

    def collect(self, joints: _Joints, upper: np.ndarray, lower: np.ndarray | None, floor_mm: float) -> None:
        self.frames += 1
        for name, (proximal, distal, _) in LIMB_BONES.items():
            a, b = joints.get(proximal), joints.get(distal)
            if a is not None and b is not None:
                self.add(name, float(np.linalg.norm(b - a)))
        spine, neck, pelvis = joints.get("spine"), joints.get("neck"), joints.get("pelvis")
        if spine is not None and neck is not None:
            self.add("upper_torso", float(np.linalg.norm(neck - spine)))
            self.add("waist_height", float(spine[2] - floor_mm))
            self.add("facing", (lower if lower is not None else upper)[:2, 0])
            if pelvis is not None and joints.ok[INDEX["spine_mid"]]:
                total = float(np.linalg.norm(neck - pelvis))
                if total > 1.0:
                    self.add("spine_fraction", float(np.linalg.norm(spine - pelvis)) / total)
        if spine is not None and pelvis is not None:
            self.add("lower_torso", float(np.linalg.norm(spine - pelvis)))
        if spine is not None:
            for side, sign in (("l", 1.0), ("r", -1.0)):
                mirror = np.array([1.0, sign, 1.0])
                shoulder, hip = joints.get(f"shoulder_{side}"), joints.get(f"hip_{side}")
                if shoulder is not None:
                    self.add("shoulder", upper.T @ (shoulder - spine) * mirror)
                if hip is not None and lower is not None:
                    self.add("hip", lower.T @ (hip - spine) * mirror)
        head = joints.get("head")
        if neck is not None and head is not None:
            self.add("head_centre", upper.T @ (head - neck))
        for side in ("l", "r"):
            ankle, heel, toe = joints.get(f"ankle_{side}"), joints.get(f"heel_{side}"), joints.get(f"foot_{side}")
            frame = foot_frame(joints, side)
            if frame is not None and ankle is not None and heel is not None and toe is not None:
                self.add("heel", frame.T @ (heel - ankle))
                self.add("toe", frame.T @ (toe - ankle))
            elif ankle is not None and toe is not None and lower is not None:
                self.add("toe_yaw", _yaw_only(lower).T @ (toe - ankle))
        seen = np.array([joints.ok[INDEX[name]] for name in FACE])
        points = joints.p[[INDEX[name] for name in FACE]]
        face_rotation = None
        self.face_rotation = None
        if _face_spread_ok(points[seen]):
            rotation, scale = _kabsch(FACE_TEMPLATE_M[seen] * 1000.0, points[seen], np.ones(int(seen.sum())), True)
            around = np.array([joints.get(name) if joints.get(name) is not None else np.full(3, np.nan)
                               for name in HEAD_POINTS])
            local = (around - points[seen].mean(axis=0)) @ rotation + scale * FACE_TEMPLATE_M[seen].mean(axis=0) \
                * 1000.0
            local[:len(FACE)][~seen] = np.nan
            self.face.append(local)
            self.face_scale.append(scale)
            face_rotation = self.face_rotation = rotation
            self.add("head_in_trunk", upper.T @ rotation)
            if neck is not None and head is not None:
                self.add("neck_to_head_in_head", rotation.T @ _unit(head - neck))
        if joints.head_orientation is not None:
            # The sensor's head frame to ours: against the face where one is seen, else the trunk (the
            # calibration seconds' head posture is neutral).
            self.add("head_orientation", joints.head_orientation.T @ (face_rotation if face_rotation is not None
                                                                      else upper))

    def _facing(self) -> np.ndarray:
        """The way the person faced over the calibration seconds (on the floor; lab +x when unknown)."""
        values = self.samples.get("facing", [])
        mean = np.mean(values, axis=0) if values else np.zeros(2)
        n = float(np.linalg.norm(mean))
        return np.array([mean[0] / n, mean[1] / n, 0.0]) if n > 0.5 else np.array([1.0, 0.0, 0.0])

    def skeleton(self, rate_hz: float, head_neutral: str = "calibration") -> tuple[Skeleton, dict[str, Any]]:
        """The held skeleton (mm) and what the per-frame posture needs from calibration."""
        lengths: dict[str, float] = {}
        defaulted: list[str] = []
        for name in ("upper_arm", "forearm", "hand", "thigh", "shank"):
            values = [v for s in ("l", "r") for v in self.samples.get(f"{name}_{s}", [])]
            if len(values) >= MIN_SAMPLES:
                lengths[name] = float(np.median(values))
        for name in ("upper_torso", "lower_torso"):
            value = self.median(name)
            if value is not None:
                lengths[name] = float(value)
        heights = [lengths[k] / DEFAULT_FRACTIONS[k] for k in lengths]
        height_mm = float(np.median(heights)) if heights else DEFAULT_HEIGHT_M * 1000.0
        for name, fraction in DEFAULT_FRACTIONS.items():
            if name not in lengths:
                lengths[name] = fraction * height_mm
                defaulted.append(name)
        shoulder = self.median("shoulder")
        if shoulder is None:
            shoulder = np.array([0.0, 0.12, 0.17]) * height_mm
            defaulted.append("shoulder")
        hip = self.median("hip")
        if hip is None:
            hip = np.array([0.0, 0.05, -0.11]) * height_mm
            defaulted.append("hip")
        head_centre = self.median("head_centre")
        if head_centre is None:
            head_centre = np.array([0.0, 0.0, 0.065]) * height_mm
            defaulted.append("head_centre")
        heel, toe = self.median("heel"), self.median("toe")
        toe_yaw = self.median("toe_yaw")
        if toe is None:
            toe = toe_yaw if toe_yaw is not None else np.array([0.61, 0.0, -0.08]) * lengths["shank"]
            if toe_yaw is None:
                defaulted.append("toe")
        if heel is None:
            heel = np.array([-0.1, 0.0, -0.16]) * lengths["shank"]
            defaulted.append("heel")
        for v in (shoulder, hip, heel, toe):
            v[1] = abs(v[1]) if v is shoulder or v is hip else 0.0      # left-right symmetric, feet in their plane
        waist = self.median("waist_height")
        if waist is None:
            waist = 0.039 * height_mm + lengths["shank"] + lengths["thigh"] - hip[2]
        face = None
        if len(self.face) >= MIN_SAMPLES:
            stack = np.array(self.face)
            counts = np.isfinite(stack[:, :, 0]).sum(axis=0)
            if (counts[:len(FACE)] >= MIN_SAMPLES).sum() >= 1:
                # Each point's median where it was seen often enough, else the template at the person's scale.
                face = np.full((len(HEAD_POINTS), 3), np.nan)        # the head and neck: only where seen
                face[:len(FACE)] = FACE_TEMPLATE_M * 1000.0 * float(np.median(self.face_scale))
                for j in np.flatnonzero(counts >= MIN_SAMPLES):
                    column = stack[:, j]
                    face[j] = np.median(column[np.isfinite(column[:, 0])], axis=0)
        if face is None:
            defaulted.append("face")
        neck_to_head = self.median("neck_to_head_in_head")
        # The head's neutral: the face template's (anatomical), or the calibration seconds' mean head posture
        # relative to the trunk (asked for, or without a face: the neck-to-head line then).
        # With a face, the head frame is the template's (anatomical); the calibration neutral is then taken by
        # MarkerlessBody from the frames the head is held still (``neutral``), not from these seconds' mean (the
        # patient may be nodding through them: the game's autopilot is, and a -23 degree neutral followed).
        neutral = np.eye(3)
        in_head = None
        if neck_to_head is None or face is None:
            head_neutral = "calibration"
            neck_to_head = head_centre
        else:
            in_head = _unit(np.asarray(neck_to_head, dtype=float))
            if head_neutral == "calibration":
                head_neutral = "still"
        spine_fraction = self.median("spine_fraction")
        corrections = self.samples.get("head_orientation", [])
        orientation = _mean_rotation(np.array(corrections)) if len(corrections) >= MIN_SAMPLES else None

        segments = []
        offsets = {"upper_torso": None, "lower_torso": np.zeros(3),
                   "head": np.array([0.0, 0.0, lengths["upper_torso"]])}
        ends = {"upper_torso": offsets["head"], "lower_torso": np.array([0.0, 0.0, -lengths["lower_torso"]]),
                "head": head_centre, "foot_l": toe, "foot_r": toe * [1.0, -1.0, 1.0]}
        for side, sign in (("l", 1.0), ("r", -1.0)):
            mirror = np.array([1.0, sign, 1.0])
            offsets[f"upper_arm_{side}"] = shoulder * mirror
            offsets[f"thigh_{side}"] = hip * mirror
            for name in ("forearm", "hand", "shank", "foot"):
                parent = PARENT[f"{name}_{side}"]
                assert parent is not None
                bone = LIMB_BONES[parent]
                offsets[f"{name}_{side}"] = np.array(bone[2]) * lengths[parent[:-2]]
            ends[f"hand_{side}"] = np.array(LIMB_BONES[f"hand_{side}"][2]) * lengths["hand"]
        for name in SEGMENTS:
            end = ends.get(name)
            child_end = np.asarray(end if end is not None else next(offsets[c] for c in SEGMENTS
                                                                      if PARENT[c] == name), dtype=float)
            segments.append(Segment(name, PARENT[name], offsets[name],
                                    [Marker(f"{name}_end", child_end)],
                                    float(np.linalg.norm(child_end))))
        pois = [PointOfInterest(f"heel_{s}", f"foot_{s}", heel * [1.0, m, 1.0]) for s, m in (("l", 1.0), ("r", -1.0))]
        skeleton = Skeleton(segments, pois, {
            "source": "markerless", "person": self.person_id, "frames": self.frames, "rate_hz": rate_hz,
            "height_m": round(height_mm / 1000, 4), "defaulted": defaulted, "head_neutral": head_neutral},
            "full_body", np.array([0.0, 0.0, float(waist)]))
        ensure_standard_pois(skeleton)
        extra = {"face": face, "neck_to_head": _unit(np.asarray(neck_to_head, dtype=float)),
                 "neck_to_head_in_head": in_head,
                 "spine_fraction": float(spine_fraction) if spine_fraction is not None else None,
                 "lengths": lengths, "head_orientation": orientation, "face_to_head": neutral.T,
                 "facing": self._facing(), "head_neutral": head_neutral}
        return skeleton, extra


# --- the body --------------------------------------------------------------------------------------------------
class MarkerlessBody:
    """One person's markerless body: calibrates their skeleton, then gives the movement signals every frame."""

    def __init__(self, rate_hz: float = 30.0, walking_direction: Any = None, floor_m: float = 0.0,
                 calibration_s: float = 2.0, min_confidence: float = MIN_CONFIDENCE,
                 head_neutral: str = "calibration", measure_confidence: float = MEASURE_CONFIDENCE) -> None:
        """``head_neutral``: "calibration" (the mean head posture relative to the trunk while the head rests near
        upright, as the marker tracker's neutral is its calibration pose: the patient looking ahead) or
        "anatomical" (the face template's: the Frankfurt plane level; detectors place face points differently, so
        this is off by the difference: 2.5 degrees of flexion for the simulated sensors' face, 8 with nose and eyes
        only); without face points the calibration seconds' neck-to-head line is neutral either way."""
        if head_neutral not in ("anatomical", "calibration"):
            raise ValueError(f"head_neutral must be 'anatomical' or 'calibration', not {head_neutral!r}")
        self.head_neutral = head_neutral
        self.measure_confidence = measure_confidence
        self.rate_hz = rate_hz
        self.walking_direction = walking_direction
        self.floor_mm = floor_m * 1000.0
        self.calibration_frames = max(MIN_SAMPLES, int(round(calibration_s * rate_hz)))
        self.min_confidence = min_confidence
        self.skeleton: Skeleton | None = None
        self.model: TrackingModel | None = None
        self.parameters: MovementParameters | None = None
        self._calibration: _Calibration | None = None
        self._extra: dict[str, Any] = {}
        self._person_id: int | None = None
        self._world = np.tile(np.eye(3), (len(SEGMENTS), 1, 1))
        self._relative = self._world.copy()
        self._last_seen_s: float | None = None
        self._last_spine: np.ndarray | None = None
        self._spine_fraction = 1 / 3
        self._confidence = np.zeros(len(JOINTS))
        self._sure = np.zeros(len(JOINTS))            # the share of recent frames a joint was good for measures
        self._oriented: set[str] = set()
        self.frames = 0
        self.skeletons_built = 0
        self.unseen_reaches = 0         # reaches not reported: the wrist was not seen all the way up
        self._wrist_unseen_s = {"left": -np.inf, "right": -np.inf}
        self.last_frame: TrackedFrame | None = None
        self._head_source = ""
        self._head_filter: np.ndarray | None = None      # the smoothed head-in-trunk rotation (template frame)
        self._head_filter_s = -np.inf
        self._head_slow = np.zeros(3)             # degrees (flexion-like y, lateral-like x, rotation z)
        self._head_angles = np.zeros(3)
        self._head_history: deque[np.ndarray] = deque(maxlen=max(2, int(round(HEAD_SPEED_S * rate_hz)) + 1))
        self._head_window: deque[np.ndarray] = deque(maxlen=max(4, int(round(HEAD_STILL_S * rate_hz))))
        self._head_raw_window: deque[np.ndarray] = deque(maxlen=self._head_window.maxlen)
        self._reset_neutral()

    def _reset_neutral(self) -> None:
        self._neutral_sum = np.zeros((3, 3))
        self.neutral_frames = 0
        self.neutral: np.ndarray | None = None          # head-in-trunk at rest (template frame), once known

    # --- what the joints support ------------------------------------------------------------------------------
    def recent_confidence(self) -> dict[str, float]:
        """Each joint's confidence averaged over the last second or so (for `supported_measures`)."""
        return {name: round(float(c), 3) for name, c in zip(JOINTS, self._confidence, strict=True)}

    def measures(self) -> dict[str, str | None]:
        """`supported_measures` for what this body has seen over the last second or so: a joint counts when it
        was good enough for measures (``measure_confidence``) in at least half the recent frames."""
        sure = {name: float(v) for name, v in zip(JOINTS, self._sure, strict=True)}
        out = self.supported_measures(sure, self._oriented)
        if self.neutral_pending:
            for axis in ("head.flexion", "head.lateral", "head.rotation"):
                out[axis] = out[axis] or NEUTRAL_PENDING
        return out

    @property
    def neutral_pending(self) -> bool:
        """True while the head's neutral is still to be taken (a face seen, the head not yet at rest)."""
        return self.head_neutral == "calibration" and self.neutral is None and (
            self.skeleton is None or self._extra.get("head_neutral") == "still")

    def supported_measures(self, confidence_by_joint: Mapping[str, float], oriented: Collection[str] = (),
                           threshold: float = 0.5) -> dict[str, str | None]:
        """For each of `MEASURES`: None when these joints (confidence >= ``threshold``; ``oriented``: joints
        with an orientation) support it, else the reason it is not available."""
        def seen(name: str) -> bool:
            return float(confidence_by_joint.get(name, 0.0)) >= threshold
        out: dict[str, str | None] = {}
        feet = [any(seen(f"{j}_{s}") for j in ("heel", "ankle")) for s in ("l", "r")]
        out["gait.speed_kmh"] = None if all(feet) else "no ankles or heels of both feet: walking speed needs them"
        arms = [seen(f"wrist_{s}") and seen(f"shoulder_{s}") for s in ("l", "r")]
        out["reach"] = None if any(arms) else "no wrist with its shoulder: reach height needs both"
        trunk = (seen("shoulder_l") and seen("shoulder_r")) and (seen("pelvis") or (seen("hip_l") and seen("hip_r")))
        out["trunk"] = None if trunk else "shoulders and hips (or pelvis) are needed for the trunk's posture"
        face = sum(seen(name) for name in FACE)
        swing = seen("head") and (seen("neck") or (seen("shoulder_l") and seen("shoulder_r")))
        bent = None if trunk and (face >= 3 or swing) else \
            "the head (face points or a head joint above the neck) and the trunk are needed"
        out["head.flexion"] = out["head.lateral"] = bent
        out["head.rotation"] = None if trunk and (face >= 3 or (face and swing) or "head" in oriented) else \
            "no face points (nose, eyes, ears) or head orientation: axial rotation cannot be measured"
        return out

    # --- the frame ------------------------------------------------------------------------------------------------
    def update(self, time_s: float, person: PersonPose | None) -> dict[str, Any]:
        """This frame's bus values for the person (None: nobody seen)."""
        self.frames += 1
        values: dict[str, Any] = {"mocap.tracking": False}
        self._confidence *= 0.97
        self._sure *= 0.97
        if person is None:
            return values
        joints = _Joints(person, self.min_confidence, self._spine_fraction)
        self._confidence += 0.03 * joints.confidence
        self._sure += 0.03 * (joints.confidence >= self.measure_confidence)
        if person.orientations_xyzw is not None:
            finite = np.isfinite(np.asarray(person.orientations_xyzw, dtype=float)).all(axis=1)
            self._oriented = {name for name, f in zip(JOINTS, finite, strict=True) if f}
        if self._person_id != person.person_id:
            if self._calibration is None or self._calibration.person_id != person.person_id:
                self._calibration = _Calibration(person.person_id)
            self._person_id = person.person_id
        if self.skeleton is not None:
            self._jumps(time_s, joints)
            self._gate(joints)
        upper, lower, feet, full = body_frames(joints)
        if upper is None:
            return values            # no trunk: no frame to hang the body on
        if self._calibration is not None:
            self._calibration.collect(joints, upper, lower, self.floor_mm)
            self._calibration.heads.append((time_s, upper, joints.e.copy(), joints.ok.copy(), joints.confidence))
            if self._calibration.frames >= self.calibration_frames:
                built = self._adopt(self._calibration)
                if built is not None:
                    values["mocap.skeleton"] = built
                    # The calibration seconds through the person's own face (the template's fit of a depth
                    # sensor's three face points alone turns ~10 degrees from it): their rests give the neutral.
                    for head_s, head_upper, e, ok, confidence in self._calibration.heads:
                        rotation = self._face_rotation(e, ok, confidence)
                        if rotation is not None:
                            self._track_head(head_s, head_upper.T @ rotation)
                self._calibration = None
        if self.skeleton is None:
            return values
        values.update(self._posture(time_s, joints, upper, lower, feet, full))
        return values

    def _adopt(self, calibration: _Calibration) -> dict[str, Any] | None:
        """Build the calibrated skeleton; keep the one we have when it is the same person's (same bones)."""
        skeleton, extra = calibration.skeleton(self.rate_hz, self.head_neutral)
        if self.skeleton is not None:
            old = self._extra["lengths"]
            difference = np.median([abs(extra["lengths"][k] - old[k]) / old[k] for k in old])
            if difference <= NEW_PERSON_DIFFERENCE:
                return None
        if self.skeleton is not None:
            self._reset_neutral()         # a different person: their own neutral
        self.skeleton, self._extra = skeleton, extra
        if self.neutral is not None:
            self._set_neutral(self.neutral)
        self.model = TrackingModel.from_skeleton(skeleton, "the markerless skeleton")
        if extra["spine_fraction"] is not None:
            self._spine_fraction = extra["spine_fraction"]
        self._reset_parameters()
        self._offsets = self.model.offset_mm.copy()
        self._prepare(extra["lengths"], skeleton.points_of_interest[0].position_mm)
        self.skeletons_built += 1
        return skeleton.to_dict()

    def _prepare(self, lengths: dict[str, float], heel_mm: np.ndarray) -> None:
        """Index arrays and reference vectors the per-frame posture reads (so it runs without Python loops)."""
        assert self.model is not None
        toe = self.model.marker_local_mm[SEG["foot_l"]]
        checks = [(INDEX[a], INDEX[b], lengths[name[:-2]]) for name, (a, b, _) in LIMB_BONES.items()]
        checks += [(INDEX[f"ankle_{s}"], INDEX[f"{j}_{s}"], float(np.linalg.norm(v)))
                   for s in ("l", "r") for j, v in (("heel", heel_mm), ("foot", toe))]
        self._check_a, self._check_b, length = (np.array(v) for v in zip(*checks, strict=True))
        self._check_tolerance = np.maximum(BONE_TOLERANCE * length, BONE_TOLERANCE_MM)
        self._check_length = length
        leaves = set(self._check_b.tolist()) - set(self._check_a.tolist())
        self._leaf = np.zeros(_J, dtype=bool)
        self._leaf[list(leaves)] = True
        limbs = [n for level in LEVELS for n in level]      # parents before children
        trunk = {"upper_arm": "upper_torso", "forearm": "upper_torso", "hand": "upper_torso",
                 "thigh": "lower_torso", "shank": "lower_torso"}
        self._limbs = (np.array([SEG[n] for n in limbs]), np.array([SEG[trunk[n[:-2]]] for n in limbs]),
                       np.array([INDEX[LIMB_BONES[n][0]] for n in limbs]),
                       np.array([INDEX[LIMB_BONES[n][1]] for n in limbs]),
                       np.array([LIMB_BONES[n][2] for n in limbs], dtype=float)[:, :, None])
        self._feet = np.array([SEG["foot_l"], SEG["foot_r"]])
        self._toe_direction = _unit(self.model.marker_local_mm[self._feet])
        self._proximal = np.array([EXTENDED[PROXIMAL[n]] for n in SEGMENTS])
        self._distal = np.array([EXTENDED[DISTAL[n]] for n in SEGMENTS])
        self._distal_label = np.array([INDEX[DISTAL[n]] for n in SEGMENTS])
        self._head_points = np.array([EXTENDED[n] for n in HEAD_POINTS])
        face = self._extra.get("face")
        self._head_known = np.zeros(len(HEAD_POINTS), dtype=bool) if face is None else np.isfinite(face[:, 0])
        self._joint_mm = np.full((_J, 3), np.nan)     # where each joint was last used, and when
        self._joint_s = np.full(_J, np.nan)
        self._jump_run = np.zeros(_J, dtype=int)

    def _reset_parameters(self) -> None:
        assert self.model is not None and self.skeleton is not None
        # Walking is measured along the given direction, else the way the person faced while calibrating (as the
        # marker tracker's is its calibration's forward).
        direction = self.walking_direction if self.walking_direction is not None else self._extra["facing"]
        self.parameters = MovementParameters(self.model, self.skeleton, direction, self.floor_mm,
                                             self.rate_hz, log_length=1000)

    def _jumps(self, time_s: float, joints: _Joints) -> None:
        """Drop joints that moved faster than a body can since they were last used (a detector's wrong pick);
        most of the body moving so is a new body (an identity swap) and is taken whole."""
        ok, p = joints.ok[:_J], joints.p
        step = p - self._joint_mm                    # NaN where a joint is not seen or was never used
        moved = np.sqrt(np.einsum("ij,ij->i", step, step)) - MAX_JOINT_SPEED_MM_S * (time_s - self._joint_s)
        jumped = (moved > JOINT_JUMP_MM) & (self._jump_run < JUMP_FRAMES)
        if jumped.any():
            known = int(np.count_nonzero(moved == moved))
            if jumped.sum() > 0.5 * max(1, known):
                jumped[:] = False
            joints.drop(np.flatnonzero(jumped))
        self._jump_run = np.where(jumped, self._jump_run + 1, 0)
        used = ok & ~jumped
        self._joint_mm[used] = p[used]
        self._joint_s[used] = time_s

    def _gate(self, joints: _Joints) -> None:
        """Drop joints whose bone is far off its calibrated length (a detector's jump or a swapped side): a joint
        when both its bones are off, an end joint when its one bone is off and the joint before it is trusted."""
        a, b, ok = self._check_a, self._check_b, joints.ok
        d = joints.p[b] - joints.p[a]
        both = ok[a] & ok[b]
        wrong = np.zeros(len(a), dtype=bool)
        wrong[both] = np.abs(np.sqrt(np.einsum("ij,ij->i", d[both], d[both])) - self._check_length[both]) \
            > self._check_tolerance[both]
        if not wrong.any():
            return
        off = np.bincount(a[wrong], minlength=_J) + np.bincount(b[wrong], minlength=_J)
        dropped = off >= 2
        end = b[wrong]
        blamed = end[self._leaf[end] & (off[end] == 1) & (off[a[wrong]] == 1)]
        dropped[blamed] = True
        joints.drop(np.flatnonzero(dropped))

    def _posture(self, time_s: float, joints: _Joints, upper: np.ndarray, lower: np.ndarray | None,
                 feet_measured: np.ndarray, full: np.ndarray) -> dict[str, Any]:
        assert self.model is not None and self.parameters is not None
        world, relative, e, ok = self._world, self._relative, joints.e, joints.ok
        ut, lt = SEG["upper_torso"], SEG["lower_torso"]
        measured = np.zeros(len(SEGMENTS), dtype=bool)
        world[ut] = upper
        measured[ut] = True
        if lower is not None:
            world[lt] = lower
            measured[lt] = True
        else:
            world[lt] = upper @ relative[lt]
        head_rotation = self._head(joints, world, measured)
        head_pending = False
        if head_rotation:
            # The face's (or the sensor's) head, relative to the trunk in the template's frame: smoothed, then
            # turned by the neutral; without one yet the avatar's head is the template's upright one and no head
            # angle is given.
            raw = upper.T @ world[SEG["head"]]
            smoothed = self._track_head(time_s, raw)
            if self._head_source == "orientation":
                smoothed = raw          # a sensor's head orientation is its own (smoothed) rigid estimate
            neutral = self.neutral if self._extra.get("head_neutral") == "still" else _I3
            head_pending = neutral is None
            world[SEG["head"]] = upper @ smoothed if neutral is None else upper @ smoothed @ neutral.T
        # Bones: the shortest swing of the trunk-carried T-pose direction onto the observed one (the joints give
        # a limb no twist of its own); a bone not seen keeps its last rotation relative to its parent.
        seg, trunk, proximal, distal, reference = self._limbs
        d = e[distal] - e[proximal]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        valid = ok[proximal] & ok[distal] & (length > 1.0)
        base = world[trunk]
        carried = (base @ reference)[:, :, 0]
        target = np.where(valid[:, None], d / np.where(valid, length, 1.0)[:, None], carried)
        world[seg] = _swing(carried, target) @ base
        measured[seg] = valid
        if not valid.all():
            parent = self.model.parent
            for k in seg[~valid]:
                world[k] = world[parent[k]] @ relative[k]
        # Feet: ankle, heel and toe give the whole rotation; ankle and toe a swing of the flat foot; else flat.
        a_ok, t_ok = ok[_ANKLES], ok[_TOES]
        flat = _yaw_only(world[lt])
        swung = ~full & a_ok & t_ok
        feet = np.where(full[:, None, None], feet_measured, flat)
        if swung.any():
            carried = (flat @ self._toe_direction[swung].T).T
            feet[swung] = _swing(carried, _unit(e[_TOES[swung]] - e[_ANKLES[swung]])) @ flat
        world[self._feet] = feet
        measured[self._feet] = full | swung
        self._relative = relative = self.model.relative_from_world(world)
        # Origins: each segment's proximal joint where it was seen, else carried from its parent.
        seen_origin = ok[self._proximal]
        origin = e[self._proximal].copy()
        status = np.where(measured, MEASURED, PREDICTED).astype(np.int8)
        if not seen_origin.all():
            parent = self.model.parent
            for k in np.flatnonzero(~seen_origin):        # parents come first
                p = int(parent[k])
                origin[k] = origin[p] + world[p] @ self._offsets[k]
            status[~seen_origin & measured] = INVERSE_KINEMATICS
        spine = origin[ut]
        reinitialised = False
        if self._last_seen_s is None or time_s - self._last_seen_s > LOST_RESET_S or (
                self._last_spine is not None and float(np.linalg.norm(spine - self._last_spine)) > JUMP_MM):
            if self._last_seen_s is not None:
                self._reset_parameters()          # no step, reach or head movement across the gap
            reinitialised = True
        self._last_seen_s, self._last_spine = time_s, spine.copy()
        # One virtual marker per segment at its distal end: seen where that joint was.
        markers = self.model.marker_positions(world, origin)
        observed = ok[self._distal]
        seen_points = e[self._distal[observed]]
        residual = float(np.sqrt(((markers[observed] - seen_points) ** 2).sum(axis=1).mean())) \
            if observed.any() else float("nan")
        markers[observed] = seen_points
        labels = np.where(observed, self._distal_label, -1)
        frame = TrackedFrame(world.copy(), origin, relative, status, labels, markers, observed, residual,
                             reinitialised, True)
        self.last_frame = frame
        sure = np.append(joints.confidence, (1.0, 1.0, 1.0)) >= self.measure_confidence
        measured_origin = np.where((seen_origin & sure[self._proximal])[:, None], origin, np.nan)
        head = joints.get("head")
        if head is not None and sure[INDEX["head"]]:
            # head.pos_m is the head's centre: the head joint itself (a Kinect's Head, MediaPipe's mid-ears),
            # wherever the detector puts the neck below it (MediaPipe's is between the shoulders).
            measured_origin[SEG["head"]] = head - world[SEG["head"]] @ _HEAD_CENTRE_MM
        for_parameters = TrackedFrame(frame.world, measured_origin, relative, status, labels, markers, observed,
                                      residual, reinitialised, True)
        values = self.parameters.update(time_s, for_parameters)
        out = {name: value for name, value in values.items() if _finite(value)}
        for side, k in (("left", SEG["hand_l"]), ("right", SEG["hand_r"])):
            if not np.isfinite(measured_origin[k, 0]):
                self._wrist_unseen_s[side] = time_s
            elif f"reach.{side}.peak_m" in out and self._wrist_unseen_s[side] >= self.parameters.reach_log[-1].start_s:
                # The wrist went unseen on the way up (above the sensor's view, say): its top is not known.
                self.unseen_reaches += 1
                out.pop(f"reach.{side}.peak_m")
                out.pop(f"reach.{side}.above_shoulder_m", None)
        if not measured[SEG["head"]] or head_pending:
            for key in [k for k in out if k.startswith("head.") and k != "head.pos_m"]:
                del out[key]
        elif not head_rotation:
            out.pop("head.rotation_deg", None)
            out.pop("head.rotation_dps", None)
            if out.get("head.movement", ("",))[0] == "rotation":
                del out["head.movement"]
        out["mocap.pose"] = pose_message(frame)
        return out

    def _track_head(self, time_s: float, raw: np.ndarray) -> np.ndarray:
        """Smooth the head-in-trunk rotation, each clinical axis on its own, and, while the head is still near
        upright, add it to the neutral; returns the smoothed rotation."""
        if self._head_filter is not None and time_s == self._head_filter_s:
            return self._head_filter
        dt = time_s - self._head_filter_s
        history = self._head_history
        angles = _yxz(raw)
        if self._head_filter is None or not 0 < dt <= LOST_RESET_S:
            self._head_angles, self._head_slow = angles.copy(), angles.copy()
            history.clear()
            self._head_window.clear()
            self._head_raw_window.clear()
        else:
            # How fast each axis turns, from the steadily smoothed angles over the last HEAD_SPEED_S (a frame's
            # step is mostly the face points' noise), opens that axis's cut-off: a nod lets no tilt noise through.
            self._head_slow += _alpha(HEAD_STILL_CUTOFF_HZ, dt) * _wrapped(angles - self._head_slow)
            drift_dps = np.abs(self._head_slow - history[0]) / (len(history) * dt) if history else np.zeros(3)
            # And how far the output trails the steadily smoothed angles (a step, or the end of a turn).
            gap_deg = np.abs(_wrapped(self._head_slow - self._head_angles))
            cutoff = (HEAD_MIN_CUTOFF_HZ + HEAD_CUTOFF_PER_DPS * np.maximum(0.0, drift_dps - HEAD_NOISE_DPS)
                      + HEAD_CUTOFF_PER_GAP_DEG * np.maximum(0.0, gap_deg - HEAD_NOISE_GAP_DEG))
            self._head_angles += 1.0 / (1.0 + 1.0 / (2 * np.pi * cutoff * dt)) * _wrapped(angles - self._head_angles)
        self._head_filter = _from_yxz(self._head_angles)
        self._head_filter_s = time_s
        history.append(self._head_slow.copy())
        window = self._head_window
        window.append(angles)
        self._head_raw_window.append(raw)
        if (self.head_neutral == "calibration" and self.neutral_frames < NEUTRAL_MAX_FRAMES
                and len(window) == window.maxlen and self._head_still()):
            # The window's middle frame: still before and after it (the end of a turn back is not neutral yet).
            self._neutral_sum += self._head_raw_window[len(self._head_raw_window) // 2]
            self.neutral_frames += 1
            if self.neutral_frames >= NEUTRAL_MIN_FRAMES:
                self._set_neutral(_mean_rotation(self._neutral_sum[None]))
        return self._head_filter

    def _head_still(self) -> bool:
        """The head at rest near upright over the last HEAD_STILL_S: the mean angles of the window's thirds
        differ by less than HEAD_STILL_DEG on every axis (a turn at 60 deg/s moves them 12 degrees apart; a single
        sensor's face noise, several degrees a frame, averages out) and lie within NEUTRAL_NEAR_DEG of upright."""
        window = np.array(self._head_window)
        third = len(window) // 3
        means = np.array([window[:third].mean(axis=0), window[third:-third].mean(axis=0),
                          window[-third:].mean(axis=0)])
        # Beyond what the frames' own scatter makes of the thirds' means (a single sensor's unfused face).
        scatter = np.sqrt(np.mean([window[:third].var(axis=0), window[third:-third].var(axis=0),
                                   window[-third:].var(axis=0)], axis=0))
        allowed = np.maximum(HEAD_STILL_DEG, HEAD_STILL_SIGMAS * scatter * np.sqrt(2.0 / third))
        if (means.max(axis=0) - means.min(axis=0) >= allowed).any():
            return False
        middle = means[1]
        if self.neutral is None:
            return bool(np.abs(middle).max() < NEUTRAL_NEAR_DEG)
        # Refined only by rests near the neutral found (a head held bent is not neutral).
        return bool(np.abs(_wrapped(middle - _yxz(self.neutral))).max() < NEUTRAL_REFINE_DEG)

    def _set_neutral(self, neutral: np.ndarray) -> None:
        first = self.neutral is None
        self.neutral = neutral
        in_head = self._extra.get("neck_to_head_in_head")
        if in_head is not None and self._extra.get("head_neutral") == "still":
            self._extra["neck_to_head"] = _unit(neutral @ in_head)
        if first and self.parameters is not None:
            self.parameters.head = HeadMovements(self.rate_hz)    # no movement measured from a made-up neutral

    def _face_rotation(self, e: np.ndarray, ok: np.ndarray, confidence: np.ndarray) -> np.ndarray | None:
        """The head's rotation fitted to the person's face (None: too few face points)."""
        face = self._extra.get("face")
        if face is None:
            return None
        seen = ok[self._head_points] & self._head_known
        faces = int(seen[:len(FACE)].sum())
        # Four face points span the head; fewer (a face tracker's nose and eyes, or a profile) are fitted
        # with the head-neck line (three of the five are never in a line; one needs that line).
        if faces >= 4:
            seen[len(FACE):] = False
        if not (faces >= 3 or (faces and seen[len(FACE):].all())):
            return None
        idx = self._head_points[seen]
        weight = np.append(confidence, (1.0, 1.0, 1.0))[idx]
        return _kabsch(face[seen], e[idx], np.maximum(weight, 0.1))[0]

    def _head(self, joints: _Joints, world: np.ndarray, measured: np.ndarray) -> bool:
        """The head's rotation: from the face (True: axial rotation measured), else the neck-to-head swing."""
        k = SEG["head"]
        upper = world[SEG["upper_torso"]]
        face = self._extra.get("face")
        rotation = self._face_rotation(joints.e, joints.ok, joints.confidence)
        if rotation is not None:
            world[k] = rotation @ self._extra["face_to_head"]
            measured[k] = True
            self._head_source = "face"
            return True
        correction = self._extra.get("head_orientation")
        if joints.head_orientation is not None and correction is not None:
            world[k] = joints.head_orientation @ correction
            measured[k] = True
            self._head_source = "orientation"
            return True
        neck, head = joints.get("neck"), joints.get("head")
        if neck is not None and head is not None and float((head - neck) @ (head - neck)) > 400.0:
            # Swing the held head (its last twist from the face) or, never having seen a face, the trunk (no
            # twist at all) so that its neck-to-head line lies on the observed one.
            base = upper if face is None else upper @ self._relative[k]
            reference = base @ self._extra["neck_to_head"]
            world[k] = _swing(reference[None], _unit(head - neck)[None])[0] @ base
            measured[k] = True
            return False
        world[k] = upper @ self._relative[k]
        return False


def _alpha(cutoff_hz: float, dt_s: float) -> float:
    """The smoothing factor of a first-order low-pass at ``cutoff_hz`` for a step of ``dt_s``."""
    return 1.0 / (1.0 + 1.0 / (2 * np.pi * cutoff_hz * dt_s))


def _finite(value: Any) -> bool:
    """False for a number or a position with a NaN in it (a point that was not seen this frame)."""
    if isinstance(value, float):
        return value == value
    if isinstance(value, tuple) and len(value) == 3 and isinstance(value[0], float):
        return value[0] == value[0] and value[1] == value[1] and value[2] == value[2]
    return True


def pose_message(frame: TrackedFrame) -> dict[str, Any]:
    """The posture for the avatar, as `input_plugins.plugins.tracking.pose_message`: the root's position (m, lab
    axes) and every segment's joint rotation as a quaternion (x, y, z, w) in lab axes, plain lists."""
    quats = np.round(_quaternions(frame.relative), 6).tolist()
    return {"root_m": np.round(frame.origin_mm[0] / 1000, 5).tolist(),
            "joints": dict(zip(SEGMENTS, quats, strict=True))}
