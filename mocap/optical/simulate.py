"""The simulated IR camera rig: cameras around a capture volume, what they see of the simulated subject's markers.

`ring_of_cameras` sets up a calibrated rig around a 3 × 3 × 2 m volume. `simulate_blobs` gives each camera's 2D
marker centres with a chosen centroid noise and no images (fast, for 3D tests and benchmarks); `render` draws the
IR image itself: each marker a blob with a luminance profile at its distorted projection, sensor noise, static
reflections, and markers hidden by the body (`body_capsules`). Both use the same visibility. `write_simulation`
puts a whole session on disk (true cameras, intrinsics, subject, wand and L-frame frames, the truth).

Rendering computes light only in patches around the blobs, and the read noise is a random window of a fixed noise
field (so no 1.3 million random numbers a frame): about 1 ms of CPU per 1280×1024 image with 40 markers, a body
and three reflections. A plain luminance-weighted centroid of a rendered blob lands within 0.015 px (RMS) of the
true projection with the default sensor noise; ``centroid_noise_px`` adds the issue's 0.2 px on purpose.

>>> import numpy as np
>>> cameras = ring_of_cameras(4)
>>> [c.name for c in cameras], round(float(cameras[0].K[0, 0]), -1)
(['cam1', 'cam2', 'cam3', 'cam4'], 990.0)
>>> points = np.array([[0.0, 0, 1000], [200, -100, 1500]])
>>> centres = simulate_blobs(cameras[0], points, noise_px=0.0)
>>> bool(np.allclose(centres, cameras[0].project(points)))
True

A capsule between the camera and a marker hides it:

>>> wall = Capsules(np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 2000]]), np.array([300.0]))
>>> behind = np.array([[-1000.0, -1000, 1000]])         # cam1 stands at the (+x, +y) corner
>>> bool(np.isfinite(simulate_blobs(cameras[0], behind)).all()), bool(np.isnan(simulate_blobs(
...     cameras[0], behind, occluders=wall)).all())
(True, True)
"""
from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.optical.cameras import Camera, look_at
from mocap.simulate.body import Body
from mocap.simulate.markers import Artefacts

VOLUME_MM = (3000.0, 3000.0, 2000.0)     # the capture volume: x, y, z extents
VOLUME_CENTRE_MM = (0.0, 0.0, 1000.0)    # standing on the floor, centred on the origin
MARKER_RADIUS_MM = 7.0                   # a 14 mm passive marker
OCCLUDER_SHRINK = 0.85                   # capsules a little inside the skin, so markers sewn on it still show


# --- the rig -------------------------------------------------------------------------------------------------------

def ring_of_cameras(count: int = 4, width: int = 1280, height: int = 1024,
                    volume_mm: Sequence[float] = VOLUME_MM, seed: int = 0) -> list[Camera]:
    """``count`` cameras evenly around the volume (the first at a corner), 600 mm above its top, each looking at
    its centre and far enough back to see all of it; focal length 1000 px per 1280 px of width (a 65° lens),
    with small per-camera differences in focus, principal point and lens distortion, reproducible from ``seed``.
    """
    if count < 1:
        raise ValueError(f"ring_of_cameras: count {count}; give at least 1 camera")
    rng = np.random.default_rng(seed)
    vx, vy, vz = (float(v) for v in volume_mm)
    centre = np.array([0.0, 0.0, vz / 2])
    corners = np.array([[sx * vx / 2, sy * vy / 2, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, vz)])
    cameras = []
    for k in range(count):
        azimuth = np.pi / 4 + 2 * np.pi * k / count + rng.uniform(-0.05, 0.05)
        f = 1000.0 * width / 1280 * (1 + rng.uniform(-0.03, 0.03))
        K = np.array([[f, 0.0, (width - 1) / 2 + rng.uniform(-10, 10)],
                      [0.0, f * (1 + rng.uniform(-0.002, 0.002)), (height - 1) / 2 + rng.uniform(-10, 10)],
                      [0.0, 0.0, 1.0]])
        dist = np.array([rng.uniform(-0.1, 0.05), rng.uniform(-0.02, 0.05), rng.normal(scale=3e-4),
                         rng.normal(scale=3e-4), 0.0])
        height_mm = vz + 600.0 + rng.uniform(-100, 100)
        direction = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
        # Back off until every corner of the volume falls inside the image with a 4 % margin.
        for radius in np.arange(2000.0, 20000.0, 50.0):
            eye = direction * radius + [0.0, 0.0, height_mm]
            R, t = look_at(eye, centre)
            cam = Camera(f"cam{k + 1}", width, height, K, dist, R, t)
            if cam.in_view(cam.project(corners), margin_px=0.04 * width).all():
                break
        cameras.append(cam)
    return cameras


