"""``marker_source`` with ``source: file``: a C3D or TRC recording played at its own frame rate.

::

    - type: marker_source
      source: file
      path: sessions/p01/walk.c3d
      loop: false
"""
from __future__ import annotations

from input_plugins.devices.markers.source import MarkerSource
from input_plugins.node import NodeError

MAX_CATCH_UP_FRAMES = 30            # never more than half a second of catching up at 60 Hz


class FileMarkers(MarkerSource):
    transport = "file"

    def open(self) -> None:
        from mocap.io import MocapInputError, read_points
        if self.config["twin"]:
            raise NodeError("marker_source: a file needs no twin; give its path")
        try:
            self._data = read_points(self.config["path"])
        except MocapInputError as error:
            raise NodeError(f"marker_source: {error}") from error
        if self._data.frames == 0:
            raise NodeError(f"marker_source: {self.config['path']} has no frames; record a trial first")
        self.frames_in = 0
        self._started_s: float | None = None
        self._next = 0

    @property
    def stated_rate_hz(self) -> float | None:
        """The file's frame rate, once opened (None before, or when it could not be read)."""
        data = getattr(self, "_data", None)
        return float(data.rate_hz) if data is not None else None

    def poll(self, now_s: float) -> None:
        data = self._data
        if self._started_s is None:
            self._started_s = now_s
        due = int((now_s - self._started_s) * data.rate_hz) + 1
        for _ in range(min(due - self._next, MAX_CATCH_UP_FRAMES)):
            if self._next >= data.frames:
                if not self.config["loop"]:
                    return
                self._started_s, self._next, due = now_s, 0, 1
            self._emit_points(now_s, data.points_mm[self._next])
            self._next += 1
