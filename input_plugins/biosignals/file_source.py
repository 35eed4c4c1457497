"""Replay a real biosignal recording (CSV/TXT columns or C3D analogs) as a live source.

Rig snippet::

    - type: emg_filter
      rate_hz: 1000
      channels: [emg.trapezius_left.rms_uv]
      inputs:
        - type: biosignal_file
          path: recordings/emg/biosppy_emg_1.txt     # e.g. under $MAGUPTA_RECORDINGS
          rate_hz: 1000
          columns: ["0"]
          stream: emg.raw
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from input_plugins.biosignals.__main__ import InputError, column, read_table
from input_plugins.node import NodeError, Param, Source
from input_plugins.sample import Sample


class BiosignalFileSource(Source):
    type_name = "biosignal_file"
    description = "a recorded EMG/ECG file (CSV, TXT, C3D analogs) played back at its own rate"
    params = {"path": Param(str, "", "the recording", required=True),
              "columns": Param(list, ["0"], "column names or 0-based indices, one per channel"),
              "rate_hz": Param(float, 0.0, "sampling rate (0: from the file, for C3D)"),
              "stream": Param(str, "emg.raw", "output stream name"),
              "block": Param(int, 16, "samples per emitted block"),
              "loop": Param(bool, False, "start again at the end")}

    def open(self) -> None:
        path = Path(self.config["path"])
        try:
            names, data, file_rate = read_table(path)
            self.data = np.stack([column(names, data, str(c), path) for c in self.config["columns"]], axis=1)
        except InputError as exc:
            raise NodeError(f"biosignal_file: {exc}") from exc
        rate = self.config["rate_hz"] or file_rate
        if not rate:
            raise NodeError(f"biosignal_file: {path}: give rate_hz (the file does not say)")
        self.rate: float = rate
        self.position = 0
        self._start_s: float | None = None
        self.finished = False

    def poll(self, now_s: float) -> None:
        if self.finished:
            return
        if self._start_s is None:
            self._start_s = now_s
        due = min(len(self.data), int((now_s - self._start_s) * self.rate))
        block = self.config["block"]
        while self.position + block <= due or (due == len(self.data) and self.position < due):
            rows = self.data[self.position:min(due, self.position + block)]
            self.position += len(rows)
            self.emit(Sample(now_s, self.config["stream"], rows.tolist()))
        if self.position >= len(self.data):
            if self.config["loop"]:
                self.position, self._start_s = 0, now_s
            else:
                self.finished = True
