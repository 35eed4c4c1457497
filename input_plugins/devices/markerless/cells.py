"""Cells: one sensor and what turns it into poses, behind one protocol (5.4.2's cell, Fig. 5.3 a).

A cell is built from its rig entry (``cell:`` its name, ``type:`` its kind, and the kind's options) by `make_cell`,
in whichever process runs it (`input_plugins.devices.markerless.process`). A *triggered* cell answers every trigger
of its parent with one `mocap.markerless.pose.PoseMessage` (an empty one when it sees nobody: the node clears it);
a *free-running* cell (a webcam) delivers what its device gives, whenever it gives it.

==========================  ==========================================================  =====================
``type``                    what                                                         runs
==========================  ==========================================================  =====================
``simulated_depth_sensor``  the simulated world's people seen by a simulated Kinect        triggered (the truth
                            (`mocap.markerless.simulate.depth_sensor`): field of view,    comes in the trigger)
                            range, noise growing with distance, self-occlusion, NiTE
                            confidence levels, users lost at the frustum's edge
``kinect_recording``        a Kinect v2 joint file (KERAAL's) replayed on the graph's      triggered (the
                            clock (`mocap.markerless.kinect_file`), placed in the lab by    trigger's time picks
                            the cell's pose                                                 the frame)
``kinect_live``             an Azure Kinect / Orbbec Femto through its Python SDK          free running
                            (pyk4a + body tracking, pyorbbecsdk); `KinectLiveCell.probe`
                            says what is missing here
``webcam``                  OpenCV capture and MediaPipe Pose                              free running
                            (`input_plugins.devices.markerless.webcam`)
==========================  ==========================================================  =====================

Every cell's pose in the lab: ``position_m: [x, y, z]``, ``yaw_deg`` (about z, 0 looking along +x, 90 along +y),
``pitch_deg`` (down is negative), in lab axes (x forward, y left, z up).

>>> cell = make_cell({"cell": "k1", "type": "simulated_depth_sensor", "position_m": [2.5, 0.0, 1.3],
...                   "yaw_deg": 180.0, "frame_rate": 30})
Traceback (most recent call last):
...
ValueError: cell k1: unknown option 'frame_rate' for simulated_depth_sensor; known: extrinsics, face_tracking, ...
>>> sorted(CELL_TYPES)
['kinect_live', 'kinect_recording', 'simulated_depth_sensor', 'webcam']
"""
from __future__ import annotations

import importlib
import importlib.util
from dataclasses import replace
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from input_plugins.devices.markerless import webcam
from input_plugins.devices.markerless.geometry import lab_from_sensor

if TYPE_CHECKING:
    from mocap.markerless.pose import PoseMessage

_POSE_KEYS = ("position_m", "yaw_deg", "pitch_deg")


class Cell(Protocol):
    name: str
    triggered: bool

    def observe(self, trigger: dict[str, Any]) -> PoseMessage | None:
        """Triggered cells: the pose for this trigger (``frame``, ``time_s``, ``people``); None: nothing now."""

    def read(self) -> list[PoseMessage]:
        """Free-running cells: every pose the device delivered since the last call (never blocks long)."""

    def close(self) -> None:
        """Release the device."""


class CellBase:
    """What every cell kind shares: its name, options checked against ``options`` (name -> default), its pose."""

    kind: ClassVar[str] = ""
    triggered: ClassVar[bool] = True
    options: ClassVar[dict[str, Any]] = {}

    def __init__(self, spec: dict[str, Any]) -> None:
        self.name = str(spec.get("cell") or "")
        if not self.name:
            raise ValueError(f"a {self.kind} cell without a name; fix: give it `cell: NAME`")
        extra = sorted(set(spec) - {"cell", "type"} - set(self.options) - set(_POSE_KEYS))
        if extra:
            known = ", ".join(sorted(set(self.options) | set(_POSE_KEYS)))
            raise ValueError(f"cell {self.name}: unknown option {extra[0]!r} for {self.kind}; known: {known}")
        self.config = {**self.options, **{k: v for k, v in spec.items() if k in self.options}}
        position = spec.get("position_m", [0.0, 0.0, 1.3])
        try:
            self.position_m = np.asarray(position, dtype=float).reshape(3)
            self.yaw_deg = float(spec.get("yaw_deg", 0.0))
            self.pitch_deg = float(spec.get("pitch_deg", 0.0))
        except (TypeError, ValueError) as error:
            raise ValueError(f"cell {self.name}: position_m must be [x, y, z] metres and yaw_deg, pitch_deg "
                             f"numbers (got position_m {position!r}): {error}") from error
        if not np.isfinite(self.position_m).all():
            raise ValueError(f"cell {self.name}: position_m {position!r} is not finite")
        self.frames = 0

    @classmethod
    def probe(cls) -> str:
        return "usable"

    def observe(self, trigger: dict[str, Any]) -> PoseMessage | None:
        raise NotImplementedError(f"{self.kind} runs free; it has no triggered frames")

    def read(self) -> list[PoseMessage]:
        return []

    def close(self) -> None:
        pass


