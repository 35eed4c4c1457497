"""Blobs: an IR camera image (8-bit grey) to the luminance-weighted centres of its markers (chapter 3.1.2).

The image is read once for its pixels above the threshold, and only those are touched after that: 40 markers
cover a few thousand of a 1280×1024 image's 1.3 million pixels, and a full-image labelling pass
(`cv2.connectedComponentsWithStats`) costs ten to twenty times what all the rest does. The bright pixels' exact
8-connected components and every component's moments come from compiled loops (`mocap.optical.kernels`; the
numpy form, `_label` on a compacted image and `_measure` by one `np.add.reduceat`, is kept as the reference,
`_detect_arrays`), and a component that is round and of a marker's size is a marker: its centre the centroid of
its pixels weighted by how far they rise above the threshold (a pixel just over it weighs almost nothing, so
noise that tips an edge pixel in or out moves the centre little).

Overlapping markers make one oblong blob. The thesis split them with a circular Hough transform; here the blob's
light (its pixels and a one-pixel rim, less the dark level) is taken as a mixture of two markers' light, whose
second and third moments give the two centres and their shares in closed form, for all oblong blobs at once
(`_split_pairs`): within about 0.2 px of the truth at 1.2 marker radii apart, better further apart.
``BlobOptions(refine_splits=True)`` then fits two markers' light profiles to the pixels (about 0.02 px, and an
oblique marker is told from two, at a few milliseconds per blob). A blob that neither one marker nor two explain
(a streak, a ring, a window) is rejected and counted in ``Blobs.stats``.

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

import functools
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from mocap.optical import kernels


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
    a few milliseconds per split); ``max_refine_px``: the most the polish may move a centre. ``mask``: bool (h, w),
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
        "components": 0,        # 8-connected components of the bright pixels
        "oblong": 0,            # components of a marker's size that were not round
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
    return _detect([image], [options])[0]


def detect_blobs_many(images: Sequence[np.ndarray], options: BlobOptions | Sequence[BlobOptions] = DEFAULT_OPTIONS
                      ) -> list[Blobs]:
    """`detect_blobs` of several images (a frame's cameras) in one batch: the same blobs, centres equal to
    ~1e-9 px, in less time than one image at a time.

    Past the threshold every step works on a few thousand pixels: the images' bright pixels are stacked (image
    k's rows below image k-1's, two dark rows between) and labelled and measured at once by one compiled call
    (`mocap.optical.kernels.label_and_measure`), so the per-call overhead is paid once a frame, not once an
    image. Oblong blobs (two markers merged, a marker seen obliquely: a few a frame) are then handled image by
    image. ``options``: one for all images, or one per image (each with its own ``mask``); images whose other
    settings differ are done one by one.

    >>> import numpy as np
    >>> image = np.zeros((40, 60), np.uint8)
    >>> image[10:14, 20:24] = 200
    >>> [len(b) for b in detect_blobs_many([image, image[::-1].copy(), np.zeros((30, 30), np.uint8)])]
    [1, 1, 0]
    >>> detect_blobs_many([image])[0].centres_px.tolist()
    [[21.5, 11.5]]
    """
    count_images = len(images)
    per = [options] * count_images if isinstance(options, BlobOptions) else list(options)
    if len(per) != count_images:
        raise ValueError(f"detect_blobs_many: {len(per)} options for {count_images} images; fix: one BlobOptions "
                         "for all, or one per image")
    if count_images == 0:
        return []
    if any(_settings(o) != _settings(per[0]) for o in per[1:]):
        return [_detect([image], [o])[0] for image, o in zip(images, per, strict=True)]
    return _detect(images, per)


_NO_MASK = np.zeros(0, np.bool_)
_PIXELS = threading.local()      # per thread: the bright pixels' x, y and grey level, reused frame after frame


def _pixel_buffers(needed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """This thread's arrays for the bright pixels, at least ``needed`` long (a fresh array a frame is fresh
    pages the kernel maps on first touch, which costs more than filling them)."""
    buffers = getattr(_PIXELS, "arrays", None)
    if buffers is None or len(buffers[0]) < needed:
        size = max(needed + needed // 2, 1 << 16)
        buffers = _PIXELS.arrays = (np.empty(size, np.int32), np.empty(size, np.int32), np.empty(size, np.uint8))
    return buffers


def _detect(images: Sequence[np.ndarray], per: Sequence[BlobOptions]) -> list[Blobs]:
    """The blobs of images whose options differ in their masks only (`detect_blobs_many`)."""
    count_images = len(images)
    first = per[0]
    stats = [_new_stats() for _ in range(count_images)]
    checked = []
    offsets = np.zeros(count_images + 1, dtype=np.int64)
    for k, (image, o) in enumerate(zip(images, per, strict=True)):
        image = _check_image(image)
        if o.mask is not None and o.mask.shape != image.shape:
            raise ValueError(f"BlobOptions.mask: shape {o.mask.shape}, image {image.shape}; fix: a mask made "
                             "from this camera's images")
        checked.append(image)
        offsets[k + 1] = offsets[k] + image.shape[0] + 2         # two dark rows between images: never adjacent
    xs, ys, light = _pixel_buffers(0)
    while True:
        at = 0
        for k, (image, o) in enumerate(zip(checked, per, strict=True)):
            flat = image.reshape(-1)
            mask = _NO_MASK if o.mask is None else _flat_mask(o)
            end, hidden = kernels.bright_pixels(flat, flat[:len(flat) // 8 * 8].view(np.uint64), image.shape[1],
                                                first.threshold, mask, int(offsets[k]), xs, ys, light, at)
            stats[k]["masked_px"] = hidden
            stats[k]["bright_px"] = end - at
            at = end
        if at <= len(xs):
            break
        xs, ys, light = _pixel_buffers(at)              # more bright pixels than ever before: again, in bigger arrays
    if at == 0:
        return [_empty(st) for st in stats]
    xs, ys, light = xs[:at], ys[:at], light[:at]
    _, starts, area, peak, owner, centres, elongation, fill, order, _ = kernels.label_and_measure(
        xs, ys, light, offsets, first.threshold)
    small = area < first.min_area_px
    large = area > first.max_area_px
    sized = ~small & ~large
    round_ = sized & (elongation <= first.round_elongation) & (fill >= first.min_fill)
    oblong = sized & ~round_
    tallies = np.stack([np.bincount(owner, minlength=count_images),
                        np.bincount(owner, weights=small, minlength=count_images),
                        np.bincount(owner, weights=large, minlength=count_images),
                        np.bincount(owner, weights=oblong, minlength=count_images)]).astype(int).T.tolist()
    bounds = np.searchsorted(owner, np.arange(count_images + 1)).tolist()   # image k: bounds[k]:bounds[k+1]
    if any(tally[3] for tally in tallies):
        xs, ys, light = xs.take(order), ys.take(order), light.take(order)
    out = []
    for k in range(count_images):
        st = stats[k]
        st["components"], st["too_small"], st["too_large"], st["oblong"] = tallies[k]
        a, b = bounds[k], bounds[k + 1]
        if a == b:
            out.append(_empty(st))
            continue
        if not st["oblong"]:
            keep = np.flatnonzero(round_[a:b]) + a
            centre = centres[keep]
            rows = np.argsort(centre[:, 1], kind="stable")
            out.append(Blobs(centre[rows], area.take(keep[rows]).astype(np.float64),
                             peak.take(keep[rows]).astype(np.float64), np.zeros(len(keep), bool), st))
            continue
        mine = slice(a, b)
        split = np.zeros(b - a, bool)
        kept = [_Found(centres[mine][round_[mine]], area[mine][round_[mine]], peak[mine][round_[mine]],
                       split[round_[mine]])]
        p0 = int(starts[a])
        p1 = int(starts[b]) if b < len(starts) else len(xs)
        own = _Measured(centres[mine], area[mine], peak[mine], split, elongation[mine], fill[mine])
        first_px = starts[mine] - p0
        last_px = np.append(first_px[1:], p1 - p0)
        kept.extend(_oblong(checked[k], None, oblong[mine], own, first_px, last_px, xs[p0:p1],
                            ys[p0:p1] - np.int32(offsets[k]), light[p0:p1], per[k], st))
        centre = np.concatenate([piece.centres_px for piece in kept])
        rows = np.argsort(centre[:, 1], kind="stable")
        out.append(Blobs(centre[rows], np.concatenate([piece.area for piece in kept]).astype(np.float64)[rows],
                         np.concatenate([piece.peak for piece in kept]).astype(np.float64)[rows],
                         np.concatenate([piece.split for piece in kept])[rows], st))
    return out


def _detect_arrays(image: np.ndarray, options: BlobOptions = DEFAULT_OPTIONS) -> Blobs:
    """`detect_blobs` in numpy alone (``_label``, ``_measure``): the reference the compiled path is tested
    against."""
    image = _check_image(image)
    stats = _new_stats()
    height, width = image.shape
    binary = _threshold(image, options.threshold, 0)
    found = cv2.findNonZero(binary)
    if found is None:
        return _empty(stats)
    pixels = np.asarray(found, dtype=np.int32).reshape(-1, 2)
    xs, ys = pixels[:, 0].copy(), pixels[:, 1].copy()
    if options.mask is not None:
        if options.mask.shape != image.shape:
            raise ValueError(f"BlobOptions.mask: shape {options.mask.shape}, image {image.shape}; fix: a mask made "
                             "from this camera's images")
        keep = ~_flat_mask(options).take(ys * np.int32(width) + xs)
        stats["masked_px"] = int(len(xs) - np.count_nonzero(keep))
        xs = xs[keep]
        ys = ys[keep]
        if len(xs) == 0:
            return _empty(stats)
    stats["bright_px"] = len(xs)

    labels, count = _label(xs, ys)
    # From here on the pixels are in component order, each component a contiguous run from starts[k].
    order = np.argsort(labels, kind="stable")
    labels = labels.take(order)
    xs = xs.take(order)
    ys = ys.take(order)
    luminance = image.reshape(-1).take(ys * width + xs)
    starts = np.searchsorted(labels, np.arange(1, count))
    stats["components"] = count - 1
    measured = _measure(starts, xs, ys, luminance, options.threshold)
    small = measured.area < options.min_area_px
    large = measured.area > options.max_area_px
    stats["too_small"] = int(np.count_nonzero(small))
    stats["too_large"] = int(np.count_nonzero(large))
    sized = ~small & ~large
    round_ = sized & (measured.elongation <= options.round_elongation) & (measured.fill >= options.min_fill)
    kept = [measured.keep(round_)]
    oblong = sized & ~round_
    stats["oblong"] = int(np.count_nonzero(oblong))
    if stats["oblong"]:
        ends = np.append(starts[1:], len(xs))
        kept.extend(_oblong(image, binary, oblong, measured, starts, ends, xs, ys, luminance, options, stats,
                             compiled=False))
    centres = np.concatenate([k.centres_px for k in kept])
    rows = np.argsort(centres[:, 1], kind="stable")
    return Blobs(centres[rows], np.concatenate([k.area for k in kept]).astype(np.float64)[rows],
                 np.concatenate([k.peak for k in kept]).astype(np.float64)[rows],
                 np.concatenate([k.split for k in kept])[rows], stats)


_BUFFERS = threading.local()      # per thread (the wand's frames are read by a thread pool): {(slot, shape): image}


def _threshold(image: np.ndarray, threshold: int, slot: int) -> np.ndarray:
    """The thresholded image (255 above ``threshold``), written into a buffer kept for this thread, slot and size:
    a fresh 1.3 MB array a call is fresh pages the kernel maps on first touch, which cost more than the
    threshold itself (4 images at once: 2.7 ms a threshold instead of 0.6 on a busy machine). The buffer is
    overwritten by the next call with the same slot; callers use it before then."""
    buffers = getattr(_BUFFERS, "images", None)
    if buffers is None:
        buffers = _BUFFERS.images = {}
    key = (slot, image.shape)
    binary = buffers.get(key)
    if binary is None:
        binary = buffers[key] = np.empty(image.shape, np.uint8)
    cv2.threshold(image, threshold, 255, cv2.THRESH_BINARY, dst=binary)
    return binary


@functools.lru_cache(maxsize=64)     # BlobOptions hash by identity (eq=False): one per options object
def _flat_mask(options: BlobOptions) -> np.ndarray:
    """The options' mask as one flat row (1D ``take`` is cheaper than 2D fancy indexing)."""
    assert options.mask is not None
    return np.ascontiguousarray(options.mask).reshape(-1)


