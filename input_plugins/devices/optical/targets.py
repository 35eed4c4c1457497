"""``rigid_targets``: 6-DOF targets (head band, pointer, treadmill frame) found in ``mocap.points``.

A filter on any ``mocap.points`` stream (a ``marker_source``, ``optical_reconstruction``, ``simulated_markers``):
for every target seen in a frame it emits ``target.<name>.pose`` = (x, y, z, h, p, r), position in m and
heading (about z), pitch (about x) and roll (about y) in degrees, lab axes, the same convention as ``pointer.pose``
(`input_plugins.devices.hydra.codec`). A target hidden for a frame or two keeps its predicted pose; hidden longer,
it is not published and its signal goes stale on the bus (lost after 0.5 s). The finding and posing is
`mocap.optical.targets` (distance tables, maximum clique, Horn, DESP).

``mocap.points`` is passed on, and so is every other sample (the skeleton, speech, EMG...). With
``remove_target_points: true`` the targets' markers (and any point within 10 mm of where a target has one, and
the frame's empty NaN rows) are taken out of the points first, so the skeleton tracker downstream does not mistake
a head band for the head.

Rig snippet::

    - type: mocap_tracker
      inputs:
        - type: rigid_targets
          targets: [head_band, pointer]         # built-in names, or target YAML files
          pointer_target: pointer               # also drive pointer.pose (the island's walk) with it
          remove_target_points: true
          inputs:
            - type: optical_reconstruction

>>> import numpy as np
>>> from input_plugins.sample import Sample
>>> from mocap.optical.targets import builtin_targets
>>> node = RigidTargetsNode({"targets": ["pointer"], "remove_target_points": True})
>>> node.open()
>>> out = []
>>> node.connect(out.append)
>>> pointer = builtin_targets(["pointer"])[0].markers_mm
>>> body = np.array([[0.0, 0.0, 1000.0], [300.0, 0.0, 1400.0]])
>>> node.on_sample(Sample(0.0, "mocap.points", np.vstack([body, pointer + [100.0, 200.0, 1100.0]]), "mm"))
>>> [(s.stream, s.value) for s in out[:-1]]
[('target.pointer.pose', (0.1, 0.2, 1.1, 0.0, 0.0, 0.0))]
>>> out[-1].stream, out[-1].value.tolist() == body.tolist()
('mocap.points', True)
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from input_plugins.devices.markers.source import POINTS
from input_plugins.node import Filter, NodeError, Param
from input_plugins.sample import Sample
from mocap.optical.targets import TOLERANCE_MM, TargetFileError, TargetPose, TargetTracker, targets_from

DEFAULT_TARGETS = ["head_band", "pointer", "treadmill_frame"]


def pose_signal(pose: TargetPose) -> tuple[float, ...]:
    """(x, y, z) m and (heading, pitch, roll) deg of a target's pose, as ``pointer.pose`` carries them."""
    heading, pitch, roll = Rotation.from_matrix(pose.rotation).as_euler("ZXY", degrees=True)
    values = (*(np.asarray(pose.translation_mm) / 1000.0), heading, pitch, roll)
    return tuple(round(float(v), 6) + 0.0 for v in values)      # + 0.0: no -0.0 on the bus


class RigidTargetsNode(Filter):
    type_name = "rigid_targets"
    description = "rigid targets (head band, pointer, treadmill frame) in mocap.points: target.<name>.pose"
    params = {
        "targets": Param(list, list(DEFAULT_TARGETS), "built-in target names or target YAML files"),
        "tolerance_mm": Param(float, TOLERANCE_MM, "two distances are the same within this (about 3 SD of the "
                                                  "points' distance noise)"),
        "remove_target_points": Param(bool, False, "pass mocap.points on without the targets' markers"),
        "pointer_target": Param(str, "", "a target whose pose also drives pointer.pose (e.g. pointer)"),
        "acquire_markers": Param(int, 0, "markers a target needs to be found first (0: four, or all if it has fewer)"),
        "rate_hz": Param(float, 0.0, "the points' frame rate, to coast through dropped frames (0: learnt)"),
    }
    tracker: TargetTracker | None = None

    def open(self) -> None:
        specs = [str(s) for s in self.config["targets"]]
        try:
            targets = targets_from(specs, self.config["tolerance_mm"])
        except TargetFileError as error:
            raise NodeError(f"rigid_targets: {error}") from error
        names = [t.name for t in targets]
        pointer = self.config["pointer_target"]
        if pointer and pointer not in names:
            raise NodeError(f"rigid_targets: pointer_target {pointer!r} is none of the targets {names}; "
                            f"fix: name one of them, or add it to targets:")
        self.tracker = TargetTracker(targets, self.config["tolerance_mm"],
                                     acquire_markers=self.config["acquire_markers"] or None,
                                     rate_hz=self.config["rate_hz"] or None)

    def on_sample(self, sample: Sample) -> None:
        if sample.stream != POINTS or self.tracker is None:
            self.emit(sample)
            return
        try:
            points = np.asarray(sample.value, dtype=float)
            if points.ndim != 2 or points.shape[1] != 3:
                raise ValueError(f"shape {points.shape}")
        except (TypeError, ValueError):
            self.dropped += 1            # not a point cloud: counted, never fatal
            return
        for pose in self.tracker.step(points, sample.time_s):
            value = pose_signal(pose)
            self.emit(Sample(sample.time_s, f"target.{pose.name}.pose", value, "m, deg"))
            if pose.name == self.config["pointer_target"]:
                self.emit(Sample(sample.time_s, "pointer.pose", value, "m, deg"))
        if self.config["remove_target_points"]:
            sample = replace(sample, value=points[self.tracker.remaining()])
        self.emit(sample)

    def stats(self) -> dict[str, Any]:
        stats = super().stats()
        if self.tracker is not None:
            stats["targets"] = self.tracker.counts()
        return stats
