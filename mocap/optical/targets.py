"""Rigid targets in an unlabelled point cloud (reference 3.1.4–3.1.6): distance tables, maximum clique, Horn, DESP.

A target is a few markers rigidly fixed together at known, pairwise different distances (a head band, a hand-held
pointer, the treadmill's frame; the built-in definitions are the YAML files in ``mocap/optical/targets/``). Each
frame, `TargetTracker.step` finds every target among the points and poses it:

1. **Near the prediction first** (the cheap path): a target tracked in the last frame has a DESP prediction
   (`mocap.optical.desp`); each of its markers takes the nearest point within ``gate_mm`` of where the prediction
   puts it; a point whose distances to the others are not the table's is dropped, and Horn's alignment must fit
   the rest within ``max_rms_mm`` (else the worst fitted is dropped and the rest refit).
2. **Otherwise, the search**: the distances between all points are compared with the target's distance table
   (two distances are equal when they differ by less than ``tolerance_mm``). Every (marker, point) pair that
   could be part of the target is a node of the compatibility graph, and two nodes are joined when the distance
   of their points equals the distance of their markers. A consistent labelling is a clique, so the best
   labelling is the largest clique (networkx's ``find_cliques``) that Horn can fit within ``max_rms_mm``. As in
   the reference's complexity reduction, a pair is a node only when its point has matching distances to enough
   other points, which leaves a small graph even in a cloud of 40 body markers and ghosts. A tracked target that
   the search finds with fewer markers than it is acquired with must be within 100 mm and 30° of its prediction.
3. **Coasting**: a target not found in a frame keeps its predicted pose for up to two frames
   (``TargetPose.coasted``), then counts as lost.

A target is first acquired with four of its markers (all of them if it has fewer, or ``acquire_markers``): in
21 600 frames of simulated bodies (40 markers, walking, gym and free motion, five times the usual ghosts) no
target was ever found where there was none, while acquiring with three gave a false target every 50 frames
(220 in 10 800). Once tracked, three markers near the prediction carry it on.

>>> import numpy as np
>>> from scipy.spatial.transform import Rotation
>>> pointer = builtin_targets(["pointer"])[0]
>>> turn = Rotation.from_euler("zx", [30, 10], degrees=True).as_matrix()
>>> seen = pointer.markers_mm @ turn.T + [200.0, 300.0, 1100.0]
>>> cloud = np.vstack([np.random.default_rng(0).uniform(-1000, 1000, (40, 3)), seen])   # 40 other points
>>> tracker = TargetTracker([pointer])
>>> [pose] = tracker.step(cloud, time_s=0.0)
>>> pose.name, pose.translation_mm.round(3).tolist(), bool(np.allclose(pose.rotation, turn))
('pointer', [200.0, 300.0, 1100.0], True)
>>> pose.marker_index.tolist(), tracker.remaining().tolist() == list(range(40))
([40, 41, 42, 43], True)
"""
from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import yaml

from mocap.horn import align
from mocap.optical.desp import MAX_COAST_FRAMES, PosePredictor
from mocap.track.predict import ALPHA

TARGETS_DIR = Path(__file__).resolve().with_name("targets")
TOLERANCE_MM = 2.0           # two distances are the same within this: ~3 SD of a distance between 0.5 mm points
GATE_MM = 20.0               # how far a marker may be from its prediction: a hand accelerating at 4 g for a frame
MIN_TRIANGLE_HEIGHT_MM = 10.0  # flatter triangles pose badly when the fourth marker is hidden
ACQUIRE_MARKERS = 4          # markers a target needs to be found the first time (see the module's notes)
REACQUIRE_MM = 100.0         # a tracked target found again with fewer markers than it is acquired with must be
REACQUIRE_DEG = 30.0         # this near its predicted pose (four frames of a fast hand, a fast turn)
MAX_TRIES = 8                # cliques refined per search before giving up (the best fitting come first)
MAX_CLIQUES = 400            # maximal cliques scored per search; a real cloud yields a handful


