"""Stage 10 of calibration: rigid segments (reference 3.2.1.4) assembled into the skeleton.

    assembled, info = assemble(trial, mended, edges, naming, data, options)
    assembled.skeleton.save("patient.skeleton.yaml")
    info.error_mm2               # formula 4.2 over the whole skeleton

The tree is rooted where the names put the trunk; marker tracks of one segment that are one marker seen before
and after an occlusion are merged (`merge_duplicates`); each segment's markers and joints take their rigid shape
(`rigid.rigid_shape`), and the error of formula 4.2 is measured (`fit_error`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import numpy as np

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.fit_error import fit_error
from mocap.calibrate.joint_tree import Edge, Estimates, Mended, Segment, joint_at_frames, neighbours, rooted
from mocap.calibrate.naming import Naming
from mocap.calibrate.noise import Trial
from mocap.calibrate.outcome import CalibrationOptions, round_or_none
from mocap.calibrate.refusal import Refused
from mocap.calibrate.rigid import rigid_shape
from mocap.io import PointData
from mocap.poi import standard_pois
from mocap.skeleton import Marker, Skeleton
from mocap.skeleton import Segment as SkeletonSegment

DUPLICATE_MM = 10.0          # two never-coexisting marker tracks this close on one rigid segment are one marker


@dataclass
class Assembled:
    skeleton: Skeleton
    order: list[int]                     # segments from the root outwards
    parent: list[int]                    # per segment (-1: the root)
    fit: dict[str, Any]                  # formula 4.2: "error", "per_segment" (in ``order``), "marker_mm", ...
    segments: list[Segment]              # the tracks of each segment, duplicates merged
    fragment_marker: np.ndarray          # per fragment: the skeleton marker it became (-1: unused)
    joint_centres_mm: dict[str, np.ndarray] = field(default_factory=dict)   # per segment: its proximal joint


@dataclass
class AssemblyInfo:
    error_mm2: float
    joints: list[dict[str, Any]]         # per joint: how it was found and what it cost
    segment_errors_mm2: dict[str, float | None]


def assemble(trial: Trial, mended: Mended, edges: list[Edge], naming: Naming, data: PointData,
             options: CalibrationOptions) -> tuple[Assembled, AssemblyInfo]:
    """The skeleton from the named tree; refused when the tree does not reach every segment. With
    ``options.use_labels`` markers keep the file's names (``data.labels``)."""
    frag, estimates, reference = trial.frag_mm, mended.estimates, trial.reference_frame
    segments = mended.segments
    order, parent = rooted(edges, len(segments), naming.root)
    if len(order) < len(segments):      # the tree must reach every segment, or a body part would vanish
        raise Refused(f"{len(segments) - len(order)} segments could not be joined to the body; make sure the whole "
                      "suit is in view and repeat the gym motion")
    segments = [merge_duplicates(frag, segments[u], [joint_at_frames(estimates, u, w, frag.shape[0])
                                                     for w in neighbours(edges, u)], reference)
                for u in range(len(segments))]
    label_of = {f: data.labels[f] for f in range(frag.shape[1]) if f < len(data.labels)} \
        if options.use_labels else {}
    skeleton, fit = _assemble(frag, segments, order, parent, estimates, naming.names, reference, naming.template,
                              label_of)
    joints = [{"segment": naming.names[c], "parent": naming.names[parent[c]],
               "initialiser": est.initialiser, "local_cost": round_or_none(est.local_cost),
               "closed_form": est.closed_form, "closed_form_cost": round_or_none(est.closed_form_cost),
               "cost": round_or_none(est.cost)}
              for c in order if parent[c] >= 0
              for est in [estimates.get((parent[c], c)) or estimates[(c, parent[c])]]]
    fragment_marker = np.full(frag.shape[1], -1)
    index = 0
    for u in order:
        for members in sorted(segments[u], key=lambda m: fit["marker_order"][u].index(id(m))):
            fragment_marker[members] = index
            index += 1
    assembled = Assembled(skeleton, order, parent, fit, segments, fragment_marker)
    for c in order:
        if parent[c] >= 0:
            assembled.joint_centres_mm[naming.names[c]] = joint_at_frames(estimates, parent[c], c, frag.shape[0])
    segment_errors = {naming.names[u]: round_or_none(e) for u, e in zip(order, fit["per_segment"], strict=True)}
    skeleton.calibration.update({"error_mm2": round_or_none(fit["error"]), "trial": str(data.path),
                                 "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                                 "frames": int(data.frames), "rate_hz": float(trial.rate_hz),
                                 "reference_frame": int(reference), "rigid_mm": round(trial.rigid_mm, 2),
                                 "segment_errors_mm2": segment_errors})
    return assembled, AssemblyInfo(fit["error"], joints, segment_errors)


