"""The simulated patient seen by a simulated passive optical tracker, live: one frame of anonymous points at a time.

`LiveSubject` holds a random subject with a marker layout (the same person the calibration trial was recorded
from, when made with `from_trial`), turns the simulated patient's state (treadmill speed, arm elevations, head
angles) into joint rotations, and `capture` makes the frame's point cloud with noise, occlusion bursts and ghosts,
shuffled as a tracker delivers it.

>>> import numpy as np
>>> subject = LiveSubject.from_seed(1)
>>> state = BodyState(speed_kmh=3.0, elevation_deg={"left": 90.0, "right": 0.0})
>>> cloud = subject.capture(state, dt_s=1 / 60)
>>> cloud.shape[1], len(cloud) >= 30
(3, True)
>>> wrist = subject.joint_mm(state)[subject.body.index("hand_l")]
>>> bool(wrist[0] > 300)                   # the left arm raised forward: the wrist is in front of the body
True
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.simulate.body import Body
from mocap.simulate.markers import Artefacts, MarkerLayout, marker_positions_mm
from mocap.simulate.motion import Motion, gait_angles, pose, stride_frequency_hz
from mocap.simulate.trial import simulate_trial

LAB = Artefacts(noise_sd_mm=1.0, occlusion_fraction=0.02, ghosts_per_s=0.5, jump_probability=0.0)
OCCLUSION_BURST_FRAMES = 12       # mean length of a marker's occlusion (0.2 s at 60 Hz)


@dataclass
class BodyState:
    """What the simulated patient does now (the simulated_patient node publishes it as ``body.state``)."""
    speed_kmh: float = 0.0
    elevation_deg: dict = field(default_factory=lambda: {"left": 0.0, "right": 0.0})   # 0 hanging, 180 overhead
    head_deg: dict = field(default_factory=lambda: {"flexion": 0.0, "lateral": 0.0, "rotation": 0.0})
    azimuth_deg: dict = field(default_factory=lambda: {"left": 0.0, "right": 0.0})     # 0 ahead, +90 to the right

    @classmethod
    def from_value(cls, value: dict) -> BodyState:
        return cls(float(value.get("speed_kmh", 0.0)), dict(value.get("elevation_deg", {})),
                   dict(value.get("head_deg", {})), dict(value.get("azimuth_deg", {})))


class LiveSubject:
    def __init__(self, body: Body, layout: MarkerLayout, artefacts: Artefacts = LAB, seed: int = 0) -> None:
        self.body, self.layout, self.artefacts = body, layout, artefacts
        self.rng = np.random.default_rng(seed + 1000)
        self.phase = 0.0
        self._hidden = np.zeros(len(layout.names), dtype=bool)
        self._ghosts: list[list] = []       # [position, frames left]

    @classmethod
    def from_seed(cls, seed: int, artefacts: Artefacts = LAB) -> LiveSubject:
        trial = simulate_trial(seed=seed, motion="gym", seconds=0.1, artefacts=artefacts)
        return cls(trial.body, trial.layout, artefacts, seed)

    def motion(self, state: BodyState) -> Motion:
        """One frame of joint rotations for ``state`` (the walking phase advances in `capture`)."""
        body = self.body
        motion = Motion(60.0, np.array([[0.0, 0.0, body.root_height_m]]), np.zeros((1, 3)),
                        {s.name: np.zeros((1, 3)) for s in body.segments[1:]})
        if state.speed_kmh > 0.1:
            angles, hip_height = gait_angles(body, state.speed_kmh, np.array([self.phase]))
            for name, angle in angles.items():
                motion.joint_rotvec[name][0, 1] = angle[0]
            motion.root_position_m[0, 2] = hip_height - body.segments[body.index("thigh_l")].offset_m[2]
        for side, s, sign in (("left", "l", -1.0), ("right", "r", 1.0)):
            # Hanging (the T-pose arm turned down), then raised forward through the sagittal plane.
            # Then swung about the vertical by the azimuth (+ to the patient's right, lab -y): a pointing arm.
            elevation = np.radians(float(state.elevation_deg.get(side, 0.0)))
            azimuth = np.radians(float(state.azimuth_deg.get(side, 0.0)))
            arm = (Rotation.from_euler("z", -azimuth) * Rotation.from_euler("y", -elevation)
                   * Rotation.from_euler("x", sign * np.pi / 2))
            motion.joint_rotvec[f"upper_arm_{s}"][0] = arm.as_rotvec()
            motion.joint_rotvec[f"forearm_{s}"][0] = Rotation.from_euler("y", -np.radians(10)).as_rotvec()
        head = state.head_deg
        # The inverse of `mocap.parameters.head.head_angles_deg`: flexion, then lateral, then rotation.
        motion.joint_rotvec["head"][0] = Rotation.from_euler(
            "YXZ", [head.get("flexion", 0.0), -head.get("lateral", 0.0), head.get("rotation", 0.0)],
            degrees=True).as_rotvec()
        return motion

    def joint_mm(self, state: BodyState) -> np.ndarray:
        centres, _ = pose(self.body, self.motion(state))
        return centres[0] * 1000.0

    def capture(self, state: BodyState, dt_s: float) -> np.ndarray:
        """This frame's anonymous points (n, 3) in mm, in random order."""
        if state.speed_kmh > 0.1:
            self.phase = (self.phase + dt_s * stride_frequency_hz(state.speed_kmh)) % 1.0
        centres, rotations = pose(self.body, self.motion(state))
        exact = marker_positions_mm(self.layout, centres, rotations)[0]
        a, rng = self.artefacts, self.rng
        seen = exact + rng.normal(scale=a.noise_sd_mm, size=exact.shape)
        start = a.occlusion_fraction / (OCCLUSION_BURST_FRAMES * max(1e-9, 1 - a.occlusion_fraction))
        flips = rng.random(len(self._hidden))
        self._hidden = np.where(self._hidden, flips > 1 / OCCLUSION_BURST_FRAMES, flips < start)
        points = [seen[~self._hidden]]
        if rng.random() < a.ghosts_per_s * dt_s:
            anchor = exact[rng.integers(len(exact))]
            life = max(1, int(rng.uniform(*a.ghost_life_s) / dt_s))
            self._ghosts.append([anchor + rng.normal(scale=80.0, size=3), life])
        self._ghosts = [[p, n - 1] for p, n in self._ghosts if n > 1]
        if self._ghosts:
            points.append(np.array([p for p, _ in self._ghosts]))
        cloud = np.concatenate(points)
        return cloud[rng.permutation(len(cloud))]
