"""Blobs: an IR camera image (8-bit grey) to the luminance-weighted centres of its markers (chapter 3.1.2).

The image is thresholded, and only the pixels above the threshold are touched after that (`cv2.findNonZero`):
40 markers cover a few thousand of a 1280×1024 image's 1.3 million pixels, so a full-image labelling pass
(`cv2.connectedComponentsWithStats`) costs several times what the rest of the work does. The bright pixels are
grouped by labelling a coarse grid of 8×8-pixel cells, every group's moments come from a handful of
`np.bincount` calls, and a group that is round and of a marker's size is a marker: its centre the centroid of the
pixels weighted by how far they rise above the threshold (a pixel just over it weighs almost nothing, so noise
that tips an edge pixel in or out moves the centre little). Only groups that are not round take the slow path,
one at a time: the exact components of the group, and for an elongated component the two-marker model — the
thesis used a circular Hough transform for overlapping blobs; here two circles are fitted to the blob's
sub-pixel outline (the threshold crossings between pixels), leaving out the outline where the two markers'
light adds up (the neck), which is the Hough idea solved as least squares. A component that neither one round
marker nor two explain (a long streak, a ring, a large spot) is rejected and counted.

Static reflections look like markers; as in the thesis they are masked in a calibration step:
`reflection_mask` of a few frames with no markers in view, passed as `BlobOptions(mask=...)`.

Centres are in the image's own (distorted) pixel coordinates with the centre of the top-left pixel at (0, 0),
as `cv2.projectPoints` gives them; `mocap.optical.cameras.Camera.undistort_px` undistorts them.

>>> import numpy as np
>>> image = np.full((64, 80), 8, np.uint8)
>>> yy, xx = np.mgrid[0:64, 0:80]
>>> for x, y in [(20.3, 30.6), (55.0, 12.4)]:
...     spot = 230 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 1.5 ** 2))
...     image = np.maximum(image, spot.astype(np.uint8))
>>> blobs = detect_blobs(image)
>>> len(blobs)
2
>>> np.round(blobs.centres_px, 1).tolist()
[[55.0, 12.4], [20.3, 30.6]]
>>> blobs.split.tolist(), blobs.stats["too_small"]
([False, False], 0)
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

_CELL_SHIFT = 3            # 8×8-pixel cells for grouping: a 160×128 grid for 1280×1024, labelled in ~0.04 ms


@dataclass
class Blobs:
    """The markers found in one image, in detection order (top of the image first)."""

    centres_px: np.ndarray      # (n, 2) x, y: luminance-weighted centroids, DISTORTED pixel coordinates
    areas_px: np.ndarray        # (n,) pixels above the threshold
    peak: np.ndarray            # (n,) brightest pixel
    split: np.ndarray           # (n,) bool: one of two markers split out of a merged blob
    stats: dict[str, int] = field(default_factory=dict)   # counts: see `_new_stats`

    def __len__(self) -> int:
        return len(self.centres_px)


@dataclass(frozen=True, eq=False)      # eq=False: the mask is an array
class BlobOptions:
    """How bright, how big and how round a marker's blob is, and when a blob is two markers.

    ``threshold``: the grey level a marker's pixels exceed (strictly). ``min_area_px``, ``max_area_px``: the pixel
    counts of one marker. ``round_elongation``: a blob whose light is rounder than this (the ratio of its principal
    axes) is one marker at once. ``split_elongation``: a blob more elongated than this may be two markers
    (``split``); a marker seen obliquely at a 65° lens' corner reaches about 1.3. ``min_split_ratio``: the two
    centres' least distance, in marker radii, for a split. ``max_elongation``: the most elongated one marker may
    be (smeared by motion) when it is not split. ``min_fill``: the pixel count over the area of the ellipse with
    the pixels' moments, about 1 for a disc; a ring, an L or a ragged reflection falls below. ``refine_splits``:
    polish split centres by fitting two markers' light to the pixels (about 0.02 px instead of about 0.2 px, at
    about a millisecond per split); ``max_refine_px``: the most the polish may move a centre. ``mask``: bool (h, w),
    True where pixels are ignored (`reflection_mask`).
    """

    threshold: int = 60
    min_area_px: int = 3
    max_area_px: int = 2000
    round_elongation: float = 1.2
    split_elongation: float = 1.3
    min_split_ratio: float = 0.5
    max_elongation: float = 3.0
    min_fill: float = 0.6
    split: bool = True
    refine_splits: bool = False
    max_refine_px: float = 1.0
    mask: np.ndarray | None = None

    def __post_init__(self) -> None:
        checks = [
            ("threshold", 0 <= self.threshold <= 254, "a grey level 0..254"),
            ("min_area_px", self.min_area_px >= 1, "at least 1"),
            ("max_area_px", self.max_area_px >= self.min_area_px, "at least min_area_px"),
            ("round_elongation", 1.0 <= self.round_elongation <= self.split_elongation,
             "between 1.0 (a perfect circle) and split_elongation"),
            ("split_elongation", self.split_elongation <= self.max_elongation, "at most max_elongation"),
            ("min_split_ratio", self.min_split_ratio > 0.0, "a positive number of radii"),
            ("min_fill", 0.0 <= self.min_fill <= 1.0, "between 0 and 1"),
            ("max_refine_px", self.max_refine_px > 0.0, "a positive distance"),
        ]
        for name, ok, fix in checks:
            if not ok:
                raise ValueError(f"BlobOptions.{name}: {getattr(self, name)!r} is out of range; fix: use {fix}")
        if self.mask is not None and (self.mask.ndim != 2 or self.mask.dtype != np.bool_):
            raise ValueError(f"BlobOptions.mask: {self.mask.dtype} {self.mask.shape}; fix: a bool (h, w) array, "
                             "e.g. from reflection_mask")


DEFAULT_OPTIONS = BlobOptions()


def _new_stats() -> dict[str, int]:
    return {
        "bright_px": 0,         # pixels above the threshold (after the mask)
        "masked_px": 0,         # bright pixels the mask removed
        "groups": 0,            # groups of nearby bright pixels (the coarse grid's components)
        "slow_path": 0,         # groups that were not simply one round marker
        "too_small": 0,         # components under min_area_px (noise, a marker's sliver)
        "too_large": 0,         # components over max_area_px (a lamp, a window, a shiny surface)
        "odd_shape": 0,         # neither one marker (elongation, fill) nor two
        "split": 0,             # merged blobs split into two markers
    }


def _check_image(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image: a {type(image).__name__}; fix: pass a numpy uint8 (h, w) grey image")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"image: {image.dtype} {image.shape}; fix: an 8-bit grey (h, w) image, e.g. "
                         "cv2.imread(path, cv2.IMREAD_GRAYSCALE) or cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)")
    return np.ascontiguousarray(image)


def detect_blobs(image: np.ndarray, options: BlobOptions = DEFAULT_OPTIONS) -> Blobs:
    """The markers' blobs in an 8-bit grey image (h, w); see the module docstring for the method."""
    image = _check_image(image)
    stats = _new_stats()
    height, width = image.shape
    _, binary = cv2.threshold(image, options.threshold, 255, cv2.THRESH_BINARY)
    found = cv2.findNonZero(binary)
    if found is None:
        return _empty(stats)
    xs, ys = np.asarray(found, dtype=np.int32).reshape(-1, 2).T.copy()
    if options.mask is not None:
        if options.mask.shape != image.shape:
            raise ValueError(f"BlobOptions.mask: shape {options.mask.shape}, image {image.shape}; fix: a mask made "
                             "from this camera's images")
        keep = ~options.mask[ys, xs]
        stats["masked_px"] = int(len(xs) - np.count_nonzero(keep))
        xs = xs[keep]
        ys = ys[keep]
        if len(xs) == 0:
            return _empty(stats)
    stats["bright_px"] = len(xs)

    # Group: pixels in the same or touching 8×8 cells. A group holds one or more whole 8-connected components.
    grid_width = (width >> _CELL_SHIFT) + 1
    cell = (ys >> _CELL_SHIFT) * grid_width + (xs >> _CELL_SHIFT)
    grid = np.zeros(((height >> _CELL_SHIFT) + 1, grid_width), np.uint8)
    grid.reshape(-1)[cell] = 1
    count, cell_labels = cv2.connectedComponents(grid, connectivity=8, ltype=cv2.CV_16U)
    labels = cell_labels.reshape(-1).take(cell)
    # From here on the pixels are in group order, each group a contiguous run from starts[g].
    order = np.argsort(labels, kind="stable")
    labels = labels.take(order)
    xs = xs.take(order)
    ys = ys.take(order)
    luminance = image.reshape(-1).take(ys * width + xs)
    groups = count - 1
    starts = np.searchsorted(labels, np.arange(1, count))
    stats["groups"] = groups
    measured = _measure(starts, xs, ys, luminance, options.threshold)
    # A round group of a marker's size is one marker (two markers side by side would make it oblong).
    small = measured.area < options.min_area_px
    sized = ~small & (measured.area <= options.max_area_px)
    done = sized & (measured.elongation <= options.round_elongation) & (measured.fill >= options.min_fill)
    kept = [measured.take(done)]
    slow = np.flatnonzero(~done & ~small)
    stats["too_small"] += int(np.count_nonzero(small))
    stats["slow_path"] = len(slow)
    if len(slow):
        kept.extend(_slow_groups(image, binary, slow, starts, xs, ys, luminance, options, stats))
    centres = np.concatenate([k.centres_px for k in kept])
    rows = np.argsort(centres[:, 1], kind="stable")
    return Blobs(centres[rows], np.concatenate([k.area for k in kept]).astype(np.float64)[rows],
                 np.concatenate([k.peak for k in kept]).astype(np.float64)[rows],
                 np.concatenate([k.split for k in kept])[rows], stats)


