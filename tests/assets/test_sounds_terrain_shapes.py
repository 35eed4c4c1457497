import wave

import numpy as np
import pytest

from assets import sounds
from assets.terrain import FLAT_RADIUS_M, SITES, SPAWN, Island, scatter


@pytest.mark.parametrize("name", sorted(sounds.BANK))
def test_every_sound_is_audible_and_unclipped(name):
    samples = sounds.BANK[name]()
    assert samples.dtype == np.float32 and len(samples) > 1000
    assert 0.05 < np.abs(samples).max() <= 1.0
    assert np.isfinite(samples).all()


def test_pipes_sound_at_their_pitch():
    for name, f in (("pipe_low", 261.63), ("pipe_high", 392.0)):
        samples = sounds.BANK[name]()
        spectrum = np.abs(np.fft.rfft(samples))
        peak_hz = np.argmax(spectrum) * sounds.RATE_HZ / len(samples)
        assert peak_hz == pytest.approx(f, rel=0.02)


def test_wav_files_are_readable(tmp_path):
    path = sounds.write_wav(tmp_path / "c.wav", sounds.chime([440.0]))
    with wave.open(str(path)) as handle:
        assert handle.getframerate() == sounds.RATE_HZ and handle.getnframes() > 0


@pytest.fixture(scope="module")
def island():
    return Island.generate(seed=1)


def test_the_island_has_water_beach_hills_and_the_cliff(island):
    assert island.height_at(0, -190) < -2                    # open sea
    assert 0 < island.height_at(*SPAWN) < 3                  # a beach to land on
    assert island.heights.max() > 25                         # the cliff of Cronos
    cx, cy = SITES["cliff"]
    assert island.height_at(cx, cy + 22) > island.height_at(cx, cy) + 15


def test_sites_are_on_flat_dry_ground(island):
    for name, (x, y) in SITES.items():
        heights = [island.height_at(x + dx, y + dy) for dx in (-5, 0, 5) for dy in (-5, 0, 5)]
        assert min(heights) > 0.3, name
        assert max(heights) - min(heights) < 1.5, name


def test_the_island_is_the_same_every_time():
    assert np.array_equal(Island.generate(seed=1).heights, Island.generate(seed=1).heights)
    assert not np.array_equal(Island.generate(seed=1).heights, Island.generate(seed=2).heights)


def test_vegetation_keeps_clear_of_sites(island):
    points = scatter(island, 40, seed=5, min_h=1.0, max_h=14.0, keep_clear=list(SITES.values()))
    assert len(points) == 40
    for x, y, z in points:
        assert 1.0 <= z <= 14.0
        assert all(np.hypot(x - sx, y - sy) >= 12.0 for sx, sy in SITES.values())


def test_map_image_shows_sea_and_land(island):
    image = island.map_image()
    assert image.shape == island.heights.shape + (3,) and image.dtype == np.uint8
    assert image[0, 0, 2] > image[0, 0, 0]                   # a corner is sea: blue
    assert FLAT_RADIUS_M > 0


def test_shapes_build_real_geometry():
    from assets import shapes
    for node in (shapes.box(1, 1, 1, (1, 0, 0)), shapes.cylinder(0.5, 2, (0, 1, 0)), shapes.sphere(1, (0, 0, 1)),
                 shapes.octahedron(1, (1, 1, 0)), shapes.disc(2, (1, 1, 1))):
        geom = node.node().getGeom(0)
        assert geom.getPrimitive(0).getNumPrimitives() > 0
        low, high = node.getTightBounds()
        assert (high - low).length() > 0.5