class TargetFileError(ValueError):
    """A target file that cannot be used: the message names the file, the field and the fix."""

    def __init__(self, path: str | Path, field: str, problem: str, fix: str) -> None:
        super().__init__(f"{path}: {field}: {problem}; fix: {fix}")
        self.path, self.field, self.problem, self.fix = str(path), field, problem, fix


@dataclass
class Target:
    """A rigid marker set: ``markers_mm`` (k, 3) in the target's own frame (its pose maps them into the lab)."""
    name: str
    markers_mm: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        self.markers_mm = np.asarray(self.markers_mm, dtype=float).reshape(-1, 3)

    @property
    def distances_mm(self) -> np.ndarray:
        """(k, k) the distance table."""
        return np.linalg.norm(self.markers_mm[:, None] - self.markers_mm[None], axis=2)


@dataclass
class TargetPose:
    """One target in one frame: lab = ``rotation @ target + translation_mm``."""
    name: str
    rotation: np.ndarray                 # (3, 3) target frame -> lab
    translation_mm: np.ndarray           # (3,) the target's origin in the lab
    rms_mm: float                        # Horn's fit over the markers used (NaN when coasted)
    marker_index: np.ndarray             # (k,) index into the frame's points per marker, -1 where not found
    coasted: bool = False                # not found this frame: the DESP prediction

    @property
    def markers_found(self) -> int:
        return int((self.marker_index >= 0).sum())


# --- target files ----------------------------------------------------------------------------------------------
def builtin_targets(names: Sequence[str] | None = None) -> list[Target]:
    """The targets shipped in ``mocap/optical/targets/`` (all, or those named), e.g. ``["head_band"]``.

    >>> [t.name for t in builtin_targets()]
    ['head_band', 'pointer', 'treadmill_frame']
    """
    available = {p.stem: p for p in sorted(TARGETS_DIR.glob("*.yaml"))}
    chosen = list(available) if names is None else list(names)
    unknown = [n for n in chosen if n not in available]
    if unknown:
        raise TargetFileError(TARGETS_DIR, "name", f"no built-in target {unknown[0]!r}",
                              f"choose from {', '.join(available)} or give a target file's path")
    targets = [t for n in chosen for t in load_targets(available[n])]
    check_targets(targets, source=TARGETS_DIR)
    return targets


def targets_from(specs: Sequence[str], tolerance_mm: float = TOLERANCE_MM) -> list[Target]:
    """Targets by built-in name (``pointer``) or by file path (``lab/wand.yaml``), checked together.

    >>> [t.name for t in targets_from(["head_band", "pointer"])]
    ['head_band', 'pointer']
    """
    targets: list[Target] = []
    for spec in specs:
        spec = str(spec)
        if spec.endswith((".yaml", ".yml")) or "/" in spec:
            targets += load_targets(spec, tolerance_mm)
        else:
            targets += builtin_targets([spec])
    check_targets(targets, tolerance_mm, source=", ".join(str(s) for s in specs))
    return targets