@functools.lru_cache(maxsize=64)     # BlobOptions hash by identity (eq=False): one tuple per options object
def _settings(options: BlobOptions) -> tuple[object, ...]:
    """Everything of ``options`` but the mask."""
    return tuple(getattr(options, name) for name in _SETTINGS)


_SETTINGS = [name for name in BlobOptions.__dataclass_fields__ if name != "mask"]


def _label(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, int]:
    """Exact 8-connected component labels (1..count-1) of pixels in raster order, by labelling a compacted image.

    The rows that hold bright pixels are stacked with one dark row where the image had a gap of one or more,
    and likewise the columns: pixels adjacent in the image are adjacent there and pixels apart stay apart, but
    40 markers fill some 30 000 pixels instead of 1.3 million, so `cv2.connectedComponents` is cheap.
    """
    row = np.empty(len(ys), np.int32)
    row[0] = 0
    np.cumsum(np.minimum(np.diff(ys), 2), out=row[1:])            # raster order: ys never decrease
    by_column = np.argsort(xs, kind="stable")
    column_sorted = np.empty(len(xs), np.int32)
    column_sorted[0] = 0
    np.cumsum(np.minimum(np.diff(xs[by_column]), 2), out=column_sorted[1:])
    column = np.empty(len(xs), np.int32)
    column[by_column] = column_sorted
    compact = np.zeros((int(row[-1]) + 1, int(column_sorted[-1]) + 1), np.uint8)
    compact[row, column] = 1
    count, labels = cv2.connectedComponents(compact, connectivity=8, ltype=_label_type(compact))
    return labels[row, column], int(count)


