"""A simulated depth sensor with a skeleton tracker (Kinect v2 + its SDK, or OpenNI/NiTE): what a cell reports.

`SimulatedDepthSensor.observe(time_s, people_truth)` turns the world's truth (``{person_id: (J, 3)}`` m, lab axes,
from `mocap.markerless.simulate.world.World.truth`) into the `PoseMessage` the sensor's tracker would give: the
joints of each person it tracks, in lab axes (the cell's extrinsics applied, ``frame="lab"``) or in the sensor's own
frame (``frame="sensor"``: x along the optical axis, y to the sensor's left, z up; what an extrinsic calibration
works from).

What it models, and the figures it uses:

- **Field of view and range** of the Kinect v2 depth camera: 70.6° × 60°, 0.5–4.5 m (Microsoft's specification;
  the body tracker's range). A sensor's pose: position, yaw (0 looks along lab +x, 90 along +y) and pitch
  (positive tilts it down; 5.4.4.2 found level sensors best).
- **Users lost at the frustum edge**: a person is acquired when the torso (pelvis, spine, neck) and
  ``ACQUIRE_FRACTION`` of the body are in view for ``acquire_s``; lost when the torso leaves the view (or the person
  is hidden behind another) for ``lose_s``; re-acquired with a **new track id** (5.4.4.1: at the edge single limbs
  are already outside the frustum while the torso keeps the skeleton; a lost user comes back as a new user).
  Joints outside the frustum while the person is tracked: inferred, clamped to the frustum's edge, within
  ``edge_margin_m`` of it; not tracked beyond.
- **NiTE-like confidence levels**: 1 tracked, 0.5 inferred, 0 not tracked (position NaN) — 5.4.3.2: "in the current
  NiTE implementation confidence values are limited to 0, 0.5 and 1"; the Kinect v2 SDK's TrackingState is the same
  three levels.
- **Self-occlusion from the sensor's viewpoint** (`mocap.markerless.simulate.occlusion`): a joint whose line of
  sight passes through the torso, another limb or another person is *inferred* (0.5) at a biased position: pulled
  towards the occluding surface (the depth image shows the occluder there) by ``inferred_pull`` of the gap, plus a
  slowly wandering error of ``inferred_sd_m`` — 5.4.3.2: "lower confidence usually is associated with a very rough
  approximation"; 5.4.4.2: walking past a sensor, the far arm and leg are occluded by the body.
- **Noise growing with distance** (`DepthNoise`), in three parts per joint, each scaled by a per-joint factor
  (torso steadiest; hands, and feet most: 5.3 saw jitter in the hand positions "clearly visible" and "even stronger"
  for the feet):
  - frame-to-frame jitter, anisotropic: across the line of sight ``lateral_a + lateral_b·d`` (a pixel's footprint
    grows linearly with distance) and along it ``depth_a + depth_b·d²`` (depth error of a triangulating or
    time-of-flight sensor grows with the square of distance: Khoshelham & Elberink 2012 measured the random depth
    error growing quadratically to ~4 cm at 5 m for the Kinect v1; Yang et al. 2015 < 2 mm up to 3 m for the
    Kinect v2 depth map, which the skeleton fit's jitter then dominates);
  - a skeleton-fit error correlated over ``fit_tau_s`` (the fitted model lags and overshoots; 5.3 saw the Kinect's
    velocities "strongly disturbed");
  - a per-track bias (each sensor's fit of this person places joints a little differently; Wang et al. 2015
    found Kinect v2 joint offsets against optical mocap of several centimetres, 5.3 and [97] ~5–7 cm at the
    hand/wrist). ``hand_offset_m`` adds 5.3's systematic "the hand extends slightly larger" along the forearm
    (0 by default: then every error is one the fusion could average or filter away).
  - rare outliers (``outlier_rate`` per joint and frame, up to ``outlier_m``: the mixture of Gaussian and
    uniform errors Wang et al. 2015 fitted).
- **Joint sets**: ``joint_set="kinect_v2"`` gives what the Kinect v2 SDK gives (`mocap.markerless.joints`'s
  ``from_kinect_v2``: no ears, no heels) and, with ``face_tracking``, the face points of its face tracker (nose,
  eyes) while the face turns towards the sensor by less than ``FACE_TRACKING_DEG``; ``"all"`` gives every joint
  (a tracker like Azure Kinect's body tracking, ears and heels included).
- **Several people** (up to ``max_people``, 6 as the Kinect v2), each with its own track.
- **Latency** (``latency_s``, 0 by default): the message reports the world as it was that long ago (5.3 estimated
  the Kinect's at about 100 ms against the optical tracker's 20-40 ms).

What the defaults give for a person standing and facing the sensor (tracked joints, 5 seeds × 10 s): rms error
torso 1.1 / 1.8 / 2.6 / 3.2 cm, hands 2.1 / 3.4 / 4.8 / 5.9 cm, feet – / 4.4 / 6.4 / 7.9 cm at 1.5 / 2.5 / 3.5 /
4.3 m (the feet are below the view at 1.5 m); frame-to-frame jitter of the hands 1.0 / 1.6 / 2.3 / 2.9 cm (so a
still hand "moves" at 0.3–0.9 m/s, the disturbed velocities of 5.3). Inferred joints err by about 14 cm.

Deterministic: the same seed, world and call times give the same messages. `truth_id` tells which person of the
world a track id follows (for scoring; a real sensor cannot know it).

>>> import numpy as np
>>> from mocap.markerless.simulate.world import LabPatient, World
>>> from mocap.simulate.live import BodyState
>>> world = World([LabPatient(0, seed=23, position_m=(2.5, 0.0), heading_deg=180.0)])  # facing the sensor
>>> sensor = SimulatedDepthSensor("kinect_1", SensorPose((0.0, 0.0, 1.3)), seed=1)
>>> messages = [sensor.observe(k / 30, world.truth(k / 30)) for k in range(15)]
>>> [len(m.people) for m in messages[:3]], len(messages[-1].people)      # acquired after acquire_s
([0, 0, 0], 1)
>>> person = messages[-1].people[0]
>>> person.person_id, sorted(set(person.confidence.round(1).tolist()))     # ears and heels: not given
(1, [0.0, 1.0])
>>> error = np.nanmax(np.linalg.norm(person.positions_m - world.truth(14 / 30)[0], axis=1))
>>> bool(error < 0.25)
True
>>> sensor.truth_id(1)
0
"""
from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS, from_kinect_v2
from mocap.markerless.pose import PersonPose, PoseMessage
from mocap.markerless.simulate.occlusion import (
    CAPSULE_ENDS,
    FACE,
    Wall,
    body_capsules,
    facing_away,
    wall_hidden,
)

