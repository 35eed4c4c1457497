"""Kinect v2 skeleton files (KERAAL's format) read and replayed as pose messages in the lab.

A file has one row per frame and 25 joints × 7 numbers per row: ``x y z qx qy qz qw`` (metres, quaternion) in
the Kinect SDK's joint order (`mocap.markerless.joints.KINECT_V2_25`: SpineBase, SpineMid, Neck, Head,
ShoulderLeft, ...). The frame rate is not stored: Kinect v2 delivers 30 Hz (`KINECT_RATE_HZ`). A joint the sensor
did not give is all zeros (its quaternion is zero for the end joints: Head, the feet, hand tips and thumbs, which
have no orientation); such a joint is "not seen" (NaN, confidence 0). The files store no tracking state, so every
joint with a position gets confidence 1.

Kinect camera space (the SDK's ``CameraSpacePoint``; checked on KERAAL's files, where the person faces the sensor
and their right shoulder has the larger x): origin at the depth camera, **x to the sensor's left** (the right of a
person facing it), **y up** (tilted with the sensor), **z away from the sensor** along its optical axis; right
handed. `camera_to_lab` maps it into the lab (x forward, y left, z up, floor at 0) for a sensor standing at
``position_m`` with its optical axis at ``yaw_deg`` (0: looking along +x; 180: facing a patient who faces +x) and
``pitch_deg`` (positive: tilted up). `auto_placement` guesses that placement from the recording itself when the
sensor's pose was not measured: the sensor level, the person's pelvis over the lab's origin, the feet on the floor.

>>> import io, numpy as np
>>> row = np.zeros((25, 7))
>>> row[:, :3] = [0.3, -0.5, 3.0]                          # every joint at one point 3 m in front of the sensor
>>> row[0, 3:] = [0.0, 0.0, 0.0, 1.0]
>>> recording = read_kinect_file(io.StringIO(" ".join(f"{v:.6f}" for v in row.ravel()) + "\\n"), name="demo")
>>> recording.frames, recording.rate_hz
(1, 30.0)
>>> message = recording.message(0, cell="kinect", camera_to_lab=camera_to_lab((3.0, 0.0, 1.0), yaw_deg=180.0))
>>> pelvis, confidence = message.people[0].joint("pelvis")
>>> pelvis.round(3).tolist(), confidence                   # 3 m in front of the sensor = the lab's x = 0
([0.0, -0.3, 0.5], 1.0)
>>> read_kinect_file(io.StringIO("1 2 3\\n"), name="short.txt")
Traceback (most recent call last):
...
mocap.markerless.kinect_file.KinectFileError: short.txt: line 1: 3 numbers, a Kinect v2 row has 175 (25 joints × x y \
z qx qy qz qw); fix: give one frame per line, 175 numbers separated by spaces
"""
from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.markerless.joints import JOINTS, KINECT_V2_25, from_kinect_v2
from mocap.markerless.pose import PersonPose, PoseMessage

KINECT_RATE_HZ = 30.0
VALUES_PER_JOINT = 7               # x y z qx qy qz qw
ROW_VALUES = len(KINECT_V2_25) * VALUES_PER_JOINT
FOOT_JOINT_HEIGHT_M = 0.04         # the SDK's FootLeft/Right sit on the forefoot, a few cm above the floor
_CANONICAL_FROM_KINECT = np.asarray(from_kinect_v2(np.column_stack([np.arange(25.0), np.zeros((25, 2))]),
                                                   np.ones(25))[0][:, 0])   # canonical joint -> Kinect index (NaN)


class KinectFileError(ValueError):
    """A Kinect file we cannot use; the text names the file, the line and the fix."""


