"""The distance statistics the calibration rests on (`mocap.calibrate.marker_sets.cross_stats`), against the
definition computed pair by pair, on tracks that come and go as fragments do."""
import numpy as np

from mocap.calibrate import marker_sets as ms
from mocap.calibrate.joints import segment_poses


def _by_definition(a_mm, b_mm):
    """Count, mean and SD of the distance over the frames each pair shares, one pair at a time."""
    shape = (a_mm.shape[1], b_mm.shape[1])
    overlap, mean, sd = np.zeros(shape, int), np.full(shape, np.nan), np.full(shape, np.nan)
    for i in range(shape[0]):
        for j in range(shape[1]):
            d = np.linalg.norm(a_mm[:, i] - b_mm[:, j], axis=1)
            d = d[np.isfinite(d)]
            overlap[i, j] = len(d)
            if len(d) >= ms.MIN_OVERLAP_FRAMES:
                mean[i, j], sd[i, j] = d.mean(), d.std()
    return overlap, mean, sd


def _fragments(rng, frames=300, count=40):
    """Tracks alive for a stretch each, moving, with a few missing frames inside."""
    out = np.full((frames, count, 3), np.nan)
    t = np.linspace(0, 4, frames)[:, None]
    for k in range(count):
        start = int(rng.integers(0, frames - 40))
        end = start + int(rng.integers(5, 200))
        path = rng.normal(size=3) * 300 + 200 * np.hstack([np.sin(t * (k % 5 + 1)), np.cos(t), t])
        out[start:end, k] = path[start:end]
        out[rng.integers(start, max(start + 1, min(end, frames)), size=3), k] = np.nan
    return out


def test_cross_stats_equal_the_definition_on_fragments_that_come_and_go():
    rng = np.random.default_rng(3)
    a, b = _fragments(rng), _fragments(rng, count=25)
    stats = ms.cross_stats(a, b)
    overlap, mean, sd = _by_definition(a, b)
    assert np.array_equal(stats.overlap, overlap)
    assert np.array_equal(np.isnan(stats.sd_mm), np.isnan(sd))
    assert np.nanmax(np.abs(stats.mean_mm - mean)) < 1e-9
    assert np.nanmax(np.abs(stats.sd_mm - sd)) < 1e-6


def test_a_rigid_pair_far_from_the_origin_keeps_a_zero_spread():
    # The squared distances come from |a|² + |b|² - 2 a·b; metres from the origin must not leak into the SD.
    t = np.linspace(0, 6, 500)[:, None]
    a = 5000.0 + 100 * np.hstack([np.cos(t), np.sin(t), 0 * t])
    b = a + np.array([30.0, 40.0, 0.0])
    stats = ms.pair_stats(np.stack([a, b], axis=1))
    assert abs(stats.mean_mm[0, 1] - 50.0) < 1e-9
    assert stats.sd_mm[0, 1] < 1e-6


def test_a_segments_poses_are_shared_and_cannot_be_changed_by_whoever_asks():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(50, 3, 3)) * 100
    first, again = segment_poses(points), segment_poses(points.copy())
    assert all(x is y for x, y in zip(first, again, strict=True))
    assert not first[0].flags.writeable
    moved = segment_poses(points + 1.0)             # other points: computed again (the same turns, shifted)
    assert moved[0] is not first[0] and np.allclose(moved[0], first[0])
    assert not np.allclose(moved[1], first[1])
