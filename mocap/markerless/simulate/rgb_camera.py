"""A simulated calibrated RGB camera with a 2D pose detector: keypoints in pixels with confidences, per person.

The camera is a `mocap.optical.cameras.Camera` (OpenCV conventions: ``x_cam = R @ X + t`` with X in **mm**, K in
px, lens distortion; pixel (0, 0) the centre of the top-left pixel), so a triangulation (Pose2Sim-style DLT) uses
exactly what a real calibration file gives. `camera_looking_at` makes one from a position and a target in metres.

`SimulatedRgbCamera.observe(time_s, people_truth)` gives an `RgbFrame`: for every person whose torso is in the
image, `Keypoints2D` — the canonical joints' distorted pixel positions (J, 2) and confidences (J,):

- **noise** of a 2D detector: Gaussian, with a standard deviation of ``noise_fraction`` of the person's height in
  the image (detectors err in proportion to the person's size: about 1 % of it for MediaPipe/HRNet-class models on
  clean images, the spread COCO's keypoint sigmas describe), times a per-joint factor (face points tighter, hips
  looser: the COCO sigmas' order);
- **confidence**: ``visible_confidence`` ± a little for a visible joint; a joint hidden behind the body or another
  person (`mocap.markerless.simulate.occlusion`) is still guessed, as detectors do, with ``hidden_confidence``
  and three times the error; outside the image: NaN and 0;
- **joint set**: ``"mediapipe"`` (all canonical joints but ``spine_mid``, as MediaPipe Pose fills them) or
  ``"coco"`` (COCO-17's face points, shoulders to wrists, hips to ankles, and the pelvis, neck and head
  `mocap.markerless.joints.from_coco17` derives from them);
- **ids**: the camera's own per-person track ids (a person who leaves the image comes back with a new one; ids do
  not match across cameras — associating them is the fuser's work). `truth_id` maps back for scoring.

>>> import numpy as np
>>> from mocap.markerless.simulate.world import LabPatient, World
>>> world = World([LabPatient(0, seed=23, position_m=(2.5, 0.0), heading_deg=180.0)])
>>> camera = SimulatedRgbCamera(camera_looking_at("rgb_1", (0.0, 0.3, 1.3), (2.5, 0.0, 1.0)), seed=2)
>>> frame = camera.observe(0.0, world.truth(0.0))
>>> person = frame.people[0]
>>> person.keypoints_px.shape, person.person_id
((27, 2), 1)
>>> exact = camera.camera.project(world.truth(0.0)[0] * 1000.0)
>>> bool(np.nanmedian(np.linalg.norm(person.keypoints_px - exact, axis=1)) < 10.0)      # a few pixels off
True
>>> bool(np.isnan(person.keypoints_px[1]).all()), float(person.confidence[1])            # spine_mid: not given
(True, 0.0)
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS, from_coco17, from_mediapipe
from mocap.markerless.simulate.occlusion import FACE, body_capsules, facing_away
from mocap.optical.cameras import Camera, look_at

J = len(JOINTS)
CORE = np.array([INDEX["pelvis"], INDEX["neck"]])
_FACTOR = {name: 1.0 for name in JOINTS}
_FACTOR.update({n: 0.5 for n in ("nose", "eye_l", "eye_r")})
_FACTOR.update({"ear_l": 0.7, "ear_r": 0.7, "pelvis": 1.3, "hip_l": 1.5, "hip_r": 1.5})
JOINT_FACTOR = np.array([_FACTOR[n] for n in JOINTS])
HIDDEN_ERROR_FACTOR = 3.0


def _given(convert: Any, size: int) -> np.ndarray:
    """The canonical joints a detector's set fills (through the lead's mappings, so both agree)."""
    return np.asarray(convert(np.zeros((size, 3)), np.ones(size))[1] > 0)


JOINT_SETS = {"mediapipe": _given(from_mediapipe, 33), "coco": _given(from_coco17, 17)}


def camera_looking_at(name: str, position_m: Sequence[float] | np.ndarray, target_m: Sequence[float] | np.ndarray,
                      width: int = 1280, height: int = 720, hfov_deg: float = 70.0) -> Camera:
    """A distortion-free `Camera` at ``position_m`` looking at ``target_m`` (lab metres; the camera in mm)."""
    focal = width / 2 / np.tan(np.radians(hfov_deg) / 2)
    K = np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
    R, t = look_at(np.asarray(position_m, dtype=float) * 1000.0, np.asarray(target_m, dtype=float) * 1000.0)
    return Camera(name, width, height, K, np.zeros(5), R, t)


@dataclass
class Keypoints2D:
    person_id: int                   # this camera's track id
    keypoints_px: np.ndarray         # (J, 2) distorted pixels, NaN where not given
    confidence: np.ndarray           # (J,) 0..1


@dataclass
class RgbFrame:
    camera: str
    time_s: float
    frame: int
    people: list[Keypoints2D] = field(default_factory=list)

    def to_wire(self) -> dict[str, Any]:
        """Plain lists (NaN as None), joint names included."""
        return {"camera": self.camera, "time_s": self.time_s, "frame": self.frame, "joints": list(JOINTS),
                "people": [{"id": p.person_id,
                            "keypoints_px": [None if not np.isfinite(v) else round(float(v), 3)
                                             for v in p.keypoints_px.ravel()],
                            "confidence": [round(float(c), 4) for c in p.confidence]} for p in self.people]}


class SimulatedRgbCamera:
    """A calibrated camera and a 2D pose detector (see the module docstring)."""

    def __init__(self, camera: Camera, seed: int = 0, noise_fraction: float = 0.01, joint_set: str = "mediapipe",
                 visible_confidence: float = 0.9, hidden_confidence: float = 0.3) -> None:
        if joint_set not in JOINT_SETS:
            raise ValueError(f"camera {camera.name}: joint_set must be one of {sorted(JOINT_SETS)}, got {joint_set!r}")
        self.camera, self.seed = camera, int(seed)
        self.noise_fraction = float(noise_fraction)
        self.joint_set = joint_set
        self.visible_confidence, self.hidden_confidence = float(visible_confidence), float(hidden_confidence)
        self._given = JOINT_SETS[joint_set]
        self._centre_m = camera.centre_mm / 1000.0
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng([self.seed, 22])
        self._tracks: dict[int, int] = {}           # world person -> this camera's id
        self._next_id = 1
        self._frame = 0

    @property
    def name(self) -> str:
        return self.camera.name

    def truth_id(self, track_id: int) -> int | None:
        """The world's person a track id follows (for scoring)."""
        for person, track in self._tracks.items():
            if track == track_id:
                return person
        return None

    def observe(self, time_s: float, people_truth: Mapping[int, np.ndarray]) -> RgbFrame:
        self._frame += 1
        ids = sorted(people_truth)
        frame = RgbFrame(self.camera.name, float(time_s), self._frame)
        if not ids:
            self._tracks.clear()
            return frame
        truth = np.stack([np.asarray(people_truth[i], dtype=float).reshape(J, 3) for i in ids])
        count = len(ids)
        flat = truth.reshape(-1, 3)
        finite = np.isfinite(flat).all(axis=1)
        px = self.camera.project(np.where(finite[:, None], flat, np.nan) * 1000.0)
        in_image = self.camera.in_view(px) & finite
        # Occlusion in a frame looking along the optical axis (x forward for the capsule test).
        rotation = self.camera.R.T @ np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
        local = (np.where(finite[:, None], flat, 0.0) - self._centre_m) @ rotation
        owner = np.repeat(np.arange(count), J)
        joint = np.tile(np.arange(J), count)
        hidden = np.zeros(len(flat), dtype=bool)
        if in_image.any():
            capsules = body_capsules(local.reshape(count, J, 3))
            hidden[in_image] = capsules.hidden_by(local[in_image], owner[in_image], joint[in_image])[0]
            face = in_image & np.isin(joint, FACE)
            if face.any():
                hidden[face] |= facing_away(self._centre_m, flat[face], truth[:, INDEX["head"]][owner[face]])
        g = self._rng.standard_normal((count, J, 2))
        jitter = self._rng.uniform(-0.05, 0.05, (count, J))
        in2, hid2 = in_image.reshape(count, J), hidden.reshape(count, J)
        px2 = px.reshape(count, J, 2)
        for p, person_id in enumerate(ids):
            if not in2[p, CORE].all():
                self._tracks.pop(person_id, None)        # out of the picture: a new id when it comes back
                continue
            if person_id not in self._tracks:
                self._tracks[person_id] = self._next_id
                self._next_id += 1
            rows = px2[p][np.isfinite(px2[p]).all(axis=1)]
            height_px = float(np.ptp(rows[:, 1])) if len(rows) > 1 else 0.0
            sd = self.noise_fraction * max(height_px, 20.0) * JOINT_FACTOR
            sd = np.where(hid2[p], sd * HIDDEN_ERROR_FACTOR, sd)
            keypoints = px2[p] + g[p] * sd[:, None]
            confidence = np.where(hid2[p], self.hidden_confidence, self.visible_confidence) + jitter[p]
            shown = in2[p] & self._given
            confidence = np.where(shown, np.clip(confidence, 0.0, 1.0), 0.0)
            keypoints[~shown] = np.nan
            frame.people.append(Keypoints2D(self._tracks[person_id], keypoints, confidence))
        return frame
