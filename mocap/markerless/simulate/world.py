"""People in the lab for the simulated markerless sensors: the patient the game drives, and scripted walkers.

Every person gives ``truth_joints(time_s)``: the canonical `mocap.markerless.joints.JOINTS` (J, 3) in metres, lab
axes (x forward, y left, z up, the floor at z = 0). The joints come from the articulated bodies of
`mocap.simulate.body` posed by `mocap.simulate.motion`, so they are a real skeleton (bone lengths held, a real gait):

- proximal joints: ``pelvis`` (the lower torso's joint, SpineBase), ``spine_mid`` (the upper torso's joint),
  ``neck`` (the head's joint), ``shoulder``/``elbow``/``wrist``, ``hip``/``knee``/``ankle``;
- distal points, defined as `mocap.markerless.joints` maps the sensors' sets: ``head`` the middle of the ears (the
  head's centre, `HEAD_CENTRE` of height above the neck), the face points ``nose``, ``eye_*``, ``ear_*``
  (`FACE_POINTS`, in the head's frame), ``hand`` the knuckles (`HAND_KNUCKLES` of the hand segment from the
  wrist), ``foot`` the toe (the foot segment's distal end), ``heel`` behind the ankle on the floor (as
  `mocap.simulate.truth` places the heel POI).

People:

- `LabPatient`: the simulated patient as the game drives it — a `mocap.simulate.live.LiveSubject` (the same body
  and motion as the optical simulation: treadmill gait at ``speed_kmh``, arm elevations and azimuths, head angles)
  following a `BodyState`, placed at a lab position and heading (its treadmill);
- `Walker`: a person walking a path of waypoints at a walking speed with the treadmill gait of
  `mocap.simulate.motion.gait_angles` carried over the floor (the standing foot stays put: no sliding statue),
  speeding up from standing and slowing down at the end and at sharp corners, where they turn on the spot;
  arms swinging against the legs. With ``facing_deg`` they face one way and step sideways along the path
  (leading leg out, trailing leg closing; 5.4.4.2's "facing the sensors and stepping sideways").

`World` holds them and gives everyone's truth at a time (``{person_id: (J, 3)}``), the input of
`mocap.markerless.simulate.depth_sensor.SimulatedDepthSensor.observe`.

>>> import numpy as np
>>> from mocap.markerless.joints import INDEX
>>> from mocap.simulate.live import BodyState
>>> patient = LabPatient(person_id=0, seed=23, position_m=(2.0, 0.0), heading_deg=180.0)
>>> patient.set_state(BodyState(speed_kmh=0.0, elevation_deg={"left": 180.0, "right": 0.0}), time_s=0.0)
>>> joints = patient.truth_joints(0.0)
>>> joints.shape
(27, 3)
>>> bool(joints[INDEX["wrist_l"], 2] > joints[INDEX["head"], 2])     # the left arm overhead
True
>>> bool(joints[INDEX["nose"], 0] < joints[INDEX["head"], 0])        # facing -x: the nose is nearer the origin
True
>>> walker = Walker(1, random_body(np.random.default_rng(3)), [(2.0, -3.0), (2.0, 3.0)], speed_kmh=4.0)
>>> round(walker.end_s, 1)                                           # 6 m at 4 km/h, with the ramps
6.0
>>> world = World([patient, walker])
>>> truth = world.truth(3.0)
>>> sorted(truth), bool(abs(truth[1][INDEX["pelvis"], 1]) < 0.5)     # halfway along the path at 3 s
([0, 1], True)
>>> float(truth[1][:, 2].min()) >= -1e-9                              # nobody below the floor
True
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.markerless.joints import INDEX, JOINTS
from mocap.simulate.body import ANKLE_HEIGHT, Body, random_body
from mocap.simulate.live import BodyState, LiveSubject
from mocap.simulate.motion import Motion, gait_angles, pose, stride_frequency_hz

__all__ = ["FACE_POINTS", "HAND_KNUCKLES", "HEAD_CENTRE", "LabPatient", "Person", "Walker", "World",
           "body_joints_m", "random_body"]

J = len(JOINTS)
HEAD_CENTRE = 0.05          # the middle of the ears above the neck joint, fraction of body height (the head
#                             segment is 0.13 of height from the neck to the top: the ears sit about 0.08 below it)
# Face points from the head's centre in the head's frame (x forward, y left, z up), fractions of body height:
# nose 9.6 cm ahead, eyes 3.2 cm apart from the midline (interpupillary ~63 mm), ears 7.4 cm to the side.
FACE_POINTS = {"nose": (0.055, 0.0, -0.005), "eye_l": (0.045, 0.018, 0.012), "eye_r": (0.045, -0.018, 0.012),
               "ear_l": (0.0, 0.042, 0.0), "ear_r": (0.0, -0.042, 0.0)}
HAND_KNUCKLES = 0.65        # the knuckles along the hand segment (wrist -> finger end), as MediaPipe's "hand"
HEEL = (-0.025, 0.0, -ANKLE_HEIGHT)   # from the ankle in the foot's frame, fraction of height (mocap.simulate.truth)
RAMP_S = 0.6                # from standing to full walking speed (and back)
TURN_DEG_S = 180.0          # turning on the spot at a sharp corner
SHARP_TURN_DEG = 45.0       # a corner sharper than this is walked by stopping and turning
HEADING_TAU_S = 0.25        # a gentle corner: the heading follows the path with this time constant
ARM_HANG_DEG = -80.0        # the T-pose arm turned down beside the body (as mocap.simulate.motion.treadmill_walk)
ARM_SWING_DEG = 20.0
SIDE_STEP_MAX_M = 0.45      # the longest sideways step per cycle: faster side-stepping steps more often
SIDE_STEP_WIDTH_M = 0.06    # each foot this much outside its hip while side-stepping (the feet never cross)
SIDE_STEP_TOLERANCE_DEG = 30.0
CRAWL = 0.05               # the last centimetres before a stop are walked at this fraction of the speed
FEET = [INDEX[f"{part}_{s}"] for part in ("ankle", "heel", "foot") for s in ("l", "r")]
SAMPLE_HZ = 120.0           # a walker's motion is computed at this rate and interpolated


class Person(Protocol):
    """Anyone in the world: an id, a role and where their joints are."""
    person_id: int
    role: str

    def truth_joints(self, time_s: float) -> np.ndarray: ...


def body_joints_m(body: Body, centres_m: np.ndarray, rotations: Sequence[Rotation]) -> np.ndarray:
    """Canonical joints (frames, J, 3) m of a posed body (``centres_m`` (frames, segments, 3) and ``rotations``
    from `mocap.simulate.motion.pose`), in the body's own frame."""
    frames = centres_m.shape[0]
    out = np.empty((frames, J, 3))
    h = body.height_m

    def at(segment: str) -> np.ndarray:
        return np.asarray(centres_m[:, body.index(segment)])

    def along(segment: str, local: np.ndarray) -> np.ndarray:
        return at(segment) + rotations[body.index(segment)].apply(local).reshape(frames, 3)

    out[:, INDEX["pelvis"]] = at("lower_torso")
    out[:, INDEX["spine_mid"]] = at("upper_torso")
    out[:, INDEX["neck"]] = at("head")
    head = along("head", np.array([0.0, 0.0, HEAD_CENTRE * h]))
    out[:, INDEX["head"]] = head
    head_rotation = rotations[body.index("head")]
    for name, local in FACE_POINTS.items():
        out[:, INDEX[name]] = head + head_rotation.apply(np.asarray(local) * h).reshape(frames, 3)
    for s in ("l", "r"):
        out[:, INDEX[f"shoulder_{s}"]] = at(f"upper_arm_{s}")
        out[:, INDEX[f"elbow_{s}"]] = at(f"forearm_{s}")
        out[:, INDEX[f"wrist_{s}"]] = at(f"hand_{s}")
        hand = body.segments[body.index(f"hand_{s}")]
        out[:, INDEX[f"hand_{s}"]] = along(f"hand_{s}", HAND_KNUCKLES * hand.bone_m)
        out[:, INDEX[f"hip_{s}"]] = at(f"thigh_{s}")
        out[:, INDEX[f"knee_{s}"]] = at(f"shank_{s}")
        out[:, INDEX[f"ankle_{s}"]] = at(f"foot_{s}")
        out[:, INDEX[f"heel_{s}"]] = along(f"foot_{s}", np.asarray(HEEL) * h)
        out[:, INDEX[f"foot_{s}"]] = along(f"foot_{s}", body.segments[body.index(f"foot_{s}")].bone_m)
    return out


