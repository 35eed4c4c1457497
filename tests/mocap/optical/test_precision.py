"""The triangulation bound (mocap.optical.precision): it is what a least-squares triangulation reaches on noisy
blobs, it is infinite where depth is unknown, it scales with the noise, and the placement search covers the
volume it is asked to."""
import numpy as np
import pytest

from mocap.optical.precision import (
    best_placement,
    error_bound_mm,
    fisher_information,
    projection_jacobian_px,
    rig_bound,
    seen_mask,
    symmetric_rig,
    volume_points_mm,
)
from mocap.optical.reconstruct import triangulate
from mocap.optical.simulate import ring_of_cameras


@pytest.fixture(scope="module")
def ring():
    return ring_of_cameras(4, 1280, 1024, seed=1)


def test_the_jacobian_is_the_projection_s_derivative(ring):
    cam = ring[0]
    point = np.array([[300.0, -200.0, 1200.0]])
    J = projection_jacobian_px(cam, point)[0]
    step = np.array([0.3, -0.2, 0.1])                    # mm: small beside 5 m, the projection near linear
    moved = cam.project(point + step)[0] - cam.project(point)[0]
    assert np.allclose(J @ step, moved, atol=1e-6)


@pytest.mark.parametrize("views", [2, 3, 4])
def test_least_squares_triangulation_reaches_the_bound(ring, views):
    """Monte Carlo: 4000 noisy observations of points in the volume; the RMS 3D error of the known-correspondence
    triangulation is the bound's RMS within a few percent (it is the maximum-likelihood estimate)."""
    rng = np.random.default_rng(views)
    points = rng.uniform([-1500, -1500, 0], [1500, 1500, 2000], (4000, 3))
    cams = ring[:views]
    noise_px = 0.2
    px = np.stack([c.project(points) for c in cams], axis=1)
    noisy = px + rng.normal(scale=noise_px, size=px.shape)
    found, _ = triangulate(cams, noisy, iterations=5)
    rmse = np.sqrt(np.mean(np.sum((found - points) ** 2, axis=1)))
    bound = error_bound_mm(fisher_information(cams, points, noise_px, np.ones((len(points), views), bool)))
    expected = np.sqrt(np.mean(bound ** 2))
    assert abs(rmse / expected - 1) < 0.05, (rmse, expected)


def test_one_view_or_one_line_gives_no_depth(ring):
    point = np.array([[0.0, 0.0, 1000.0]])
    assert np.isinf(error_bound_mm(fisher_information(ring[:1], point, 0.2)))[0]
    # Two cameras on one line through the point: both rays the same line.
    opposite = symmetric_rig(1280, 1024, 1000.0, 5000.0, 1000.0, 1000.0)
    assert np.isinf(error_bound_mm(fisher_information([opposite[0], opposite[2]], point, 0.2)))[0]
    assert np.isfinite(error_bound_mm(fisher_information(opposite[:2], point, 0.2)))[0]


def test_the_bound_is_linear_in_the_noise(ring):
    a = rig_bound(ring, 0.1, step_mm=750.0)
    b = rig_bound(ring, 0.3, step_mm=750.0)
    assert b.rmse_mm == pytest.approx(3 * a.rmse_mm, rel=1e-9)


def test_the_ring_sees_the_whole_volume(ring):
    bound = rig_bound(ring, 0.2, step_mm=500.0)
    assert bound.min_views == 4 and bound.covered == 1.0
    assert bound.median_mm <= bound.p95_mm <= bound.max_mm


def test_bad_noise_is_refused(ring):
    with pytest.raises(ValueError, match="noise_px"):
        fisher_information(ring, np.zeros((1, 3)), 0.0)


def test_the_placement_search_covers_the_volume():
    cams, bound, rows = best_placement(heights_mm=(2600.0,), radii_mm=(4000.0, 5000.0), aim_z_mm=(1000.0,),
                                       aim_offsets_mm=(0.0, 1000.0), step_mm=750.0, final_step_mm=500.0)
    assert len(cams) == 4 and bound.params in [r.params for r in rows[:5]]
    assert [r.rmse_mm for r in rows] == sorted(r.rmse_mm for r in rows)
    points = volume_points_mm(step_mm=500.0)
    assert (seen_mask(cams, points).sum(axis=1) >= 2).all()
    assert bound.covered == 1.0 and np.isfinite(bound.max_mm)
    # The longest lens that covers: 3 % longer leaves a point of the volume with fewer than two views.
    p = bound.params
    longer = symmetric_rig(1280, 1024, 1.03 * p["f_px"], p["radius_mm"], p["height_mm"], p["aim_z_mm"],
                           p["aim_offset_mm"], p["layout"] == "corners")
    assert (seen_mask(longer, volume_points_mm(step_mm=750.0)).sum(axis=1) < 2).any()