def _slow_groups(image: np.ndarray, binary: np.ndarray, slow: np.ndarray, starts: np.ndarray, xs: np.ndarray,
                 ys: np.ndarray, luminance: np.ndarray, options: BlobOptions,
                 stats: dict[str, int]) -> list[_Measured]:
    """The markers in the groups that are not one round blob: each group's exact 8-connected components (labelled
    in the binary image's crop around the group), judged alone, the oblong ones split or kept or rejected."""
    ends = np.append(starts[1:], len(xs))
    pieces = []
    labels = []
    total = 0
    for g in slow:
        gx = xs[starts[g]:ends[g]]
        gy = ys[starts[g]:ends[g]]
        x0, y0 = int(gx.min()), int(gy.min())
        # A crop may hold pixels of another group too; they are not looked up, and cannot touch this group's.
        found, crop_labels = cv2.connectedComponents(binary[y0:int(gy.max()) + 1, x0:int(gx.max()) + 1],
                                                     connectivity=8, ltype=cv2.CV_16U)
        local = crop_labels[gy - y0, gx - x0].astype(np.intp)
        pieces.append(np.arange(starts[g], ends[g]))
        labels.append(local + total)
        total += found
    index = np.concatenate(pieces)
    component = np.concatenate(labels)
    order = np.argsort(component, kind="stable")
    index = index.take(order)
    component = component.take(order)
    _, first = np.unique(component, return_index=True)
    pxs, pys, plum = xs.take(index), ys.take(index), luminance.take(index)
    parts = _measure(first, pxs, pys, plum, options.threshold)
    small = parts.area < options.min_area_px
    large = parts.area > options.max_area_px
    stats["too_small"] += int(np.count_nonzero(small))
    stats["too_large"] += int(np.count_nonzero(large))
    sized = ~small & ~large
    round_ = sized & (parts.elongation <= options.round_elongation) & (parts.fill >= options.min_fill)
    kept = [parts.take(round_)]
    oblong = np.flatnonzero(sized & ~round_)
    if not len(oblong):
        return kept
    # The dark level, for the light a merged blob has below the threshold: a sparse sample is enough.
    background = float(np.median(image[::32, ::32]))
    last = np.append(first[1:], len(pxs))
    for k in oblong:
        run = slice(first[k], last[k])
        two = None
        if (options.split and parts.elongation[k] > options.split_elongation
                and parts.area[k] >= 2 * options.min_area_px):
            two = _split_two(image, binary, pxs[run], pys[run], plum[run], options, background)
        if two is not None:
            stats["split"] += 1
            kept.append(two)
        elif parts.elongation[k] <= options.max_elongation and parts.fill[k] >= options.min_fill:
            kept.append(parts.take(np.array([k])))     # one marker seen obliquely or smeared
        else:
            stats["odd_shape"] += 1
    return kept


