"""Seeded terrain generators for tests, benchmarks and the demo, and the bundled default terrain.

Smooth kinds (``SMOOTH_KINDS``): sums of smooth components (Gaussian bumps, Gaussian trenches
and crests, smoothstep ramps, planes) whose widths are at least ~0.6 m; each component is
scaled to a target steepness and the sum is rescaled if its steepest cell exceeds
``MAX_SLOPE_DEG``.

Rough kinds (``ROUGH_KINDS``): features of the robot's own size, where a rigid Husky
stands on three wheels and a coarse terrain model fails. Sizes are "across" at half height
(the full width at half maximum of a bump, a rock or the channel), heights crest to trough:

- ``bumpy``: dense bumps and hollows 0.8-3 m across, 0.1-0.4 m crest to trough, on rolling
  ground.
- ``rocks``: scattered boulders 0.4-0.8 m across and 0.1-0.2 m high (smooth Gaussian caps,
  at least 2 m apart) on a hillside ramp of 0.4-0.6 m; a rock's flank is limited to 20 deg
  (a 0.8 m rock is then at most 0.2 m high, a 0.4 m one 0.1 m).
- ``gully``: a channel 1-2 m across and 0.3-0.6 m deep roughly along y through the middle
  (a path along x has to cross it), meandering, on rolling ground.
- ``ledges``: terraces: flat treads 1.2-3 m deep between steps of 5-15 cm, each step a
  smoothstep ramp no steeper than 22 deg, along the contours of a gently curved field.

Every rough grid is capped at ``ROUGH_MAX_SLOPE_DEG`` (25 deg) and its relief stays below ~1 m
over 20 m.

Steep kinds (``STEEP_KINDS``, ``sim.steep_terrains``): embankments, steep ridges, drop-offs,
trenches and boulders where a Husky can tip over or high-centre, and a closed course (a goal
ringed by a moat), uncapped. Pure NumPy; the same (kind, seed, size, resolution) always
gives the same grid.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.sim import steep_terrains
from uneven_planner.sim.terrain_shapes import (bumps, FWHM, GAUSS_SLOPE, gradient_norm,
                                               line_distance, max_slope_deg_of, rolling, scaled,
                                               smoothstep)

SMOOTH_KINDS = ('hills', 'ditch', 'ridge', 'slope', 'hazard')
ROUGH_KINDS = ('bumpy', 'rocks', 'gully', 'ledges')
STEEP_KINDS = steep_terrains.STEEP_KINDS
KINDS = SMOOTH_KINDS + ROUGH_KINDS + STEEP_KINDS
MAX_SLOPE_DEG = 20.0
ROUGH_MAX_SLOPE_DEG = 25.0
MAX_SIZE = 40.0  # metres: the largest terrain side make_terrain accepts
DEFAULT_TERRAIN_FILE = 'default_terrain.npz'
# The demo mission of the ``hazard`` kind: the obstacle sits midway on the straight line.
HAZARD_START = (-5.0, 0.0)
HAZARD_GOAL = (5.0, 0.0)


def max_slope_deg(grid: TerrainGrid) -> float:
    """Steepest slope of the grid in degrees (central differences between cell centres)."""
    return max_slope_deg_of(grid.heights, grid.resolution)


def _hills(rng, gx, gy, res):
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 12.0))
    return scaled(bumps(rng, gx, gy, count, (1.0, 3.0)), res, rng.uniform(10.0, 17.0))


def _ditch(rng, gx, gy, res):
    # A trench roughly along y through the middle: a path along x has to cross it.
    direction = np.pi / 2 + rng.uniform(-0.3, 0.3)
    d = line_distance(gx, gy, (rng.uniform(-0.5, 0.5), 0.0), direction)
    width = rng.uniform(0.7, 1.2)
    trench = -np.exp(-d ** 2 / (2 * width ** 2))
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 15.0))
    around = scaled(bumps(rng, gx, gy, count, (1.2, 3.0)), res, rng.uniform(4.0, 7.0))
    return scaled(trench, res, rng.uniform(14.0, 18.0)) + around


def _ridge(rng, gx, gy, res):
    direction = rng.uniform(0.0, np.pi)
    d = line_distance(gx, gy, (rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)), direction)
    width = rng.uniform(0.8, 1.6)
    crest = np.exp(-d ** 2 / (2 * width ** 2))
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 15.0))
    around = scaled(bumps(rng, gx, gy, count, (1.2, 3.0)), res, rng.uniform(4.0, 7.0))
    return scaled(crest, res, rng.uniform(14.0, 18.0)) + around


def _slope(rng, gx, gy, res):
    tilt = rng.uniform(4.0, 10.0)
    heading = rng.uniform(-np.pi, np.pi)
    plane = np.tan(np.radians(tilt)) * (gx * np.cos(heading) + gy * np.sin(heading))
    # A mesa: a ramp up, a plateau, a ramp down, across a second random direction.
    across = rng.uniform(-np.pi, np.pi)
    d = line_distance(gx, gy, (0.0, 0.0), across)
    ramp_length = rng.uniform(3.0, 5.0)
    plateau = rng.uniform(3.0, 6.0)
    mesa = (smoothstep((d + plateau / 2 + ramp_length) / ramp_length)
            - smoothstep((d - plateau / 2) / ramp_length))
    rough = scaled(bumps(rng, gx, gy, max(4, int(np.ptp(gx) * np.ptp(gy) / 20.0)), (1.5, 3.0)),
                   res, 2.0)
    return plane + scaled(mesa, res, rng.uniform(10.0, 16.0)) + rough


def _hazard(rng, gx, gy, res):
    # Gentle undulations plus one steep hill or pit midway between start and goal.
    count = max(4, int(np.ptp(gx) * np.ptp(gy) / 12.0))
    undulations = scaled(bumps(rng, gx, gy, count, (1.5, 3.0)), res, rng.uniform(4.0, 6.0))
    mid = 0.5 * (np.asarray(HAZARD_START) + np.asarray(HAZARD_GOAL))
    cx, cy = mid + rng.uniform(-0.3, 0.3, size=2)
    sx, sy = rng.uniform(1.2, 1.6), rng.uniform(1.2, 1.6)
    sign = rng.choice([-1.0, 1.0])
    hazard = sign * np.exp(-0.5 * (((gx - cx) / sx) ** 2 + ((gy - cy) / sy) ** 2))
    return undulations + scaled(hazard, res, rng.uniform(17.0, 19.0))


def _bumpy(rng, gx, gy, res):
    # Bumps and hollows of random sign, FWHM 0.8-3 m, one per ~1.5 m^2, then scaled to a
    # standard deviation that gives 0.1-0.4 m between neighbouring crests and troughs.
    field = np.zeros_like(gx)
    span_x = (gx.min() - 1.5, gx.max() + 1.5)
    span_y = (gy.min() - 1.5, gy.max() + 1.5)
    for _ in range(int(np.ptp(span_x) * np.ptp(span_y) / 1.5)):
        cx, cy = rng.uniform(*span_x), rng.uniform(*span_y)
        s = rng.uniform(0.8, 3.0) / FWHM
        field += rng.choice([-1.0, 1.0]) * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * s * s))
    field *= rng.uniform(0.055, 0.075) / field.std()
    if max_slope_deg_of(field, res) > 22.0:
        field = scaled(field, res, 22.0)
    return field + rolling(rng, gx, gy, res, rng.uniform(3.0, 5.0))


def _rocks(rng, gx, gy, res):
    # A hillside (a smoothstep ramp across a random direction) with boulders strewn over it.
    d = line_distance(gx, gy, (rng.uniform(-2.0, 2.0), 0.0), rng.uniform(0.0, np.pi))
    ramp_length = rng.uniform(9.0, 12.0)
    ground = rng.uniform(0.4, 0.6) * smoothstep(d / ramp_length + 0.5)
    ground = ground + rolling(rng, gx, gy, res, 2.0)
    rocks = np.zeros_like(gx)
    centres: list[tuple[float, float]] = []
    wanted = int(np.ptp(gx) * np.ptp(gy) / 12.0)
    tries = 0
    while len(centres) < wanted and tries < 50 * wanted:
        tries += 1
        cx, cy = rng.uniform(gx.min(), gx.max()), rng.uniform(gy.min(), gy.max())
        across = rng.uniform(0.4, 0.8)
        sigma = across / FWHM
        # A flank no steeper than 20 deg: height <= tan(20 deg) sigma / GAUSS_SLOPE.
        top = min(0.25, np.tan(np.radians(20.0)) * sigma / GAUSS_SLOPE)
        height = rng.uniform(0.1, max(0.1, top))
        if any(np.hypot(cx - px, cy - py) < 2.0 for px, py in centres):
            continue
        centres.append((cx, cy))
        rocks += height * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * sigma * sigma))
    return ground + rocks


def _gully(rng, gx, gy, res):
    # A Gaussian channel roughly along y through the middle, meandering by up to 0.8 m.
    direction = np.pi / 2 + rng.uniform(-0.3, 0.3)
    along = gx * np.cos(direction) + gy * np.sin(direction)
    wiggle = rng.uniform(0.3, 0.8) * np.sin(2 * np.pi * along / rng.uniform(10.0, 16.0)
                                            + rng.uniform(0.0, 2 * np.pi))
    d = line_distance(gx, gy, (rng.uniform(-0.5, 0.5), 0.0), direction) + wiggle
    depth = rng.uniform(0.3, 0.6)
    # Flanks no steeper than 22 deg: FWHM >= GAUSS_SLOPE FWHM depth / tan(22 deg).
    narrowest = max(1.0, GAUSS_SLOPE * FWHM * depth / np.tan(np.radians(22.0)))
    sigma = rng.uniform(narrowest, max(narrowest, 2.0)) / FWHM
    channel = -depth * np.exp(-d ** 2 / (2 * sigma * sigma))
    return channel + rolling(rng, gx, gy, res, rng.uniform(3.0, 5.0))


def _ledges(rng, gx, gy, res):
    # Terraces along the contours of a gently curved field g (|grad g| about 1): step k rises
    # s_k (5-15 cm, three in four up) where g crosses G_k, over a smoothstep ramp of
    # 1.5 s_k / tan(22 deg) in g, steeper nowhere than 22 deg where |grad g| <= 1.
    heading = rng.uniform(-np.pi, np.pi)
    g = gx * np.cos(heading) + gy * np.sin(heading)
    g = g + scaled(bumps(rng, gx, gy, max(4, int(np.ptp(gx) * np.ptp(gy) / 60.0)),
                         (4.0, 7.0)), res, 12.0)
    g = g / gradient_norm(g, res).max()
    heights = np.zeros_like(gx)
    level = g.min() + rng.uniform(0.0, 1.0)
    while level < g.max():
        step = rng.uniform(0.05, 0.15) * (1.0 if rng.uniform() < 0.75 else -1.0)
        ramp = 1.5 * abs(step) / np.tan(np.radians(22.0))
        heights += step * smoothstep((g - level) / ramp + 0.5)
        level += rng.uniform(1.2, 3.0) + ramp
    return heights


_GENERATORS = {
    'hills': _hills,
    'ditch': _ditch,
    'ridge': _ridge,
    'slope': _slope,
    'hazard': _hazard,
    'bumpy': _bumpy,
    'rocks': _rocks,
    'gully': _gully,
    'ledges': _ledges,
    **steep_terrains.GENERATORS,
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
        enough to drive around); the rough kinds ``bumpy``, ``rocks``, ``gully`` and
        ``ledges`` of the module docstring; the steep kinds of ``sim.steep_terrains``.
    seed
        random seed; equal arguments give equal grids.
    size
        side length in metres, at most ``MAX_SIZE``.
    resolution
        cell size in metres.

    Raises
    ------
    ValueError
        for an unknown kind, a size / resolution that gives no grid, or a size above
        ``MAX_SIZE``.

    """
    if kind not in _GENERATORS:
        raise ValueError(f'unknown terrain kind {kind!r}; choose one of {", ".join(KINDS)}')
    if not (np.isfinite(size) and np.isfinite(resolution)) or resolution <= 0 or size < resolution:
        raise ValueError(
            f'terrain size ({size!r}) must be at least the resolution ({resolution!r}) > 0')
    if size > MAX_SIZE:
        raise ValueError(f'terrain size ({size!r}) must be at most {MAX_SIZE:g} m')
    n = int(round(size / resolution)) + 1
    coords = (np.arange(n) - 0.5 * (n - 1)) * resolution
    gx, gy = np.meshgrid(coords, coords)
    rng = np.random.default_rng([int(seed), KINDS.index(kind)])
    heights = _GENERATORS[kind](rng, gx, gy, resolution)
    if kind not in STEEP_KINDS:
        cap = ROUGH_MAX_SLOPE_DEG if kind in ROUGH_KINDS else MAX_SLOPE_DEG
        if max_slope_deg_of(heights, resolution) > cap:
            heights = scaled(heights, resolution, cap)
    return TerrainGrid.centered(heights, resolution)


def default_terrain_path() -> Path:
    """Path of the bundled default terrain: ``make_terrain('hazard', seed=0)`` in float32."""
    return Path(str(resources.files('uneven_planner') / 'data' / DEFAULT_TERRAIN_FILE))
