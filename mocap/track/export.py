"""What tracking writes for other tools (reference 6.8): labelled points for gait-lab software (C3D), the skeleton
in motion for animation tools (BVH), and joint angles with movement parameters for spreadsheets and Matlab (CSV).

`Recording` collects the tracked frames; each writer takes it.

- **Labelled points** (`labelled_points`): every skeleton marker under its skeleton name (NaN where it was not
  identified), ``JOINT:<segment>`` for the proximal joint centre of every non-root segment, ``POI:<name>`` for every
  point of interest, and each virtual marker set's markers under their clinical names as well (``LASI`` ...).
- **BVH**: Y up, as animation tools expect (the lab's z becomes Y, x becomes Z, y becomes X); millimetres; every
  joint ``Zrotation Xrotation Yrotation``; end sites along each end segment towards its markers.
- **CSV**: one row per frame: time, tracking quality, each joint's angles about the body's left (flexion),
  forward (abduction) and up (rotation) axes in degrees (intrinsic y-x-z, as `mocap.parameters.head`), and the
  movement parameters of `mocap.parameters.movement` (empty where not known).

>>> import tempfile, pathlib
>>> from mocap.simulate.trial import simulate_trial
>>> from mocap.simulate.truth import truth_skeleton
>>> from mocap.track.session import TrackingSession
>>> trial = simulate_trial(seed=3, motion="free", seconds=1.0)
>>> session = TrackingSession(truth_skeleton(trial.body, trial.layout))
>>> recording = Recording(session.model, session.skeleton, 60.0)
>>> for k, p in enumerate(trial.points_mm):
...     recording.add(k / 60.0, *session.feed(k / 60.0, p))
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> write_bvh(folder / "t.bvh", recording); write_csv(folder / "t.csv", recording)
>>> (folder / "t.bvh").read_text().splitlines()[1], len((folder / "t.csv").read_text().splitlines())
('ROOT upper_torso', 61)
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from durable.atomic import atomic_write_text
from mocap.poi import body_frame
from mocap.skeleton import Skeleton
from mocap.track.model import TrackingModel
from mocap.track.tracker import TrackedFrame

# Lab (x forward, y left, z up) to BVH (X left, Y up, Z forward): a proper rotation, so handedness is kept.
TO_BVH = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
PARAMETER_COLUMNS = ("gait.speed_kmh", "reach.left.height_m", "reach.right.height_m", "reach.left.peak_m",
                     "reach.right.peak_m", "hand.left.speed_m_s", "hand.right.speed_m_s", "head.flexion_deg",
                     "head.lateral_deg", "head.rotation_deg", "head.flexion_dps", "head.lateral_dps",
                     "head.rotation_dps")


class Recording:
    """Tracked frames kept for writing; a frame the session dropped (None) is kept as a gap."""

    def __init__(self, model: TrackingModel, skeleton: Skeleton, rate_hz: float) -> None:
        self.model, self.skeleton, self.rate_hz = model, skeleton, rate_hz
        self.times: list[float] = []
        self.frames: list[TrackedFrame | None] = []
        self.values: list[dict] = []

    def add(self, time_s: float, frame: TrackedFrame | None, values: dict) -> None:
        self.times.append(time_s)
        self.frames.append(frame)
        self.values.append(values)


def labelled_points(recording: Recording) -> tuple[list[str], np.ndarray]:
    """Names and (frames, points, 3) mm for the labelled C3D."""
    model = recording.model
    joints = [k for k in range(model.segments) if model.parent[k] >= 0]
    virtual = [k for k, p in enumerate(recording.skeleton.points_of_interest) if p.marker_set]
    names = (list(model.marker_names) + [f"JOINT:{model.segment_names[k]}" for k in joints]
             + [f"POI:{name}" for name in model.poi_names]
             + [recording.skeleton.points_of_interest[k].name for k in virtual])
    out = np.full((len(recording.frames), len(names), 3), np.nan)
    for f, frame in enumerate(recording.frames):
        if frame is None or not frame.tracking:
            continue
        m = model.markers
        out[f, :m][frame.observed] = frame.markers_mm[frame.observed]
        out[f, m:m + len(joints)] = frame.origin_mm[joints]
        pois = model.poi_positions(frame.world, frame.origin_mm)
        out[f, m + len(joints):m + len(joints) + len(pois)] = pois
        out[f, m + len(joints) + len(pois):] = pois[virtual]
    return names, out


def end_site_mm(model: TrackingModel, skeleton: Skeleton, k: int) -> np.ndarray:
    """Where an end segment's bone ends, in its own frame: towards the middle of its markers, its length away."""
    markers = model.marker_local_mm[model.segment_markers[k]]
    direction = markers.mean(axis=0) if len(markers) else np.array([0.0, 0.0, 1.0])
    length = skeleton.segments[k].length_mm or float(np.linalg.norm(direction))
    return direction / max(np.linalg.norm(direction), 1e-9) * length