@dataclass
class _Measured:
    """Per pixel set (group or component): what `detect_blobs` judges it by."""
    centres_px: np.ndarray     # (n, 2) luminance-weighted
    area: np.ndarray           # (n,) pixels
    peak: np.ndarray           # (n,)
    elongation: np.ndarray     # (n,) of the light
    fill: np.ndarray           # (n,) of the pixel set
    split: np.ndarray          # (n,) bool

    def take(self, which: np.ndarray) -> _Measured:
        return _Measured(self.centres_px[which], self.area[which], self.peak[which], self.elongation[which],
                         self.fill[which], self.split[which])


def _measure(starts: np.ndarray, xs: np.ndarray, ys: np.ndarray, luminance: np.ndarray, threshold: int) -> _Measured:
    """Moments of pixel sets stored as contiguous runs (set k from ``starts[k]`` to the next start), all at once:
    one `np.add.reduceat` over a table of the sums' terms.

    Elongation comes from the light's second moments (smooth: a small round blob's pixel outline is a jagged
    polygon, but its light is round), fill from the pixel set's (a ring's light can be round, its pixels are not).
    A pixel is a unit square, which adds 1/12 to each axis' variance: without it a one-pixel-wide blob would have
    a zero minor axis and infinite elongation.
    """
    count = len(starts)
    x = xs.astype(np.float64)
    y = ys.astype(np.float64)
    terms = np.empty((12, len(x)))             # rows: the terms of each sum, reduced along the pixels at once
    terms[0] = 1.0
    terms[1] = x
    terms[2] = y
    np.multiply(x, x, out=terms[3])
    np.multiply(y, y, out=terms[4])
    np.multiply(x, y, out=terms[5])
    np.multiply(terms[:6], luminance - float(threshold), out=terms[6:])   # weights > 0: strictly above
    sums = np.add.reduceat(terms, starts, axis=1)
    # Raw moments to central ones, for the pixels (block 0) and the light (block 1) together: coordinates below
    # 10^4 px in float64 leave no cancellation to fear.
    moments = np.empty((2, 5, count))
    np.divide(sums[1:6], sums[0], out=moments[0])
    np.divide(sums[7:12], sums[6], out=moments[1])
    mx, my = moments[:, 0], moments[:, 1]
    vx = moments[:, 2] - mx * mx + 1.0 / 12.0
    vy = moments[:, 3] - my * my + 1.0 / 12.0
    vxy = moments[:, 4] - mx * my
    det = np.maximum(vx * vy - vxy * vxy, 1e-12)
    half = 0.5 * (vx + vy)
    root = np.sqrt(np.maximum(half * half - det, 0.0))
    elongation = np.sqrt((half[1] + root[1]) / np.maximum(half[1] - root[1], 1e-12))
    area = sums[0]
    fill = area / (4.0 * np.pi * np.sqrt(det[0]))   # a filled ellipse of semi-axes a, b: variances a²/4, b²/4
    return _Measured(moments[1, :2].T, area.astype(np.intp), np.maximum.reduceat(luminance, starts), elongation,
                     fill, np.zeros(count, bool))


