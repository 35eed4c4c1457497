"""A simple moving skeleton and simulated depth-sensor views of it, for the fusion tests (until the simulated world
of `mocap.markerless.simulate` exists, and as a fixed, fast world afterwards).

`walker(t)`: canonical joints of a person walking at ``speed`` along ``heading`` (a 0.9 Hz gait: legs, arms
swinging, pelvis bobbing). `Sensor.observe`: what a Kinect-like sensor reports: joints inside its field of view and
range, noise growing with distance (first-order autoregressive, as a depth sensor's joints wobble rather than
flicker), the limbs on the far side of the body "inferred" (confidence 0.5, biased by a fixed offset), random
drop-outs, a small extrinsic error of its own, and a new track id whenever it re-acquires someone.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.markerless.joints import INDEX, JOINTS
from mocap.markerless.pose import PersonPose, PoseMessage

J = len(JOINTS)


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def body(phase: float, reach: float = 0.0) -> np.ndarray:
    """(J, 3) joints in the body frame (x forward, y left, z up, pelvis over the origin) at a gait phase (rad)."""
    p = np.zeros((J, 3))
    down = np.array([0.0, 0.0, -1.0])
    pelvis = np.array([0.0, 0.0, 0.95 + 0.02 * np.cos(2 * phase)])
    p[INDEX["pelvis"]] = pelvis
    p[INDEX["spine_mid"]] = pelvis + [0.0, 0.0, 0.28]
    neck = pelvis + [0.0, 0.0, 0.55]
    p[INDEX["neck"]] = neck
    head = neck + [0.02, 0.0, 0.15]
    p[INDEX["head"]] = head
    p[INDEX["nose"]] = head + [0.10, 0.0, 0.0]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        swing = 0.45 * np.sin(phase) * sign                    # hip flexion (rad), the left leg forward at phase π/2
        knee_flex = 0.6 * max(0.0, np.sin(phase * 1.0 + (0 if sign > 0 else np.pi) - 0.6))
        p[INDEX[f"eye_{side}"]] = head + [0.08, 0.03 * sign, 0.03]
        p[INDEX[f"ear_{side}"]] = head + [0.0, 0.075 * sign, 0.0]
        hip = pelvis + [0.0, 0.1 * sign, -0.02]
        knee = hip + _rot_y(-swing) @ down * 0.45
        ankle = knee + _rot_y(-swing + knee_flex) @ down * 0.43
        p[INDEX[f"hip_{side}"]], p[INDEX[f"knee_{side}"]], p[INDEX[f"ankle_{side}"]] = hip, knee, ankle
        foot_dir = _rot_y(-swing + knee_flex * 0.3) @ np.array([1.0, 0.0, 0.0])
        p[INDEX[f"heel_{side}"]] = ankle - foot_dir * 0.05 + [0, 0, -0.06]
        p[INDEX[f"foot_{side}"]] = ankle + foot_dir * 0.16 + [0, 0, -0.06]
        shoulder = neck + [0.0, 0.18 * sign, -0.03]
        arm = -0.8 * swing - (reach if side == "r" else 0.0)
        elbow = shoulder + _rot_y(arm) @ down * 0.30
        forearm = _rot_y(arm - 0.35) @ down
        wrist = elbow + forearm * 0.26
        p[INDEX[f"shoulder_{side}"]], p[INDEX[f"elbow_{side}"]], p[INDEX[f"wrist_{side}"]] = shoulder, elbow, wrist
        p[INDEX[f"hand_{side}"]] = wrist + forearm * 0.08
    return p


@dataclass
class Walker:
    """A person walking from ``start_m`` along ``heading_rad`` at ``speed_m_s`` between ``t0_s`` and ``t1_s``."""
    start_m: tuple[float, float]
    heading_rad: float = 0.0
    speed_m_s: float = 1.0
    t0_s: float = 0.0
    t1_s: float = 1e9
    cadence_hz: float = 0.9

    def present(self, t: float) -> bool:
        return self.t0_s <= t <= self.t1_s

    def joints(self, t: float) -> np.ndarray:
        tau = min(max(t, self.t0_s), self.t1_s) - self.t0_s
        rot = _rot_z(self.heading_rad)
        centre = np.array([*self.start_m, 0.0]) + rot @ np.array([self.speed_m_s * tau, 0.0, 0.0])
        return np.asarray(body(2 * np.pi * self.cadence_hz * tau) @ rot.T + centre)


@dataclass
class Sensor:
    """A Kinect-like depth sensor at ``position_m`` looking along ``yaw_rad`` (horizontal)."""
    name: str
    position_m: tuple[float, float, float]
    yaw_rad: float
    seed: int = 0
    fov_h_deg: float = 70.6
    range_m: tuple[float, float] = (0.5, 4.5)
    sigma0_m: float = 0.008
    sigma_per_m2: float = 0.004
    dropout: float = 0.03
    extrinsic_error: tuple[float, float] = (0.01, 0.5)      # metres, degrees
    ar_rho: float = 0.7
    inferred_bias_m: float = 0.12
    rng: np.random.Generator = field(init=False)
    _ar: dict[int, np.ndarray] = field(init=False, default_factory=dict)
    _bias: np.ndarray = field(init=False)
    _ids: dict[int, int] = field(init=False, default_factory=dict)
    _next: int = field(init=False, default=1)
    _frame: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        shift_m, angle_deg = self.extrinsic_error
        self._err_rot = _rot_z(np.radians(angle_deg) * self.rng.choice([-1, 1]))
        direction = self.rng.normal(size=3)
        self._err_shift = shift_m * direction / np.linalg.norm(direction)
        bias = self.rng.normal(size=(J, 3))
        self._bias = self.inferred_bias_m * bias / np.linalg.norm(bias, axis=1, keepdims=True)

    def observe(self, t: float, people: dict[int, np.ndarray]) -> PoseMessage:
        """People (truth id -> (J, 3) joints) as this sensor reports them at time t."""
        out: list[PersonPose] = []
        eye = np.array(self.position_m)
        axis = np.array([np.cos(self.yaw_rad), np.sin(self.yaw_rad)])
        half = np.radians(self.fov_h_deg / 2)
        for truth_id, joints in people.items():
            rel = joints[:, :2] - eye[:2]
            dist = np.linalg.norm(joints - eye, axis=1)
            ang = np.abs(np.arctan2(rel[:, 0] * axis[1] - rel[:, 1] * axis[0], rel @ axis))
            inside = (ang < half) & (dist > self.range_m[0]) & (dist < self.range_m[1])
            if not inside[INDEX["pelvis"]] or inside.sum() < 10:
                self._ids.pop(truth_id, None)
                self._ar.pop(truth_id, None)
                continue
            if truth_id not in self._ids:
                self._ids[truth_id] = self._next
                self._next += 1
            sigma = self.sigma0_m + self.sigma_per_m2 * dist ** 2
            white = self.rng.normal(size=(J, 3)) * sigma[:, None]
            ar = self._ar.get(truth_id)
            ar = white if ar is None else self.ar_rho * ar + np.sqrt(1 - self.ar_rho ** 2) * white
            self._ar[truth_id] = ar
            seen = joints + ar
            conf = np.where(inside, 1.0, 0.0)
            # the far side of the body: the body's left axis against the direction to the sensor
            left = joints[INDEX["hip_l"]] - joints[INDEX["hip_r"]]
            to_sensor = eye - joints[INDEX["pelvis"]]
            side = float(np.dot(left[:2], to_sensor[:2]) / (np.linalg.norm(left[:2]) * np.linalg.norm(to_sensor[:2])))
            far = "r" if side > 0.3 else "l" if side < -0.3 else None
            if far is not None:
                hidden = np.array([n.endswith("_" + far) and not n.startswith(("eye", "ear", "hip", "shoulder"))
                                   for n in JOINTS]) & inside
                conf[hidden] = 0.5
                seen[hidden] += self._bias[hidden]
            drop = self.rng.random(J) < self.dropout
            conf[drop] = 0.0
            seen = (seen - eye) @ self._err_rot.T + eye + self._err_shift
            seen[conf <= 0] = np.nan
            out.append(PersonPose(self._ids[truth_id], seen, conf))
        self._frame += 1
        return PoseMessage(self.name, t, self._frame, out)


def walk_through(seed: int = 0, bystander: bool = False) -> tuple[list[Sensor], dict[int, Walker], float]:
    """Three sensors side by side 2.5 m apart at 1.3 m (as 5.4.4.2), 3 m from the line a subject walks along;
    with ``bystander``, a second person crosses the view at x = 1 m from t = 3 s."""
    sensors = [Sensor(f"k{k}", (x, 3.0, 1.3), -np.pi / 2, seed=seed * 10 + k) for k, x in enumerate((-2.5, 0.0, 2.5))]
    people = {1: Walker((-4.5, 0.0), 0.0, 1.0, 0.0, 9.0)}
    if bystander:
        people[2] = Walker((1.0, 2.5), -np.pi / 2, 1.2, 3.0, 7.0)
    return sensors, people, 9.0


def run(sensors: list[Sensor], people: dict[int, Walker], duration_s: float, rate_hz: float = 30.0
        ) -> list[tuple[float, dict[int, np.ndarray], list[PoseMessage]]]:
    """(time, truth joints by id, the sensors' messages) per frame."""
    frames = []
    for k in range(int(duration_s * rate_hz)):
        t = k / rate_hz
        truth = {pid: w.joints(t) for pid, w in people.items() if w.present(t)}
        frames.append((t, truth, [s.observe(t, truth) for s in sensors]))
    return frames