# --- occlusion by the body -----------------------------------------------------------------------------------------

@dataclass
class Capsules:
    """Occluders: capsules (segments with a radius) that block the line of sight; mm."""
    p0_mm: np.ndarray       # (c, 3)
    p1_mm: np.ndarray       # (c, 3)
    radius_mm: np.ndarray   # (c,)

    def __post_init__(self) -> None:
        self.p0_mm = np.asarray(self.p0_mm, dtype=float).reshape(-1, 3)
        self.p1_mm = np.asarray(self.p1_mm, dtype=float).reshape(-1, 3)
        self.radius_mm = np.broadcast_to(np.asarray(self.radius_mm, dtype=float), (len(self.p0_mm),)).copy()

    def __len__(self) -> int:
        return len(self.p0_mm)

    def blocks(self, eye_mm: np.ndarray, points_mm: np.ndarray) -> np.ndarray:
        """Bool (n,): the segment eye -> point passes through a capsule (NaN points: False)."""
        points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
        if not len(self) or not len(points):
            return np.zeros(len(points), dtype=bool)
        distance = _segment_distances(np.asarray(eye_mm, dtype=float), points, self.p0_mm, self.p1_mm)
        with np.errstate(invalid="ignore"):
            return np.asarray((distance < self.radius_mm[None, :]).any(axis=1))