def _empty(stats: dict[str, int]) -> Blobs:
    return Blobs(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool), stats)


def _split_two(image: np.ndarray, binary: np.ndarray, xs: np.ndarray, ys: np.ndarray, luminance: np.ndarray,
               options: BlobOptions, background: float) -> _Measured | None:
    """Two markers' centres from an elongated blob by the moments of a two-marker mixture, or None when the
    moments do not describe two markers of a size ``min_split_ratio`` apart.

    When two markers' light adds up, the blob's light is a mixture: along the major axis its variance is the
    markers' own s² plus q d² (d their distance, q = p (1 - p), p one marker's share of the light), across
    the axis just s², and its third moment along the axis is q (1 - 2p) d³ (both markers' own profiles are
    symmetric). Three moments, three unknowns: no iterations, no model of the profile. The light is that of the
    blob's own pixels and a rim of `SPLIT_RIM_PX` below the threshold, less the dark level, so the faint skirt
    the threshold cut off counts too; other blobs' pixels in the rim are left out.
    """
    height, width = image.shape
    x0 = max(int(xs.min()) - SPLIT_RIM_PX, 0)
    x1 = min(int(xs.max()) + SPLIT_RIM_PX + 1, width)
    y0 = max(int(ys.min()) - SPLIT_RIM_PX, 0)
    y1 = min(int(ys.max()) + SPLIT_RIM_PX + 1, height)
    own = np.zeros((y1 - y0, x1 - x0), np.uint8)
    own[ys - y0, xs - x0] = 1
    rim = cv2.dilate(own, _RIM_KERNEL)
    # In the rim but another blob's: not this blob's light.
    rim[(binary[y0:y1, x0:x1] > 0) & (own == 0)] = 0
    rows, columns = np.nonzero(rim)
    raw = image[y0:y1, x0:x1][rows, columns]
    light = raw.astype(np.float64) - background
    x = columns.astype(np.float64) + x0
    y = rows.astype(np.float64) + y0
    total = float(light.sum())
    if not total > 0:
        return None
    mean = np.array([light @ x, light @ y]) / total
    dx = x - mean[0]
    dy = y - mean[1]
    covariance = np.array([[light @ (dx * dx), light @ (dx * dy)], [light @ (dx * dy), light @ (dy * dy)]]) / total
    eigenvalues, eigenvectors = np.linalg.eigh(covariance)
    axis = eigenvectors[:, 1]
    spread = float(eigenvalues[1] - eigenvalues[0])           # q d²
    across = float(eigenvalues[0])                             # s²
    if not (spread > 0 and across > 0):
        return None
    along = dx * axis[0] + dy * axis[1]
    skew = float(light @ along ** 3) / total                   # q (1 - 2p) d³
    # skew² / spread³ = (1 - 4q) / q, so q = 1 / (4 + skew² / spread³).
    q = 1.0 / (4.0 + skew * skew / spread ** 3)
    distance = float(np.sqrt(spread / q))
    lean = float(np.sqrt(max(1.0 - 4.0 * q, 0.0)))             # |1 - 2p|
    share = 0.5 * (1.0 - lean) if skew > 0 else 0.5 * (1.0 + lean)   # p: the share of the marker on the - side
    if min(share, 1.0 - share) < MIN_SHARE:
        return None                                          # a lopsided blob, not two markers
    # A filled disc of radius r has variance r²/4 across: the markers' radius from s².
    radius = 2.0 * np.sqrt(across)
    if distance < options.min_split_ratio * radius:
        return None
    centres = np.stack([mean - (1.0 - share) * distance * axis, mean + share * distance * axis])
    if options.refine_splits:
        refined = _refine_two(x, y, light, raw < 255, centres, covariance, options)
        if refined is None:
            return None
        centres = refined
    # Each blob pixel to the nearer centre: the two markers' areas and peaks.
    pixel = np.stack([xs, ys], axis=1).astype(np.float64)
    owner = (((pixel - centres[0]) ** 2).sum(axis=1) > ((pixel - centres[1]) ** 2).sum(axis=1)).astype(np.intp)
    areas = np.bincount(owner, minlength=2).astype(np.float64)
    if areas.min() < options.min_area_px:
        return None
    peaks = np.array([luminance[owner == k].max() for k in (0, 1)], dtype=np.float64)
    return _Measured(centres, areas, peaks, np.ones(2), np.ones(2), np.ones(2, bool))


