"""Seeded terrain generators for tests, benchmarks and the demo, and the bundled default terrain.

Every kind is a sum of smooth components (Gaussian bumps, Gaussian trenches and crests,
smoothstep ramps, planes) whose widths are at least ~0.6 m, so a 0.1 m heightfield resolves
them and the rigid Husky (wheel radius 0.178 m) rolls over them; each component is scaled to a
target steepness and the sum is rescaled if its steepest cell exceeds ``MAX_SLOPE_DEG``.
Pure NumPy; the same (kind, seed, size, resolution) always gives the same grid.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from uneven_planner.core.terrain_file import TerrainGrid

KINDS = ('hills', 'ditch', 'ridge', 'slope', 'hazard')
MAX_SLOPE_DEG = 20.0
DEFAULT_TERRAIN_FILE = 'default_terrain.npz'
# The demo mission of the ``hazard`` kind: the obstacle sits midway on the straight line.
HAZARD_START = (-5.0, 0.0)
HAZARD_GOAL = (5.0, 0.0)


def _gradient_norm(heights: np.ndarray, resolution: float) -> np.ndarray:
    gy, gx = np.gradient(heights, resolution)
    return np.hypot(gx, gy)


def max_slope_deg(grid: TerrainGrid) -> float:
    """Steepest slope of the grid in degrees (central differences between cell centres)."""
    return float(np.degrees(np.arctan(_gradient_norm(grid.heights, grid.resolution).max())))


def _scaled(heights: np.ndarray, resolution: float, slope_deg: float) -> np.ndarray:
    """``heights`` scaled so that its steepest cell has the given slope."""
    steepest = _gradient_norm(heights, resolution).max()
    if steepest <= 0.0:
        return heights
    return heights * (np.tan(np.radians(slope_deg)) / steepest)


def _bumps(rng: np.random.Generator, gx: np.ndarray, gy: np.ndarray, count: int,
           sigma: tuple[float, float]) -> np.ndarray:
    """Sum of ``count`` Gaussian bumps of random sign, centre and width (unscaled)."""
    span_x = (gx.min() - 2.0, gx.max() + 2.0)
    span_y = (gy.min() - 2.0, gy.max() + 2.0)
    heights = np.zeros_like(gx)
    for _ in range(count):
        cx, cy = rng.uniform(*span_x), rng.uniform(*span_y)
        s = rng.uniform(*sigma)
        heights += rng.normal() * s * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * s * s))
    return heights


def _line_distance(gx: np.ndarray, gy: np.ndarray, point: tuple[float, float],
                   direction_rad: float) -> np.ndarray:
    """Signed distance of each grid point from the line through ``point`` along a heading."""
    return (-(gx - point[0]) * np.sin(direction_rad) + (gy - point[1]) * np.cos(direction_rad))


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _hills(rng, gx, gy, res):
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 12.0))
    return _scaled(_bumps(rng, gx, gy, count, (1.0, 3.0)), res, rng.uniform(10.0, 17.0))


def _ditch(rng, gx, gy, res):
    # A trench roughly along y through the middle: a path along x has to cross it.
    direction = np.pi / 2 + rng.uniform(-0.3, 0.3)
    d = _line_distance(gx, gy, (rng.uniform(-0.5, 0.5), 0.0), direction)
    width = rng.uniform(0.7, 1.2)
    trench = -np.exp(-d ** 2 / (2 * width ** 2))
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 15.0))
    around = _scaled(_bumps(rng, gx, gy, count, (1.2, 3.0)), res, rng.uniform(4.0, 7.0))
    return _scaled(trench, res, rng.uniform(14.0, 18.0)) + around


def _ridge(rng, gx, gy, res):
    direction = rng.uniform(0.0, np.pi)
    d = _line_distance(gx, gy, (rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)), direction)
    width = rng.uniform(0.8, 1.6)
    crest = np.exp(-d ** 2 / (2 * width ** 2))
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 15.0))
    around = _scaled(_bumps(rng, gx, gy, count, (1.2, 3.0)), res, rng.uniform(4.0, 7.0))
    return _scaled(crest, res, rng.uniform(14.0, 18.0)) + around


def _slope(rng, gx, gy, res):
    tilt = rng.uniform(4.0, 10.0)
    heading = rng.uniform(-np.pi, np.pi)
    plane = np.tan(np.radians(tilt)) * (gx * np.cos(heading) + gy * np.sin(heading))
    # A mesa: a ramp up, a plateau, a ramp down, across a second random direction.
    across = rng.uniform(-np.pi, np.pi)
    d = _line_distance(gx, gy, (0.0, 0.0), across)
    ramp_length = rng.uniform(3.0, 5.0)
    plateau = rng.uniform(3.0, 6.0)
    mesa = (_smoothstep((d + plateau / 2 + ramp_length) / ramp_length)
            - _smoothstep((d - plateau / 2) / ramp_length))
    rough = _scaled(_bumps(rng, gx, gy, max(4, int(np.ptp(gx) * np.ptp(gy) / 20.0)), (1.5, 3.0)),
                    res, 2.0)
    return plane + _scaled(mesa, res, rng.uniform(10.0, 16.0)) + rough


def _hazard(rng, gx, gy, res):
    # Gentle undulations plus one steep hill or pit midway between start and goal.
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 12.0))
    undulations = _scaled(_bumps(rng, gx, gy, count, (1.5, 3.0)), res, rng.uniform(4.0, 6.0))
    mid = 0.5 * (np.asarray(HAZARD_START) + np.asarray(HAZARD_GOAL))
    cx, cy = mid + rng.uniform(-0.3, 0.3, size=2)
    sx, sy = rng.uniform(1.2, 1.6), rng.uniform(1.2, 1.6)
    sign = rng.choice([-1.0, 1.0])
    hazard = sign * np.exp(-0.5 * (((gx - cx) / sx) ** 2 + ((gy - cy) / sy) ** 2))
    return undulations + _scaled(hazard, res, rng.uniform(17.0, 19.0))


_GENERATORS = {
    'hills': _hills,
    'ditch': _ditch,
    'ridge': _ridge,
    'slope': _slope,
    'hazard': _hazard,
}


def make_terrain(kind: str, seed: int, size: float = 30.0,
                 resolution: float = 0.1) -> TerrainGrid:
    """Generate a square terrain of side ``size`` metres centred on (0, 0).

    Parameters
    ----------
    kind
        one of ``KINDS``: ``hills`` (smooth random bumps), ``ditch`` (a trench roughly
        along y through the middle, hills around), ``ridge`` (a crest across the middle),
        ``slope`` (an inclined plane with a ramped mesa), ``hazard`` (the demo: gentle
        undulations with a steep hill or pit midway between (-5, 0) and (5, 0), narrow
        enough to drive around).
    seed
        random seed; equal arguments give equal grids.
    size
        side length in metres.
    resolution
        cell size in metres.

    Raises
    ------
    ValueError
        for an unknown kind or a size / resolution that gives no grid.

    """
    if kind not in _GENERATORS:
        raise ValueError(f'unknown terrain kind {kind!r}; choose one of {", ".join(KINDS)}')
    if not (np.isfinite(size) and np.isfinite(resolution)) or resolution <= 0 or size < resolution:
        raise ValueError(
            f'terrain size ({size!r}) must be at least the resolution ({resolution!r}) > 0')
    n = int(round(size / resolution)) + 1
    coords = (np.arange(n) - 0.5 * (n - 1)) * resolution
    gx, gy = np.meshgrid(coords, coords)
    rng = np.random.default_rng([int(seed), KINDS.index(kind)])
    heights = _GENERATORS[kind](rng, gx, gy, resolution)
    steepest = np.degrees(np.arctan(_gradient_norm(heights, resolution).max()))
    if steepest > MAX_SLOPE_DEG:
        heights = _scaled(heights, resolution, MAX_SLOPE_DEG)
    return TerrainGrid.centered(heights, resolution)


def default_terrain_path() -> Path:
    """Path of the bundled default terrain: ``make_terrain('hazard', seed=0)`` in float32."""
    return Path(str(resources.files('uneven_planner') / 'data' / DEFAULT_TERRAIN_FILE))