def _oblong(image: np.ndarray, binary: np.ndarray | None, oblong: np.ndarray, measured: _Measured, first: np.ndarray,
            last: np.ndarray, xs: np.ndarray, ys: np.ndarray, luminance: np.ndarray, options: BlobOptions,
            stats: dict[str, int], compiled: bool = True) -> list[_Found]:
    """The components that are not one round marker: split into two, kept as one marker seen obliquely or
    smeared, or rejected as an odd shape. ``compiled``: the pairs' moments by `mocap.optical.kernels.split_pairs`
    (else by `_split_pairs`, the numpy reference)."""
    kept: list[_Found] = []
    tried = np.zeros(len(first), bool)
    if options.split:
        tried = oblong & (measured.elongation > options.split_elongation) & (measured.area >= 2 * options.min_area_px)
    if tried.any():
        # The dark level, for the light a blob has above it: a sparse sample of the image is enough.
        background = float(np.median(image[::32, ::32]))
        chosen = np.flatnonzero(tried)
        if compiled:
            centres, areas, peaks, split, pixels, pixel_starts = kernels.split_pairs(
                image, options.threshold, first[chosen], last[chosen], xs, ys, luminance, background,
                options.min_split_ratio, options.min_area_px, MIN_SHARE, EXTENT_SLACK_PX, EXTENT_SLACK,
                options.refine_splits)
            pairs = _Found(centres, areas, peaks, np.ones(len(areas), bool))
            lit = ([pixels[pixel_starts[j]:pixel_starts[j + 1]] for j in range(len(chosen))]
                   if options.refine_splits else [])
        else:
            assert binary is not None, "the numpy reference needs the thresholded image"
            pairs, split, lit = _split_pairs(image, binary, first[chosen], last[chosen], xs, ys, luminance,
                                             background, options)
        for j in np.flatnonzero(split) if options.refine_splits else []:
            rows, columns = np.divmod(lit[j], image.shape[1])
            refined = _refine_two(columns, rows, image.reshape(-1)[lit[j]], background,
                                  pairs.centres_px[2 * j:2 * j + 2], options)
            if refined is None:
                split[j] = False                           # one oblong marker explains the light as well
            else:
                pairs.centres_px[2 * j:2 * j + 2] = refined
        kept.append(pairs.keep(np.repeat(split, 2)))
        stats["split"] += int(np.count_nonzero(split))
        tried[chosen[~split]] = False
    # The rest: one marker seen obliquely or smeared, or no marker at all.
    single = oblong & ~tried
    one = single & (measured.elongation <= options.max_elongation) & (measured.fill >= options.min_fill)
    stats["odd_shape"] += int(np.count_nonzero(single & ~one))
    kept.append(measured.keep(one))
    return kept