class SimulatedDepthSensorCell(CellBase):
    """The simulated Kinect (`mocap.markerless.simulate.depth_sensor.SimulatedDepthSensor`) at the cell's pose; the
    people it looks at come in each trigger (the world lives in the root, so every cell sees the same instant).

    ``extrinsics`` (``{position_m, yaw_deg, pitch_deg}``) is the pose the cell *believes* (its calibration), used
    to put the joints into the lab; without it the true pose (a perfect calibration). ``joint_set`` is
    ``kinect_v2`` (what the Kinect v2 SDK gives) or ``all`` (ears and heels too, as Azure Kinect's tracker)."""

    kind = "simulated_depth_sensor"
    options = {"fov_h_deg": 70.6, "fov_v_deg": 60.0, "range_m": [0.5, 4.5], "seed": 0, "joint_set": "kinect_v2",
               "face_tracking": True, "noise": {}, "extrinsics": {}, "max_people": 6}

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        from mocap.markerless.simulate.depth_sensor import SimulatedDepthSensor
        c = self.config
        believed = c["extrinsics"] or None
        if believed is not None:
            believed = self._sensor_pose(believed, "extrinsics")
        self.sensor = SimulatedDepthSensor(
            self.name, self._sensor_pose({"position_m": self.position_m.tolist(), "yaw_deg": self.yaw_deg,
                                          "pitch_deg": self.pitch_deg}, "position_m"),
            fov_h_deg=float(c["fov_h_deg"]), fov_v_deg=float(c["fov_v_deg"]),
            range_m=(float(c["range_m"][0]), float(c["range_m"][1])), seed=int(c["seed"]),
            noise=dict(c["noise"]) or None, joint_set=str(c["joint_set"]), face_tracking=bool(c["face_tracking"]),
            max_people=int(c["max_people"]), believed_pose=believed)

    def _sensor_pose(self, value: Any, where: str) -> dict[str, Any]:
        """A rig pose as the simulator takes it: its pitch is positive *down*, the rig's (as every cell's) up."""
        if not isinstance(value, dict) or "position_m" not in value:
            raise ValueError(f"cell {self.name}: {where} must be {{position_m: [x, y, z], yaw_deg, pitch_deg}}, "
                             f"got {value!r}")
        return {"position_m": value["position_m"], "yaw_deg": float(value.get("yaw_deg", 0.0)),
                "pitch_deg": -float(value.get("pitch_deg", 0.0))}

    @classmethod
    def probe(cls) -> str:
        return "simulated" if importlib.util.find_spec("mocap.markerless.simulate") else \
            "unavailable: mocap.markerless.simulate is not installed"

    def observe(self, trigger: dict[str, Any]) -> PoseMessage | None:
        people = {int(p["id"]): truth_array(p["positions_m"]) for p in trigger.get("people", [])}
        message = self.sensor.observe(float(trigger["time_s"]), people)
        self.frames += 1
        return replace(message, cell=self.name, frame=int(trigger["frame"]), time_s=float(trigger["time_s"]))


def truth_array(rows: Any) -> np.ndarray:
    """A trigger's person (J rows of [x, y, z] or None) as a (J, 3) array, NaN where unknown."""
    return np.array([[np.nan] * 3 if row is None else [float(v) for v in row] for row in rows], dtype=float)


def truth_rows(positions_m: np.ndarray) -> list[list[float] | None]:
    """(J, 3) truth as the trigger carries it: rows of floats, None where a joint is unknown."""
    return [None if not np.isfinite(row).all() else [round(float(v), 6) for v in row]
            for row in np.asarray(positions_m, dtype=float)]