SPLIT_RIM_PX = 2           # pixels around a merged blob whose light counts too: where it fades into the background
_RIM_KERNEL = np.ones((2 * SPLIT_RIM_PX + 1, 2 * SPLIT_RIM_PX + 1), np.uint8)
MIN_SHARE = 0.1            # each of two split markers carries at least this share of the light


@dataclass
class _TwoFit:
    centres_px: np.ndarray     # (2, 2)
    cost: float                # sum of squared residuals, DN², over the unsaturated pixels fitted


_Model = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _levenberg_marquardt(evaluate: _Model, theta: np.ndarray, value: np.ndarray, lower: np.ndarray,
                         upper: np.ndarray, positions: int) -> tuple[np.ndarray, float] | None:
    """Least squares of ``value - model(theta)`` within bounds; stops when the first ``positions`` parameters
    (the centres, px) move less than 1e-4 px. None when the normal equations are singular."""
    theta = np.clip(theta, lower, upper)
    model, jacobian = evaluate(theta)
    residual = value - model
    cost = float(residual @ residual)
    damping = 1e-3
    for _ in range(30):
        normal = jacobian.T @ jacobian
        try:
            step = np.linalg.solve(normal + damping * np.diag(np.diag(normal) + 1e-9), jacobian.T @ residual)
        except np.linalg.LinAlgError:
            return None
        trial = np.clip(theta + np.clip(step, -2.0, 2.0), lower, upper)
        trial_model, trial_jacobian = evaluate(trial)
        trial_residual = value - trial_model
        trial_cost = float(trial_residual @ trial_residual)
        if trial_cost < cost and np.isfinite(trial_jacobian).all():
            theta, jacobian, residual, cost = trial, trial_jacobian, trial_residual, trial_cost
            damping *= 0.3
            if float(np.abs(step[:positions]).max()) < 1e-4:
                break
        else:
            damping *= 10.0
            if damping > 1e6:
                break
    return theta, cost