def load_targets(path: str | Path, tolerance_mm: float = TOLERANCE_MM) -> list[Target]:
    """Targets from a YAML file: one target (``name``, ``markers_mm``: [[x, y, z], ...] mm, optional
    ``description`` and ``units: mm``) or several under ``targets:``. Raises `TargetFileError`.

    >>> import tempfile
    >>> bad = Path(tempfile.mkdtemp()) / "stick.yaml"
    >>> _ = bad.write_text("name: stick\\nmarkers_mm: [[0, 0, 0], [100, 0, 0]]\\n")
    >>> load_targets(bad)
    Traceback (most recent call last):
    ...
    mocap.optical.targets.TargetFileError: .../stick.yaml: markers_mm: 2 markers; fix: a target needs at least 3 \
markers (4 are better: it is still posed with one hidden)
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise TargetFileError(path, "file", f"cannot be read ({exc.strerror or exc})",
                              "give the path of a target YAML file") from exc
    except yaml.YAMLError as exc:
        raise TargetFileError(path, "file", f"not YAML ({exc})", "correct the YAML syntax") from exc
    if isinstance(data, dict) and "targets" in data:
        entries, prefix = data["targets"], "targets"
        if not isinstance(entries, list) or not entries:
            raise TargetFileError(path, "targets", "not a list of targets", "list targets as name/markers_mm maps")
    elif isinstance(data, dict):
        entries, prefix = [data], ""
    else:
        raise TargetFileError(path, "file", "not a mapping", "write name: and markers_mm: (or a targets: list)")
    targets = [_parse_target(path, entry, f"{prefix}[{i}]." if prefix else "") for i, entry in enumerate(entries)]
    check_targets(targets, tolerance_mm, source=path)
    return targets


def _parse_target(path: Path, entry: Any, where: str) -> Target:
    if not isinstance(entry, dict):
        raise TargetFileError(path, where.rstrip(".") or "file", "not a mapping", "give name: and markers_mm:")
    unknown = sorted(set(entry) - {"name", "markers_mm", "description", "units"})
    if unknown:
        raise TargetFileError(path, f"{where}{unknown[0]}", "unknown field",
                              "use name, markers_mm, description and units only")
    name = entry.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        raise TargetFileError(path, f"{where}name", f"{name!r} is not a name",
                              "give a name of letters, digits and _ (it becomes the signal target.<name>.pose)")
    if entry.get("units", "mm") != "mm":
        raise TargetFileError(path, f"{where}units", f"{entry['units']!r}", "give the markers in mm (units: mm)")
    try:
        markers = np.asarray(entry.get("markers_mm"), dtype=float)
    except (TypeError, ValueError) as exc:
        raise TargetFileError(path, f"{where}markers_mm", "not numbers", "list [x, y, z] in mm per marker") from exc
    if markers.ndim != 2 or markers.shape[1] != 3 or not np.isfinite(markers).all():
        raise TargetFileError(path, f"{where}markers_mm", f"shape {markers.shape} or not finite",
                              "list [x, y, z] in mm per marker")
    if len(markers) < 3:
        raise TargetFileError(path, f"{where}markers_mm", f"{len(markers)} markers",
                              "a target needs at least 3 markers (4 are better: it is still posed with one hidden)")
    return Target(name, markers, str(entry.get("description", "")))


def check_targets(targets: Sequence[Target], tolerance_mm: float = TOLERANCE_MM, source: str | Path = "") -> None:
    """Refuse targets that could be mistaken for themselves turned, or for each other: within a target every two
    distances must differ by 2 tolerances and no three markers may be nearly in line; no two targets (or a target
    with itself) may share a triangle of markers within 2 tolerances; names unique."""
    names = [t.name for t in targets]
    for name in names:
        if names.count(name) > 1:
            raise TargetFileError(source, "name", f"target {name!r} defined twice", "give each target its own name")
    margin = 2 * tolerance_mm
    for t in targets:
        k = len(t.markers_mm)
        pairs = list(itertools.combinations(range(k), 2))
        d = t.distances_mm
        for (p, q), (r, s) in itertools.combinations(pairs, 2):
            if abs(d[p, q] - d[r, s]) < margin:
                raise TargetFileError(source, f"{t.name}.markers_mm", f"ambiguous distances: markers {p}-{q} "
                                      f"({d[p, q]:.1f} mm) and {r}-{s} ({d[r, s]:.1f} mm) differ by less than "
                                      f"{margin:g} mm", "move a marker so that every two distances differ more")
        for tri in itertools.combinations(range(k), 3):
            a, b, c = t.markers_mm[list(tri)]
            height = np.linalg.norm(np.cross(b - a, c - a)) / max(d[tri[0], tri[1]], d[tri[0], tri[2]],
                                                                   d[tri[1], tri[2]])
            if height < MIN_TRIANGLE_HEIGHT_MM:
                raise TargetFileError(source, f"{t.name}.markers_mm", f"markers {tri} are nearly in line "
                                      f"({height:.1f} mm off)", "move one of them sideways by a centimetre or more")
    for t, u in itertools.combinations(targets, 2):
        clash = _shared_triangle(t, u, margin)
        if clash:
            raise TargetFileError(source, f"{u.name}.markers_mm", f"ambiguous distances: markers {clash[1]} of "
                                  f"{u.name} form the triangle of markers {clash[0]} of {t.name}",
                                  "move a marker of one of them by a centimetre")


def _triangles(t: Target) -> tuple[list[tuple[int, int, int]], np.ndarray]:
    d = t.distances_mm
    tris = list(itertools.combinations(range(len(t.markers_mm)), 3))
    sides = np.array([sorted((d[a, b], d[a, c], d[b, c])) for a, b, c in tris])
    return tris, sides


def _shared_triangle(t: Target, u: Target, margin: float) -> tuple[tuple[int, int, int], tuple[int, int, int]] | None:
    tris_t, sides_t = _triangles(t)
    tris_u, sides_u = _triangles(u)
    close = (np.abs(sides_t[:, None] - sides_u[None]) < margin).all(axis=2)
    if close.any():
        i, j = np.argwhere(close)[0]
        return tris_t[i], tris_u[j]
    return None


def _near(found: tuple[np.ndarray, np.ndarray, float, np.ndarray], predicted: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether a pose is near enough its prediction to be the tracked target found again with few markers: three
    markers matching by chance elsewhere in the cloud are not it."""
    cos_turn = (float(np.trace(found[0] @ predicted[0].T)) - 1.0) / 2.0
    return bool(_length(found[1] - predicted[1]) < REACQUIRE_MM and cos_turn > np.cos(np.radians(REACQUIRE_DEG)))


