"""The compiled 2D and 3D kernels against the numpy forms they replace (kept in blobs.py and reconstruct.py as
the reference): the same blobs, seeds, candidates and points, to rounding."""
from __future__ import annotations

import numpy as np
import pytest

from mocap.optical import kernels
from mocap.optical.blobs import BlobOptions, _detect_arrays, detect_blobs, detect_blobs_many
from mocap.optical.reconstruct import ReconstructOptions, Reconstructor
from mocap.optical.simulate import render, ring_of_cameras, simulate_blobs

CAMERAS = ring_of_cameras(4, 640, 512, seed=7)


def assert_same_blobs(found, reference) -> None:
    assert found.stats == reference.stats
    assert found.centres_px.shape == reference.centres_px.shape
    assert np.abs(found.centres_px - reference.centres_px).max(initial=0.0) < 1e-9
    assert np.array_equal(found.areas_px, reference.areas_px)
    assert np.array_equal(found.peak, reference.peak)
    assert np.array_equal(found.split, reference.split)


def test_warm_up_compiles_every_kernel() -> None:
    assert kernels.warm_up() >= 0.0


@pytest.mark.parametrize("refine", [False, True])
def test_rendered_rig_images_give_the_numpy_paths_blobs(refine: bool) -> None:
    """Crowded images (80 markers: merged pairs, oblique markers, blobs at the edges), a reflection masked."""
    rng = np.random.default_rng(11)
    points = rng.uniform([-1400, -1400, 0], [1400, 1400, 2000], (80, 3))
    mask = np.zeros((512, 640), bool)
    mask[90:111, 90:111] = True
    images = [render(c, points, rng=rng, reflections=np.array([[100.0, 100.0, 4.0, 250.0]])) for c in CAMERAS]
    options = [BlobOptions(mask=mask if k % 2 else None, refine_splits=refine) for k in range(len(images))]
    batch = detect_blobs_many(images, options)
    for image, option, found in zip(images, options, batch, strict=True):
        reference = _detect_arrays(image, option)
        assert_same_blobs(found, reference)
        assert_same_blobs(detect_blobs(image, option), reference)
    assert sum(b.stats["split"] for b in batch) > 0 and sum(b.stats["masked_px"] for b in batch) > 0


def test_ragged_noise_gives_the_numpy_paths_components() -> None:
    """Random bright speckle: components of every shape (diagonal chains, rings, one-pixel specks, pixels on the
    first and last rows and columns), the labelling's hard cases."""
    rng = np.random.default_rng(2)
    for density in (0.05, 0.2, 0.45):
        image = np.where(rng.random((60, 90)) < density, rng.integers(61, 256, (60, 90)), 0).astype(np.uint8)
        options = BlobOptions(min_area_px=1, max_area_px=10_000)
        assert_same_blobs(detect_blobs(image, options), _detect_arrays(image, options))
    empty = np.zeros((30, 40), np.uint8)
    assert_same_blobs(detect_blobs(empty), _detect_arrays(empty))


def frame_of_blobs(rng: np.random.Generator, count: int = 40, noise_px: float = 0.2) -> list[np.ndarray]:
    points = rng.uniform([-1500, -1500, 0], [1500, 1500, 2000], (count, 3))
    views = []
    for camera in CAMERAS:
        px = simulate_blobs(camera, points, noise_px=noise_px, rng=rng)
        px = px[np.isfinite(px[:, 0])]
        clutter = rng.uniform([0, 0], [640, 512], (3, 2))             # blobs that are no marker
        views.append(rng.permutation(np.vstack([px, clutter])))
    return views