def _place(joints: np.ndarray, position_m: np.ndarray, heading_rad: np.ndarray | float) -> np.ndarray:
    """Body-frame joints (frames, J, 3) turned by ``heading_rad`` about z and moved to ``position_m`` (x, y)."""
    heading = np.broadcast_to(np.asarray(heading_rad, dtype=float), (joints.shape[0],))
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    out = joints.copy()
    x, y = joints[..., 0], joints[..., 1]
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    out[..., :2] += np.asarray(position_m, dtype=float).reshape(-1, 1, 2)
    return out


class LabPatient:
    """The game's simulated patient (a `LiveSubject` following a `BodyState`) on a treadmill at a lab position.

    ``set_state(state, time_s)`` is what the game (``body.state``) and the graph's clock drive; the walking phase
    advances with time at the state's belt speed. ``heading_deg`` 0 faces +x, 90 faces +y."""

    def __init__(self, person_id: int = 0, seed: int = 23, position_m: Sequence[float] = (0.0, 0.0),
                 heading_deg: float = 0.0, role: str = "patient", subject: LiveSubject | None = None) -> None:
        self.person_id, self.role = int(person_id), role
        self.subject = subject if subject is not None else LiveSubject.from_seed(seed)
        self.position_m = np.asarray(position_m, dtype=float).reshape(2)
        self.heading_rad = float(np.radians(heading_deg))
        self.state = BodyState()
        self._phase = 0.0
        self._time_s: float | None = None
        self._cache: tuple[float, np.ndarray] | None = None

    @property
    def body(self) -> Body:
        return self.subject.body

    def set_state(self, state: BodyState | Mapping[str, Any], time_s: float) -> None:
        """What the patient does from ``time_s`` on (a `BodyState` or its ``body.state`` dict)."""
        self._phase = self._phase_at(time_s)
        self._time_s = float(time_s)
        self.state = state if isinstance(state, BodyState) else BodyState.from_value(dict(state))
        self._cache = None

    def _phase_at(self, time_s: float) -> float:
        if self._time_s is None or self.state.speed_kmh <= 0.1:
            return self._phase
        return (self._phase + max(0.0, time_s - self._time_s) * stride_frequency_hz(self.state.speed_kmh)) % 1.0

    def truth_joints(self, time_s: float) -> np.ndarray:
        if self._cache is not None and self._cache[0] == time_s:
            return self._cache[1]
        self.subject.phase = self._phase_at(time_s)
        centres, rotations = pose(self.subject.body, self.subject.motion(self.state))
        joints = _place(body_joints_m(self.subject.body, centres, rotations), self.position_m, self.heading_rad)[0]
        self._cache = (time_s, joints)
        return joints


