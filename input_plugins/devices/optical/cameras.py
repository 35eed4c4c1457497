"""``optical_cameras``: a set of IR cameras, each optionally in its own process, delivering 2D blobs per frame.

The rig type is one name; ``source`` picks the class when the node is built (as ``marker_source`` does)::

    - type: optical_cameras
      source: simulated          # simulated | folder | uvc
      cameras: lab/cameras.yaml  # the camera file (simulated: empty = a simulated wand calibration at open)
      processes: true            # one process per camera (false: all in this process)

=============  ============================================================  ==================================
``source``     class                                                         frames
=============  ============================================================  ==================================
``simulated``  `input_plugins.devices.optical.simulated.SimulatedCameras`    the simulated patient's markers,
                                                                             rendered (``body.state`` input)
``folder``     `input_plugins.devices.optical.folder.FolderCameras`          ``DIR/<camera>/<frame:06d>.png``
``uvc``        `input_plugins.devices.optical.uvc.UvcCameras`                OpenCV capture (UVC), free running
=============  ============================================================  ==================================

What it emits (for ``optical_reconstruction``, which turns them into ``mocap.points``):

- ``optical.cameras`` once after every open: ``{"cameras": [camera-file entries], "match": "index" | "time",
  "rate_hz", "source"}`` (the calibration the reconstruction must use, and how to match the cameras' frames);
- ``optical.blobs`` per camera and frame: ``{"camera": index, "name", "frame", "time_s", "centres_px" (n, 2)}``;
- ``optical.lost``: the indices of the cameras that are silent now, whenever that changes.

Triggered sources (simulated, folder) send each camera a ``frame`` message per capture period of the graph's
clock, as a sync generator strobes shutter-synchronised cameras; a free-running source (uvc) stamps its own
frames. A camera that has sent nothing for ``silent_s`` while it owes frames (or whose process died) is marked
lost and left out; with fewer than two cameras left the node itself is lost, and the graph reopens it (restarting
the processes) with backoff. A message that does not decode is dropped and counted.

On a stepped clock (``--autoplay``, tests) the cameras run in lockstep: each poll waits, up to ``lockstep_s``,
for every live camera's blobs of the frames it triggered, so a scripted run sees the same frames on any machine.
"""
from __future__ import annotations

import logging
import time
from typing import Any, ClassVar

import numpy as np

from input_plugins.clock import SteppedClock
from input_plugins.devices.optical import messages
from input_plugins.devices.optical.process import CameraProcess, InProcessCamera
from input_plugins.node import Context, Filter, NodeError, Param
from input_plugins.sample import Sample

log = logging.getLogger(__name__)

CAMERAS = "optical.cameras"
BLOBS = "optical.blobs"
LOST = "optical.lost"
SOURCES = ("simulated", "folder", "uvc")
MAX_FRAMES_PER_POLL = 6       # after a stall, trigger at most this many frames at once, then skip ahead
MAX_IN_FLIGHT = 3             # a camera this many frames behind: the next frame is not triggered at all


class CameraLink:
    """The parent's view of one camera: its process (or in-process worker) and what it has sent."""

    def __init__(self, index: int, name: str, handle: CameraProcess | InProcessCamera) -> None:
        self.index, self.name, self.handle = index, name, handle
        self.ready = False
        self.lost = False
        self.error = ""
        self.frames = 0              # blob messages received
        self.triggers = 0            # frame messages sent
        self.skipped = 0             # triggers the camera could not take (not connected, or too far behind)
        self.last_message_s = time.monotonic()
        self.owing_since_s = self.last_message_s
        self.last_frame = -1
        self.ms_2d: list[float] = []

    def stats(self) -> dict[str, Any]:
        ms = np.array(self.ms_2d[-600:]) if self.ms_2d else np.zeros(0)
        return {"name": self.name, "pid": self.handle.pid, "frames": self.frames, "triggers": self.triggers,
                "skipped_triggers": self.skipped, "lost": self.lost, "error": self.error,
                "ms_2d_median": round(float(np.median(ms)), 3) if len(ms) else None}


