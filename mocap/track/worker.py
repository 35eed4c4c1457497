"""A `TrackingSession` in its own process, so a live tracker never holds the caller's interpreter.

The game's input graph runs in a thread of the game's process: whatever Python the tracker runs there holds the
interpreter lock, a few milliseconds a frame, while the render thread waits for it. `SessionProcess` moves the
session (tracker and movement parameters) into a child process: ``submit`` hands it a frame of points and returns
at once, ``results`` collects what it has finished (each frame's time, signal values and pose message). A frame
submitted while ``MAX_IN_FLIGHT`` are still being tracked is skipped and counted: a tracker that falls behind
drops frames rather than lagging ever further. ``wait=True`` (a stepped clock: tests, ``--autoplay``) makes
``submit`` return only when the frame is tracked, so a scripted run sees the same signals on any machine.

The child exits on ``close``, and by itself when its parent is gone (it checks ``os.getppid()`` twice a second).

>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> trial = simulate_trial(seed=2, motion="reach", seconds=0.5)
>>> worker = SessionProcess(truth_skeleton(trial.body, trial.layout).to_dict(), rate_hz=60.0)
>>> done = [worker.submit(k / 60.0, points, wait=True) for k, points in enumerate(trial.points_mm[:30])]
>>> frames = [r for batch in done for r in batch]
>>> len(frames), worker.frames, sorted(frames[-1].pose)
(30, 30, ['joints', 'root_m'])
>>> worker.close()
"""
from __future__ import annotations

import multiprocessing
import os
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

MAX_IN_FLIGHT = 6            # frames handed over and not yet tracked: beyond this a new frame is skipped
SUMMARY_EVERY = 60           # the child sends its summary this often (frames), for stats() without a round trip
START_TIMEOUT_S = 180.0      # a stepped run waits this long for the first frame (the child imports numpy/scipy;
                             # the first run on a machine also compiles the tracker's kernels, about 30 s)
FRAME_TIMEOUT_S = 10.0       # ... and this long for any later one
SUMMARY_TIMEOUT_S = 5.0      # stats() waits this long for the child's current summary
PARENT_CHECK_S = 0.5


@dataclass
class TrackedResult:
    """What the child hands back for one frame: the signal values, the pose message (None while the body is not
    tracked), and the frame's ``labelled_fraction``."""
    time_s: float
    values: dict[str, Any]
    pose: dict[str, Any] | None
    labelled_fraction: float
    dropped: bool = False                    # the points were not a frame at all (the session dropped it)
    extra: dict[str, Any] = field(default_factory=dict)