@dataclass
class _Timeline:
    """A walker's schedule sampled at SAMPLE_HZ: position, heading, speed fraction and gait phase."""
    times_s: np.ndarray
    position_m: np.ndarray      # (n, 2)
    heading_rad: np.ndarray     # (n,)
    pace: np.ndarray            # (n,) 0 standing .. 1 full speed
    phase: np.ndarray           # (n,) gait cycles


def _timeline(waypoints: np.ndarray, speed_m_s: float, stride_hz: float, start_s: float) -> _Timeline:
    """Walk the polyline: accelerate over RAMP_S, stop before sharp corners and turn on the spot, stop at the end."""
    dt = 1.0 / SAMPLE_HZ
    legs = np.diff(waypoints, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    keep = lengths > 1e-6
    legs, lengths = legs[keep], lengths[keep]
    starts = np.vstack([waypoints[:1], waypoints[1:][keep]])[:-1] if len(legs) else waypoints[:1]
    directions = np.arctan2(legs[:, 1], legs[:, 0]) if len(legs) else np.zeros(1)
    stop_after = [True] * len(legs)
    for k in range(len(legs) - 1):
        turn = np.degrees(abs(np.angle(np.exp(1j * (directions[k + 1] - directions[k])))))
        stop_after[k] = bool(turn > SHARP_TURN_DEG)
    accel = speed_m_s / RAMP_S
    times, positions, headings, paces, phases = [], [], [], [], []
    t, heading, speed, phase = 0.0, float(directions[0]), 0.0, 0.0

    def record(point: np.ndarray) -> None:
        times.append(t)
        positions.append(point)
        headings.append(heading)
        paces.append(speed / speed_m_s if speed_m_s > 0 else 0.0)
        phases.append(phase)

    while t < start_s:
        record(waypoints[0])
        t += dt
    for k in range(len(legs)):
        target = float(directions[k])
        while abs(np.angle(np.exp(1j * (target - heading)))) > 1e-3 and speed == 0.0:   # turn on the spot
            step = np.radians(TURN_DEG_S) * dt
            delta = float(np.angle(np.exp(1j * (target - heading))))
            heading += float(np.clip(delta, -step, step))
            record(starts[k])
            t += dt
        travelled = 0.0
        while travelled < lengths[k] - 1e-9:
            remaining = lengths[k] - travelled
            if stop_after[k] and speed * speed / (2 * accel) >= remaining:
                speed = max(speed - accel * dt, CRAWL * speed_m_s)     # slowing down to stop at the corner
            else:
                speed = min(speed + accel * dt, speed_m_s)
            travelled = min(travelled + speed * dt, float(lengths[k]))
            delta = float(np.angle(np.exp(1j * (target - heading))))
            heading += delta * min(1.0, dt / HEADING_TAU_S)
            phase += stride_hz * speed / speed_m_s * dt
            t += dt
            record(starts[k] + legs[k] / lengths[k] * travelled)
        if stop_after[k]:
            speed = 0.0
    speed = 0.0
    for _ in range(int(SAMPLE_HZ * RAMP_S)):        # stand at the end, gait settled
        record(waypoints[-1] if not len(legs) else starts[-1] + legs[-1])
        t += dt
    return _Timeline(np.array(times), np.array(positions), np.unwrap(np.array(headings)), np.array(paces),
                     np.array(phases))


class Walker:
    """A person walking ``waypoints_m`` ((x, y) in the lab, metres) at ``speed_kmh`` from ``start_s``.

    Standing at the first waypoint before ``start_s``, at the last after `end_s`. The gait is the treadmill gait of
    `mocap.simulate.motion.gait_angles` at that speed with the pelvis carried forward at the walking speed, so a
    standing foot stays on the floor; its amplitude follows the pace through the ramps."""

    def __init__(self, person_id: int, body: Body, waypoints_m: Sequence[Sequence[float]], speed_kmh: float = 4.0,
                 start_s: float = 0.0, role: str = "subject", facing_deg: float | None = None) -> None:
        self.person_id, self.body, self.role = int(person_id), body, role
        points = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
        if len(points) < 1:
            raise ValueError("Walker: waypoints_m must hold at least one (x, y) point")
        if not speed_kmh > 0:
            raise ValueError(f"Walker: speed_kmh must be above 0, got {speed_kmh}")
        self.waypoints_m, self.speed_kmh, self.start_s = points, float(speed_kmh), float(start_s)
        self.facing_deg = None if facing_deg is None else float(facing_deg)
        if self.facing_deg is not None:
            legs = np.diff(points, axis=0)
            for k, leg in enumerate(legs):
                if np.linalg.norm(leg) < 1e-6:
                    continue
                off = abs(np.degrees(np.angle(np.exp(1j * (np.arctan2(leg[1], leg[0]) - np.radians(self.facing_deg))))))
                if abs(off - 90.0) > SIDE_STEP_TOLERANCE_DEG:
                    raise ValueError(f"Walker: facing_deg {facing_deg:g} side-steps, so every leg of the path must "
                                     f"run sideways to it (90 ± {SIDE_STEP_TOLERANCE_DEG:g}°); leg {k + 1} runs "
                                     f"{off:.0f}° from it")
            stride_hz = max(0.8, speed_kmh / 3.6 / SIDE_STEP_MAX_M)
        else:
            stride_hz = stride_frequency_hz(speed_kmh)
        timeline = _timeline(points, speed_kmh / 3.6, stride_hz, start_s)
        if self.facing_deg is not None:
            timeline.heading_rad = np.full(len(timeline.times_s), np.radians(self.facing_deg))
        self.times_s = timeline.times_s
        self.pace = timeline.pace
        self.joints_m = self._pose(timeline) if self.facing_deg is None else self._side_steps(timeline, stride_hz)

    @property
    def end_s(self) -> float:
        """When the walker has arrived and stands still."""
        moving = np.flatnonzero(self.pace > 0)
        return float(self.times_s[moving[-1]] + 1 / SAMPLE_HZ) if len(moving) else self.start_s

    def _pose(self, timeline: _Timeline) -> np.ndarray:
        body, n = self.body, len(timeline.times_s)
        pace = timeline.pace
        motion = Motion(SAMPLE_HZ, np.tile([0.0, 0.0, body.root_height_m], (n, 1)), np.zeros((n, 3)),
                        {s.name: np.zeros((n, 3)) for s in body.segments[1:]}, "walk")
        angles, hip_height = gait_angles(body, self.speed_kmh, timeline.phase)
        for name, angle in angles.items():
            motion.joint_rotvec[name][:, 1] = angle * pace
        hip_offset_z = body.segments[body.index("thigh_l")].offset_m[2]
        walking_root = hip_height - hip_offset_z
        motion.root_position_m[:, 2] = body.root_height_m + (walking_root - body.root_height_m) * pace
        for side, offset, sign in (("l", 0.0, 1.0), ("r", 0.5, -1.0)):
            swing = np.radians(ARM_SWING_DEG) * np.sin(2 * np.pi * (timeline.phase + offset)) * pace
            # Mirrored for the right side as mocap.simulate.motion._mirror does (x and z parts flip)
            motion.joint_rotvec[f"upper_arm_{side}"] = np.stack(
                [np.full(n, sign * np.radians(ARM_HANG_DEG)), np.zeros(n), sign * swing], axis=1)
        centres, rotations = pose(body, motion)
        local = body_joints_m(body, centres, rotations)
        # Scaling the gait's angles by the pace (the ramps) gives a leg a little too long for the pelvis height:
        # lift the body so that the lowest foot point is on the floor, as the standing leg would push it.
        local[:, :, 2] -= np.minimum(local[:, FEET, 2].min(axis=1), 0.0)[:, None]
        return _place(local, timeline.position_m, timeline.heading_rad)

    def _side_steps(self, timeline: _Timeline, stride_hz: float) -> np.ndarray:
        """Stepping sideways while facing one way (5.4.4.2: facing the sensors and stepping sideways from one view
        to the next): per cycle the leading leg steps out, then the trailing leg closes; each ankle, relative to
        its hip, follows the gait's profile (half the cycle on the floor, moving back at the walking speed; half
        swinging, lifted) across the body instead of along it, a little wider than the hips so the feet never
        cross. Hip abduction, knee and hip flexion from two-link inverse kinematics; the feet kept flat."""
        body, n = self.body, len(timeline.times_s)
        pace = timeline.pace
        h = body.height_m
        thigh, shank = body.segments[body.index("thigh_l")], body.segments[body.index("shank_l")]
        l1, l2 = -thigh.bone_m[2], -shank.bone_m[2]
        step = self.speed_kmh / 3.6 / stride_hz                     # sideways per cycle
        ankle_height = ANKLE_HEIGHT * h
        widest = SIDE_STEP_WIDTH_M + step / 4
        hip_height = ankle_height + float(np.sqrt((0.99 * (l1 + l2)) ** 2 - widest ** 2))
        # Which way the body moves, in its own frame: +1 to its left, -1 to its right (kept while standing).
        velocity = np.gradient(timeline.position_m, axis=0)
        heading = timeline.heading_rad
        lateral = -np.sin(heading) * velocity[:, 0] + np.cos(heading) * velocity[:, 1]
        direction = np.sign(lateral)
        for k in range(1, n):
            if direction[k] == 0:
                direction[k] = direction[k - 1]
        direction[direction == 0] = 1.0
        motion = Motion(SAMPLE_HZ, np.tile([0.0, 0.0, body.root_height_m], (n, 1)), np.zeros((n, 3)),
                        {s.name: np.zeros((n, 3)) for s in body.segments[1:]}, "side steps")
        for side, sigma in (("l", 1.0), ("r", -1.0)):
            lead = direction == sigma                               # this leg is on the side the body moves to
            u = np.mod(timeline.phase + np.where(lead, 0.5, 0.0), 1.0)
            stance = u < 0.5
            s_stance, s_swing = u / 0.5, (u - 0.5) / 0.5
            smooth = 0.5 - 0.5 * np.cos(np.pi * s_swing)
            across = np.where(stance, step / 4 - step / 2 * s_stance, -step / 4 + step / 2 * smooth)
            lift = np.where(stance, 0.0, 0.04 * np.sin(np.pi * s_swing))
            dy = sigma * SIDE_STEP_WIDTH_M * pace + direction * across * pace
            down = hip_height - ankle_height - lift * pace
            reach = np.minimum(np.hypot(dy, down), 0.999 * (l1 + l2))
            knee = np.arccos(np.clip((reach ** 2 - l1 ** 2 - l2 ** 2) / (2 * l1 * l2), -1.0, 1.0))
            flexion = np.pi - np.arctan2(-l2 * np.sin(knee), -l1 - l2 * np.cos(knee))
            flexion = np.mod(flexion + np.pi, 2 * np.pi) - np.pi
            abduction = np.arctan2(dy, down)
            motion.joint_rotvec[f"thigh_{side}"] = Rotation.from_euler(
                "XY", np.stack([abduction, flexion], axis=1)).as_rotvec()
            motion.joint_rotvec[f"shank_{side}"][:, 1] = knee
            motion.joint_rotvec[f"foot_{side}"] = Rotation.from_euler(
                "YX", np.stack([-(flexion + knee), -abduction], axis=1)).as_rotvec()
            motion.joint_rotvec[f"upper_arm_{side}"][:, 0] = sigma * np.radians(ARM_HANG_DEG)
        hip_offset_z = thigh.offset_m[2]
        motion.root_position_m[:, 2] = body.root_height_m + (hip_height - hip_offset_z - body.root_height_m) * pace
        centres, rotations = pose(body, motion)
        local = body_joints_m(body, centres, rotations)
        local[:, :, 2] -= np.minimum(local[:, FEET, 2].min(axis=1), 0.0)[:, None]
        return _place(local, timeline.position_m, timeline.heading_rad)

    def truth_joints(self, time_s: float) -> np.ndarray:
        x = (float(time_s) - self.times_s[0]) * SAMPLE_HZ
        if x <= 0:
            return np.asarray(self.joints_m[0].copy())
        k = int(x)
        if k >= len(self.times_s) - 1:
            return np.asarray(self.joints_m[-1].copy())
        w = x - k
        return np.asarray((1 - w) * self.joints_m[k] + w * self.joints_m[k + 1])


class World:
    """Everyone in the lab. ``truth(time_s)`` is ``{person_id: (J, 3) m}``; ``set_state`` drives the patients."""

    def __init__(self, people: Sequence[Person]) -> None:
        ids = [p.person_id for p in people]
        if len(set(ids)) != len(ids):
            raise ValueError(f"World: person ids must differ, got {ids}")
        self.people = list(people)

    @property
    def roles(self) -> dict[int, str]:
        return {p.person_id: p.role for p in self.people}

    def person(self, person_id: int) -> Person:
        for p in self.people:
            if p.person_id == person_id:
                return p
        raise KeyError(f"no person {person_id} in the world (ids: {[p.person_id for p in self.people]})")

    def set_state(self, state: BodyState | Mapping[str, Any], time_s: float) -> None:
        """The game's ``body.state`` for every `LabPatient` in the world."""
        for p in self.people:
            if isinstance(p, LabPatient):
                p.set_state(state, time_s)

    def truth(self, time_s: float) -> dict[int, np.ndarray]:
        return {p.person_id: p.truth_joints(time_s) for p in self.people}