def write_bvh(path: Path | str, recording: Recording) -> None:
    model, skeleton = recording.model, recording.skeleton
    lines = ["HIERARCHY"]
    order: list[int] = []

    def emit(k: int, depth: int) -> None:
        pad = "  " * depth
        root = model.parent[k] < 0
        lines.append(f"{pad}{'ROOT' if root else 'JOINT'} {model.segment_names[k]}")
        lines.append(f"{pad}{{")
        offset = np.zeros(3) if root else TO_BVH @ model.offset_mm[k]
        lines.append(f"{pad}  OFFSET {offset[0]:.3f} {offset[1]:.3f} {offset[2]:.3f}")
        channels = "6 Xposition Yposition Zposition " if root else "3 "
        lines.append(f"{pad}  CHANNELS {channels}Zrotation Xrotation Yrotation")
        order.append(k)
        if model.children[k]:
            for child in model.children[k]:
                emit(child, depth + 1)
        else:
            end = TO_BVH @ end_site_mm(model, skeleton, k)
            lines.extend([f"{pad}  End Site", f"{pad}  {{",
                          f"{pad}    OFFSET {end[0]:.3f} {end[1]:.3f} {end[2]:.3f}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(model.root, 0)
    frames = recording.frames
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {1.0 / recording.rate_hz:.6f}"]
    last: TrackedFrame | None = None
    for frame in frames:
        frame = frame or last
        if frame is None:
            lines.append(" ".join(["0"] * (3 + 3 * len(order))))
            continue
        last = frame
        position = TO_BVH @ frame.origin_mm[model.root]
        values = [f"{v:.3f}" for v in position]
        for k in order:
            rotation = TO_BVH @ frame.relative[k] @ TO_BVH.T
            values += [f"{v:.4f}" for v in Rotation.from_matrix(rotation).as_euler("ZXY", degrees=True)]
        lines.append(" ".join(values))
    atomic_write_text(Path(path), "\n".join(lines) + "\n")


def joint_angles_deg(recording: Recording, frame: TrackedFrame) -> np.ndarray:
    """(S - 1, 3): each non-root joint's (flexion, abduction, rotation) about the body's left, forward, up axes."""
    model = recording.model
    axes = np.stack(body_frame(recording.skeleton), axis=1)
    joints = [k for k in range(model.segments) if model.parent[k] >= 0]
    relative = np.einsum("ji,sjk,kl->sil", axes, frame.relative[joints], axes)
    return Rotation.from_matrix(relative).as_euler("YXZ", degrees=True)


def write_csv(path: Path | str, recording: Recording) -> None:
    model = recording.model
    joints = [model.segment_names[k] for k in range(model.segments) if model.parent[k] >= 0]
    header = ["time_s", "tracking", "labelled_fraction", "residual_mm"]
    header += [f"{j}.{axis}_deg" for j in joints for axis in ("flexion", "abduction", "rotation")]
    header += list(PARAMETER_COLUMNS)
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    held: dict = {}
    for time_s, frame, values in zip(recording.times, recording.frames, recording.values, strict=True):
        held.update({k: v for k, v in values.items() if k in ("gait.speed_kmh",)})
        row: list = [f"{time_s:.4f}"]
        if frame is None:
            writer.writerow(row + [""] * (len(header) - 1))
            continue
        row += [int(frame.tracking), f"{frame.labelled_fraction:.4f}",
                "" if not np.isfinite(frame.residual_mm) else f"{frame.residual_mm:.2f}"]
        row += [f"{a:.3f}" for a in joint_angles_deg(recording, frame).ravel()]
        for column in PARAMETER_COLUMNS:
            value = values.get(column, held.get(column))
            row.append("" if value is None else f"{value:.4f}")
        writer.writerow(row)
    atomic_write_text(Path(path), text.getvalue())
