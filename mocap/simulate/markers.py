"""Markers on the simulated body and what a passive optical tracker makes of them.

`place_markers` sews markers on a suit (2-4 per segment by default, on the limb's surface, at least 40 mm apart);
`capture` moves them with the body and adds what real data has: Gaussian noise, soft-tissue artefact, occlusion
bursts, markers that "jump" just before they vanish and after they return, and ghost markers.

>>> import numpy as np
>>> from mocap.simulate.body import random_body
>>> rng = np.random.default_rng(3)
>>> layout = place_markers(random_body(rng), rng, total=36)
>>> len(layout.names)
36
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.simulate.body import Body

MIN_MARKER_SPACING_M = 0.04   # closer markers merge into one blob on a real camera


@dataclass
class MarkerLayout:
    """Where each marker sits: its segment and its position in that segment's frame (m, from the proximal joint)."""
    names: list[str]
    segment_index: np.ndarray     # (markers,)
    local_m: np.ndarray           # (markers, 3)


@dataclass
class Artefacts:
    """How imperfect the capture is. Defaults follow the calibration benchmark of the issue."""
    noise_sd_mm: float = 1.0
    soft_tissue_mm: float = 0.0          # amplitude of the slow skin sliding, scaled by joint motion
    occlusion_fraction: float = 0.08     # fraction of marker-frames hidden, in bursts
    occlusion_burst_s: tuple[float, float] = (0.1, 1.0)
    jump_probability: float = 0.3        # chance that an occlusion is framed by jumping positions
    jump_mm: tuple[float, float] = (20.0, 80.0)
    ghosts_per_s: float = 2.0            # short-lived reflections near the body
    ghost_life_s: tuple[float, float] = (0.02, 0.4)
    static_reflections: int = 0          # reflections fixed in the room for the whole trial


@dataclass
class Capture:
    """Marker trajectories as they were captured, with the truth kept beside them."""
    rate_hz: float
    positions_mm: np.ndarray             # (frames, markers, 3), NaN where occluded
    ghosts_mm: list[np.ndarray] = field(default_factory=list)   # each (frames, 3), NaN where absent


def place_markers(body: Body, rng: np.random.Generator, total: int = 36,
                  per_segment: tuple[int, int] = (2, 4), segments: list[str] | None = None,
                  fixed: dict[str, int] | None = None) -> MarkerLayout:
    """Sew ``total`` markers on the named segments (all by default), between ``per_segment`` on each; ``fixed``
    sets the count of some segments (e.g. a head band of 4: ``{"head": 4}``)."""
    chosen = [body.index(n) for n in (segments or body.names)]
    low, high = per_segment
    if not low * len(chosen) <= total <= high * len(chosen):
        raise ValueError(f"{total} markers cannot go {low}-{high} per segment on {len(chosen)} segments")
    counts = np.full(len(chosen), low)
    pinned = np.zeros(len(chosen), dtype=bool)
    for name, count in (fixed or {}).items():
        k = chosen.index(body.index(name))
        counts[k], pinned[k] = count, True
    if counts.sum() > total:
        raise ValueError(f"the fixed counts {fixed} leave too few of {total} markers for the other segments")
    while counts.sum() < total:
        pick = rng.integers(len(chosen))
        if counts[pick] < high and not pinned[pick]:
            counts[pick] += 1
    names, seg_index, local = [], [], []
    for k, count in zip(chosen, counts, strict=True):
        segment = body.segments[k]
        placed: list[np.ndarray] = []
        spacing, attempts = MIN_MARKER_SPACING_M, 0
        while len(placed) < count:
            candidate = _surface_point(segment.bone_m, segment.radius_m, rng)
            if all(np.linalg.norm(candidate - p) >= spacing for p in placed):
                placed.append(candidate)
            attempts += 1
            if attempts % 2000 == 0:
                # Four markers may not fit 40 mm apart on a small hand: sew them a little closer.
                spacing *= 0.9
        for j, p in enumerate(placed):
            names.append(f"{segment.name}_{j + 1}")
            seg_index.append(k)
            local.append(p)
    return MarkerLayout(names, np.array(seg_index), np.array(local))


def _surface_point(bone: np.ndarray, radius: float, rng: np.random.Generator) -> np.ndarray:
    """A point on the limb's surface, 25-75 % of the way along the bone (suits keep markers off the joints)."""
    axis = bone / np.linalg.norm(bone)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    angle = rng.uniform(0, 2 * np.pi)
    return bone * rng.uniform(0.25, 0.75) + radius * (np.cos(angle) * u + np.sin(angle) * v)


def marker_positions_mm(layout: MarkerLayout, centres_m: np.ndarray, rotations: list[Rotation]) -> np.ndarray:
    """Exact marker positions (frames, markers, 3) in millimetres for a posed body."""
    matrices = np.stack([r.as_matrix().reshape(-1, 3, 3) for r in rotations], axis=1)   # (frames, S, 3, 3)
    if len(matrices) != len(centres_m):
        matrices = np.broadcast_to(matrices, (len(centres_m),) + matrices.shape[1:])
    seg = layout.segment_index
    out = centres_m[:, seg] + np.einsum("fmij,mj->fmi", matrices[:, seg], layout.local_m)
    return out * 1000.0