class KinectRecordingCell(CellBase):
    """A Kinect v2 joint file (`mocap.markerless.kinect_file`) replayed on the graph's clock: the trigger's time
    (counted from the first trigger, looped) picks the recording's frame, so a stepped clock replays it frame by
    frame on any machine. The sensor's pose is the cell's (Kinect camera space into the lab by
    `mocap.markerless.kinect_file.camera_to_lab`: yaw 180 faces a patient who faces +x), or with ``auto_placement``
    guessed from the recording (level sensor, the person over the lab's origin, feet on the floor)."""

    kind = "kinect_recording"
    options = {"path": "", "loop": True, "rate_hz": 30.0, "auto_placement": False}

    def __init__(self, spec: dict[str, Any]) -> None:
        if "yaw_deg" not in spec:
            spec = {**spec, "yaw_deg": 180.0}          # facing the patient, who faces +x
        super().__init__(spec)
        path = str(self.config["path"])
        if not path:
            raise ValueError(f"cell {self.name}: kinect_recording needs `path:` (a Kinect v2 joint file, e.g. "
                             "KERAAL's G*-Kinect-*.txt)")
        from mocap.markerless import kinect_file
        try:
            self.recording = kinect_file.read_kinect_file(path, rate_hz=float(self.config["rate_hz"]))
        except kinect_file.KinectFileError as error:
            raise ValueError(f"cell {self.name}: {error}") from error
        self.camera_to_lab = (kinect_file.auto_placement(self.recording) if self.config["auto_placement"]
                              else kinect_file.camera_to_lab(self.position_m, self.yaw_deg, self.pitch_deg))
        self._start_s: float | None = None
        self._frames: dict[int, PoseMessage] = {}

    def observe(self, trigger: dict[str, Any]) -> PoseMessage | None:
        from mocap.markerless.pose import PoseMessage
        time_s, frame = float(trigger["time_s"]), int(trigger["frame"])
        if self._start_s is None:
            self._start_s = time_s
        k = self.recording.frame_at(time_s - self._start_s, loop=bool(self.config["loop"]))
        self.frames += 1
        if k is None:
            return PoseMessage(self.name, time_s, frame, [])      # the recording is over: nobody in view
        if k not in self._frames:
            # Each frame into canonical joints and the lab once (1.5 ms each): a looped replay costs nothing after.
            self._frames[k] = self.recording.message(k, cell=self.name, camera_to_lab=self.camera_to_lab)
        return replace(self._frames[k], frame=frame, time_s=time_s)


# Python SDKs of the live depth sensors, and what each one needs besides the wheel.
LIVE_SDKS = (("pyk4a", "pip install pyk4a; it needs Microsoft's Azure Kinect SDK (libk4a) and, for skeletons, "
                       "the Azure Kinect Body Tracking SDK (k4abt) with a CUDA or DirectML GPU"),
             ("pyorbbecsdk", "pip install pyorbbecsdk (Orbbec SDK v2); an Orbbec Femto gives depth, and skeletons "
                             "through the Azure Kinect Body Tracking SDK's K4A wrapper"))