# Bounds of the profile's log amplitude (DN), log scale (px) and log exponent: from peaked to flat-topped.
_LOG_AMPLITUDE = (0.0, np.log(1e4))
_LOG_SCALE = (np.log(0.3), np.log(100.0))
_LOG_SHAPE = (np.log(0.8), np.log(12.0))


def _fit_two(pixels: np.ndarray, value: np.ndarray, centres: np.ndarray, additive: bool) -> _TwoFit | None:
    """Two markers of one radial profile a_k exp(-(|p - c_k| / s)^beta) fitted to pixel values: their light
    added (``additive``, as blur and blooming spread it) or the brighter one showing (one marker in front of the
    other). ``pixels`` (m, 2) and ``value`` (m,) above the background, saturated pixels already left out (their
    true value is unknown)."""
    scale = float(np.sqrt(len(value) / (4.0 * np.pi))) + 0.5
    peak = max(float(value.max()), 1.0)
    theta = np.concatenate([centres.ravel(), [np.log(peak), np.log(peak), np.log(scale), np.log(2.0)]])
    rows = np.arange(len(value))

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = theta[:4].reshape(2, 2)
        amplitude = np.exp(theta[4:6])
        s = np.exp(theta[6])
        beta = np.exp(theta[7])
        dx = pixels[:, 0:1] - c[None, :, 0]                     # (m, 2 markers)
        dy = pixels[:, 1:2] - c[None, :, 1]
        rho_sq = dx * dx + dy * dy + 1e-9
        u = (rho_sq / (s * s)) ** (beta / 2)
        light = amplitude * np.exp(-u)                          # (m, 2)
        if additive:
            lit = light
        else:
            lit = np.zeros_like(light)
            brighter = np.argmax(light, axis=1)
            lit[rows, brighter] = light[rows, brighter]
        slope = lit * beta * u / rho_sq                         # d model / d c_k, before the direction
        jacobian = np.column_stack([slope[:, 0] * dx[:, 0], slope[:, 0] * dy[:, 0],
                                    slope[:, 1] * dx[:, 1], slope[:, 1] * dy[:, 1],
                                    lit[:, 0], lit[:, 1],
                                    (lit * beta * u).sum(axis=1),
                                    -(lit * beta * u * 0.5 * np.log(rho_sq / (s * s))).sum(axis=1)])
        return lit.sum(axis=1), jacobian

    lower = np.array([-np.inf] * 4 + [_LOG_AMPLITUDE[0]] * 2 + [_LOG_SCALE[0], _LOG_SHAPE[0]])
    upper = np.array([np.inf] * 4 + [_LOG_AMPLITUDE[1]] * 2 + [_LOG_SCALE[1], _LOG_SHAPE[1]])
    solved = _levenberg_marquardt(evaluate, theta, value, lower, upper, 4)
    if solved is None:
        return None
    theta, cost = solved
    return _TwoFit(theta[:4].reshape(2, 2), cost)


