"""``optical_reconstruction``: the cameras' 2D blobs, frame by frame, to unlabelled 3D points (``mocap.points``, mm).

::

    - type: mocap_tracker                 # unchanged: it reads mocap.points from any marker source
      inputs:
        - type: optical_reconstruction
          inputs:
            - type: optical_cameras
              source: simulated

It reads ``optical.cameras`` (the calibration, and whether frames match by index or by time; a ``cameras:`` file
given here wins), ``optical.lost`` (cameras to stop waiting for) and ``optical.blobs``, and hands every other
sample on (the simulated skeleton, speech, EMG ...). Frames are put together

- by index (triggered cameras: simulated, folder): a frame is reconstructed when every live camera has sent it,
  or, missing a camera, ``wait_s`` after its first blobs came (then from the cameras it has, if two or more:
  ``partial``; else dropped and counted as ``incomplete``). Blobs of a frame already gone are ``late``.
- by time (free-running cameras: uvc): the oldest waiting blobs of each camera within half a period of each other
  make a frame, stamped with their mean time (a camera that has sent nothing is waited for while the others'
  blobs span less than ``wait_s``).

Each frame goes through `mocap.optical.reconstruct.SequentialReconstructor` (epipolar correspondence helped by
the previous frames' points, triangulation, the reprojection gate, ghost rejection; ``predict: false`` for the
frame-by-frame `Reconstructor`; predictions are forgotten across skipped frames) and leaves as one
``mocap.points`` sample stamped with the frame's time.
"""
from __future__ import annotations

import logging
import time
from collections import deque
from typing import Any

import numpy as np

from input_plugins.devices.markers.source import POINTS
from input_plugins.devices.optical.cameras import BLOBS, CAMERAS, LOST
from input_plugins.node import Filter, NodeError, Param
from input_plugins.sample import Sample

log = logging.getLogger(__name__)

MATCHES = ("auto", "index", "time")
MAX_PENDING_FRAMES = 240           # a camera that never completes a frame cannot grow the buffer without end