class OpticalCameras(Filter):
    """The rig's ``optical_cameras``: built as the class of its ``source``. Every source shares these parameters
    (and reads the ones it needs), so a rig reads the same whatever the cameras are."""

    type_name = "optical_cameras"
    description = ("IR cameras (simulated, a frames folder or UVC), each in its own process, sending 2D blobs "
                   "(optical.blobs) for optical_reconstruction")
    params = {
        "source": Param(str, "simulated", "simulated, folder or uvc"),
        "cameras": Param(str, "", "camera file (YAML); simulated: empty = calibrate a simulated wand at open"),
        "rate_hz": Param(float, 60.0, "frames per second (triggered sources)"),
        "processes": Param(bool, True, "one process per camera (false: every camera in this process)"),
        "port": Param(int, 0, "first loopback port (camera i: trigger port+2i, data port+2i+1); 0: free ports"),
        "threshold": Param(int, 60, "2D: grey level a blob pixel exceeds"),
        "min_area_px": Param(int, 3, "2D: smaller blobs are noise"),
        "max_area_px": Param(int, 2000, "2D: larger blobs are reflections"),
        "silent_s": Param(float, 1.0, "a camera owing frames and silent this long is lost"),
        "startup_s": Param(float, 60.0, "how long the camera processes may take to open"),
        "lockstep_s": Param(float, 5.0, "stepped clock: how long a poll waits for the cameras' blobs"),
        # simulated
        "count": Param(int, 4, "simulated: cameras in the ring"),
        "width": Param(int, 1280, "simulated: image width (px)"),
        "height": Param(int, 1024, "simulated: image height (px)"),
        "seed": Param(int, 23, "simulated: the subject (as simulated_markers; 23: 1.81 m, 36 markers)"),
        "rig_seed": Param(int, 0, "simulated: the camera ring, its reflections and the wand waved at open"),
        "images": Param(bool, True, "simulated: render images and find their blobs (false: noisy projections)"),
        "noise_px": Param(float, 0.2, "simulated without images: centroid noise (px)"),
        "sensor_noise": Param(float, 2.0, "simulated images: sensor noise (grey levels, SD)"),
        "reflections": Param(int, 2, "simulated images: static bright spots per camera"),
        "calibration_s": Param(float, 10.0, "simulated: the gym motion the skeleton is calibrated from at open"),
        "wand_s": Param(float, 10.0, "simulated: seconds of wand waving calibrated at open (no `cameras:`)"),
        "skeleton": Param(bool, True, "simulated: calibrate the subject's skeleton at open and announce it "
                                      "(mocap.skeleton) for mocap_tracker"),
        "skeleton_through_cameras": Param(bool, False, "simulated: calibrate the skeleton from the gym motion as "
                                                       "the cameras see it (slow), not as the default rig does"),
        # folder
        "path": Param(str, "", "folder: the frames folder (DIR/<camera>/<frame:06d>.png)"),
        "loop": Param(bool, True, "folder: start again from the first frame at the end"),
        # uvc
        "devices": Param(list, [], "uvc: per camera in the camera file, an OpenCV index (0) or a device path"),
        "exposure": Param(float, -1.0, "uvc: exposure as the driver counts it (-1: leave as it is)"),
        "gain": Param(float, -1.0, "uvc: gain (-1: leave as it is)"),
    }
    source_kind: ClassVar[str] = ""        # the ``source`` this class reads; "" for the dispatcher
    match: ClassVar[str] = "index"         # how the reconstruction matches this source's frames
    triggered: ClassVar[bool] = True
    by_source: ClassVar[dict[str, type[OpticalCameras]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.source_kind:
            OpticalCameras.by_source[cls.source_kind] = cls

    def __new__(cls, config: dict[str, Any] | None = None, context: Context | None = None) -> OpticalCameras:
        if cls is OpticalCameras:
            _import_sources()
            kind = (config or {}).get("source", "simulated")
            chosen = OpticalCameras.by_source.get(kind, OpticalCameras) if isinstance(kind, str) else OpticalCameras
            return super().__new__(chosen)
        return super().__new__(cls)

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        if self.source_kind:
            self.config["source"] = self.source_kind
        self.links: list[CameraLink] = []
        self._outbox: list[Sample] = []
        self.cameras: list[Any] = []
        self.calibration: dict[str, Any] = {}

    @classmethod
    def probe(cls) -> str:
        try:
            import cv2  # noqa: F401
            import zmq  # noqa: F401
        except ImportError as exc:
            return f"library missing: {exc.name}"
        if cls is OpticalCameras:
            _import_sources()
            return "; ".join(f"{kind}: {OpticalCameras.by_source[kind].probe()}" for kind in SOURCES)
        return "usable"

    # --- what a source provides -------------------------------------------------------------------------------
    def prepare(self) -> list[dict[str, Any]]:
        """Set ``self.cameras`` (the calibration the reconstruction uses) and return one process spec per camera
        (``source``, ``index``, ``camera`` and the source's options)."""
        raise NodeError(f"optical_cameras: source {self.config['source']!r} is not one of {', '.join(SOURCES)}")

    def trigger(self, frame: int, time_s: float) -> bytes | None:
        """The ``frame`` message for this capture instant; None: nothing to capture now."""
        return messages.encode_frame(frame, time_s)

    def announcements(self, now_s: float) -> list[Sample]:
        """Samples to emit once after opening, besides ``optical.cameras`` (the simulated skeleton)."""
        return []

    # --- life cycle -------------------------------------------------------------------------------------------
    def open(self) -> None:
        self.close()
        rate_hz = self.config["rate_hz"]
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise NodeError(f"optical_cameras: rate_hz {rate_hz:g}; fix: give the frames per second, e.g. 60")
        specs = self.prepare()
        options = {"threshold": self.config["threshold"], "min_area_px": self.config["min_area_px"],
                   "max_area_px": self.config["max_area_px"]}
        self.links = []
        try:
            for spec in specs:
                spec = {**spec, "blob_options": options}
                port = self.config["port"] + 2 * int(spec["index"]) if self.config["port"] else 0
                handle = CameraProcess(spec, port) if self.config["processes"] else InProcessCamera(spec)
                self.links.append(CameraLink(int(spec["index"]), str(spec["camera"]["name"]), handle))
            self._wait_ready()
        except BaseException:
            self.close()
            raise
        self._announced = False
        self._last_s: float | None = None
        self._frame = 0
        self._lost_reported: list[int] = []
        self.decode_errors = 0
        self.skipped_frames = 0

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.config["startup_s"]
        while not all(link.ready for link in self.links):
            for link in self.links:
                if not link.ready:
                    self._receive(link, 0.05, emit=False)
                    if link.error:
                        raise NodeError(f"optical_cameras: camera {link.name}: {link.error}")
                    if not link.handle.alive:
                        raise NodeError(f"optical_cameras: camera {link.name}: its process exited")
            if time.monotonic() > deadline:
                waiting = [link.name for link in self.links if not link.ready]
                raise NodeError(f"optical_cameras: cameras {waiting} did not open within {self.config['startup_s']:g}"
                                " s; fix: raise startup_s, or check the devices")

    def close(self) -> None:
        links, self.links = self.links, []
        if links:
            self._closed_links = links            # their figures stay for stats() after the graph closes
        for link in links:
            try:
                link.handle.close()
            except Exception as exc:
                log.warning("optical_cameras: closing %s: %s", link.name, exc)

    # --- running ----------------------------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        if not self._announced:
            self.emit(Sample(now_s, CAMERAS, {"cameras": [c.to_dict() for c in self.cameras], "match": self.match,
                                              "rate_hz": self.config["rate_hz"], "source": self.source_kind,
                                              "calibration": self.calibration}))
            for sample in self.announcements(now_s):
                self.emit(sample)
            self._announced = True
        triggered = self._trigger_due(now_s) if self.triggered else 0
        lockstep = isinstance(self.context.clock, SteppedClock) and triggered > 0
        deadline = time.monotonic() + (self.config["lockstep_s"] if lockstep else 0.0)
        for link in self.links:
            if link.lost:
                continue
            while True:
                self._receive(link, 0.0)
                if not lockstep or link.lost or link.last_frame >= self._frame - 1 or not link.handle.alive:
                    break
                if time.monotonic() > deadline:
                    break
                self._receive(link, min(0.05, max(0.0, deadline - time.monotonic())))
                if link.last_frame >= self._frame - 1:
                    break
        # Every camera read before any blobs go on, so that the reconstruction sees each frame whole, not the first
        # camera's newer frames before the others' older ones.
        outbox, self._outbox = self._outbox, []
        for sample in sorted(outbox, key=lambda s: (s.value["frame"], s.value["camera"])):
            self.emit(sample)
        self._check_silent(lockstep and time.monotonic() > deadline)

    def _trigger_due(self, now_s: float) -> int:
        period = 1.0 / self.config["rate_hz"]
        if self._last_s is None:
            self._last_s = now_s - period
        steps = int((now_s - self._last_s) / period + 1e-9)
        sent = 0
        for _ in range(min(steps, MAX_FRAMES_PER_POLL)):
            self._last_s += period
            wire = self.trigger(self._frame, self._last_s)
            if wire is None:
                continue
            if any(not link.lost and link.triggers - link.frames >= MAX_IN_FLIGHT for link in self.links):
                # A camera cannot keep up (a slow machine): the whole frame is skipped, as a sync generator holds
                # off, rather than letting latency grow or leaving that camera out of every frame.
                self.skipped_frames += 1
                continue
            for link in self.links:
                if link.lost:
                    continue
                if link.triggers == link.frames:
                    link.owing_since_s = time.monotonic()     # silence counts from the first frame it owes
                if link.handle.send(wire):
                    link.triggers += 1
                else:
                    link.skipped += 1
            self._frame += 1
            sent += 1
        if steps > MAX_FRAMES_PER_POLL:
            self._last_s = now_s
        return sent

    def _receive(self, link: CameraLink, timeout_s: float, emit: bool = True) -> None:
        for wire in link.handle.receive(timeout_s):
            try:
                message = messages.decode(wire)
            except messages.MessageError as error:
                self.dropped += 1
                self.decode_errors = getattr(self, "decode_errors", 0) + 1
                if self.dropped == 1:
                    log.warning("optical_cameras: camera %s: a message dropped (%s)", link.name, error)
                continue
            link.last_message_s = time.monotonic()
            kind = message["kind"]
            if kind == "hello":
                link.ready = True
            elif kind == "error":
                link.error = message["message"]
                link.lost = True
            elif kind == "blobs":
                link.frames += 1
                link.last_frame = max(link.last_frame, message["frame"])
                link.ms_2d.append(float(message["ms_2d"]))
                if len(link.ms_2d) > 1200:
                    del link.ms_2d[:600]
                if emit:
                    self._outbox.append(Sample(float(message["time_s"]), BLOBS,
                                               {"camera": link.index, "name": link.name, "frame": message["frame"],
                                                "time_s": float(message["time_s"]),
                                                "centres_px": message["centres_px"]}, "px"))

    def _check_silent(self, lockstep_timed_out: bool) -> None:
        wall = time.monotonic()
        for link in self.links:
            if link.lost:
                continue
            owes = link.triggers > link.frames if self.triggered else True
            quiet_s = wall - max(link.last_message_s, link.owing_since_s if self.triggered else 0.0)
            if not link.handle.alive:
                link.lost, link.error = True, "its process exited"
            elif owes and (quiet_s > self.config["silent_s"] or lockstep_timed_out):
                link.lost, link.error = True, f"silent for {quiet_s:.1f} s"
            if link.lost:
                log.warning("optical_cameras: camera %s lost: %s", link.name, link.error)
        lost = [link.index for link in self.links if link.lost]
        if lost != self._lost_reported:
            self._lost_reported = lost
            self.emit(Sample(self.context.clock(), LOST, lost))
        if len(self.links) - len(lost) < 2:
            reasons = "; ".join(f"{link.name}: {link.error}" for link in self.links if link.lost)
            raise ConnectionError(f"optical_cameras: fewer than two cameras left ({reasons})")

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out["source"] = self.config["source"]
        out["cameras"] = [link.stats() for link in self.links or getattr(self, "_closed_links", [])]
        out["decode_errors"] = getattr(self, "decode_errors", 0)
        out["skipped_frames"] = getattr(self, "skipped_frames", 0)
        return out


def _import_sources() -> None:
    """Import every source's module so that it registers its ``source:`` (they build on this one)."""
    from input_plugins.devices.optical import folder, simulated, uvc  # noqa: F401