@dataclass
class _Found:
    """Markers kept: what `Blobs` reports of them."""
    centres_px: np.ndarray     # (n, 2)
    area: np.ndarray           # (n,) pixels
    peak: np.ndarray           # (n,)
    split: np.ndarray          # (n,) bool

    def keep(self, which: np.ndarray) -> _Found:
        return _Found(self.centres_px[which], self.area[which], self.peak[which], self.split[which])


@dataclass
class _Measured(_Found):
    """Per pixel set (group or component): what `detect_blobs` judges it by."""
    elongation: np.ndarray     # (n,) of the light
    fill: np.ndarray           # (n,) of the pixel set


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
    return _Measured(moments[1, :2].T, area.astype(np.intp), np.maximum.reduceat(luminance, starts),
                     np.zeros(count, bool), elongation, fill)


def _label_type(image: np.ndarray) -> int:
    """16-bit labels (half the memory traffic) when they cannot run out: fewer pixels than labels."""
    return int(cv2.CV_16U) if image.size < 65535 else int(cv2.CV_32S)


def _empty(stats: dict[str, int]) -> Blobs:
    return Blobs(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool), stats)


def _split_pairs(image: np.ndarray, binary: np.ndarray, first: np.ndarray, last: np.ndarray, xs: np.ndarray,
                 ys: np.ndarray, luminance: np.ndarray, background: float,
                 options: BlobOptions) -> tuple[_Found, np.ndarray, list[np.ndarray]]:
    """Two markers from each of k elongated pixel runs ``first[j]:last[j]`` by the moments of a two-marker
    mixture, all at once: the markers (2k, rows 2j and 2j + 1 from run j), which runs split (k,), the others
    because their moments do not describe two markers at least ``min_split_ratio`` radii apart, and (for
    ``refine_splits``) each run's pixels with their rim, as flat indices into the image.

    When two markers' light adds up, the blob's light is a mixture: along its major axis the variance is the
    markers' own s² plus q d² (d their distance, q = p (1 - p), p the share of the light of the marker on the
    axis' negative side), across the axis just s², and the third moment along the axis is q (2p - 1) d³ (each
    marker's own profile is symmetric). Three moments, three unknowns: no iterations and no model of the light
    profile. The light is the pixels' grey level less the dark level ``background``.
    """
    count = len(first)
    height, width_px = image.shape
    lengths = last - first
    run = np.repeat(np.arange(count), lengths)
    index = np.arange(len(run)) + np.repeat(first - np.cumsum(lengths) + lengths, lengths)
    # The light: each run's own pixels and their 4-neighbours below the threshold, where the skirt the threshold
    # cut off fades into the dark (other blobs' pixels left out); runs sorted one after another.
    own = ys[index].astype(np.int64) * width_px + xs[index]
    step = np.array([-width_px, -1, 1, width_px])
    near = (own[:, None] + step[None, :]).ravel()
    near_run = np.repeat(run, len(step))
    inside = (near >= 0) & (near < height * width_px)
    near, near_run = near[inside], near_run[inside]
    dark = binary.reshape(-1)[near] == 0       # the image's edge wraps to the next row: a dark pixel there is
    near, near_run = near[dark], near_run[dark]    # still dark and adds nothing but a little noise
    key = np.unique(near_run * (height * width_px) + near)
    rim_run = key // (height * width_px)
    rim = key - rim_run * (height * width_px)
    pixel = np.concatenate([own, rim])
    pixel_run = np.concatenate([run, rim_run])
    order = np.argsort(pixel_run, kind="stable")
    pixel, pixel_run = pixel[order], pixel_run[order]
    sizes = np.bincount(pixel_run, minlength=count)
    starts = np.cumsum(sizes) - sizes
    py_, px_ = np.divmod(pixel, width_px)
    # About each run's first pixel, so the third moments' sums stay small.
    x = (px_ - xs[first][pixel_run]).astype(np.float64)
    y = (py_ - ys[first][pixel_run]).astype(np.float64)
    light = image.reshape(-1)[pixel] - background
    terms = np.empty((10, len(x)))
    terms[0] = light
    np.multiply(light, x, out=terms[1])
    np.multiply(light, y, out=terms[2])
    np.multiply(terms[1], x, out=terms[3])
    np.multiply(terms[1], y, out=terms[4])
    np.multiply(terms[2], y, out=terms[5])
    np.multiply(terms[3], x, out=terms[6])
    np.multiply(terms[3], y, out=terms[7])
    np.multiply(terms[4], y, out=terms[8])
    np.multiply(terms[5], y, out=terms[9])
    sums = np.add.reduceat(terms, starts, axis=1)
    # A blob whose light does not rise above the dark level (a bright background) has no moments: NaN, not split.
    with np.errstate(invalid="ignore", divide="ignore"):
        total = sums[0]
        m = sums[1:] / total                               # raw moments: x y xx xy yy xxx xxy xyy yyy
        mx, my = m[0], m[1]
        cxx = m[2] - mx * mx
        cxy = m[3] - mx * my
        cyy = m[4] - my * my
        half = 0.5 * (cxx + cyy)
        root = np.sqrt(np.maximum(0.25 * (cxx - cyy) ** 2 + cxy * cxy, 0.0))
        spread = 2.0 * root                                # major - minor variance: q d²
        across = half - root                               # s²
        angle = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
        ax, ay = np.cos(angle), np.sin(angle)
        # Central third moments, then the one along the major axis.
        m30 = m[5] - 3 * mx * m[2] + 2 * mx ** 3
        m21 = m[6] - 2 * mx * m[3] - my * m[2] + 2 * mx * mx * my
        m12 = m[7] - 2 * my * m[3] - mx * m[4] + 2 * mx * my * my
        m03 = m[8] - 3 * my * m[4] + 2 * my ** 3
        skew = ax ** 3 * m30 + 3 * ax * ax * ay * m21 + 3 * ax * ay * ay * m12 + ay ** 3 * m03   # q (2p - 1) d³
        q = 1.0 / (4.0 + skew * skew / spread ** 3)    # skew² / spread³ = (1 - 4q) / q
        distance = np.sqrt(spread / q)
        lean = np.sqrt(np.maximum(1.0 - 4.0 * q, 0.0))       # |2p - 1|; the fainter marker is the long tail
        share = np.where(skew > 0, 0.5 * (1.0 + lean), 0.5 * (1.0 - lean))
        # A filled disc of radius r has variance r²/4 across: the markers' radius from s².
        ok = ((total > 0) & (spread > 0) & (across > 0) & (np.minimum(share, 1.0 - share) >= MIN_SHARE)
              & (distance >= options.min_split_ratio * 2.0 * np.sqrt(across)))
    ok &= np.isfinite(distance) & np.isfinite(mx) & np.isfinite(my)
    # The runs that do not split carry on with harmless numbers, and are dropped at the end.
    distance = np.where(ok, distance, 0.0)
    share = np.where(ok, share, 0.5)
    mx = np.where(ok, mx, 0.0)
    my = np.where(ok, my, 0.0)
    ax = np.where(ok, ax, 1.0)
    ay = np.where(ok, ay, 0.0)
    axis = np.stack([ax, ay], axis=1)
    origin = np.stack([xs[first], ys[first]], axis=1) + np.stack([mx, my], axis=1)
    centres = np.empty((count, 2, 2))
    centres[:, 0] = origin - ((1.0 - share) * distance)[:, None] * axis
    centres[:, 1] = origin + (share * distance)[:, None] * axis
    # Each pixel to the nearer of its run's two centres: the markers' areas and peaks.
    px = xs[index] - centres[run, 0, 0]
    py = ys[index] - centres[run, 0, 1]
    qx = xs[index] - centres[run, 1, 0]
    qy = ys[index] - centres[run, 1, 1]
    owner = 2 * run + (qx * qx + qy * qy < px * px + py * py)
    areas = np.bincount(owner, minlength=2 * count)
    peaks = np.zeros(2 * count, luminance.dtype)
    np.maximum.at(peaks, owner, luminance[index])
    ok &= areas.reshape(count, 2).min(axis=1) >= options.min_area_px
    # Two round markers span their distance plus a marker's width along the axis, and a marker's width across
    # it: a streak or a bar, whose moments a pair can mimic, does not.
    bx = xs[index] - origin[run, 0]
    by = ys[index] - origin[run, 1]
    along = bx * ax[run] + by * ay[run]
    side = by * ax[run] - bx * ay[run]
    own_starts = np.cumsum(lengths) - lengths
    length = np.maximum.reduceat(along, own_starts) - np.minimum.reduceat(along, own_starts)
    width = np.maximum.reduceat(side, own_starts) - np.minimum.reduceat(side, own_starts)
    ok &= np.abs(length - (distance + width)) <= np.maximum(EXTENT_SLACK_PX, EXTENT_SLACK * length)
    # Touching the image's edge, a marker is cut and its moments are not a pair's.
    ok &= (np.minimum.reduceat(xs[index], own_starts) > 0) & (np.minimum.reduceat(ys[index], own_starts) > 0)
    ok &= (np.maximum.reduceat(xs[index], own_starts) < width_px - 1)
    ok &= (np.maximum.reduceat(ys[index], own_starts) < height - 1)
    lit = np.split(pixel, starts[1:]) if options.refine_splits else []
    return _Found(centres.reshape(-1, 2), areas, peaks, np.ones(2 * count, bool)), ok, lit


