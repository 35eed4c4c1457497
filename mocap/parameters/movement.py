"""From tracked postures to the movement parameters the game reads (reference 4.3.3.1): one object per patient
that turns every `TrackedFrame` into named bus values, and keeps the per-movement records a therapist reviews.

Signals (units in the names; positions in the game's convention, x right, y forward, z up, metres above the floor):
``gait.speed_kmh``, ``gait.heel_strike`` (the side, on the frame it is known), ``hand.<side>.pos_m``,
``shoulder.<side>.pos_m`` and ``head.pos_m`` (the head's centre: where the menus' body pointer starts a ray and
the arm's extension), ``hand.<side>.speed_m_s``, ``reach.<side>.height_m`` (the wrist now), ``reach.<side>.peak_m`` and
``reach.<side>.above_shoulder_m`` (on the frame a reach's top is confirmed), ``head.<axis>_deg`` and
``head.<axis>_dps`` for flexion, lateral and rotation, ``head.movement`` (axis and peak, when one ends), and
``mocap.labelled`` / ``mocap.residual_mm`` / ``mocap.tracking`` about the tracker itself.

>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> from mocap.track.model import TrackingModel
>>> from mocap.track.tracker import Tracker
>>> trial = simulate_trial(seed=2, motion="head", seconds=6.0)
>>> skeleton = truth_skeleton(trial.body, trial.layout)
>>> model = TrackingModel.from_skeleton(skeleton)
>>> tracker, parameters = Tracker(model), MovementParameters(model, skeleton)
>>> values = [parameters.update(k / 60.0, tracker.step(p)) for k, p in enumerate(trial.points_mm)]
>>> max(v["head.lateral_deg"] for v in values) > 25
True
>>> head, shoulder = values[-1]["head.pos_m"], values[-1]["shoulder.left.pos_m"]
>>> 0.1 < head[2] - shoulder[2] < 0.4                      # the head's centre above the shoulder, in metres
True
"""
from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mocap.parameters.gait import WalkingSpeed
from mocap.parameters.head import AXES, HeadMovements, head_angles_deg
from mocap.parameters.reach import ReachDetector
from mocap.poi import body_frame
from mocap.skeleton import Skeleton
from mocap.track.model import TrackingModel
from mocap.track.tracker import TrackedFrame

SIDES = {"left": "l", "right": "r"}
HEAD_CENTRE_ABOVE_NECK_MM = 110.0      # the head's centre (between the eyes) along the head segment from its joint


class MovementParameters:
    def __init__(self, model: TrackingModel, skeleton: Skeleton, walking_direction: ArrayLike | None = None,
                 floor_mm: float = 0.0,
                 rate_hz: float = 60.0, log_length: int | None = None) -> None:
        self.model = model
        forward, left, up = body_frame(skeleton)
        self.axes = np.stack([forward, left, up], axis=1)
        self.floor_mm = floor_mm
        self.gait = WalkingSpeed(forward if walking_direction is None else walking_direction)
        self.reaches = {side: ReachDetector(side, floor_mm, rate_hz) for side in SIDES}
        self.head = HeadMovements(rate_hz)
        # The last ``log_length`` movements (all of them when None: a file tracked whole).
        self.reach_log: deque = deque(maxlen=log_length)
        self.head_log: deque = deque(maxlen=log_length)
        self._poi = {name: k for k, name in enumerate(model.poi_names)}
        self._segment = {name: k for k, name in enumerate(model.segment_names)}
        self._last_wrist: dict[str, tuple[float, np.ndarray]] = {}
        self._head_centre_mm = up * HEAD_CENTRE_ABOVE_NECK_MM      # in the head segment's frame (= reference pose)

    def _game_position_m(self, point_mm: np.ndarray) -> tuple[float, float, float]:
        """Lab millimetres to the game's metres: x to the patient's right, y forward, z up from the floor."""
        forward, left, up = self.axes.T
        return (float(-(point_mm @ left)) / 1000, float(point_mm @ forward) / 1000,
                float(point_mm @ up - self.floor_mm) / 1000)

    def update(self, time_s: float, frame: TrackedFrame) -> dict[str, Any]:
        values: dict[str, Any] = {"mocap.labelled": round(frame.labelled_fraction, 4),
                                  "mocap.residual_mm": frame.residual_mm, "mocap.tracking": frame.tracking}
        if not frame.tracking:
            return values
        pois = self.model.poi_positions(frame.world, frame.origin_mm)
        poi = {name: pois[k] for name, k in self._poi.items()}
        heels = {side: poi.get(f"heel_{s}", poi.get(f"ankle_{s}")) for side, s in SIDES.items()}
        if all(h is not None for h in heels.values()):
            speed = self.gait.update(time_s, heels)
            if speed is not None:
                values["gait.speed_kmh"] = speed
            for side, _ in self.gait.heel_strikes:
                values["gait.heel_strike"] = side
        if "head" in self._segment:
            k = self._segment["head"]
            values["head.pos_m"] = self._game_position_m(frame.origin_mm[k] + frame.world[k] @ self._head_centre_mm)
        for side, s in SIDES.items():
            shoulder = poi.get(f"shoulder_{s}")
            if shoulder is not None:
                values[f"shoulder.{side}.pos_m"] = self._game_position_m(shoulder)
            wrist = poi.get(f"wrist_{s}")
            if wrist is None:
                continue
            values[f"hand.{side}.pos_m"] = self._game_position_m(wrist)
            values[f"reach.{side}.height_m"] = values[f"hand.{side}.pos_m"][2]
            if side in self._last_wrist and time_s > self._last_wrist[side][0]:
                t0, w0 = self._last_wrist[side]
                values[f"hand.{side}.speed_m_s"] = float(np.linalg.norm(wrist - w0)) / 1000 / (time_s - t0)
            self._last_wrist[side] = (time_s, wrist)
            reach = self.reaches[side].update(time_s, wrist, poi.get(f"shoulder_{s}"))
            if reach is not None:
                self.reach_log.append(reach)
                values[f"reach.{side}.peak_m"] = reach.height_mm / 1000
                values[f"reach.{side}.above_shoulder_m"] = reach.above_shoulder_mm / 1000
        if "head" in self._segment and "upper_torso" in self._segment:
            angles = head_angles_deg(frame.world[self._segment["upper_torso"]], frame.world[self._segment["head"]],
                                     self.axes)
            velocity, movements = self.head.update(time_s, angles)
            for k, axis in enumerate(AXES):
                values[f"head.{axis}_deg"] = float(angles[k])
                values[f"head.{axis}_dps"] = float(velocity[k])
            for movement in movements:
                self.head_log.append(movement)
                values["head.movement"] = (movement.axis, round(movement.peak_deg, 2))
        return values