def _fit_oblong(pixels: np.ndarray, value: np.ndarray, centre: np.ndarray, covariance: np.ndarray) -> float | None:
    """The cost (DN²) of one marker seen obliquely or smeared by motion: a exp(-(d^T A d)^(beta/2)), d = p - c,
    A symmetric positive definite, fitted to the same pixels as `_fit_two`; None when it fails."""
    form = np.linalg.inv(covariance + np.eye(2) / 12.0) / 4.0      # d^T A d = 1 at the rim of a filled ellipse
    peak = max(float(value.max()), 1.0)
    theta = np.array([centre[0], centre[1], np.log(peak), form[0, 0], form[0, 1], form[1, 1], np.log(2.0)])

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx = pixels[:, 0] - theta[0]
        dy = pixels[:, 1] - theta[1]
        a11, a12, a22 = theta[3], theta[4], theta[5]
        beta = np.exp(theta[6])
        q = np.maximum(a11 * dx * dx + 2 * a12 * dx * dy + a22 * dy * dy, 1e-12)
        u = q ** (beta / 2)
        light = np.exp(theta[2]) * np.exp(-u)
        dq = -light * (beta / 2) * u / q                        # d model / d q
        jacobian = np.column_stack([dq * -2 * (a11 * dx + a12 * dy), dq * -2 * (a12 * dx + a22 * dy), light,
                                    dq * dx * dx, dq * 2 * dx * dy, dq * dy * dy,
                                    -light * u * (beta / 2) * np.log(q)])
        return light, jacobian

    big = 1e4
    lower = np.array([-np.inf, -np.inf, _LOG_AMPLITUDE[0], 1e-6, -big, 1e-6, _LOG_SHAPE[0]])
    upper = np.array([np.inf, np.inf, _LOG_AMPLITUDE[1], big, big, big, _LOG_SHAPE[1]])
    solved = _levenberg_marquardt(evaluate, theta, value, lower, upper, 2)
    if solved is None:
        return None
    theta, cost = solved
    if theta[3] * theta[5] - theta[4] ** 2 <= 0:
        return None                                          # not an ellipse: no single marker looks like that
    return cost


def _refine_two(x: np.ndarray, y: np.ndarray, light: np.ndarray, unsaturated: np.ndarray, centres: np.ndarray,
                covariance: np.ndarray, options: BlobOptions) -> np.ndarray | None:
    """Split centres polished by fitting two markers' light to the pixels (`_fit_two`: added, or one in front),
    or None when one oblong marker (`_fit_oblong`) explains the pixels about as well (then it is not split).
    Saturated pixels are left out: their true value is unknown. Unchanged ``centres`` when the fits fail or
    move a centre more than ``max_refine_px``."""
    pixels = np.column_stack([x[unsaturated], y[unsaturated]])
    value = light[unsaturated]
    if len(value) < 12:
        return centres
    fits = [f for f in (_fit_two(pixels, value, centres, True), _fit_two(pixels, value, centres, False))
            if f is not None]
    if not fits:
        return centres
    best = min(fits, key=lambda f: f.cost)
    oblong = _fit_oblong(pixels, value, centres.mean(axis=0), covariance)
    if oblong is not None and best.cost > SPLIT_GAIN * oblong:
        return None
    if not np.isfinite(best.centres_px).all() or np.abs(best.centres_px - centres).max() > options.max_refine_px:
        return centres
    return best.centres_px


SPLIT_GAIN = 0.7           # two markers must leave at most this much of one oblong marker's squared residual


def reflection_mask(images: list[np.ndarray], options: BlobOptions = DEFAULT_OPTIONS, fraction: float = 0.5,
                    grow_px: int = 2) -> np.ndarray:
    """Pixels to ignore: bright in at least ``fraction`` of ``images`` taken with no markers in view.

    Grown by ``grow_px`` so a reflection's flickering rim stays masked too. Pass the result as
    ``BlobOptions(mask=...)``.

    >>> import numpy as np
    >>> still = np.zeros((20, 20), np.uint8); still[5:8, 5:8] = 200
    >>> mask = reflection_mask([still, still])
    >>> bool(mask[6, 6]), bool(mask[15, 15])
    (True, False)
    """
    if not images:
        raise ValueError("reflection_mask: images: none given; fix: pass a few frames with no markers in view")
    first = _check_image(images[0])
    count = np.zeros(first.shape, np.int32)
    for index, image in enumerate(images):
        image = _check_image(image)
        if image.shape != first.shape:
            raise ValueError(f"reflection_mask: images[{index}]: shape {image.shape}, images[0] {first.shape}; "
                             "fix: frames of one camera")
        count += image > options.threshold
    bright = (count >= fraction * len(images)).astype(np.uint8)
    if grow_px > 0:
        bright = np.asarray(cv2.dilate(bright, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow_px + 1,) * 2)))
    return bright.astype(bool)