J = len(JOINTS)
KINECT_V2_FOV_DEG = (70.6, 60.0)
KINECT_V2_RANGE_M = (0.5, 4.5)
TRACKED, INFERRED, NOT_TRACKED = 1.0, 0.5, 0.0
CORE = np.array([INDEX["pelvis"], INDEX["spine_mid"], INDEX["neck"]])
ACQUIRE_FRACTION = 0.7          # of the body's joints in view (and not hidden by someone else) to acquire a user
HIDDEN_LOST_FRACTION = 0.3      # fewer joints than this visible (someone in front): the user is lost
FACE_TRACKING_DEG = 50.0        # the Kinect v2 face tracker follows a face turned this far from the sensor
HEAD = INDEX["head"]
_FACE_COS = math.cos(math.radians(FACE_TRACKING_DEG))
_IS_FACE = np.isin(np.arange(J), FACE)
_CAPSULE_FROM, _CAPSULE_TO = CAPSULE_ENDS

# Per-joint noise factor: the torso's joints are the steadiest, then the head, the limbs' joints, hands and feet.
_FACTOR = {"pelvis": 0.6, "spine_mid": 0.6, "neck": 0.7, "head": 0.7, "nose": 0.8, "eye_l": 0.8, "eye_r": 0.8,
           "ear_l": 0.9, "ear_r": 0.9}
