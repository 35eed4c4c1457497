"""``optical_cameras`` with ``source: simulated``: the simulated patient watched by a ring of simulated IR cameras.

::

    - type: optical_cameras
      source: simulated
      count: 4                   # cameras around the 3 × 3 × 2 m volume (mocap.optical.simulate.ring_of_cameras)
      cameras: ""                # empty: a simulated wand is waved and calibrated at open (mocap.optical.wand)
      inputs:
        - type: simulated_patient
          publish_body: false

It follows ``body.state`` as ``simulated_markers`` does (the same `mocap.simulate.live.LiveSubject`), but instead
of a point cloud it hands each camera the frame's exact markers and the body's capsules; every camera process
renders its IR image (`mocap.optical.simulate.render`: blobs with a luminance profile, lens distortion, sensor
noise, static reflections, markers hidden by the body) and finds its blobs, as a real camera would. With
``images: false`` a camera skips the image and adds ``noise_px`` to the projections (same occlusion): cheaper,
for slow machines. At open the skeleton is calibrated as the default rig does (the same subject's gym motion, the
real calibration; with ``skeleton_through_cameras: true`` that motion is seen through these cameras and the
reconstruction first, which takes a few minutes) and announced as ``mocap.skeleton``.

The cameras the reconstruction uses are not the true ones: without a ``cameras:`` file a wand is waved through
the volume, seen by the true cameras with 0.2 px noise, and calibrated (wand length and L-frame as in a lab), so
the whole chain carries a real calibration's error.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from input_plugins.devices.optical import messages
from input_plugins.devices.optical.cameras import OpticalCameras
from input_plugins.devices.optical.process import Shot
from input_plugins.node import NodeError
from input_plugins.plugins.tracking import SILENT_AFTER_S, FollowsPatient, SimulatedMarkers
from input_plugins.sample import Sample

log = logging.getLogger(__name__)

WAND_MM = 500.0
WAND_RATE_HZ = 30.0
CALIBRATION_NOISE_PX = 0.2
BACKGROUND_FRAMES = 5          # empty-volume frames a simulated camera masks its reflections from
SKELETON = "mocap.skeleton"


# --- the scene, in the parent ------------------------------------------------------------------------------------
class SimulatedScene:
    """The simulated subject's exact markers and body capsules for a `BodyState`, one frame at a time."""

    def __init__(self, seed: int) -> None:
        from mocap.optical.simulate import segment_radii_mm
        from mocap.simulate.live import LiveSubject
        self.subject = LiveSubject.from_seed(seed)
        self.radii_mm = segment_radii_mm(self.subject.body)
        self.parents = self.subject.body.parent_index()

    def frame(self, state: Any, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Markers (n, 3) mm and capsules (c, 7): p0_mm, p1_mm, radius_mm; the walking phase advances by dt_s."""
        from mocap.optical.simulate import body_capsules, segment_tips_mm
        from mocap.simulate.markers import marker_positions_mm
        from mocap.simulate.motion import pose, stride_frequency_hz
        subject = self.subject
        if state.speed_kmh > 0.1:
            subject.phase = (subject.phase + dt_s * stride_frequency_hz(state.speed_kmh)) % 1.0
        centres, rotations = pose(subject.body, subject.motion(state))
        markers = marker_positions_mm(subject.layout, centres, rotations)[0]
        tips = segment_tips_mm(subject.body, centres, rotations)[0]
        capsules = body_capsules(centres[0] * 1000.0, self.parents, self.radii_mm, tips_mm=tips)
        return markers, capsules_array(capsules)


def capsules_array(capsules: Any) -> np.ndarray:
    """`mocap.optical.simulate.Capsules` as one (c, 7) array, for the wire."""
    return np.hstack([capsules.p0_mm, capsules.p1_mm, capsules.radius_mm[:, None]])


def capsules_from(array: np.ndarray) -> Any:
    from mocap.optical.simulate import Capsules
    array = np.asarray(array, dtype=float).reshape(-1, 7)
    return Capsules(array[:, :3], array[:, 3:6], array[:, 6])


# --- the camera, in its process ---------------------------------------------------------------------------------
class SimulatedGrabber:
    """Renders the trigger's scene as this camera sees it (or, without images, its noisy projections)."""

    free_running = False

    def __init__(self, camera: Any, spec: dict[str, Any]) -> None:
        from mocap.optical import simulate  # noqa: F401  (imported now: the first frame is not late for it)
        self.camera = camera
        self.images = bool(spec.get("images", True))
        self.noise_px = float(spec.get("noise_px", CALIBRATION_NOISE_PX))
        self.sensor_noise = float(spec.get("sensor_noise", 2.0))
        self.rng = np.random.default_rng(int(spec.get("seed", 0)))
        self.reflections = None
        if self.images and int(spec.get("reflections", 0)) > 0:
            from mocap.optical.simulate import static_reflections
            self.reflections = static_reflections(camera, int(spec["reflections"]), rng=self.rng)

    def background(self) -> list[np.ndarray]:
        """A few frames of the empty volume (before the subject steps in), for the reflection mask."""
        if not self.images or self.reflections is None:
            return []
        from mocap.optical.simulate import render
        return [render(self.camera, np.zeros((0, 3)), reflections=self.reflections, noise_sd=self.sensor_noise,
                       rng=self.rng) for _ in range(BACKGROUND_FRAMES)]

    def grab(self, trigger: dict[str, Any] | None) -> Shot:
        if trigger is None:
            raise ValueError("a simulated camera is triggered; it has no frames of its own")
        points = trigger.get("points_mm", np.zeros((0, 3)))
        occluders = capsules_from(trigger["capsules"]) if "capsules" in trigger else None
        if not self.images:
            from mocap.optical.simulate import simulate_blobs
            centres = simulate_blobs(self.camera, points, self.noise_px, occluders=occluders, rng=self.rng)
            centres = centres[np.isfinite(centres).all(axis=1)]
            return Shot(trigger["frame"], trigger["time_s"], centres_px=centres[self.rng.permutation(len(centres))])
        from mocap.optical.simulate import render
        image = render(self.camera, points, occluders=occluders, reflections=self.reflections,
                       noise_sd=self.sensor_noise, rng=self.rng)
        return Shot(trigger["frame"], trigger["time_s"], image=image)

    def close(self) -> None:
        pass


# --- the node -------------------------------------------------------------------------------------------------------
class SimulatedCameras(FollowsPatient, OpticalCameras):
    source_kind = "simulated"
    _calibrations: ClassVar[dict[tuple[Any, ...], tuple[list[Any], dict[str, Any]]]] = {}   # per process, once
    _skeletons: ClassVar[dict[tuple[Any, ...], Any]] = {}

    def prepare(self) -> list[dict[str, Any]]:
        from mocap.optical.simulate import ring_of_cameras
        from mocap.simulate.live import BodyState
        c = self.config
        if c["count"] < 2:
            raise NodeError(f"optical_cameras: count {c['count']}; fix: give at least 2 cameras")
        self.truth = ring_of_cameras(c["count"], c["width"], c["height"], seed=c["rig_seed"])
        if c["cameras"]:
            self.cameras, self.calibration = self._camera_file(c["cameras"])
        else:
            self.cameras, self.calibration = self._wand_calibration()
        self.scene = SimulatedScene(c["seed"])
        self.state = BodyState()
        self._state_s: float | None = None
        self.skeleton = self._calibrated_skeleton() if c["skeleton"] else None
        return [{"source": "simulated", "index": i, "camera": true.to_dict(), "images": c["images"],
                 "noise_px": c["noise_px"], "sensor_noise": c["sensor_noise"], "reflections": c["reflections"],
                 "seed": 1000 * c["rig_seed"] + i} for i, true in enumerate(self.truth)]

    def _camera_file(self, path: str) -> tuple[list[Any], dict[str, Any]]:
        from mocap.optical.cameras import CameraFileError, load_camera_file
        try:
            cameras, extra = load_camera_file(path)
        except CameraFileError as error:
            raise NodeError(f"optical_cameras: {error}") from error
        names = [t.name for t in self.truth]
        if [cam.name for cam in cameras] != names:
            raise NodeError(f"optical_cameras: {path}: cameras are {[cam.name for cam in cameras]}, the simulated "
                            f"ring has {names}; fix: give the file of this ring (count, rig_seed) or leave "
                            "`cameras:` empty to calibrate it at open")
        return cameras, {"source": str(path), **(extra.get("calibration") or {})}

    def _wand_calibration(self) -> tuple[list[Any], dict[str, Any]]:
        c = self.config
        key = (c["count"], c["width"], c["height"], c["rig_seed"], c["wand_s"])
        if key not in self._calibrations:
            cameras, report = simulated_wand_calibration(self.truth, c["wand_s"], seed=c["rig_seed"])
            log.info("optical_cameras: simulated wand calibration, reprojection %s px",
                     {k: round(v, 3) for k, v in report["reprojection_px"].items()})
            self._calibrations[key] = (cameras, report)
        return self._calibrations[key]

    def _calibrated_skeleton(self) -> Any:
        c = self.config
        if not c["skeleton_through_cameras"]:
            # As the default rig: the same subject's gym motion seen by the simulated tracker, calibrated once per
            # process (shared with simulated_markers' cache).
            return SimulatedMarkers({"seed": c["seed"], "calibration_s": c["calibration_s"]},
                                    self.context)._calibrated()
        key = (c["seed"], c["calibration_s"], c["count"], c["width"], c["height"], c["rig_seed"], c["cameras"],
               c["wand_s"])
        if key not in self._skeletons:
            self._skeletons[key] = calibrate_through_cameras(c["seed"], c["calibration_s"], self.truth,
                                                            self.cameras)
        return self._skeletons[key]

    def announcements(self, now_s: float) -> list[Sample]:
        return [Sample(now_s, SKELETON, self.skeleton.to_dict())] if self.skeleton is not None else []

    def trigger(self, frame: int, time_s: float) -> bytes | None:
        if self._state_s is not None and time_s - self._state_s > SILENT_AFTER_S + 1.0 / self.config["rate_hz"]:
            return None                  # the patient is unplugged (F8): nobody in the volume
        points, capsules = self.scene.frame(self.state, 1.0 / self.config["rate_hz"])
        return messages.encode_frame(frame, time_s, points, capsules)


def simulated_wand_calibration(truth: list[Any], seconds: float, seed: int = 0,
                               noise_px: float = CALIBRATION_NOISE_PX) -> tuple[list[Any], dict[str, Any]]:
    """A 500 mm wand waved for ``seconds`` through the volume, seen by the ``truth`` cameras with ``noise_px``
    centroid noise, and calibrated from their true intrinsics (K, dist) with the floor from an L-frame: the
    calibrated cameras and the calibration's report."""
    from mocap.optical.cameras import Camera
    from mocap.optical.simulate import l_frame_points_mm, simulate_blobs, wand_motion
    from mocap.optical.wand import LFrame, WandObservation, calibrate_wand
    rng = np.random.default_rng(seed + 7)
    ends = wand_motion(seconds, WAND_RATE_HZ, wand_mm=WAND_MM, seed=seed)           # (frames, 2, 3)
    frames = len(ends)
    px = np.full((frames, len(truth), 2, 2), np.nan)
    for c, camera in enumerate(truth):
        seen = simulate_blobs(camera, ends.reshape(-1, 3), noise_px, rng=rng).reshape(frames, 2, 2)
        both = np.isfinite(seen).all(axis=(1, 2))
        px[both, c] = seen[both]
    model = l_frame_points_mm()
    floor_blobs = []
    for camera in truth:
        seen = simulate_blobs(camera, model, noise_px, rng=rng)
        floor_blobs.append(seen[np.isfinite(seen).all(axis=1)])
    intrinsics = [Camera(cam.name, cam.width, cam.height, cam.K, cam.dist, np.eye(3), np.zeros(3)) for cam in truth]
    result = calibrate_wand(WandObservation([cam.name for cam in truth], px), intrinsics, WAND_MM,
                            floor=LFrame(model, floor_blobs))
    return result.cameras, result.report()


def calibrate_through_cameras(seed: int, seconds: float, truth: list[Any], cameras: list[Any],
                              noise_px: float = CALIBRATION_NOISE_PX) -> Any:
    """The subject's skeleton, calibrated (`mocap.calibrate.pipeline`) from its gym motion as the cameras see it:
    the true cameras' noisy projections (body occlusion included), reconstructed with the calibrated ``cameras``.
    Should the calibration refuse it, the simulator's true skeleton (logged)."""
    from mocap.calibrate.pipeline import CalibrationOptions, calibrate
    from mocap.io import PointData
    from mocap.optical.reconstruct import Reconstructor
    from mocap.simulate.trial import simulate_trial
    from mocap.simulate.truth import truth_skeleton
    trial = simulate_trial(seed=seed, motion="gym", seconds=seconds)
    points = trial_through_cameras(trial, truth, Reconstructor(cameras), noise_px, np.random.default_rng(seed))
    width = max(1, max(len(p) for p in points))
    padded = np.full((len(points), width, 3), np.nan)
    for f, p in enumerate(points):
        padded[f, :len(p)] = p
    result = calibrate(PointData(Path("simulated gym motion, through the cameras"), trial.rate_hz, [], padded),
                       CalibrationOptions())
    if result.ok and result.skeleton is not None and result.skeleton.template == "full_body":
        log.info("optical_cameras: calibrated the simulated subject (%.1f mm² error)", result.error_mm2)
        return result.skeleton
    log.warning("optical_cameras: calibration gave %s; tracking with the simulator's true skeleton",
                result.problems or result.warnings or "nothing")
    return truth_skeleton(trial.body, trial.layout)


def trial_markers_and_capsules(trial: Any) -> tuple[np.ndarray, list[Any]]:
    """A `mocap.simulate.trial.Trial`'s exact markers (frames, markers, 3) and its body capsules per frame."""
    from mocap.optical.simulate import body_capsules, segment_radii_mm, segment_tips_mm
    from mocap.simulate.markers import marker_positions_mm
    from mocap.simulate.motion import pose
    centres, rotations = pose(trial.body, trial.motion)
    exact = marker_positions_mm(trial.layout, centres, rotations)
    tips = segment_tips_mm(trial.body, centres, rotations)
    radii, parents = segment_radii_mm(trial.body), trial.body.parent_index()
    capsules = [body_capsules(centres[f] * 1000.0, parents, radii, tips_mm=tips[f]) for f in range(len(exact))]
    return exact, capsules


def trial_through_cameras(trial: Any, truth: list[Any], reconstructor: Any, noise_px: float,
                          rng: np.random.Generator) -> list[np.ndarray]:
    """Each frame of ``trial`` seen by the ``truth`` cameras (noisy projections, body occlusion) and reconstructed:
    the unlabelled points (n_f, 3) mm per frame."""
    from mocap.optical.simulate import simulate_blobs
    exact, capsules = trial_markers_and_capsules(trial)
    out = []
    for f in range(len(exact)):
        views = []
        for camera in truth:
            seen = simulate_blobs(camera, exact[f], noise_px, occluders=capsules[f], rng=rng)
            seen = seen[np.isfinite(seen).all(axis=1)]
            views.append(seen[rng.permutation(len(seen))])
        out.append(reconstructor.reconstruct(views).points_mm)
    return out