def _length(vectors: np.ndarray) -> np.ndarray:
    """Euclidean lengths over the last axis (np.linalg.norm's checks cost more than this on small arrays)."""
    return np.sqrt(np.einsum("...i,...i->...", vectors, vectors))


@functools.lru_cache(maxsize=64)
def _pair_indices(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Every two of ``count`` points (i < j); clouds come in a few sizes, so the indices are kept."""
    return np.triu_indices(count, 1)


# --- tracking --------------------------------------------------------------------------------------------------
@dataclass
class _Track:
    target: Target
    predictor: PosePredictor
    acquire_markers: int
    pairs: tuple[np.ndarray, np.ndarray] = (np.zeros(0, int), np.zeros(0, int))   # the distance table: markers a, b
    pair_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))            # and their distance
    counts: dict[str, int] = field(default_factory=lambda: {"near_prediction": 0, "searched": 0, "coasted": 0,
                                                           "missed": 0})


class TargetTracker:
    """Finds and poses targets frame by frame. ``step(points_mm, time_s)`` returns the poses of the targets found
    (or coasted) in that frame; ``remaining()`` the indices of that frame's points that are no target's.

    ``rate_hz`` (when known) lets a gap in ``time_s`` count as missed frames to coast through; otherwise the frame
    period is learnt from the times given."""

    def __init__(self, targets: Sequence[Target], tolerance_mm: float = TOLERANCE_MM, *,
                 max_rms_mm: float | None = None, gate_mm: float = GATE_MM, acquire_markers: int | None = None,
                 track_markers: int = 3, exclude_mm: float | None = None, max_coast_frames: int = MAX_COAST_FRAMES,
                 alpha: float = ALPHA, rate_hz: float | None = None) -> None:
        check_targets(targets, tolerance_mm)
        self.tolerance_mm = tolerance_mm
        # The search matches distances within the tolerance; points already placed by a pose (the prediction's or a
        # clique's) may be off by twice that before they are refused, so the noise's tail does not cost a marker.
        self.agree_mm = 2 * tolerance_mm
        self.max_rms_mm = tolerance_mm if max_rms_mm is None else max_rms_mm
        self.gate_mm = gate_mm
        self.track_markers = max(3, track_markers)
        self.exclude_mm = 5 * tolerance_mm if exclude_mm is None else exclude_mm
        self.tracks = []
        for t in targets:
            k = len(t.markers_mm)
            a, b = np.triu_indices(k, 1)
            self.tracks.append(_Track(t, PosePredictor(alpha, max_coast_frames),
                                      min(k, ACQUIRE_MARKERS if acquire_markers is None else max(3, acquire_markers)),
                                      (a, b), t.distances_mm[a, b]))
        self._period_s = None if not rate_hz else 1.0 / rate_hz
        self._fixed_period = bool(rate_hz)
        self._last_time_s: float | None = None
        self._remaining = np.zeros(0, dtype=int)

    @property
    def targets(self) -> list[Target]:
        return [track.target for track in self.tracks]

    def counts(self) -> dict[str, dict[str, int]]:
        """Per target, how its frames went: near_prediction, searched, coasted, missed."""
        return {track.target.name: dict(track.counts) for track in self.tracks}

    def remaining(self) -> np.ndarray:
        """Indices into the last frame's points of the finite points that are no target's: neither a posed
        target's marker nor within ``exclude_mm`` of where a posed (or coasted) target has one. Give the skeleton
        tracker ``points[remaining()]``, so a head band's markers are not mistaken for the head's."""
        return self._remaining.copy()

    def reset(self) -> None:
        """Forget every track (the next frame searches for every target afresh)."""
        for track in self.tracks:
            track.predictor.reset()
        self._last_time_s = None

    def step(self, points_mm: np.ndarray, time_s: float) -> list[TargetPose]:
        """This frame's points (n, 3) mm (NaN rows are skipped) at ``time_s``: the poses of the targets seen."""
        points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
        index = np.flatnonzero(np.isfinite(points).all(axis=1))
        cloud = points[index]
        self._coast_gap(time_s)
        available = np.ones(len(cloud), dtype=bool)
        pairs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        poses: dict[int, TargetPose] = {}
        order = sorted(range(len(self.tracks)), key=lambda i: (not self.tracks[i].predictor.ready,
                                                               -len(self.tracks[i].target.markers_mm)))
        for i in order:
            track = self.tracks[i]
            found = self._near_prediction(track, cloud, available) if track.predictor.ready else None
            if found is not None:
                track.counts["near_prediction"] += 1
            else:
                if pairs is None:
                    first, second = _pair_indices(len(cloud))
                    pairs = (first, second, _length(cloud[first] - cloud[second]))
                found = self._search(track, cloud, pairs, available)
                if found is not None:
                    track.counts["searched"] += 1
            if found is not None:
                rotation, translation, rms, assigned = found
                available[assigned[assigned >= 0]] = False
                track.predictor.update(rotation, translation)
                poses[i] = TargetPose(track.target.name, rotation, translation, rms,
                                      np.where(assigned >= 0, index[np.maximum(assigned, 0)], -1))
            elif track.predictor.can_coast:
                rotation, translation = track.predictor.coast()
                track.counts["coasted"] += 1
                poses[i] = TargetPose(track.target.name, rotation, translation, float("nan"),
                                      np.full(len(track.target.markers_mm), -1), coasted=True)
            else:
                if track.predictor.ready:
                    track.predictor.reset()
                track.counts["missed"] += 1
        self._remaining = index[self._not_near(cloud, available, poses.values())]
        return [poses[i] for i in sorted(poses)]

    # --- the steps ---------------------------------------------------------------------------------------------
    def _coast_gap(self, time_s: float) -> None:
        """Frames missing between the last call and this one are coasted through (or end the tracks)."""
        last, self._last_time_s = self._last_time_s, time_s
        if last is None:
            return
        dt = time_s - last
        if dt <= 0:
            return
        if self._period_s is None:
            self._period_s = dt
            return
        frames = int(round(dt / self._period_s))
        if frames <= 1 and not self._fixed_period:
            self._period_s = 0.9 * self._period_s + 0.1 * dt     # follows a source's real rate
        for track in self.tracks:
            for _ in range(frames - 1):
                if not track.predictor.can_coast:
                    track.predictor.reset()
                    break
                track.predictor.coast()

    def _fit(self, target: Target, cloud: np.ndarray, assigned: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Horn on the assigned markers: rotation, translation, RMS and each assigned marker's residual."""
        used = assigned >= 0
        model = target.markers_mm[used]
        seen = cloud[assigned[used]]
        rotation, translation = align(model[None], seen[None])
        residual = _length(model @ rotation[0].T + translation[0] - seen)
        return rotation[0], translation[0], float(np.sqrt(np.mean(residual ** 2))), residual

    def _inconsistent(self, target: Target, cloud: np.ndarray, assigned: np.ndarray) -> np.ndarray:
        """(k,) per marker: how many of its distances to the other assigned markers' points are not the table's
        (plus a fraction growing with how far off they are, to choose between equals); 0 where all agree.
        Horn's fit alone would spread one wrong point over all markers and pass."""
        used = np.flatnonzero(assigned >= 0)
        seen = cloud[assigned[used]]
        error = np.abs(_length(seen[:, None] - seen[None]) - target.distances_mm[np.ix_(used, used)])
        bad = error >= self.agree_mm
        score = np.zeros(len(assigned))
        score[used] = bad.sum(axis=1) + np.tanh((error * bad).sum(axis=1) / 100.0)
        return score

    def _refine(self, track: _Track, cloud: np.ndarray, available: np.ndarray, assigned: np.ndarray,
                minimum: int) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
        """Drop markers whose distances disagree with the table, or the worst fitted one while Horn's fit is poor;
        then pick up markers not assigned so far from points where the fitted pose puts them."""
        target = track.target
        assigned = assigned.copy()
        while True:
            if (assigned >= 0).sum() < minimum:
                return None
            wrong = self._inconsistent(target, cloud, assigned)
            if wrong.any():
                assigned[np.argmax(wrong)] = -1      # the point at odds with most of the others
                continue
            rotation, translation, rms, residual = self._fit(target, cloud, assigned)
            if rms <= self.max_rms_mm:
                break
            assigned[np.flatnonzero(assigned >= 0)[np.argmax(residual)]] = -1
        missing = np.flatnonzero(assigned < 0)
        free = available.copy()
        free[assigned[assigned >= 0]] = False
        if len(missing) and free.any():
            expected = target.markers_mm[missing] @ rotation.T + translation
            gap = _length(expected[:, None] - cloud[None])
            gap[:, ~free] = np.inf
            nearest = np.argmin(gap, axis=1)
            reach = gap[np.arange(len(missing)), nearest]
            extended = assigned.copy()
            for marker, point, distance in zip(missing, nearest, reach, strict=True):
                if distance < 3 * self.tolerance_mm and point not in extended:
                    extended[marker] = point
                    if self._inconsistent(target, cloud, extended).any():
                        extended[marker] = -1
            if (extended >= 0).sum() > (assigned >= 0).sum():
                refit = self._fit(target, cloud, extended)
                if refit[2] <= self.max_rms_mm:
                    rotation, translation, rms, _ = refit
                    assigned = extended
        return rotation, translation, rms, assigned

    def _near_prediction(self, track: _Track, cloud: np.ndarray, available: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
        if not available.any():
            return None
        rotation, translation = track.predictor.predict()
        expected = track.target.markers_mm @ rotation.T + translation
        gap = _length(expected[:, None] - cloud[None])
        gap[:, ~available] = np.inf
        nearest = np.argmin(gap, axis=1)
        distance = gap[np.arange(len(nearest)), nearest]
        assigned = np.where(distance < self.gate_mm, nearest, -1)
        taken = assigned[assigned >= 0]
        if len(np.unique(taken)) < len(taken):
            for point in np.unique(taken):                 # one point per marker: the nearer marker keeps it
                claim = np.flatnonzero(assigned == point)
                if len(claim) > 1:
                    assigned[claim[claim != claim[np.argmin(distance[claim])]]] = -1
        if (assigned >= 0).sum() < self.track_markers:
            return None
        return self._refine(track, cloud, available, assigned, self.track_markers)

    def _search(self, track: _Track, cloud: np.ndarray, pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
                available: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
        """Distance tables and the maximum clique of the compatibility graph (reference 3.1.4). ``pairs`` holds
        every two points of the cloud (i < j) and their distance."""
        target = track.target
        k, m = len(target.markers_mm), len(cloud)
        # A clique may lack one of the markers needed: one of its distances may be off by more than the
        # tolerance (1 pair in 200 at 0.5 mm noise), and the pose of the rest picks that marker up (_refine).
        needed = self.track_markers if track.predictor.ready else track.acquire_markers
        minimum = max(3, needed - 1)
        if available.sum() < needed:
            return None
        first, second, distance = pairs
        free = available[first] & available[second]
        marker_a, marker_b = track.pairs
        # The distance table: which point pairs are as far apart as which marker pairs.
        hit_pair, hit_marker = np.nonzero(np.abs(distance[free][:, None] - track.pair_mm[None]) < self.tolerance_mm)
        i, j = first[free][hit_pair], second[free][hit_pair]
        # Each hit joins (a, i)-(b, j) and (a, j)-(b, i): either point may be either marker.
        na = np.concatenate([marker_a[hit_marker], marker_a[hit_marker]])
        nb = np.concatenate([marker_b[hit_marker], marker_b[hit_marker]])
        ni, nj = np.concatenate([i, j]), np.concatenate([j, i])
        # Complexity reduction: point i can be marker a only if it has the distances of a to (minimum - 1) other
        # markers; repeat, since ruling out one candidate weakens its partners.
        for _ in range(6):
            if len(na) == 0:
                return None
            partners = np.zeros((k, m, k), dtype=bool)
            partners[na, ni, nb] = True
            partners[nb, nj, na] = True
            candidate = partners.sum(axis=2) >= minimum - 1
            keep = candidate[na, ni] & candidate[nb, nj]
            if keep.all():
                break
            na, nb, ni, nj = na[keep], nb[keep], ni[keep], nj[keep]
        graph = nx.Graph()
        graph.add_edges_from(zip((na * m + ni).tolist(), (nb * m + nj).tolist(), strict=True))
        cliques = []
        for clique in nx.find_cliques(graph):
            if len(clique) >= minimum:
                cliques.append(clique)
                if len(cliques) >= MAX_CLIQUES:
                    break
        if not cliques:
            return None
        # Score every clique by Horn's fit at once: the model padded to k markers, the missing ones weighted 0.
        assigned = np.full((len(cliques), k), -1)
        for row, clique in enumerate(cliques):
            nodes = np.asarray(clique)
            assigned[row, nodes // m] = nodes % m
        weights = (assigned >= 0).astype(float)
        observed = cloud[np.maximum(assigned, 0)]
        model = np.broadcast_to(target.markers_mm, observed.shape)
        rotation, translation = align(model, observed, weights)
        residual = np.linalg.norm(np.einsum("cij,ckj->cki", rotation, model) + translation[:, None] - observed,
                                  axis=2)
        size = weights.sum(axis=1)
        rms = np.sqrt((weights * residual ** 2).sum(axis=1) / size)
        predicted = track.predictor.predict() if track.predictor.ready else None
        tries = 0
        for row in np.lexsort((rms, -size)):           # the largest clique first, the best fit among equals
            if rms[row] > self.max_rms_mm:
                continue
            found = self._refine(track, cloud, available, assigned[row], 3)
            if found is not None:
                count = int((found[3] >= 0).sum())
                if count >= track.acquire_markers or (
                        predicted is not None and count >= self.track_markers and _near(found, predicted)):
                    return found
            tries += 1
            if tries >= MAX_TRIES:
                break
        return None

    def _not_near(self, cloud: np.ndarray, available: np.ndarray, poses: Any) -> np.ndarray:
        """Indices into ``cloud`` of the available points away from every posed target's markers."""
        keep = available.copy()
        models = {track.target.name: track.target.markers_mm for track in self.tracks}
        expected = [models[pose.name] @ pose.rotation.T + pose.translation_mm for pose in poses]
        if expected and len(cloud):
            gap = _length(cloud[:, None] - np.concatenate(expected)[None])
            keep &= ~(gap < self.exclude_mm).any(axis=1)
        return np.flatnonzero(keep)