@dataclass
class KinectRecording:
    """A whole file, in Kinect camera space (see the module docstring)."""
    name: str
    positions_m: np.ndarray            # (F, 25, 3), NaN where not given
    orientations_xyzw: np.ndarray      # (F, 25, 4), NaN where not given
    rate_hz: float = KINECT_RATE_HZ

    @property
    def frames(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def duration_s(self) -> float:
        return self.frames / self.rate_hz

    @property
    def seen(self) -> np.ndarray:
        """(F, 25) bool: the joints the file gives a position for."""
        return np.asarray(np.isfinite(self.positions_m).all(axis=2))

    def canonical(self, frame: int, camera_to_lab: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame ``frame`` in canonical joints: positions (J, 3) m, confidence (J,), orientations (J, 4) xyzw, in
        the lab when ``camera_to_lab`` (4×4) is given, else in camera space."""
        if not 0 <= frame < self.frames:
            raise IndexError(f"{self.name}: frame {frame} of {self.frames}")
        xyz = self.positions_m[frame]
        seen = np.isfinite(xyz).all(axis=1)
        positions, confidence = from_kinect_v2(np.where(seen[:, None], xyz, 0.0), seen.astype(float))
        orientations = np.full((len(JOINTS), 4), np.nan)
        mapped = np.isfinite(_CANONICAL_FROM_KINECT)
        orientations[mapped] = self.orientations_xyzw[frame][_CANONICAL_FROM_KINECT[mapped].astype(int)]
        orientations[confidence <= 0] = np.nan
        if camera_to_lab is not None:
            transform = _transform(camera_to_lab)
            positions = positions @ transform[:3, :3].T + transform[:3, 3]
            have = np.isfinite(orientations).all(axis=1)
            if have.any():
                lab = Rotation.from_matrix(transform[:3, :3]) * Rotation.from_quat(orientations[have])
                orientations[have] = lab.as_quat()
        return positions, confidence, orientations

    def message(self, frame: int, cell: str = "kinect", camera_to_lab: np.ndarray | None = None,
                time_s: float | None = None, person_id: int = 0) -> PoseMessage:
        """Frame ``frame`` as a `PoseMessage` (at ``frame / rate_hz`` unless ``time_s`` is given); a frame with no
        joint at all says "nobody" (no people)."""
        positions, confidence, orientations = self.canonical(frame, camera_to_lab)
        when = frame / self.rate_hz if time_s is None else float(time_s)
        people = [PersonPose(person_id, positions, confidence, orientations)] if confidence.any() else []
        return PoseMessage(cell, when, int(frame), people)

    def messages(self, cell: str = "kinect", camera_to_lab: np.ndarray | None = None,
                 start_s: float = 0.0) -> Iterator[PoseMessage]:
        """Every frame as a `PoseMessage`, at ``start_s + frame / rate_hz``."""
        for frame in range(self.frames):
            yield self.message(frame, cell, camera_to_lab, start_s + frame / self.rate_hz)

    def frame_at(self, time_s: float, loop: bool = True) -> int | None:
        """The frame shown at ``time_s`` after the start (None past the end without ``loop``)."""
        frame = int(math.floor(time_s * self.rate_hz + 1e-9))
        if loop:
            return frame % self.frames
        return frame if 0 <= frame < self.frames else None


def read_kinect_file(source: Path | str | IO[str], name: str | None = None,
                     rate_hz: float = KINECT_RATE_HZ) -> KinectRecording:
    """A Kinect v2 skeleton file (path or open text). Bad rows raise `KinectFileError` with the line and the fix;
    a value that is empty, ``nan`` or not a number leaves that joint not seen (it never stops the file)."""
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        raise KinectFileError(f"{name or source}: rate_hz {rate_hz!r}; fix: give the frame rate, 30 for Kinect v2")
    if isinstance(source, str | Path):
        path = Path(source)
        label = name or str(path)
        if not path.is_file():
            raise KinectFileError(f"{label}: no such file; fix: give a Kinect v2 skeleton file (KERAAL's "
                                  "G*-Kinect-*.txt: one frame per line)")
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError as error:
            raise KinectFileError(f"{label}: cannot be read ({error}); fix: check the file's permissions") from None
    else:
        label = name or str(getattr(source, "name", "kinect file"))
        text = source.read()
    rows: list[np.ndarray] = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = stripped.replace(",", " ").split()
        if len(fields) != ROW_VALUES:
            raise KinectFileError(f"{label}: line {number}: {len(fields)} numbers, a Kinect v2 row has {ROW_VALUES} "
                                  f"(25 joints × x y z qx qy qz qw); fix: give one frame per line, {ROW_VALUES} "
                                  "numbers separated by spaces")
        rows.append(np.array([_number(f) for f in fields], dtype=float))
    if not rows:
        raise KinectFileError(f"{label}: no frames; fix: give a Kinect v2 skeleton file with one frame per line")
    data = np.stack(rows).reshape(len(rows), len(KINECT_V2_25), VALUES_PER_JOINT)
    positions = data[:, :, :3].copy()
    quaternions = data[:, :, 3:].copy()
    # Not given: all zeros (the SDK's untracked joint) or any value unusable.
    absent = ~np.isfinite(positions).all(axis=2) | (np.abs(positions).sum(axis=2) == 0.0)
    positions[absent] = np.nan
    norms = np.linalg.norm(np.nan_to_num(quaternions, nan=0.0), axis=2)
    no_rotation = absent | ~np.isfinite(quaternions).all(axis=2) | (norms < 0.5)
    quaternions[no_rotation] = np.nan
    quaternions[~no_rotation] /= norms[~no_rotation][:, None]
    return KinectRecording(label, positions, quaternions, float(rate_hz))


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def camera_to_lab(position_m: Sequence[float] | np.ndarray = (3.0, 0.0, 1.0), yaw_deg: float = 180.0,
                  pitch_deg: float = 0.0) -> np.ndarray:
    """The 4×4 transform Kinect camera space -> lab (m) of a sensor at ``position_m`` (lab), optical axis at
    ``yaw_deg`` about the lab's z (0: along +x) and ``pitch_deg`` up, not rolled.

    >>> T = camera_to_lab((3.0, 0.0, 1.0), yaw_deg=180.0)
    >>> (T @ [0.0, 0.0, 3.0, 1.0]).round(6).tolist()      # 3 m along the optical axis: the lab's origin, 1 m up
    [0.0, 0.0, 1.0, 1.0]
    >>> (T[:3, :3] @ [1.0, 0.0, 0.0]).round(6).tolist()   # the sensor's left is the facing patient's right (-y)
    [0.0, -1.0, 0.0]
    """
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    forward = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    up = np.array([-math.sin(pitch) * math.cos(yaw), -math.sin(pitch) * math.sin(yaw), math.cos(pitch)])
    left = np.cross(up, forward)                 # the sensor's x: y × z = x in its right-handed frame
    transform = np.eye(4)
    rotation = np.column_stack([left, up, forward])
    transform[:3, :3] = np.where(np.abs(rotation) < 1e-15, 0.0, rotation)     # cos(180°) leaves -1e-16s
    transform[:3, 3] = np.asarray(position_m, dtype=float).reshape(3)
    return transform + 0.0


def auto_placement(recording: KinectRecording, yaw_deg: float = 180.0) -> np.ndarray:
    """`camera_to_lab` guessed from the recording: the sensor level (pitch 0) at ``yaw_deg``, the person's median
    pelvis over the lab's origin, the feet (the 5th percentile of the foot joints' height) on the floor.

    Use a measured placement (or `mocap.markerless.keraal`'s fit against an optical system) when there is one: a
    tilted sensor makes the floor slope in this guess."""
    kinect = {name: k for k, name in enumerate(KINECT_V2_25)}
    pelvis = recording.positions_m[:, kinect["SpineBase"]]
    feet = recording.positions_m[:, [kinect["FootLeft"], kinect["FootRight"]], 1].ravel()
    if not np.isfinite(pelvis).all(axis=1).any():
        raise KinectFileError(f"{recording.name}: no frame has the SpineBase joint; fix: give the sensor's placement "
                              "(camera_to_lab) yourself")
    rotation = camera_to_lab((0.0, 0.0, 0.0), yaw_deg)[:3, :3]
    pelvis_lab = rotation @ np.nanmedian(pelvis, axis=0)
    finite_feet = feet[np.isfinite(feet)]
    floor_y = float(np.percentile(finite_feet, 5)) - FOOT_JOINT_HEIGHT_M if finite_feet.size else \
        float(np.nanmedian(pelvis[:, 1])) - 0.9          # no feet: a standing pelvis is about 0.9 m up
    return camera_to_lab((-pelvis_lab[0], -pelvis_lab[1], -floor_y), yaw_deg)


def _transform(value: np.ndarray) -> np.ndarray:
    transform = np.asarray(value, dtype=float)
    if transform.shape != (4, 4) or not np.isfinite(transform).all():
        raise KinectFileError(f"camera_to_lab: shape {transform.shape}; fix: give a 4×4 rigid transform (camera m "
                              "-> lab m), e.g. kinect_file.camera_to_lab(position_m, yaw_deg, pitch_deg)")
    return transform