def _segment_distances(eye: np.ndarray, points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Closest distance (n, m) between the segments eye -> points[i] and a[j] -> b[j] (Ericson, "Real-Time
    Collision Detection" 5.1.9), vectorised over both."""
    d1 = points - eye                                  # (n, 3)
    d2 = b - a                                         # (m, 3)
    r = eye[None, :] - a                               # (m, 3)
    aa = np.einsum("ij,ij->i", d1, d1)[:, None]        # (n, 1)
    ee = np.einsum("ij,ij->i", d2, d2)[None, :]        # (1, m)
    ff = np.einsum("ij,ij->i", d2, r)[None, :]         # (1, m)
    cc = d1 @ r.T                                      # (n, m)
    bb = d1 @ d2.T                                     # (n, m)
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = aa * ee - bb * bb
        s = np.where(denom > 1e-12 * aa * ee, np.clip((bb * ff - cc * ee) / denom, 0.0, 1.0), 0.0)
        safe_e = np.where(ee > 1e-12, ee, 1.0)
        u = np.where(ee > 1e-12, (bb * s + ff) / safe_e, 0.0)
        # Clamped at a capsule's end (or a capsule that is a sphere): the nearest ray point to that end.
        low, high = (u < 0.0) | (ee <= 1e-12), u > 1.0
        s = np.where(low, np.clip(-cc / aa, 0.0, 1.0), np.where(high, np.clip((bb - cc) / aa, 0.0, 1.0), s))
        u = np.clip(u, 0.0, 1.0)
    gap = (eye[None, None, :] + s[:, :, None] * d1[:, None, :]) - (a[None, :, :] + u[:, :, None] * d2[None, :, :])
    return np.asarray(np.sqrt(np.einsum("nmk,nmk->nm", gap, gap)))


def body_capsules(joint_centres_mm: np.ndarray, parents: Sequence[int], radius_mm: float | np.ndarray,
                  tips_mm: np.ndarray | None = None, shrink: float = OCCLUDER_SHRINK) -> Capsules:
    """The body as capsules, from one frame's proximal joint centres (segments, 3) and ``parents`` (index, -1 for
    the root), as `mocap.simulate.trial.Trial` holds them: each segment from its joint to its tip (``tips_mm``,
    the distal ends, e.g. from `segment_tips_mm`; without them, to the mean of its children's joints, and a leaf
    segment is left out), plus a link from a parent's joint to each child joint that sits off the parent's axis
    (the shoulder girdle, the hips), as thick as the two segments' mean. The torso is wider because its segments'
    radii are. Radii are shrunk by ``shrink`` so that a marker on the skin is hidden only by what lies in front.

    >>> joints = np.array([[0.0, 0, 900], [0, 0, 1000], [0, 200, 1350]])      # pelvis, chest, upper arm
    >>> tips = np.array([[0.0, 0, 1000], [0, 0, 1400], [0, 480, 1350]])
    >>> caps = body_capsules(joints, [-1, 0, 1], np.array([90.0, 80, 30]), tips_mm=tips)
    >>> len(caps), caps.radius_mm.round(1).tolist()     # the three and the shoulder girdle
    (4, [76.5, 68.0, 25.5, 46.8])
    """
    joints = np.asarray(joint_centres_mm, dtype=float).reshape(-1, 3)
    count = len(joints)
    radii = np.broadcast_to(np.asarray(radius_mm, dtype=float), (count,))
    children: list[list[int]] = [[] for _ in range(count)]
    for i, p in enumerate(parents):
        if p >= 0:
            children[p].append(i)
    p0, p1, rad = [], [], []
    tips = np.full((count, 3), np.nan)
    for i in range(count):
        if tips_mm is not None:
            tips[i] = np.asarray(tips_mm, dtype=float)[i]
        elif children[i]:
            tips[i] = joints[children[i]].mean(axis=0)
        if np.isfinite(tips[i]).all():
            p0.append(joints[i])
            p1.append(tips[i])
            rad.append(radii[i])
    for c, p in enumerate(parents):
        if p < 0 or not np.isfinite(tips[p]).all():
            continue
        axis = tips[p] - joints[p]
        along = np.clip((joints[c] - joints[p]) @ axis / max(float(axis @ axis), 1e-9), 0.0, 1.0)
        if np.linalg.norm(joints[p] + along * axis - joints[c]) > radii[p] * shrink:
            p0.append(joints[p])
            p1.append(joints[c])
            rad.append((radii[p] + radii[c]) / 2)
    return Capsules(np.array(p0).reshape(-1, 3), np.array(p1).reshape(-1, 3), np.array(rad) * shrink)


def segment_tips_mm(body: Body, centres_m: np.ndarray, rotations: Sequence[Rotation]) -> np.ndarray:
    """Distal ends (frames, segments, 3) mm of a posed `mocap.simulate.body.Body` (``centres_m`` and
    ``rotations`` from `mocap.simulate.motion.pose`)."""
    tips = np.empty(centres_m.shape)
    for i, segment in enumerate(body.segments):
        tips[:, i] = centres_m[:, i] + rotations[i].apply(segment.bone_m)
    return tips * 1000.0


def segment_radii_mm(body: Body) -> np.ndarray:
    """Each segment's limb radius (segments,) mm."""
    return np.array([s.radius_m * 1000.0 for s in body.segments])


# --- what a camera sees --------------------------------------------------------------------------------------------

def visible_centres(camera: Camera, points_mm: np.ndarray, occluders: Capsules | None = None,
                    margin_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The true distorted projections (n, 2) px and a mask (n,) of the markers ``camera`` sees: in front of it,
    ``margin_px`` inside the image, not hidden by ``occluders``; NaN points are never seen."""
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    px = camera.project(points)
    seen = camera.in_view(px, margin_px) & np.isfinite(points).all(axis=1)
    if occluders is not None and seen.any():
        seen[seen] &= ~occluders.blocks(camera.centre_mm, points[seen])
    return px, seen


def simulate_blobs(camera: Camera, points_mm: np.ndarray, noise_px: float = 0.2, occluders: Capsules | None = None,
                   rng: np.random.Generator | int | None = None, margin_px: float = 2.0,
                   merge_px: float = 0.0) -> np.ndarray:
    """2D blob centres (n, 2) px, row i for marker i, NaN where the camera does not see it, without rendering:
    the true distorted projection plus Gaussian noise of ``noise_px`` per axis (the issue's "0.2 px centroid
    noise"). Markers closer than ``merge_px`` in the image merge into one blob at their mean (the other row NaN),
    as an unsplit merged blob would. Shuffle and drop the NaN rows to get what a detector hands on."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    px, seen = visible_centres(camera, points_mm, occluders, margin_px)
    out = np.full(px.shape, np.nan)
    out[seen] = px[seen] + rng.normal(scale=noise_px, size=(int(seen.sum()), 2)) if noise_px > 0 else px[seen]
    if merge_px > 0:
        idx = np.flatnonzero(seen)
        for a_pos, i in enumerate(idx):
            if np.isnan(out[i, 0]):
                continue
            for j in idx[a_pos + 1:]:
                if np.isfinite(out[j, 0]) and np.hypot(*(px[i] - px[j])) < merge_px:
                    out[i] = (out[i] + out[j]) / 2
                    out[j] = np.nan
    return out


# --- the IR image --------------------------------------------------------------------------------------------------

DARK_LEVEL = 0.0             # the black level (DN), clamped as IR tracking cameras set it: half the dark pixels read 0
PEAK_AT_5M = 230.0           # a marker's peak luminance at 5 m (DN); returned light falls with distance squared
PSF_PX = 0.5                 # the lens' blur (Gaussian sigma, px)
BLOOM_PX = 1.5               # defocus and blooming: a far marker still images as a disc of about this radius
SHOT_NOISE_GAIN = 0.1        # photon noise: variance (DN^2) per DN of signal
NOISE_BANK_PAD = 64          # each frame's read noise is a random window of a larger fixed field (no full-image RNG)


@dataclass
class Rendering:
    """An IR image and what is really in it."""
    image: np.ndarray        # (h, w) uint8
    centres_px: np.ndarray   # (n, 2) each marker's true distorted projection, NaN where the camera does not see it
    visible: np.ndarray      # (n,) bool
    radius_px: np.ndarray    # (n,) the blob's radius, NaN where not visible


_NOISE_BANKS: dict[tuple[int, int, float], np.ndarray] = {}


def _noise_bank(height: int, width: int, noise_sd: float) -> np.ndarray:
    """A fixed field of black level plus read noise, a little larger than the image, built once per size."""
    key = (height, width, float(noise_sd))
    bank = _NOISE_BANKS.get(key)
    if bank is None:
        if len(_NOISE_BANKS) > 8:
            _NOISE_BANKS.clear()
        rng = np.random.default_rng(12345)
        field = DARK_LEVEL + rng.normal(scale=noise_sd, size=(height + NOISE_BANK_PAD, width + NOISE_BANK_PAD))
        bank = np.clip(np.rint(field), 0, 255).astype(np.uint8)
        _NOISE_BANKS[key] = bank
    return bank


def static_reflections(camera: Camera, count: int = 3, rng: np.random.Generator | int | None = None
                       ) -> np.ndarray:
    """``count`` static bright spots (k, 4) for one camera: u, v, radius (px), peak (DN): light bouncing off
    something shiny in the room, the same in every frame (a real system masks them; a detector must cope).

    >>> spots = static_reflections(ring_of_cameras(1)[0], 3, rng=0)
    >>> spots.shape, bool((spots[:, 2] >= 1).all())
    ((3, 4), True)
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    u = rng.uniform(20, camera.width - 20, size=count)
    v = rng.uniform(20, camera.height - 20, size=count)
    return np.stack([u, v, rng.uniform(1.0, 5.0, size=count), rng.uniform(120.0, 255.0, size=count)], axis=1)


def render_view(camera: Camera, points_mm: np.ndarray, radius_mm: float = MARKER_RADIUS_MM,
                occluders: Capsules | None = None, reflections: np.ndarray | None = None, noise_sd: float = 2.0,
                rng: np.random.Generator | int | None = None, psf_px: float = PSF_PX,
                centroid_noise_px: float = 0.0) -> Rendering:
    """Render what ``camera`` sees of markers ``points_mm`` (n, 3) and return the image with the truth.

    Each visible marker is a disc of radius ``f * radius_mm / depth`` (widened by `BLOOM_PX` in quadrature, as
    defocus and blooming do) at its distorted projection, its edge
    blurred by the lens (``psf_px``), as bright as the strobe's light returning from that distance (saturating
    when close); ``reflections`` (from `static_reflections`) are drawn the same way. Blobs that overlap add up,
    as light does. Sensor noise: read noise of ``noise_sd`` DN on a black level everywhere, photon noise on the
    blobs. Only patches around the blobs are computed, so a 1280×1024 frame takes a few milliseconds.

    The sensor noise alone moves a blob's luminance-weighted centroid by about 0.015 px; ``centroid_noise_px``
    draws each blob that much (Gaussian, per axis) off its true projection, for the issue's "0.2 px centroid
    noise" (what marker wear, vibration and imperfect spheres do to a real rig). ``centres_px`` stays the truth.

    >>> cam = ring_of_cameras(1, width=640, height=512)[0]
    >>> view = render_view(cam, np.array([[0.0, 0, 1000], [0, 0, -9000]]), rng=0)
    >>> view.image.shape, view.image.dtype, view.visible.tolist()
    ((512, 640), dtype('uint8'), [True, False])
    >>> u, v = np.rint(view.centres_px[0]).astype(int)
    >>> int(view.image[v, u]) > 150, int(np.median(view.image)) < 10
    (True, True)
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    height, width = camera.height, camera.width
    points = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    px, seen = visible_centres(camera, points, occluders, margin_px=0.0)
    depth = camera.to_camera_mm(points)[:, 2] if len(points) else np.zeros(0)
    focal = float(np.sqrt(camera.K[0, 0] * camera.K[1, 1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        radius_px = np.where(seen, np.hypot(focal * radius_mm / depth, BLOOM_PX), np.nan)
        peak = np.where(seen, PEAK_AT_5M * (5000.0 / depth) ** 2, np.nan)
    drawn = px[seen]
    if centroid_noise_px > 0:
        drawn = drawn + rng.normal(scale=centroid_noise_px, size=drawn.shape)
    blobs = np.column_stack([drawn, radius_px[seen], peak[seen]]) if seen.any() else np.zeros((0, 4))
    if reflections is not None and len(reflections):
        blobs = np.vstack([blobs, np.asarray(reflections, dtype=float).reshape(-1, 4)])
    bank = _noise_bank(height, width, noise_sd)
    oy, ox = (int(o) for o in rng.integers(0, NOISE_BANK_PAD, size=2))
    image = np.ascontiguousarray(bank[oy:oy + height, ox:ox + width])
    if len(blobs):
        _draw_blobs(image, blobs, psf_px, rng)
    centres = np.where(seen[:, None], px, np.nan)
    return Rendering(image, centres, seen, radius_px)


def render(camera: Camera, points_mm: np.ndarray, radius_mm: float = MARKER_RADIUS_MM,
           occluders: Capsules | None = None, reflections: np.ndarray | None = None, noise_sd: float = 2.0,
           rng: np.random.Generator | int | None = None, psf_px: float = PSF_PX,
           centroid_noise_px: float = 0.0) -> np.ndarray:
    """The IR image (h, w) uint8 of `render_view`, without the truth."""
    return render_view(camera, points_mm, radius_mm, occluders, reflections, noise_sd, rng, psf_px,
                       centroid_noise_px).image


def _draw_blobs(image: np.ndarray, blobs: np.ndarray, psf_px: float, rng: np.random.Generator) -> None:
    """Add blobs (k, 4: u, v, radius px, peak DN) into ``image`` in place, each in a patch around it."""
    height, width = image.shape
    radius = np.clip(blobs[:, 2], 0.3, 60.0)
    # The pixel integrates light over its area: a box of 1 px, i.e. a further 0.29 px of blur (1/sqrt(12)); one
    # sample per pixel of the so-widened profile centroids as well as 2×2 samples of the sharp one (~0.015 px).
    sigma = float(np.hypot(max(psf_px, 1e-3), 1 / np.sqrt(12)))
    halves = np.ceil(radius + 3.5 * sigma + 1).astype(int)
    flats, values = [], []
    for half in np.unique(halves):             # a patch size per group: a big reflection does not widen them all
        group = halves == half
        flat, value = _blob_light(blobs[group, 0], blobs[group, 1], radius[group], blobs[group, 3], int(half),
                                  sigma, height, width)
        flats.append(flat)
        values.append(value)
    where, which = np.unique(np.concatenate(flats), return_inverse=True)
    light = np.bincount(which, weights=np.concatenate(values))
    shot = rng.normal(size=len(where)) * np.sqrt(light * SHOT_NOISE_GAIN)
    pixels = image.reshape(-1)
    pixels[where] = np.clip(np.rint(pixels[where] + light + shot), 0, 255).astype(np.uint8)


def _blob_light(u: np.ndarray, v: np.ndarray, radius: np.ndarray, peak: np.ndarray, half: int, sigma: float,
                height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat pixel indices and light (DN) of blurred discs, in (2 half + 1)² patches clipped to the image."""
    from scipy.special import erfc

    offsets = np.arange(-half, half + 1)
    xs = np.rint(u).astype(int)[:, None] + offsets[None, :]          # (k, P)
    ys = np.rint(v).astype(int)[:, None] + offsets[None, :]
    d = np.sqrt(((ys - v[:, None]) ** 2)[:, :, None] + ((xs - u[:, None]) ** 2)[:, None, :])
    value = 0.5 * peak[:, None, None] * erfc((d - radius[:, None, None]) / (np.sqrt(2.0) * sigma))
    inside = ((ys >= 0) & (ys < height))[:, :, None] & ((xs >= 0) & (xs < width))[:, None, :]
    keep = inside & (value > 0.05)
    return (ys[:, :, None] * width + xs[:, None, :])[keep], value[keep]


# --- calibration objects -------------------------------------------------------------------------------------------

def wand_motion(seconds: float = 10.0, rate_hz: float = 60.0, wand_mm: float = 500.0,
                volume_mm: Sequence[float] = VOLUME_MM, seed: int = 0) -> np.ndarray:
    """A two-marker wand waved through the volume: its end markers (frames, 2, 3) mm, ``wand_mm`` apart. The
    middle sweeps the volume on a random Lissajous path (the whole volume covered within ``seconds``, as an
    operator walks it), the wand turning all the while, both ends kept inside the volume.

    >>> ends = wand_motion(2.0, 60.0, wand_mm=500.0)
    >>> ends.shape, bool(np.allclose(np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1), 500.0))
    ((120, 2, 3), True)
    """
    rng = np.random.default_rng(seed)
    frames = max(1, int(round(seconds * rate_hz)))
    t = np.arange(frames) / rate_hz
    extent = np.asarray(volume_mm, dtype=float)
    half = extent / 2 - wand_mm / 2          # the middle stays far enough in that both ends do too
    half = np.maximum(half, 0.0)
    low = np.array([-half[0], -half[1], wand_mm / 2])
    high = np.array([half[0], half[1], max(extent[2] - wand_mm / 2, wand_mm / 2)])
    mid = np.empty((frames, 3))
    duration_s = max(frames / rate_hz, 1.0)
    for axis in range(3):
        # Two sines per axis, about one and two and a half sweeps per recording, as an operator walks the whole
        # volume once in whatever time the calibration takes; the ratio varies, so the path does not repeat.
        f1, f2 = rng.uniform(0.7, 1.3) / duration_s, rng.uniform(1.8, 3.2) / duration_s
        wave = 0.6 * np.sin(2 * np.pi * f1 * t + rng.uniform(0, 2 * np.pi)) \
            + 0.4 * np.sin(2 * np.pi * f2 * t + rng.uniform(0, 2 * np.pi))
        mid[:, axis] = low[axis] + (high[axis] - low[axis]) * (wave + 1) / 2
    # The direction: a slowly turning unit vector (smoothed random angular velocity).
    spin = np.stack([np.sin(2 * np.pi * rng.uniform(0.1, 0.4) * t + rng.uniform(0, 2 * np.pi)) for _ in range(3)], 1)
    direction = spin + rng.normal(scale=0.05, size=3)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    half_wand = direction * (wand_mm / 2)
    return np.stack([mid - half_wand, mid + half_wand], axis=1)


def wand_markers_mm(ends_mm: np.ndarray, spacing_mm: Sequence[float]) -> np.ndarray:
    """The markers of a wand along its ends ``ends_mm`` (frames, 2, 3) (from `wand_motion` with ``wand_mm`` the
    spacings' sum): (frames, len(spacing_mm) + 1, 3), from the first end, the distances between neighbours
    ``spacing_mm``. A three-marker wand has two unequal spacings, so its ends are told apart.

    >>> ends = wand_motion(1.0, 10.0, wand_mm=500.0)
    >>> markers = wand_markers_mm(ends, (150.0, 350.0))
    >>> markers.shape, np.round(np.linalg.norm(np.diff(markers, axis=1), axis=2)[0], 6).tolist()
    ((10, 3, 3), [150.0, 350.0])
    """
    spacing = np.asarray(spacing_mm, dtype=float)
    along = np.concatenate([[0.0], np.cumsum(spacing)]) / spacing.sum()
    ends = np.asarray(ends_mm, dtype=float)
    return np.asarray(ends[:, :1] + along[None, :, None] * (ends[:, 1:2] - ends[:, :1]))


L_FRAME_MM = np.array([[0.0, 0.0, 0.0], [300.0, 0.0, 0.0], [750.0, 0.0, 0.0], [0.0, 500.0, 0.0]])


def l_frame_points_mm() -> np.ndarray:
    """An L-frame lying on the floor (4, 3) mm: the corner at the world origin, three markers along +x (unequal
    spacing tells the arm's direction: 0, 300, 750 mm) and one 500 mm along +y. The marker centres define the
    floor (z = 0) and the axes.

    >>> l_frame_points_mm()[:, :2].tolist()
    [[0.0, 0.0], [300.0, 0.0], [750.0, 0.0], [0.0, 500.0]]
    """
    return L_FRAME_MM.copy()


# --- a whole simulated session on disk -----------------------------------------------------------------------------

CLEAN = Artefacts(noise_sd_mm=0.0, occlusion_fraction=0.0, ghosts_per_s=0.0, jump_probability=0.0)


L_FRAME_SHOTS = 60       # still L-frame frames written (one gives the world frame to 5-20 mm, 60 to about 2 mm)


def write_simulation(out_dir: Path | str, cameras: int = 4, seconds: float = 2.0, rate_hz: float = 60.0,
                     seed: int = 0, width: int = 1280, height: int = 1024, motion: str = "gym", markers: int = 40,
                     reflections: int = 3, noise_sd: float = 2.0, centroid_noise_px: float = 0.2,
                     wand_mm: float | Sequence[float] = 500.0,
                     wand_seconds: float | None = None, progress: bool = True,
                     l_frame_shots: int = L_FRAME_SHOTS) -> dict[str, Any]:
    """Write a simulated capture session into ``out_dir``, so every step can be tried without hardware:

    - ``cameras.yaml``: the true cameras (`ring_of_cameras`); ``intrinsics.yaml``: the same K and dist with
      placeholder extrinsics (R = I, t = 0) and ``extrinsics: unknown``, the input of a wand calibration;
    - ``frames/<cam>/<frame:06d>.png``: a `mocap.simulate.trial.simulate_trial` subject (``motion``, ``markers``
      markers, seeded) in the middle of the volume, with body occlusion, ``reflections`` static reflections per
      camera, sensor noise (``noise_sd``) and ``centroid_noise_px`` (see `render_view`); ``truth.npz``:
      ``points_mm`` (frames, markers, 3), ``rate_hz``, ``centres_px`` (frames, cameras, markers, 2; the true
      projections, NaN where unseen), ``visible``, ``reflections_px`` (cameras, k, 4: u, v, radius, peak),
      ``marker_names``, ``camera_names``, ``joint_centres_mm``; ``background/<cam>/000000.png``: the empty
      room, its reflections alone, as a system records it to mask them (the reference's 3.1.2);
    - ``wand/<cam>/...``: a ``wand_mm`` wand waved through the volume for ``wand_seconds`` (default ``seconds``;
      ``wand_mm`` one length for two markers, or two unequal spacings for a three-marker wand, `wand_markers_mm`),
      the room's reflections masked as before a real calibration; ``lframe/<cam>/<frame:06d>.png``: the still
      L-frame on the floor (`l_frame_points_mm`), ``l_frame_shots`` frames of fresh sensor and centroid noise
      (`mocap.optical.wand.calibrate_folder` averages up to 60: one frame puts the world 5-20 mm off, 60 about
      2 mm); ``wand_truth.npz``: ``points_mm`` (frames, markers, 3), ``wand_mm`` (the length, or the spacings),
      ``rate_hz``, ``centres_px``, ``l_frame_points_mm``.

    Returns a summary (paths, frames, markers, how often a marker is seen by two or more cameras, render time).
    Progress goes to stderr (tqdm). Frames are PNG-encoded on a few threads: noisy IR images barely compress
    (about 0.3 MB and 0.05-0.1 s each at 1280×1024): the default 2 s at 60 Hz with 4 cameras is 120 frames and
    120 wand frames, with the 60 L-frame frames ~1200 images, about 0.35 GB and a minute; 5 s is ~0.8 GB.

    >>> import tempfile
    >>> summary = write_simulation(tempfile.mkdtemp(), cameras=2, seconds=0.05, rate_hz=60.0, width=320,
    ...                            height=256, progress=False)
    >>> summary["frames"], summary["markers"], summary["wand_frames"]
    (3, 40, 3)
    >>> sorted(p.name for p in Path(summary["out_dir"]).iterdir())
    ['background', 'cameras.yaml', 'frames', 'intrinsics.yaml', 'lframe', 'truth.npz', 'wand', 'wand_truth.npz']
    """
    from tqdm import tqdm

    from mocap.optical.cameras import save_cameras
    from mocap.simulate.motion import pose
    from mocap.simulate.trial import simulate_trial

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rig = ring_of_cameras(cameras, width, height, seed=seed)
    names = [c.name for c in rig]
    described = {"seed": seed, "motion": motion, "markers": markers, "rate_hz": rate_hz, "seconds": seconds}
    save_cameras(out / "cameras.yaml", rig, extra={"simulation": described})
    placeholders = [Camera(c.name, c.width, c.height, c.K, c.dist, np.eye(3), np.zeros(3)) for c in rig]
    save_cameras(out / "intrinsics.yaml", placeholders, extra={"extrinsics": "unknown"})

    trial = simulate_trial(seed=seed, motion=motion, seconds=seconds, rate_hz=rate_hz, markers=markers,
                           artefacts=CLEAN)
    exact = trial.markers_mm
    centres_m, rotations = pose(trial.body, trial.motion)
    tips = segment_tips_mm(trial.body, centres_m, rotations)
    radii = segment_radii_mm(trial.body)
    parents = trial.body.parent_index()
    rng = np.random.default_rng(seed + 7919)
    spots = [static_reflections(c, reflections, rng=rng) for c in rig]
    spacing = tuple(float(v) for v in np.atleast_1d(np.asarray(wand_mm, dtype=float)))
    wand = wand_markers_mm(wand_motion(wand_seconds if wand_seconds is not None else seconds, rate_hz,
                                       sum(spacing), seed=seed), spacing)
    frames, wand_frames = len(exact), len(wand)
    shots = max(1, int(l_frame_shots))
    total = (frames + wand_frames + 1 + shots) * len(rig)
    centres = np.full((frames, len(rig), exact.shape[1], 2), np.nan)
    wand_centres = np.full((wand_frames, len(rig), wand.shape[1], 2), np.nan)
    render_s: list[float] = []
    bar = tqdm(total=total, desc="simulate", unit="image", disable=not progress, leave=False)
    with _FrameWriter(bar) as writer:
        for f in range(frames):
            capsules = body_capsules(trial.joint_centres_mm[f], parents, radii, tips_mm=tips[f])
            for c, cam in enumerate(rig):
                started = time.perf_counter()
                view = render_view(cam, exact[f], occluders=capsules, reflections=spots[c], noise_sd=noise_sd,
                                   rng=rng, centroid_noise_px=centroid_noise_px)
                render_s.append(time.perf_counter() - started)
                centres[f, c] = view.centres_px
                writer.write(out / "frames", cam.name, f, view.image)
        for f in range(wand_frames):
            for c, cam in enumerate(rig):
                view = render_view(cam, wand[f], noise_sd=noise_sd, rng=rng, centroid_noise_px=centroid_noise_px)
                wand_centres[f, c] = view.centres_px
                writer.write(out / "wand", cam.name, f, view.image)
        for c, cam in enumerate(rig):
            writer.write(out / "background", cam.name, 0, render(cam, np.zeros((0, 3)), reflections=spots[c],
                                                                 noise_sd=noise_sd, rng=rng))
        l_frame = l_frame_points_mm()
        for shot in range(shots):
            for cam in rig:
                writer.write(out / "lframe", cam.name, shot, render(cam, l_frame, noise_sd=noise_sd, rng=rng,
                                                                    centroid_noise_px=centroid_noise_px))
    bar.close()
    visible = np.isfinite(centres[..., 0])
    np.savez_compressed(out / "truth.npz", points_mm=exact, rate_hz=rate_hz, centres_px=centres, visible=visible,
                        reflections_px=np.array(spots), marker_names=np.array(trial.layout.names),
                        camera_names=np.array(names), joint_centres_mm=trial.joint_centres_mm)
    np.savez_compressed(out / "wand_truth.npz", points_mm=wand, rate_hz=rate_hz,
                        wand_mm=spacing[0] if len(spacing) == 1 else np.array(spacing),
                        centres_px=wand_centres, l_frame_points_mm=l_frame, camera_names=np.array(names))
    seen_by = visible.sum(axis=1)
    return {
        "out_dir": str(out), "cameras": str(out / "cameras.yaml"), "intrinsics": str(out / "intrinsics.yaml"),
        "frames_dir": str(out / "frames"), "truth": str(out / "truth.npz"), "wand_dir": str(out / "wand"),
        "wand_truth": str(out / "wand_truth.npz"), "lframe_dir": str(out / "lframe"),
        "background_dir": str(out / "background"),
        "camera_count": len(rig), "width": width, "height": height, "rate_hz": rate_hz, "seed": seed,
        "motion": motion, "frames": frames, "markers": int(exact.shape[1]), "wand_frames": wand_frames,
        "wand_mm": spacing[0] if len(spacing) == 1 else list(spacing), "l_frame_frames": shots,
        "seen_by_2_or_more": round(float((seen_by >= 2).mean()), 4),
        "markers_per_image": round(float(visible.sum() / max(1, frames * len(rig))), 2),
        "render_ms_per_image": round(1e3 * float(np.median(render_s)), 3) if render_s else 0.0,
    }


class _FrameWriter:
    """PNG-encodes and writes frames on a few threads (OpenCV releases the GIL), a bounded number in flight."""

    def __init__(self, bar: Any) -> None:
        from concurrent.futures import Future, ThreadPoolExecutor
        self.bar = bar
        self.workers = max(1, min(4, os.cpu_count() or 1))
        self.pool = ThreadPoolExecutor(max_workers=self.workers)
        self.pending: deque[Future[Path]] = deque()

    def write(self, root: Path, camera: str, index: int, image: np.ndarray) -> None:
        from mocap.optical.frames import write_frame
        while len(self.pending) >= 2 * self.workers:
            self.pending.popleft().result()
            self.bar.update(1)
        self.pending.append(self.pool.submit(write_frame, root, camera, index, image))

    def __enter__(self) -> _FrameWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> None:
        try:
            # After a failure, drop what is queued rather than raise a second error over the first.
            while self.pending and kind is None:
                self.pending.popleft().result()
                self.bar.update(1)
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)