MIN_SHARE = 0.1            # each of two split markers carries at least this share of the light
EXTENT_SLACK_PX = 1.5      # how far a pair's length may differ from their distance plus a marker's width (px)
EXTENT_SLACK = 0.2         # ... or this fraction of the length, when more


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


def _refine_two(xs: np.ndarray, ys: np.ndarray, luminance: np.ndarray, background: float, centres: np.ndarray,
                options: BlobOptions) -> np.ndarray | None:
    """Split centres polished by fitting two markers' light to the blob's pixels (`_fit_two`: added, or one in
    front), or None when one oblong marker (`_fit_oblong`) explains the pixels about as well (then it is not
    split). Saturated pixels are left out: their true value is unknown. Unchanged ``centres`` when the fits
    fail or move a centre more than ``max_refine_px``."""
    unsaturated = luminance < 255
    pixels = np.column_stack([xs[unsaturated], ys[unsaturated]]).astype(np.float64)
    value = luminance[unsaturated] - background
    if len(value) < 12:
        return centres
    fits = [f for f in (_fit_two(pixels, value, centres, True), _fit_two(pixels, value, centres, False))
            if f is not None]
    if not fits:
        return centres
    best = min(fits, key=lambda f: f.cost)
    oblong = _fit_oblong(pixels, value, centres.mean(axis=0), np.cov(pixels.T, bias=True))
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