class OpticalReconstruction(Filter):
    type_name = "optical_reconstruction"
    description = "2D blobs of calibrated cameras (optical.blobs) to unlabelled 3D points (mocap.points, mm)"
    params = {
        "cameras": Param(str, "", "camera file; empty: the calibration optical_cameras announces"),
        "match": Param(str, "auto", "auto (as the cameras say), index or time"),
        "max_epipolar_px": Param(float, 2.0, "blob pairs this close to each other's epipolar line correspond"),
        "max_reprojection_px": Param(float, 1.5, "every view of a point reprojects within this"),
        "min_views": Param(int, 2, "cameras a point needs"),
        "wait_s": Param(float, 0.25, "how long an incomplete frame waits for a late camera (wall clock)"),
        "rate_hz": Param(float, 0.0, "time matching: the cameras' frame rate (0: as the cameras say)"),
        "predict": Param(bool, True, "help each frame's correspondences with the points of the frames before "
                                     "(mocap.optical.reconstruct.SequentialReconstructor)"),
    }

    def open(self) -> None:
        if self.config["rate_hz"] < 0:
            raise NodeError(f"optical_reconstruction: rate_hz {self.config['rate_hz']:g}; fix: the cameras' frame "
                            "rate, or 0 for the rate they announce")
        if self.config["match"] not in MATCHES:
            raise NodeError(f"optical_reconstruction: match {self.config['match']!r}; fix: one of "
                            f"{', '.join(MATCHES)}")
        self.reconstructor: Any = None
        self.match = "index"
        self.rate_hz = 60.0
        self.camera_count = 0
        self.live: set[int] = set()
        self._pending: dict[int, dict[str, Any]] = {}
        self._queues: dict[int, deque[tuple[float, np.ndarray]]] = {}
        self._last_frame = -1
        self.frames = self.partial = self.incomplete = self.late = 0
        self.points = 0
        self._ms: deque[float] = deque(maxlen=3600)
        self._reprojection: deque[float] = deque(maxlen=3600)
        if self.config["cameras"]:
            from mocap.optical.cameras import CameraFileError, load_cameras
            try:
                self._use_cameras(load_cameras(self.config["cameras"]))
            except CameraFileError as error:
                raise NodeError(f"optical_reconstruction: {error}") from error

    def _use_cameras(self, cameras: list[Any]) -> None:
        from mocap.optical.reconstruct import ReconstructOptions, Reconstructor, SequentialReconstructor
        c = self.config
        options = ReconstructOptions(max_epipolar_px=c["max_epipolar_px"],
                                     max_reprojection_px=c["max_reprojection_px"], min_views=c["min_views"])
        try:
            self.reconstructor = (SequentialReconstructor(cameras, options) if c["predict"]
                                  else Reconstructor(cameras, options))
        except ValueError as error:
            raise NodeError(f"optical_reconstruction: {error}") from error
        self.camera_count = len(cameras)
        self.live = set(range(self.camera_count))
        self._pending.clear()
        self._queues = {i: deque() for i in range(self.camera_count)}
        self._last_frame = -1
        self._last_time_s: float | None = None

    # --- samples ----------------------------------------------------------------------------------------------
    def on_sample(self, sample: Sample) -> None:
        if sample.stream == BLOBS:
            self._blobs(sample.value)
        elif sample.stream == CAMERAS:
            self._announced(sample.value)
        elif sample.stream == LOST:
            try:
                lost = {int(i) for i in sample.value}
            except (TypeError, ValueError, OverflowError):
                self.dropped += 1        # not a list of camera indices: counted, never fatal
                return
            self.live = set(range(self.camera_count)) - lost
            self._flush()
        else:
            self.emit(sample)

    def _announced(self, value: Any) -> None:
        if not isinstance(value, dict):
            self.dropped += 1
            return
        match = self.config["match"] if self.config["match"] != "auto" else value.get("match", "index")
        try:
            rate_hz = float(self.config["rate_hz"] or value.get("rate_hz", 60.0))
        except (TypeError, ValueError):
            rate_hz = float("nan")
        if match not in MATCHES[1:] or not np.isfinite(rate_hz) or rate_hz <= 0:
            self.dropped += 1            # a rate of 0 would divide by zero at every frame
            self.last_error = f"optical.cameras unreadable: match {match!r}, rate_hz {value.get('rate_hz')!r}"
            log.warning("optical_reconstruction: %s", self.last_error)
            return
        self.match, self.rate_hz = str(match), rate_hz
        if self.config["cameras"] and self.reconstructor is not None:
            self._pending.clear()        # the cameras (re)opened: their frame count starts again
            self._queues = {i: deque() for i in range(self.camera_count)}
            self._last_frame = -1
            return                       # the file given here wins over the announced calibration
        from mocap.optical.cameras import CAMERA_KEYS, Camera
        try:
            cameras = [Camera(**{key: entry[key] for key in CAMERA_KEYS}) for entry in value["cameras"]]
        except (KeyError, TypeError, ValueError) as error:
            self.dropped += 1
            self.last_error = f"optical.cameras unreadable: {error}"
            log.warning("optical_reconstruction: %s", self.last_error)
            return
        self._use_cameras(cameras)

    def _blobs(self, value: Any) -> None:
        try:
            camera, frame, time_s = int(value["camera"]), int(value["frame"]), float(value["time_s"])
            centres = np.asarray(value["centres_px"], dtype=float).reshape(-1, 2)
        except (KeyError, TypeError, ValueError, OverflowError):     # OverflowError: int(inf)
            self.dropped += 1
            return
        if not np.isfinite(time_s) or not np.isfinite(centres).all():
            self.dropped += 1
            return
        if self.reconstructor is None or not 0 <= camera < self.camera_count:
            self.dropped += 1            # blobs before any calibration, or of a camera the calibration lacks
            return
        if self.match == "time":
            self._queues[camera].append((time_s, centres))
        else:
            if frame <= self._last_frame:
                self.late += 1
                return
            entry = self._pending.setdefault(frame, {"time_s": time_s, "views": {}, "since_s": time.monotonic()})
            entry["views"][camera] = centres
        self._flush()

    # --- matching ---------------------------------------------------------------------------------------------
    def _flush(self) -> None:
        if self.reconstructor is None:
            return
        if self.match == "time":
            self._flush_by_time()
            return
        wall = time.monotonic()
        while self._pending:
            oldest = min(self._pending)
            entry = self._pending[oldest]
            complete = self.live <= set(entry["views"])
            if not (complete or wall - entry["since_s"] > self.config["wait_s"]
                    or len(self._pending) > MAX_PENDING_FRAMES):
                return
            del self._pending[oldest]
            self._last_frame = oldest
            self._reconstruct(entry["time_s"], entry["views"])

    def _forget_if_gap(self, time_s: float) -> None:
        """Frames skipped (a slow machine): the predictions' constant velocity per frame no longer holds."""
        if self._last_time_s is not None and time_s - self._last_time_s > 1.5 / self.rate_hz:
            reset = getattr(self.reconstructor, "reset", None)
            if callable(reset):
                reset()
        self._last_time_s = time_s

    def _flush_by_time(self) -> None:
        half_s = 0.5 / self.rate_hz
        while True:
            heads = {c: q[0] for c, q in self._queues.items() if q}
            if not heads:
                return
            oldest_s = min(t for t, _ in heads.values())
            newest_s = max(q[-1][0] for q in self._queues.values() if q)
            waiting = [c for c in self.live if c not in heads]
            if waiting and newest_s - oldest_s < self.config["wait_s"]:
                return                   # a live camera has not sent this instant yet
            group = {c: head for c, head in heads.items() if head[0] - oldest_s <= half_s}
            for c in group:
                self._queues[c].popleft()
            self._reconstruct(float(np.mean([t for t, _ in group.values()])),
                              {c: centres for c, (_, centres) in group.items()})

    def poll(self, now_s: float) -> None:
        self._flush()                    # a frame still waiting for a silent camera goes when its time is up

    def _reconstruct(self, time_s: float, views: dict[int, np.ndarray]) -> None:
        if len(views) < 2:
            self.incomplete += 1
            return
        if not self.live <= set(views):
            self.partial += 1
        self._forget_if_gap(time_s)
        empty = np.zeros((0, 2))
        centres = [views.get(c, empty) for c in range(self.camera_count)]
        started = time.perf_counter()
        result = self.reconstructor.reconstruct(centres)
        self._ms.append((time.perf_counter() - started) * 1000)
        self.frames += 1
        self.points += len(result.points_mm)
        if len(result.points_mm):
            self._reprojection.append(float(np.mean(result.reprojection_px)))
        self.emit(Sample(time_s, POINTS, result.points_mm, "mm"))

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        frames = getattr(self, "frames", 0)
        out.update({"frames": frames, "partial": getattr(self, "partial", 0),
                    "incomplete": getattr(self, "incomplete", 0), "late": getattr(self, "late", 0),
                    "points_per_frame": round(self.points / frames, 2) if frames else None,
                    "ms_3d_median": round(float(np.median(self._ms)), 3) if frames and self._ms else None,
                    "mean_reprojection_px": round(float(np.mean(self._reprojection)), 4)
                    if frames and self._reprojection else None})
        return out