def capture(exact_mm: np.ndarray, rate_hz: float, artefacts: Artefacts, rng: np.random.Generator,
            joint_motion: np.ndarray | None = None) -> Capture:
    """Apply noise, soft tissue, occlusion, jumps and ghosts to exact trajectories."""
    frames, markers, _ = exact_mm.shape
    data = exact_mm.copy()
    if artefacts.soft_tissue_mm > 0:
        # Skin slides with the motion of the nearest joint: a slow displacement, in phase with joint activity.
        drive = np.ones(frames) if joint_motion is None else joint_motion
        for m in range(markers):
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            phase = rng.uniform(0, 2 * np.pi)
            slow = np.sin(2 * np.pi * rng.uniform(0.2, 0.6) * np.arange(frames) / rate_hz + phase)
            data[:, m] += artefacts.soft_tissue_mm * (slow * drive)[:, None] * direction
    data += rng.normal(scale=artefacts.noise_sd_mm, size=data.shape)
    hidden = _occlusion_mask(frames, markers, rate_hz, artefacts, rng)
    _add_jumps(data, hidden, artefacts, rng)
    data[hidden] = np.nan
    ghosts = _ghosts(exact_mm, rate_hz, artefacts, rng)
    return Capture(rate_hz, data, ghosts)


def _occlusion_mask(frames: int, markers: int, rate_hz: float, artefacts: Artefacts,
                    rng: np.random.Generator) -> np.ndarray:
    """Bursts of occlusion per marker until the wanted fraction of marker-frames is hidden; frame 0 stays clean."""
    hidden = np.zeros((frames, markers), dtype=bool)
    target = artefacts.occlusion_fraction * frames * markers
    low, high = (int(max(1, s * rate_hz)) for s in artefacts.occlusion_burst_s)
    while hidden.sum() < target:
        m = rng.integers(markers)
        length = int(rng.integers(low, high + 1))
        start = rng.integers(1, max(2, frames - length))
        hidden[start:start + length, m] = True
    return hidden


def _add_jumps(data: np.ndarray, hidden: np.ndarray, artefacts: Artefacts, rng: np.random.Generator) -> None:
    """Displace the two frames before an occlusion and after it, as reconstruction degrades at the image edge."""
    frames, markers = hidden.shape
    for m in range(markers):
        edges = np.flatnonzero(np.diff(hidden[:, m].astype(int)))
        for edge in edges:
            if rng.random() >= artefacts.jump_probability:
                continue
            offset = rng.normal(size=3)
            offset *= rng.uniform(*artefacts.jump_mm) / np.linalg.norm(offset)
            span = range(edge - 1, edge + 1) if not hidden[edge, m] else range(edge + 1, edge + 3)
            for f in span:
                if 0 <= f < frames and not hidden[f, m]:
                    data[f, m] += offset


def _ghosts(exact_mm: np.ndarray, rate_hz: float, artefacts: Artefacts, rng: np.random.Generator) -> list[np.ndarray]:
    frames = exact_mm.shape[0]
    ghosts = []
    count = rng.poisson(artefacts.ghosts_per_s * frames / rate_hz)
    for _ in range(count):
        life = min(frames, max(1, int(rng.uniform(*artefacts.ghost_life_s) * rate_hz)))
        start = rng.integers(0, max(1, frames - life))
        anchor = exact_mm[start, rng.integers(exact_mm.shape[1])]
        track = np.full((frames, 3), np.nan)
        base = anchor + rng.normal(scale=80.0, size=3)
        drift = rng.normal(scale=2.0, size=3)
        span = np.arange(life)
        track[start:start + life] = base + drift * span[:, None] + rng.normal(scale=1.0, size=(life, 3))
        ghosts.append(track)
    for _ in range(artefacts.static_reflections):
        where = rng.uniform([-2000, -2000, 0], [2000, 2000, 2500])
        ghosts.append(np.tile(where, (frames, 1)) + rng.normal(scale=0.5, size=(frames, 3)))
    return ghosts


def soma_corruption(exact_mm: np.ndarray, rate_hz: float, rng: np.random.Generator, noise_sd_mm: float = 1.0,
                    max_hidden: int = 5, max_ghosts: int = 3, hidden_fraction: float = 0.06
                    ) -> tuple[np.ndarray, list[np.ndarray]]:
    """The labelling benchmark's corruption, after SOMA (Ghorbani & Black 2021): Gaussian noise, occlusion bursts
    with at most ``max_hidden`` markers hidden in any frame, and ghost points (at most ``max_ghosts`` per frame)
    near the body; the tracker's channels are shuffled every frame anyway, so every trajectory is broken.

    Returns the captured markers (frames, markers, 3; NaN when hidden) and the ghost tracks.
    """
    frames, markers, _ = exact_mm.shape
    data = exact_mm + rng.normal(scale=noise_sd_mm, size=exact_mm.shape)
    hidden = np.zeros((frames, markers), dtype=bool)
    attempts = 0
    while hidden.sum() < hidden_fraction * frames * markers and attempts < 100000:
        attempts += 1
        m = rng.integers(markers)
        length = int(rng.integers(int(0.05 * rate_hz), int(1.0 * rate_hz) + 1))
        start = int(rng.integers(1, max(2, frames - length)))
        span = slice(start, start + length)
        if (hidden[span].sum(axis=1) >= max_hidden).any():
            continue
        hidden[span, m] = True
    data[hidden] = np.nan
    ghosts: list[np.ndarray] = []
    count = np.zeros(frames, dtype=int)
    for _ in range(int(max_ghosts * frames / (0.3 * rate_hz))):
        life = int(rng.integers(1, int(0.5 * rate_hz) + 1))
        start = int(rng.integers(0, max(1, frames - life)))
        if (count[start:start + life] >= max_ghosts).any():
            continue
        count[start:start + life] += 1
        anchor = exact_mm[start, rng.integers(markers)]
        track = np.full((frames, 3), np.nan)
        track[start:start + life] = anchor + rng.normal(scale=60.0, size=3) + rng.normal(scale=1.0, size=(life, 3))
        ghosts.append(track)
    return data, ghosts