for _s in ("l", "r"):
    _FACTOR.update({f"shoulder_{_s}": 0.8, f"elbow_{_s}": 1.0, f"wrist_{_s}": 1.2, f"hand_{_s}": 1.3,
                    f"hip_{_s}": 0.9, f"knee_{_s}": 1.1, f"ankle_{_s}": 1.5, f"heel_{_s}": 1.6, f"foot_{_s}": 1.7})
JOINT_FACTOR = np.array([_FACTOR[n] for n in JOINTS])


def _kinect_joints() -> np.ndarray:
    """The canonical joints the Kinect v2 SDK's 25 fill (through the lead's mapping, so both agree)."""
    _, confidence = from_kinect_v2(np.zeros((25, 3)), np.ones(25))
    return np.asarray(confidence > 0)


KINECT_V2_JOINTS = _kinect_joints()
KINECT_FACE = np.array([INDEX["nose"], INDEX["eye_l"], INDEX["eye_r"]])


@dataclass
class DepthNoise:
    """The error model's figures (metres, seconds); see the module docstring for where they come from."""
    lateral_a: float = 0.0015       # frame-to-frame jitter across the line of sight: a + b·d
    lateral_b: float = 0.001
    depth_a: float = 0.002          # and along it: a + b·d²
    depth_b: float = 0.0006
    fit_sd_m: float = 0.012         # skeleton-fit error at 2.5 m (grows linearly with distance), correlated over:
    fit_tau_s: float = 0.4
    bias_sd_m: float = 0.010        # per track and joint, each axis, at 2.5 m
    inferred_pull: float = 0.4      # an occluded joint moves this share of the way to the occluder's surface
    inferred_sd_m: float = 0.05     # plus a wandering error (each axis), correlated over:
    inferred_tau_s: float = 0.5
    outlier_rate: float = 0.0005    # per joint and frame
    outlier_m: float = 0.15         # an outlier lands up to this far off (uniform in a ball)
    hand_offset_m: float = 0.0      # 5.3's systematic hand offset along the forearm (0.05-0.07 to reproduce it)

    @classmethod
    def from_value(cls, value: Mapping[str, Any] | None) -> DepthNoise:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(value or {}) - known)
        if unknown:
            raise ValueError(f"depth sensor noise: unknown field(s) {unknown}; known: {sorted(known)}")
        return cls(**{k: float(v) for k, v in (value or {}).items()})


@dataclass(frozen=True)
class SensorPose:
    """Where a sensor is: ``position_m`` (x, y, z) in the lab, ``yaw_deg`` (0 looks along +x, 90 along +y) and
    ``pitch_deg`` (positive tilts it down)."""
    position_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0

    @classmethod
    def from_value(cls, value: SensorPose | Mapping[str, Any]) -> SensorPose:
        """A `SensorPose` or ``{"position_m": [x, y, z], "yaw_deg": .., "pitch_deg": ..}`` (a rig file's)."""
        if isinstance(value, SensorPose):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"sensor pose: expected {{position_m: [x, y, z], yaw_deg, pitch_deg}}, got {value!r}")
        position = value.get("position_m")
        try:
            xyz = tuple(float(v) for v in position)       # type: ignore[union-attr]
        except (TypeError, ValueError):
            xyz = ()
        if len(xyz) != 3 or not all(np.isfinite(xyz)):
            raise ValueError(f"sensor pose: position_m must be [x, y, z] in metres, got {position!r}")
        unknown = sorted(set(value) - {"position_m", "yaw_deg", "pitch_deg"})
        if unknown:
            raise ValueError(f"sensor pose: unknown field(s) {unknown}; give position_m, yaw_deg, pitch_deg")
        return cls((xyz[0], xyz[1], xyz[2]), float(value.get("yaw_deg", 0.0)), float(value.get("pitch_deg", 0.0)))

    def rotation(self) -> np.ndarray:
        """(3, 3) sensor -> lab: its columns are the sensor's forward, left and up in lab axes."""
        yaw, pitch = np.radians(self.yaw_deg), np.radians(self.pitch_deg)
        forward = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
        left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        return np.stack([forward, left, np.cross(forward, left)], axis=1)

    def to_dict(self) -> dict[str, Any]:
        return {"position_m": list(self.position_m), "yaw_deg": self.yaw_deg, "pitch_deg": self.pitch_deg}