class KinectLiveCell(CellBase):
    """A live Azure Kinect / Orbbec depth sensor. Here the SDKs are probed and, where one is missing, the cell says
    precisely what and how to get it; with an SDK and a body tracker present, skeletons come through
    ``pykinect_azure`` (the k4abt bindings), the only Python route to NiTE-like skeletons from these sensors."""

    kind = "kinect_live"
    triggered = False
    options = {"device": 0, "sdk": "auto"}

    @classmethod
    def probe(cls) -> str:
        """One line for ``python -m input_plugins list``; `missing` has the whole story."""
        missing = [module for module, _ in LIVE_SDKS if importlib.util.find_spec(module) is None]
        if len(missing) == len(LIVE_SDKS):
            return ("unavailable: neither pyk4a (Azure Kinect SDK + body tracking) nor pyorbbecsdk (Orbbec SDK) is "
                    "installed")
        if importlib.util.find_spec("pykinect_azure") is None:
            return "unavailable: no body tracker (pykinect_azure with the Azure Kinect Body Tracking SDK)"
        return "usable (a sensor must be plugged in)"

    @classmethod
    def missing(cls) -> str:
        """What is missing here, and how to get it."""
        out = [f"{module} not installed ({how})" for module, how in LIVE_SDKS
               if importlib.util.find_spec(module) is None]
        if importlib.util.find_spec("pykinect_azure") is None:
            out.append("pykinect_azure not installed (the Python route to the Azure Kinect Body Tracking SDK's "
                       "skeletons: pip install pykinect_azure)")
        return "; ".join(out)

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        status = self.probe()
        if not status.startswith("usable"):
            raise ValueError(f"cell {self.name}: kinect_live {status}: {self.missing()}")
        import pykinect_azure as pykinect  # the k4abt bindings: skeletons, not only depth
        pykinect.initialize_libraries(track_body=True)
        self._device = pykinect.start_device(device_index=int(self.config["device"]))
        self._tracker = pykinect.start_body_tracker()
        self._lab = lab_from_sensor(self.position_m, self.yaw_deg, self.pitch_deg)
        import time
        self._clock = time.monotonic

    def read(self) -> list[PoseMessage]:
        from mocap.markerless.joints import from_kinect_v2
        from mocap.markerless.pose import PersonPose, PoseMessage
        capture = self._device.update()
        if capture is None:
            return []
        frame = self._tracker.update()
        people = []
        for b in range(int(frame.get_num_bodies())):
            body = frame.get_body(b)
            # Azure Kinect's 32 joints: the first 25 in Kinect v2's order are close enough for the mapping, mm in
            # the depth camera (x right, y down, z ahead) turned into the sensor's x forward, y left, z up.
            xyz_mm = np.array([[j.position.x, j.position.y, j.position.z] for j in body.joints[:25]], dtype=float)
            conf = np.array([min(1.0, int(j.confidence_level) / 2.0) for j in body.joints[:25]])
            sensor = np.column_stack([xyz_mm[:, 2], -xyz_mm[:, 0], -xyz_mm[:, 1]]) / 1000.0
            lab = sensor @ self._lab[:3, :3].T + self._lab[:3, 3]
            positions, confidence = from_kinect_v2(lab, conf)
            people.append(PersonPose(int(body.id), positions, confidence))
        self.frames += 1
        return [PoseMessage(self.name, self._clock(), self.frames, people)]

    def close(self) -> None:
        device = getattr(self, "_device", None)
        if device is not None:
            device.close()


class WebcamCell(CellBase):
    """A webcam and MediaPipe Pose: `input_plugins.devices.markerless.webcam.WebcamWorker` (capture and detection
    in a thread; its options are this cell's: ``device``, ``camera``, ``anchor``, ``fov_h_deg``, ...)."""

    kind = "webcam"
    triggered = False
    options = {k: v for k, v in webcam.OPTIONS.items() if k not in ("cell", *_POSE_KEYS)}

    @classmethod
    def probe(cls) -> str:
        return webcam.probe()

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        self.worker = webcam.WebcamWorker({**self.config, "cell": self.name, "position_m": self.position_m.tolist(),
                                           "yaw_deg": self.yaw_deg, "pitch_deg": self.pitch_deg})

    def read(self) -> list[PoseMessage]:
        out = self.worker.read()           # OSError once the device is gone: the parent restarts the cell
        self.frames += len(out)
        return list(out)

    def close(self) -> None:
        self.worker.close()


CELL_TYPES: dict[str, type[CellBase]] = {cls.kind: cls for cls in (
    SimulatedDepthSensorCell, KinectRecordingCell, KinectLiveCell, WebcamCell)}


def make_cell(spec: dict[str, Any]) -> CellBase:
    """The cell of a rig entry; ValueError naming the cell, the option and the fix for anything wrong."""
    kind = spec.get("type")
    if kind not in CELL_TYPES:
        raise ValueError(f"cell {spec.get('cell', '?')}: type {kind!r} is not a cell; fix: one of "
                         f"{', '.join(sorted(CELL_TYPES))}")
    return CELL_TYPES[str(kind)](spec)


def probe_all() -> dict[str, str]:
    """Every cell kind and whether it can work here (the root's line in ``python -m input_plugins list``)."""
    out = {}
    for kind, cls in CELL_TYPES.items():
        try:
            out[kind] = cls.probe()
        except Exception as exc:
            out[kind] = f"probe failed: {exc.__class__.__name__}: {exc}"
    return out