@pytest.mark.parametrize("bounds", [None, ((-1000.0, -1000.0, 0.0), (1000.0, 1000.0, 1500.0))])
def test_seeds_candidates_and_fits_match_the_numpy_forms(bounds) -> None:
    reconstructor = Reconstructor(CAMERAS, ReconstructOptions(bounds_mm=bounds))
    rng = np.random.default_rng(5)
    for _ in range(3):
        undistorted = reconstructor.undistort(frame_of_blobs(rng))
        table = reconstructor._table(undistorted)
        seeds, cost = reconstructor._seeds(undistorted)
        seeds_ref, cost_ref = reconstructor._seeds_arrays(undistorted)
        assert np.array_equal(seeds, seeds_ref) and np.allclose(cost, cost_ref, rtol=0, atol=1e-9)
        mask = seeds >= 0
        px = reconstructor._gather(table, seeds)
        X = reconstructor._dlt(px, mask)
        assert np.allclose(X, reconstructor._dlt_arrays(px, mask), rtol=0, atol=1e-6)
        for iterations in (None, 1, 3):
            Xr, error = reconstructor._refine(px, mask, X, iterations)
            Xa, error_a = reconstructor._refine_arrays(px, mask, X, iterations)
            assert np.allclose(Xr, Xa, rtol=0, atol=1e-8) and np.allclose(error, error_a, rtol=0, atol=1e-8)
        assert np.array_equal(reconstructor._valid(X, mask), reconstructor._valid_arrays(X, mask))
        ok = reconstructor._valid(X, mask)
        multi = reconstructor._extend(seeds[ok], X[ok], undistorted)
        assert np.array_equal(multi, reconstructor._extend_arrays(seeds[ok], X[ok], undistorted))
        # Tuples with a wrong blob in one view (dropped and refitted), from a DLT or from a start.
        wrong = multi.copy()
        wrong[::3, 0] = np.where(wrong[::3, 0] >= 0, (wrong[::3, 0] + 1) % max(1, len(undistorted[0])), -1)
        for kwargs in ({}, {"start_mm": X[ok], "iterations": 1, "gate_px": 0.75},
                       {"start_mm": X[ok], "iterations": 1, "drop_views": False}):
            fitted, passed = reconstructor._fit_all(table, wrong, 2, **kwargs)
            reference, passed_ref = reconstructor._fit_all_arrays(table, wrong, 2, **kwargs)
            assert np.array_equal(passed, passed_ref) and np.array_equal(fitted.blobs, reference.blobs)
            assert np.array_equal(fitted.views, reference.views)
            assert np.allclose(fitted.points_mm[passed], reference.points_mm[passed], rtol=0, atol=1e-8)
            assert np.allclose(fitted.sq_px2[passed], reference.sq_px2[passed], rtol=0, atol=1e-8)
        assert passed.sum() > 10 and (~passed).sum() > 0


@pytest.mark.parametrize("threshold", [0, 1, 60, 126, 127, 128, 200, 254])
def test_bright_pixels_are_the_thresholded_images_nonzero_pixels(threshold: int) -> None:
    """Eight pixels a word at once: every threshold (the carry trick differs above 127), an image whose size is
    no multiple of eight, a mask."""
    rng = np.random.default_rng(threshold)
    image = rng.integers(0, 256, (37, 53)).astype(np.uint8)
    flat = image.reshape(-1)
    mask = rng.random(flat.size) < 0.3
    size = flat.size
    xs, ys, light = np.empty(size, np.int32), np.empty(size, np.int32), np.empty(size, np.uint8)
    end, hidden = kernels.bright_pixels(flat, flat[:size // 8 * 8].view(np.uint64), 53, threshold, mask, 5, xs, ys,
                                        light, 0)
    bright = np.flatnonzero(flat > threshold)
    shown = bright[~mask[bright]]
    assert end == len(shown) and hidden == len(bright) - len(shown)
    assert np.array_equal(ys[:end].astype(np.int64) * 53 + xs[:end] - 5 * 53, shown)
    assert np.array_equal(light[:end], flat[shown])


def test_more_bright_pixels_than_the_buffers_hold_are_all_counted() -> None:
    image = np.full((400, 300), 200, np.uint8)                  # 120 000 bright pixels: one lamp
    blobs = detect_blobs(image)
    assert blobs.stats["bright_px"] == 120_000 and blobs.stats["too_large"] == 1 and len(blobs) == 0


def test_predictions_take_the_nearest_blobs_as_the_numpy_form_does() -> None:
    """The sequential first pass: each prediction's nearest blob per camera and its gate, a camera left out,
    one with no blobs, and predictions behind a camera."""
    reconstructor = Reconstructor(CAMERAS)
    rng = np.random.default_rng(9)
    views = frame_of_blobs(rng)
    views[2] = views[2][:0]
    undistorted = reconstructor.undistort(views)
    table = reconstructor._table(undistorted)
    sizes = np.array([len(u) for u in undistorted])
    X = np.vstack([rng.uniform([-1500, -1500, 0], [1500, 1500, 2000], (30, 3)),
                   [CAMERAS[0].centre_mm * 2.0]])                          # behind camera 0
    gate = rng.uniform(5.0, 60.0, len(X))
    seen = rng.random((len(X), len(CAMERAS))) < 0.8
    for chosen in (None, seen):
        found = reconstructor._nearest_blobs(table, sizes, X, gate, chosen)
        reference = reconstructor._nearest_blobs_arrays(table, X, gate, chosen)
        near = reference[1] < 1e17                             # cameras with blobs
        assert near.sum() > 60 and (~near).sum() > 0
        assert np.array_equal(found[0][near], reference[0][near])
        assert np.allclose(found[1][near], reference[1][near], rtol=1e-12, atol=1e-9)
        assert np.array_equal(found[1] <= found[2], reference[1] <= reference[2])
        assert np.allclose(found[2], reference[2], rtol=1e-12, atol=0)
