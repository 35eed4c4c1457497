"""The island's terrain: a seeded height field with a beach ring, inland hills and the northern cliff.

Pure numpy/scipy, so the layout can be tested (and the map drawn) without rendering.

>>> island = Island.generate(seed=3)
>>> island.height_at(0, 0) > 2.0, island.height_at(0, -170) < 0
(True, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator
from scipy.ndimage import zoom

EXTENT_M = 400.0          # the square the height field covers
GRID = 97                 # vertices per side (about 4 m cells: enough shape, cheap for a software renderer)
SHORE_RADIUS_M = 118.0    # mean distance of the waterline from the centre
WATER_LEVEL_M = 0.0

#: Where things stand (x east, y north, metres). Mini-games name a site; the rest get free spots.
SITES: dict[str, tuple[float, float]] = {
    "temple": (-48.0, 22.0),
    "cliff": (12.0, 78.0),
    "beach": (84.0, -62.0),
    "lagoon": (-74.0, -58.0),
}
SPAWN = (18.0, -92.0)     # where the boat lands
FREE_SITES = [(40.0, 10.0), (-20.0, -30.0), (60.0, 45.0), (-70.0, 60.0), (0.0, -60.0), (-95.0, 0.0)]
FLAT_RADIUS_M = 14.0      # sites are levelled so symbols and buildings sit on flat ground


def _smooth_noise(rng: np.random.Generator, n: int, coarse: int) -> np.ndarray:
    field = rng.normal(0, 1, (coarse, coarse))
    return zoom(field, n / coarse, order=3)[:n, :n]


@dataclass
class Island:
    heights: np.ndarray      # (GRID, GRID) metres, row = y, column = x
    extent_m: float
    seed: int

    @classmethod
    def generate(cls, seed: int = 1, grid: int = GRID, extent_m: float = EXTENT_M) -> Island:
        rng = np.random.default_rng(seed)
        coords = np.linspace(-extent_m / 2, extent_m / 2, grid)
        xs, ys = np.meshgrid(coords, coords)
        r = np.hypot(xs, ys)
        angle = np.arctan2(ys, xs)
        shore = SHORE_RADIUS_M + 9 * np.sin(3 * angle + seed) + 6 * np.cos(5 * angle - seed)
        inland = np.clip((shore - r) / 70.0, 0, 1)                 # 0 at the waterline, 1 well inland
        hills = 16 * inland ** 1.5 * (1 + 0.35 * _smooth_noise(rng, grid, 7))
        beach = 1.6 * np.clip((shore - r) / 16.0, 0, 1)
        seabed = -9 * np.clip((r - shore) / 40.0, 0, 1)
        heights = beach + hills + seabed - 0.6 * (r > shore)
        # The cliff of Cronos: a steep ridge along the north coast, highest behind the cliff site.
        cx, cy = SITES["cliff"]
        ridge = np.exp(-(((xs - cx) / 45.0) ** 2) - (((ys - (cy + 22)) / 14.0) ** 2))
        heights += 38 * ridge
        island = cls(heights, extent_m, seed)
        free = [(f"free{i}", p) for i, p in enumerate(FREE_SITES)]
        for name, (x, y) in list(SITES.items()) + [("spawn", SPAWN)] + free:
            level = {"beach": 1.2, "lagoon": 1.0, "spawn": 1.0, "cliff": None}.get(name)
            island._flatten(xs, ys, x, y, level)
        return island

    def _flatten(self, xs, ys, x: float, y: float, level: float | None) -> None:
        d = np.hypot(xs - x, ys - y)
        weight = np.clip(1.5 - d / FLAT_RADIUS_M, 0, 1)
        target = self.height_at(x, y) if level is None else level
        self.heights = self.heights * (1 - weight) + target * weight
        self._interp = None

    @property
    def coords(self) -> np.ndarray:
        return np.linspace(-self.extent_m / 2, self.extent_m / 2, self.heights.shape[0])

    def height_at(self, x: float, y: float) -> float:
        """Ground height in metres under (x, y); sea floor outside the grid."""
        if getattr(self, "_interp", None) is None:
            self._interp = RegularGridInterpolator((self.coords, self.coords), self.heights,
                                                   bounds_error=False, fill_value=-9.0)
        return float(self._interp((y, x)))

    def colours(self) -> np.ndarray:
        """(GRID, GRID, 4) vertex colours: sea floor, wet and dry sand, grass, rock on steep or high ground."""
        h = self.heights
        gy, gx = np.gradient(h, self.extent_m / (h.shape[0] - 1))
        slope = np.hypot(gx, gy)
        rng = np.random.default_rng(self.seed + 1)
        jitter = rng.uniform(-0.04, 0.04, h.shape)
        c = np.zeros(h.shape + (4,), dtype=np.float32)
        c[...] = (0.25, 0.7, 0.72, 1)                                    # shallow sea floor
        c[h > -0.3] = (0.86, 0.78, 0.55, 1)                              # wet sand
        c[h > 0.5] = (0.96, 0.89, 0.66, 1)                               # dry sand
        grass = h > 2.2
        c[grass] = np.stack([0.28 + jitter[grass], 0.62 + jitter[grass], 0.22 + jitter[grass] / 2,
                             np.ones(grass.sum())], axis=1)
        rock = (slope > 0.75) | (h > 24)
        c[rock] = (0.5, 0.47, 0.43, 1)
        c[h < -3] = (0.12, 0.45, 0.6, 1)
        return c

    def map_image(self) -> np.ndarray:
        """Top-down RGB (uint8, row 0 = north) for the in-game map, with water drawn over the sea."""
        rgb = self.colours()[..., :3].copy()
        sea = self.heights < WATER_LEVEL_M
        rgb[sea] = rgb[sea] * 0.35 + np.array([0.05, 0.35, 0.6]) * 0.65
        return (np.flipud(rgb) * 255).astype(np.uint8)

    def site_position(self, site: str, index: int = 0) -> tuple[float, float]:
        if site in SITES:
            return SITES[site]
        return FREE_SITES[index % len(FREE_SITES)]


def scatter(island: Island, count: int, seed: int, min_h: float, max_h: float, keep_clear: list[tuple[float, float]],
            clear_radius_m: float = 12.0) -> list[tuple[float, float, float]]:
    """Random (x, y, z) points on ground between ``min_h`` and ``max_h``, away from ``keep_clear``."""
    rng = np.random.default_rng(seed)
    points = []
    tries = 0
    while len(points) < count and tries < count * 40:
        tries += 1
        x, y = rng.uniform(-island.extent_m / 2 * 0.7, island.extent_m / 2 * 0.7, 2)
        z = island.height_at(x, y)
        if not (min_h <= z <= max_h):
            continue
        if any(math.hypot(x - cx, y - cy) < clear_radius_m for cx, cy in keep_clear):
            continue
        points.append((float(x), float(y), z))
    return points
