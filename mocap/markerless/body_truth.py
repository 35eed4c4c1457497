"""The simulated subject's canonical markerless joints: the ground truth `MarkerlessBody` is tested against.

`SimulatedJoints` poses a `mocap.simulate.live.LiveSubject` (the simulated patient as the game drives it: treadmill
speed, arm elevations, head angles) and reads off the canonical `JOINTS` in metres, lab axes: every segment's
proximal joint (pelvis = the lower torso's, spine_mid = the waist, neck = the head's joint, shoulders, elbows,
wrists, hips, knees, ankles), the distal ends (hands, toes), the heel the simulator stands on and the face points
(`mocap.markerless.body.FACE_TEMPLATE_M` scaled to the subject, around the head's centre). Optional Gaussian noise
per joint (``face_noise_m`` for the face points, which detectors find more precisely than joint centres), joints
dropped at random (confidence 0), the subject placed anywhere in the lab with a heading, and optionally the head's
orientation as a depth sensor's SDK gives one (in the sensor's own bone convention, `SENSOR_HEAD_FRAME`).

>>> person = SimulatedJoints.from_seed(3)
>>> pose = person.pose(person.state(speed_kmh=3.0))
>>> bool(min(pose.joint("heel_l")[0][2], pose.joint("heel_r")[0][2]) < 0.02)     # a heel on the floor
True
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.markerless.body import FACE, FACE_TEMPLATE_M
from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose
from mocap.simulate.body import ANKLE_HEIGHT
from mocap.simulate.live import BodyState, LiveSubject
from mocap.simulate.motion import pose, stride_frequency_hz

HEAD_CENTRE = 0.065        # the head's centre (between the ears) above the neck joint, fraction of height
HAND_END = 0.5             # the hand point (the knuckles) halfway along the simulator's hand
# A sensor's head frame is not ours (Kinect's bones run along their y axis): the orientation it reports is the
# head's rotation times this constant, which calibration has to find.
SENSOR_HEAD_FRAME = Rotation.from_euler("xyz", [90.0, 0.0, 90.0], degrees=True)


class SimulatedJoints:
    def __init__(self, subject: LiveSubject, position_m: tuple[float, float] = (0.0, 0.0), heading_deg: float = 0.0,
                 noise_m: float = 0.0, dropout: float = 0.0, seed: int = 0, face_noise_m: float | None = None,
                 head_orientation: bool = False, face_shift_m: np.ndarray | None = None) -> None:
        self.subject = subject
        self.offset_m = np.array([position_m[0], position_m[1], 0.0])
        self.turn = Rotation.from_euler("z", heading_deg, degrees=True)
        self.noise_m, self.dropout = noise_m, dropout
        self.face_noise_m = noise_m if face_noise_m is None else face_noise_m
        self.head_orientation = head_orientation
        # A face unlike the template (a detector whose ear or nose points sit elsewhere): (5, 3) shifts, m.
        self.face_shift_m = np.zeros((len(FACE), 3)) if face_shift_m is None else np.asarray(face_shift_m, float)
        self.head_rotation = Rotation.identity()        # the last `truth` frame's head rotation (lab axes)
        self.rng = np.random.default_rng(seed)
        self.person_id = 1

    @classmethod
    def from_seed(cls, seed: int, **options: float | bool | tuple[float, float] | np.ndarray | None
                  ) -> SimulatedJoints:
        return cls(LiveSubject.from_seed(seed), seed=seed, **options)  # type: ignore[arg-type]

    @staticmethod
    def state(speed_kmh: float = 0.0, elevation_left_deg: float = 0.0, elevation_right_deg: float = 0.0,
              flexion_deg: float = 0.0, lateral_deg: float = 0.0, rotation_deg: float = 0.0) -> BodyState:
        return BodyState(speed_kmh, {"left": elevation_left_deg, "right": elevation_right_deg},
                         {"flexion": flexion_deg, "lateral": lateral_deg, "rotation": rotation_deg})

    def truth(self, state: BodyState, dt_s: float = 1 / 30) -> np.ndarray:
        """(J, 3) exact joints (m, lab axes) for ``state``; the walking phase advances by ``dt_s``."""
        subject, body = self.subject, self.subject.body
        if state.speed_kmh > 0.1:
            subject.phase = (subject.phase + dt_s * stride_frequency_hz(state.speed_kmh)) % 1.0
        centres, rotations = pose(body, subject.motion(state))
        c = centres[0]
        r = [rot.as_matrix()[0] for rot in rotations]
        h = body.height_m
        out = np.full((len(JOINTS), 3), np.nan)

        def put(name: str, point: np.ndarray) -> None:
            out[INDEX[name]] = point

        def at(segment: str) -> np.ndarray:
            return np.asarray(c[body.index(segment)])

        put("pelvis", at("lower_torso"))
        put("spine_mid", at("upper_torso"))
        put("neck", at("head"))
        head = body.index("head")
        self.head_rotation = self.turn * rotations[head][0]
        centre = c[head] + r[head] @ np.array([0.0, 0.0, HEAD_CENTRE * h])
        put("head", centre)
        for name, local in zip(FACE, FACE_TEMPLATE_M * h / 1.75 + self.face_shift_m, strict=True):
            put(name, centre + r[head] @ local)
        for s in ("l", "r"):
            put(f"shoulder_{s}", at(f"upper_arm_{s}"))
            put(f"elbow_{s}", at(f"forearm_{s}"))
            put(f"wrist_{s}", at(f"hand_{s}"))
            hand = body.index(f"hand_{s}")
            put(f"hand_{s}", c[hand] + r[hand] @ (HAND_END * body.segments[hand].bone_m))
            put(f"hip_{s}", at(f"thigh_{s}"))
            put(f"knee_{s}", at(f"shank_{s}"))
            put(f"ankle_{s}", at(f"foot_{s}"))
            foot = body.index(f"foot_{s}")
            put(f"heel_{s}", c[foot] + r[foot] @ (np.array([-0.025, 0.0, -ANKLE_HEIGHT]) * h))
            put(f"foot_{s}", c[foot] + r[foot] @ body.segments[foot].bone_m)
        return np.asarray(self.turn.apply(out) + self.offset_m)

    def pose(self, state: BodyState, dt_s: float = 1 / 30, missing: tuple[str, ...] = ()) -> PersonPose:
        """A `PersonPose` of the joints with this object's noise and dropout; ``missing`` joints are never seen."""
        return self.observe(self.truth(state, dt_s), missing)

    def observe(self, exact_m: np.ndarray, missing: tuple[str, ...] = ()) -> PersonPose:
        """`pose` for joints already made by `truth` (its head rotation too)."""
        positions = np.array(exact_m, dtype=float)
        confidence = np.ones(len(JOINTS))
        if self.noise_m > 0 or self.face_noise_m > 0:
            scale = np.full((len(JOINTS), 1), self.noise_m)
            scale[[INDEX[name] for name in FACE]] = self.face_noise_m
            positions = positions + self.rng.normal(size=positions.shape) * scale
        lost = self.rng.random(len(JOINTS)) < self.dropout
        for name in missing:
            lost[INDEX[name]] = True
        positions[lost] = np.nan
        confidence[lost] = 0.0
        orientations = None
        if self.head_orientation:
            orientations = np.full((len(JOINTS), 4), np.nan)
            if not lost[INDEX["head"]]:
                orientations[INDEX["head"]] = (self.head_rotation * SENSOR_HEAD_FRAME).as_quat()
        return PersonPose(self.person_id, positions, confidence, orientations)