class SessionProcess:
    """The parent's end: one child process tracking one skeleton (a `Skeleton.to_dict` document)."""

    def __init__(self, skeleton_doc: dict[str, Any], rate_hz: float = 60.0, source: str = "skeleton",
                 walking_direction: list[float] | None = None, floor_mm: float = 0.0,
                 history_frames: int | None = None) -> None:
        context = multiprocessing.get_context("spawn")     # no fork of a process with a render thread in it
        self._conn, child = context.Pipe()
        options = {"rate_hz": rate_hz, "source": source, "walking_direction": walking_direction,
                   "floor_mm": floor_mm, "history_frames": history_frames}
        self._process = context.Process(target=_child_main, args=(child, skeleton_doc, options, os.getpid()),
                                        name="mocap-tracker", daemon=True)
        self._process.start()
        child.close()
        self.in_flight = 0
        self.submitted = 0
        self.skipped = 0              # frames not handed over because the child was MAX_IN_FLIGHT behind
        self.frames = 0               # frames the child has tracked
        self.error = ""
        self._summary: dict[str, Any] = {}
        self._summary_answered = False
        self._pending: list[TrackedResult] = []    # results received while waiting for a summary

    @property
    def pid(self) -> int | None:
        return self._process.pid

    @property
    def alive(self) -> bool:
        return self._process.is_alive() and not self.error

    def submit(self, time_s: float, points: Any, wait: bool = False) -> list[TrackedResult]:
        """Hand over one frame; returns the results that came back meanwhile (with ``wait``, up to this frame's)."""
        if self.in_flight >= MAX_IN_FLIGHT and not wait:
            self.skipped += 1
            return self.results()
        try:
            array: np.ndarray | None = np.asarray(points, dtype=float)
        except (TypeError, ValueError):
            array = None                         # not points: the session drops it and counts it, as in-process
        try:
            self._conn.send(("frame", float(time_s), array))
        except (OSError, ValueError) as error:
            self.error = f"the tracker process is gone ({error.__class__.__name__})"
            return []
        self.in_flight += 1
        self.submitted += 1
        if not wait:
            return self.results()
        out, self._pending = self._pending, []
        timeout = START_TIMEOUT_S if self.frames == 0 else FRAME_TIMEOUT_S
        try:
            while self.in_flight > 0 and self.alive:
                if not self._conn.poll(timeout):
                    self.error = f"the tracker process answered no frame in {timeout:.0f} s"
                    break
                out += self._receive_one()
        except (EOFError, OSError) as error:
            self.error = f"the tracker process is gone ({error.__class__.__name__})"
        return out

    def results(self) -> list[TrackedResult]:
        """Every result the child has sent so far, without waiting."""
        out, self._pending = self._pending, []
        try:
            while self._conn.poll(0):
                out += self._receive_one()
        except (EOFError, OSError) as error:
            self.error = f"the tracker process is gone ({error.__class__.__name__})"
        return out

    def _receive_one(self) -> list[TrackedResult]:
        kind, *body = self._conn.recv()
        if kind == "frame":
            self.in_flight -= 1
            result, tracked, summary = body
            self.frames = tracked
            if summary is not None:
                self._summary = summary
            return [result]
        if kind == "summary":
            self._summary = body[0]
            self._summary_answered = True
            return []
        if kind == "error":
            self.error = str(body[0])
        return []

    def summary(self, timeout_s: float = SUMMARY_TIMEOUT_S) -> dict[str, Any]:
        """The child's `TrackingSession.summary`, with what the parent skipped: asked for now, so it counts every
        frame handed over so far (results that arrive meanwhile wait in :meth:`results`); the last one it sent
        when the child does not answer within ``timeout_s``."""
        self._ask_summary(timeout_s)
        return {**self._summary, "skipped_frames": self.skipped, "in_flight": self.in_flight,
                "process_pid": self.pid, **({"process_error": self.error} if self.error else {})}

    def _ask_summary(self, timeout_s: float) -> None:
        if not self.alive:
            return
        self._summary_answered = False
        try:
            self._conn.send(("summary",))
            deadline = time.monotonic() + timeout_s
            while not self._summary_answered and self._conn.poll(max(0.0, deadline - time.monotonic())):
                self._pending += self._receive_one()
        except (EOFError, OSError, ValueError) as error:
            self.error = f"the tracker process is gone ({error.__class__.__name__})"

    def close(self) -> None:
        try:
            self._conn.send(("stop",))
        except (OSError, ValueError):
            pass
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=1.0)
        self._conn.close()


def _child_main(conn: Connection, skeleton_doc: dict[str, Any], options: dict[str, Any], parent_pid: int) -> None:
    """The child: a `TrackingSession` fed frame by frame until ``stop`` or the parent's death."""
    from mocap.skeleton import skeleton_from_dict
    from mocap.track.session import TrackingSession
    try:
        session = TrackingSession(skeleton_from_dict(skeleton_doc, options["source"]), options["rate_hz"],
                                  source=options["source"], walking_direction=options["walking_direction"],
                                  floor_mm=options["floor_mm"], history_frames=options["history_frames"])
    except Exception as error:       # a skeleton the session refuses: say so, and end
        conn.send(("error", f"{error.__class__.__name__}: {error}"))
        return
    while True:
        if not conn.poll(PARENT_CHECK_S):
            if os.getppid() != parent_pid:
                return
            continue
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message[0] == "stop":
            return
        if message[0] == "summary":          # asked for: answered after every frame handed over before it
            try:
                conn.send(("summary", session.summary()))
            except (OSError, ValueError):
                return
            continue
        _, time_s, points = message
        try:
            frame, values = session.feed(time_s, points)
        except Exception:            # a tracking bug drops the frame (counted by the parent), not the process
            frame, values = None, {}
        pose = session.pose_message(frame) if frame is not None and frame.tracking else None
        result = TrackedResult(time_s, values, pose, frame.labelled_fraction if frame is not None else 0.0,
                               dropped=frame is None)
        summary = session.summary() if session.frames % SUMMARY_EVERY == 1 or frame is None else None
        try:
            conn.send(("frame", result, session.frames, summary))
        except (OSError, ValueError):
            return