def merge_duplicates(frag: np.ndarray, members: Segment, joints: list[np.ndarray],
                     reference: int) -> Segment:
    """Marker tracks of one segment that never coexist and sit at the same place on the rigid segment (its joints
    included) are one physical marker seen before and after an occlusion."""
    members = [list(m) for m in members]
    while True:
        track = ms.combine(frag, members)
        present = np.isfinite(track[:, :, 0])
        points = np.concatenate([track] + [j[:, None] for j in joints], axis=1)
        shape = rigid_shape(points, reference)
        best = None
        for a in range(len(members)):
            for b in range(a + 1, len(members)):
                if (present[:, a] & present[:, b]).any():
                    continue
                d = np.linalg.norm(shape[a] - shape[b])
                if np.isfinite(d) and d < DUPLICATE_MM and (best is None or d < best[0]):
                    best = (d, a, b)
        if best is None:
            return members
        _, a, b = best
        members[a] = sorted(members[a] + members[b])
        del members[b]


def _assemble(frag: np.ndarray, segments: list[Segment], order: list[int], parent: list[int],
              estimates: Estimates, names: list[str], reference: int, template: str | None,
              label_of: dict[int, str] | None = None) -> tuple[Skeleton, dict[str, Any]]:
    """Rigid segments (3.2.1.4) assembled into the skeleton, and the error of formula 4.2."""
    frames = frag.shape[0]
    shapes, pivots_own, pivots_parent, observed, extra_shape, extra_observed = [], [], [], [], [], []
    joint_in: dict[tuple[int, int], np.ndarray] = {}
    marker_order: dict[int, list[int]] = {}
    built: dict[int, tuple[Any, ...]] = {}
    for u in order:
        track = ms.combine(frag, segments[u])
        joints = [(w, joint_at_frames(estimates, u, w, frames)) for w in neighbours([(parent[x], x) for x in order
                                                                                      if parent[x] >= 0], u)]
        points = np.concatenate([track] + [j[:, None] for _, j in joints], axis=1)
        shape = rigid_shape(points, reference)
        m = track.shape[1]
        marker_shape = shape[:m]
        joint_shape = {w: shape[m + k] for k, (w, _) in enumerate(joints)}
        for w, position in joint_shape.items():
            joint_in[(u, w)] = position
        origin = joint_shape[parent[u]] if parent[u] >= 0 else np.nanmean(marker_shape, axis=0)
        # Name markers from the proximal joint outwards, so a layout reads the same from one patient to the next.
        ranking = np.argsort(np.linalg.norm(marker_shape - origin, axis=1))
        marker_order[u] = [id(segments[u][k]) for k in ranking]
        labels = [{(label_of or {}).get(f) for f in segments[u][k]} for k in ranking]
        built[u] = (track[:, ranking], marker_shape[ranking], origin, joints, joint_shape,
                    [next(iter(ls)) if len(ls) == 1 and None not in ls else None for ls in labels])
    segs = []
    index = {u: i for i, u in enumerate(order)}
    for u in order:
        track, marker_shape, origin, joints, joint_shape, labels = built[u]
        children = [w for w, _ in joints if w != parent[u]]
        if children:
            distal = np.mean([joint_shape[w] for w in children], axis=0)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)     # a segment whose markers never took shape
                distal = np.nanmean(marker_shape, axis=0)
        markers = [Marker(labels[k] or f"{names[u]}_{k + 1}", marker_shape[k] - origin)
                   for k in range(len(marker_shape))]
        offset = None
        if parent[u] >= 0:
            p = parent[u]
            offset = joint_in[(p, u)] - built[p][2]
        segs.append(SkeletonSegment(names[u], names[parent[u]] if parent[u] >= 0 else None, offset, markers,
                                    float(np.linalg.norm(distal - origin))))
        shapes.append(marker_shape)
        pivots_own.append(origin if parent[u] >= 0 else None)
        pivots_parent.append(joint_in[(parent[u], u)] if parent[u] >= 0 else None)
        observed.append(track)
        extra_shape.append(np.array([joint_shape[w] for w, _ in joints]).reshape(-1, 3))
        extra_observed.append(np.stack([j for _, j in joints], axis=1) if joints else np.zeros((frames, 0, 3)))
    parent_index = [index[parent[u]] if parent[u] >= 0 else -1 for u in order]
    error, per_segment, used, marker_mm = fit_error(parent_index, shapes, pivots_own, pivots_parent, observed,
                                                    extra_shape, extra_observed)
    root = order[0]
    skeleton = Skeleton(segs, [], {}, template, built[root][2])
    skeleton.points_of_interest.extend(standard_pois(skeleton))
    return skeleton, {"error": error, "per_segment": per_segment, "frames": used, "marker_order": marker_order,
                      "marker_mm": marker_mm}