@dataclass
class _Track:
    track_id: int
    state: np.ndarray       # (3, J, 3) in units of their sd: the bias (drawn at acquisition), fit and wander (AR(1))


@dataclass
class _Candidate:
    in_view_s: float = 0.0                    # how long the person has been acquirable
    out_s: float = 0.0                        # how long a tracked person has been losable
    track: _Track | None = None


_OWNERS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _owners(count: int) -> tuple[np.ndarray, np.ndarray]:
    """(owner, joint) of every row of ``count`` people's stacked joints (cached: the same few counts recur)."""
    if count not in _OWNERS:
        _OWNERS[count] = (np.repeat(np.arange(count), J), np.tile(np.arange(J), count))
    return _OWNERS[count]


class SimulatedDepthSensor:
    """One simulated depth sensor and its skeleton tracker (see the module docstring)."""

    def __init__(self, name: str, pose: SensorPose | Mapping[str, Any], fov_h_deg: float = KINECT_V2_FOV_DEG[0],
                 fov_v_deg: float = KINECT_V2_FOV_DEG[1], range_m: Sequence[float] = KINECT_V2_RANGE_M,
                 seed: int = 0, noise: DepthNoise | Mapping[str, Any] | None = None, joint_set: str = "kinect_v2",
                 face_tracking: bool = True, frame: str = "lab", walls: Sequence[Wall] = (),
                 acquire_s: float = 0.3, lose_s: float = 0.1, edge_margin_m: float = 0.15, max_people: int = 6,
                 believed_pose: SensorPose | Mapping[str, Any] | None = None, latency_s: float = 0.0) -> None:
        if joint_set not in ("kinect_v2", "all"):
            raise ValueError(f"sensor {name}: joint_set must be 'kinect_v2' or 'all', got {joint_set!r}")
        if frame not in ("lab", "sensor"):
            raise ValueError(f"sensor {name}: frame must be 'lab' or 'sensor', got {frame!r}")
        near, far = (float(v) for v in range_m)
        if not 0 < near < far:
            raise ValueError(f"sensor {name}: range_m must be (near, far) with 0 < near < far, got {range_m!r}")
        if not (0 < fov_h_deg < 180 and 0 < fov_v_deg < 180):
            raise ValueError(f"sensor {name}: fov_h_deg and fov_v_deg must lie between 0 and 180 degrees")
        self.name, self.seed = name, int(seed)
        self.pose = SensorPose.from_value(pose)
        # The pose the cell believes (its extrinsic calibration): lab coordinates are made with it.
        self.believed_pose = self.pose if believed_pose is None else SensorPose.from_value(believed_pose)
        self.fov_deg = (float(fov_h_deg), float(fov_v_deg))
        self.range_m = (near, far)
        self.noise = noise if isinstance(noise, DepthNoise) else DepthNoise.from_value(noise)
        self.joint_set, self.face_tracking, self.frame = joint_set, bool(face_tracking), frame
        self.walls = tuple(walls)
        self.acquire_s, self.lose_s, self.edge_margin_m = float(acquire_s), float(lose_s), float(edge_margin_m)
        self.max_people = int(max_people)
        if not 0.0 <= float(latency_s) <= 1.0:
            raise ValueError(f"sensor {name}: latency_s must lie between 0 and 1 s, got {latency_s!r}")
        self.latency_s = float(latency_s)
        self._eye = np.asarray(self.pose.position_m, dtype=float)
        self._rotation = self.pose.rotation()                 # sensor -> lab (true)
        believed = self.believed_pose.rotation()
        self._out_rotation = believed                         # sensor -> lab as the cell believes
        self._out_origin = np.asarray(self.believed_pose.position_m, dtype=float)
        self._tan = np.tan(np.radians(np.asarray(self.fov_deg) / 2))
        self._given = KINECT_V2_JOINTS.copy() if joint_set == "kinect_v2" else np.ones(J, dtype=bool)
        self.reset()

    def reset(self) -> None:
        """Back to the start: nobody tracked, the first track id 1, the noise from the seed."""
        self._rng = np.random.default_rng([self.seed, 21])
        self._candidates: dict[int, _Candidate] = {}
        self._next_id = 1
        self._frame = 0
        self._last_s: float | None = None
        self._truth_of: dict[int, int] = {}
        self._history: deque[tuple[float, dict[int, np.ndarray]]] = deque()

    # --- geometry ----------------------------------------------------------------------------------------------
    def to_sensor(self, points_m: np.ndarray) -> np.ndarray:
        """Lab points (..., 3) in the sensor's frame (x forward, y left, z up), with its true pose."""
        return np.asarray((np.asarray(points_m, dtype=float) - self._eye) @ self._rotation)

    @property
    def sensor_to_lab(self) -> np.ndarray:
        """The true 4×4 transform from the sensor's frame to the lab (the extrinsics a calibration estimates)."""
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = self._rotation, self._eye
        return out

    def in_view(self, points_m: np.ndarray) -> np.ndarray:
        """(N,) bool: lab points inside the frustum and the range (occlusion aside)."""
        local = self.to_sensor(np.asarray(points_m, dtype=float).reshape(-1, 3))
        return self._inside(local)[0]

    def _inside(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(inside (N,), how far outside the frustum's sides each point is (N,) m, 0 inside)."""
        x = local[:, 0]
        finite = np.isfinite(x) & np.isfinite(local[:, 1]) & np.isfinite(local[:, 2])
        x = np.where(finite, x, -1.0)
        outside = np.maximum(np.maximum(np.abs(np.where(finite, local[:, 1], 0.0)) - x * self._tan[0],
                                        np.abs(np.where(finite, local[:, 2], 0.0)) - x * self._tan[1]), 0.0)
        inside = (outside <= 0) & (x >= self.range_m[0]) & (x <= self.range_m[1]) & finite
        return inside, np.where(finite, outside, np.inf)

    # --- a frame -------------------------------------------------------------------------------------------------
    def observe(self, time_s: float, people_truth: Mapping[int, np.ndarray]) -> PoseMessage:
        """This frame's message: every tracked person's joints (see the module docstring)."""
        dt = 1 / 30 if self._last_s is None else min(max(float(time_s) - self._last_s, 0.0), 1.0)
        self._last_s = float(time_s)
        self._frame += 1
        if self.latency_s > 0:
            people_truth = self._delayed(float(time_s), people_truth)
        ids = sorted(people_truth)
        for gone in set(self._candidates) - set(ids):
            del self._candidates[gone]
        self._truth_of = {}
        if not ids:
            return PoseMessage(self.name, float(time_s), self._frame, [])
        truth = np.stack([self._truth_array(i, people_truth[i]) for i in ids])                  # (P, J, 3)
        count = len(ids)
        flat = truth.reshape(-1, 3)
        finite = np.isfinite(flat).all(axis=1)
        flat0 = np.where(finite[:, None], flat, 0.0)
        local = (flat0 - self._eye) @ self._rotation
        inside, outside_m = self._inside(local)
        near = finite & (local[:, 0] > 0) & (outside_m <= self.edge_margin_m)     # in view or just beyond its edge
        hidden = np.zeros(len(flat), dtype=bool)
        gap = np.zeros(len(flat))
        by_others = np.zeros(len(flat), dtype=bool)
        owner, joint = _owners(count)
        if near.any():
            # The capsules in the sensor's frame straight from the joints' sensor coordinates (the eye at 0).
            capsules = body_capsules(local.reshape(count, J, 3))
            # Only capsules that reach into the view can stand in a line of sight inside it.
            out2 = outside_m.reshape(count, J)
            reach = np.minimum(out2[capsules.owner, _CAPSULE_FROM[capsules.kind]],
                               out2[capsules.owner, _CAPSULE_TO[capsules.kind]])
            keep = (reach <= capsules.radius_m + 0.05) & finite.reshape(count, J)[capsules.owner, 0]
            if keep.any():
                if not keep.all():
                    capsules = capsules.subset(keep)
                if near.all():
                    hidden, gap, by_others = capsules.hidden_by(local, owner, joint)
                else:
                    h, gp, bo = capsules.hidden_by(local[near], owner[near], joint[near])
                    hidden[near], gap[near], by_others[near] = h, gp, bo
            face = near & _IS_FACE[joint]
            if face.any():      # face points sit on the head's surface: hidden when they face away
                hidden[face] |= facing_away(self._eye, flat0[face], truth[:, HEAD][owner[face]])
            if self.walls:
                walled = np.zeros(len(flat), dtype=bool)
                walled[near] = wall_hidden(self._eye, flat0[near], self.walls)
                inside &= ~walled
                near &= ~walled
        g = self._rng.standard_normal((4, count, J, 3))     # jitter, fit, wander, outlier direction: fixed draws
        u = self._rng.random((2, count, J))
        inside2, near2 = inside.reshape(count, J), near.reshape(count, J)
        seen2 = inside2 & ~by_others.reshape(count, J)
        finite2 = finite.reshape(count, J)
        tracked_now = sum(1 for c in self._candidates.values() if c.track is not None)
        rows: list[int] = []
        tracks: list[_Track] = []
        # Per person at once (small reductions cost more in calls than in work).
        core_in_all: list[bool] = np.asarray(inside2[:, CORE].all(axis=1)).tolist()
        shares: list[float] = np.asarray((seen2 & finite2).sum(axis=1) / np.maximum(finite2.sum(axis=1), 1)).tolist()
        for p, person_id in enumerate(ids):
            cand = self._candidates.setdefault(person_id, _Candidate())
            core_in, seen_share = core_in_all[p], shares[p]
            if cand.track is None:
                cand.in_view_s = cand.in_view_s + dt if core_in and seen_share >= ACQUIRE_FRACTION else 0.0
                if cand.in_view_s >= self.acquire_s - 1e-9 and tracked_now < self.max_people:
                    state = np.zeros((3, J, 3))
                    state[0] = self._rng.standard_normal((J, 3))
                    cand.track = _Track(self._next_id, state)
                    self._next_id += 1
                    tracked_now += 1
                    cand.out_s = 0.0
            else:
                losing = (not core_in) or seen_share < HIDDEN_LOST_FRACTION
                cand.out_s = cand.out_s + dt if losing else 0.0
                if cand.out_s >= self.lose_s - 1e-9:
                    cand.track, cand.in_view_s = None, 0.0     # lost: a later acquisition is a new user
                    tracked_now -= 1
            if cand.track is not None:
                rows.append(p)
                tracks.append(cand.track)
                self._truth_of[cand.track.track_id] = person_id
        if not rows:
            return PoseMessage(self.name, float(time_s), self._frame, [])
        r: slice | np.ndarray = slice(None) if len(rows) == count else np.asarray(rows)
        positions, confidence = self._measure(
            truth[r], local.reshape(count, J, 3)[r], inside2[r], near2[r], hidden.reshape(count, J)[r],
            gap.reshape(count, J)[r], finite2[r], tracks, dt, g[:, r], u[:, r])
        people = [PersonPose(track.track_id, positions[k], confidence[k]) for k, track in enumerate(tracks)]
        return PoseMessage(self.name, float(time_s), self._frame, people)

    def _truth_array(self, person_id: int, value: Any) -> np.ndarray:
        array = np.asarray(value, dtype=float)
        if array.shape != (J, 3):
            raise ValueError(f"sensor {self.name}: person {person_id}'s truth must be ({J}, 3) joint positions in "
                             f"metres (mocap.markerless.joints.JOINTS order, NaN where unknown), got {array.shape}")
        return array

    def _delayed(self, time_s: float, people_truth: Mapping[int, np.ndarray]) -> Mapping[int, np.ndarray]:
        """The world as it was ``latency_s`` ago (the newest frame at least that old; the oldest one at first)."""
        self._history.append((time_s, {k: np.array(v, dtype=float) for k, v in people_truth.items()}))
        while len(self._history) > 1 and self._history[1][0] <= time_s - self.latency_s + 1e-9:
            self._history.popleft()
        return self._history[0][1]

    def _measure(self, truth: np.ndarray, local: np.ndarray, inside: np.ndarray, near: np.ndarray,
                 hidden: np.ndarray, gap: np.ndarray, finite: np.ndarray, tracks: Sequence[_Track], dt: float,
                 g: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tracked people's reported joints (T, J, 3) and confidences (T, J), all at once (few, whole-array
        operations: this runs for every sensor and frame)."""
        n = self.noise
        distance = np.maximum(local[..., 0], self.range_m[0])                          # (T, J)
        near_edge = near & ~inside
        occluded = inside & hidden
        tracked = inside & ~hidden
        inferred = occluded | near_edge
        confidence = (TRACKED * tracked + INFERRED * inferred) * (self._given & finite)
        if self.joint_set == "kinect_v2" and self.face_tracking:
            face_ok = tracked[:, KINECT_FACE].all(axis=1) & self._faces_towards(truth)
            confidence[:, KINECT_FACE] = np.where(face_ok, TRACKED, NOT_TRACKED)[:, None]
        measured = local
        if near_edge.any():      # a limb beyond the frustum's edge is fitted onto the edge of the depth image
            measured = local.copy()
            m = measured[near_edge]
            limit_y, limit_z = m[:, 0] * self._tan[0], m[:, 0] * self._tan[1]
            m[:, 1] = np.minimum(np.maximum(m[:, 1], -limit_y), limit_y)
            m[:, 2] = np.minimum(np.maximum(m[:, 2], -limit_z), limit_z)
            measured[near_edge] = m
        # The sensor's frame: the line of sight's unit vector (T, J, 3), jitter across and along it.
        ray = local / np.maximum(np.sqrt((local * local).sum(axis=-1, keepdims=True)), 1e-9)
        along = (g[0] * ray).sum(axis=-1, keepdims=True) * ray
        jitter = ((n.lateral_a + n.lateral_b * distance)[..., None] * (g[0] - along)
                  + (n.depth_a + n.depth_b * distance * distance)[..., None] * along)
        # The correlated parts: each track's (bias, fit, wander) in units of their sd; fit and wander AR(1).
        rho_fit = math.exp(-dt / n.fit_tau_s) if n.fit_tau_s > 0 else 0.0
        rho_w = math.exp(-dt / n.inferred_tau_s) if n.inferred_tau_s > 0 else 0.0
        state = np.stack([t.state for t in tracks])                                   # (T, 3, J, 3)
        state[:, 1:] = (np.array([rho_fit, rho_w])[None, :, None, None] * state[:, 1:]
                        + np.array([math.sqrt(1 - rho_fit ** 2), math.sqrt(1 - rho_w ** 2)])[None, :, None, None]
                        * np.moveaxis(g[1:3], 0, 1))
        for k, track in enumerate(tracks):
            track.state = state[k]
        error = JOINT_FACTOR[None, :, None] * (
            jitter + (n.bias_sd_m * state[:, 0] + n.fit_sd_m * state[:, 1]) * (distance * (1 / 2.5))[..., None])
        # An inferred joint: pulled towards the sensor (onto the occluder's surface) and wandering.
        pull = (n.inferred_pull * np.minimum(gap, 0.4) * occluded)[..., None] * ray
        error += inferred[..., None] * (n.inferred_sd_m * state[:, 2] - pull)
        outlier = u[0] < n.outlier_rate
        if outlier.any():
            direction = g[3][outlier] / np.maximum(np.linalg.norm(g[3][outlier], axis=-1, keepdims=True), 1e-9)
            error[outlier] += direction * (n.outlier_m * np.cbrt(u[1][outlier]))[:, None]
        measured = measured + error
        if n.hand_offset_m:
            for s in ("l", "r"):
                axis = local[:, INDEX[f"hand_{s}"]] - local[:, INDEX[f"wrist_{s}"]]
                norm = np.linalg.norm(axis, axis=-1, keepdims=True)
                measured[:, INDEX[f"hand_{s}"]] += np.where(norm > 1e-6, axis / np.maximum(norm, 1e-9), 0.0) \
                    * n.hand_offset_m
        positions = measured @ self._out_rotation.T + self._out_origin if self.frame == "lab" else measured
        positions[confidence <= 0] = np.nan
        return positions, confidence

    def _faces_towards(self, truth: np.ndarray) -> np.ndarray:
        """(T,) bool: each face turned towards the sensor by less than FACE_TRACKING_DEG (seen from above)."""
        face = truth[:, INDEX["nose"], :2] - truth[:, HEAD, :2]
        to_sensor = self._eye[:2] - truth[:, HEAD, :2]
        dot = (face * to_sensor).sum(axis=1)
        norms = np.sqrt((face * face).sum(axis=1) * (to_sensor * to_sensor).sum(axis=1))
        return np.asarray(dot > _FACE_COS * norms) & (norms > 1e-9)

    # --- for scoring and for the cells ---------------------------------------------------------------------------
    def truth_id(self, track_id: int) -> int | None:
        """The world's person the sensor's ``track_id`` followed in the last frame (None: no such track)."""
        return self._truth_of.get(track_id)

    def to_spec(self) -> dict[str, Any]:
        """The constructor's arguments as plain values (a cell process rebuilds the sensor with `from_spec`)."""
        return {"name": self.name, "pose": self.pose.to_dict(), "fov_h_deg": self.fov_deg[0],
                "fov_v_deg": self.fov_deg[1], "range_m": list(self.range_m), "seed": self.seed,
                "noise": asdict(self.noise), "joint_set": self.joint_set, "face_tracking": self.face_tracking,
                "frame": self.frame, "walls": [[list(w.start_m), list(w.end_m), w.height_m] for w in self.walls],
                "acquire_s": self.acquire_s, "lose_s": self.lose_s, "edge_margin_m": self.edge_margin_m,
                "max_people": self.max_people, "believed_pose": self.believed_pose.to_dict(),
                "latency_s": self.latency_s}

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> SimulatedDepthSensor:
        """A sensor from `to_spec`'s dict (or a rig file's entry with the same keys); errors name the field."""
        values = dict(spec)
        for required in ("name", "pose"):
            if required not in values:
                raise ValueError(f"simulated depth sensor: '{required}' is missing; give name and pose "
                                 f"{{position_m: [x, y, z], yaw_deg, pitch_deg}}")
        walls = values.pop("walls", [])
        try:
            values["walls"] = tuple(Wall((float(w[0][0]), float(w[0][1])), (float(w[1][0]), float(w[1][1])),
                                         float(w[2]) if len(w) > 2 else 2.5) for w in walls)
        except (TypeError, ValueError, IndexError) as error:
            raise ValueError(f"simulated depth sensor {values['name']}: walls must be [[x0, y0], [x1, y1], "
                             f"height_m] entries, got {walls!r}") from error
        known = set(inspect.signature(cls.__init__).parameters) - {"self"}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"simulated depth sensor {values['name']}: unknown field(s) {unknown}; "
                             f"known: {sorted(known)}")
        return cls(**values)
