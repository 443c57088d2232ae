"""Generated terrains: determinism, smoothness, slope limits and the bundled default."""

import numpy as np
import pytest

from uneven_planner.core.terrain_file import load_terrain
from uneven_planner.sim.terrains import (
    default_terrain_path, HAZARD_GOAL, HAZARD_START, KINDS, make_terrain, MAX_SLOPE_DEG,
    max_slope_deg)


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('seed', [0, 1, 7])
def test_kinds_are_seeded_smooth_and_not_too_steep(kind, seed):
    grid = make_terrain(kind, seed)
    again = make_terrain(kind, seed)
    np.testing.assert_array_equal(grid.heights, again.heights)
    assert grid.shape == (301, 301) and grid.resolution == pytest.approx(0.1)
    assert grid.extent == pytest.approx((-15.0, 15.0, -15.0, 15.0))
    slope = max_slope_deg(grid)
    assert 3.0 < slope <= MAX_SLOPE_DEG + 1e-9
    # Smooth at the scale of a wheel: the slope changes by little from cell to cell
    # (curvature radius well above the 0.178 m wheel radius).
    gy, gx = np.gradient(grid.heights, grid.resolution)
    curvature = max(np.abs(np.gradient(gx, grid.resolution, axis=1)).max(),
                    np.abs(np.gradient(gy, grid.resolution, axis=0)).max())
    assert curvature < 1.0


def test_seeds_and_kinds_differ():
    a = make_terrain('hills', 0).heights
    assert not np.allclose(a, make_terrain('hills', 1).heights)
    assert not np.allclose(a, make_terrain('ridge', 0).heights)


def test_size_and_resolution():
    grid = make_terrain('slope', 3, size=10.0, resolution=0.2)
    assert grid.shape == (51, 51)
    assert grid.extent == pytest.approx((-5.0, 5.0, -5.0, 5.0))


def test_bad_arguments():
    with pytest.raises(ValueError, match='unknown terrain kind'):
        make_terrain('moon', 0)
    with pytest.raises(ValueError, match='resolution'):
        make_terrain('hills', 0, resolution=0.0)


def test_ditch_crosses_the_x_axis():
    # Along y = 0 the trench is the lowest stretch, close to the middle.
    grid = make_terrain('ditch', 2)
    xs = np.linspace(-8, 8, 161)
    profile = grid.height_at(xs, np.zeros_like(xs))
    assert abs(xs[np.argmin(profile)]) < 2.0
    assert profile.min() < np.median(profile) - 0.2


@pytest.mark.parametrize('seed', range(6))
def test_hazard_blocks_the_straight_line_but_not_a_detour(seed):
    grid = make_terrain('hazard', seed)
    (x0, y0), (x1, y1) = HAZARD_START, HAZARD_GOAL
    t = np.linspace(0.0, 1.0, 201)
    line = grid.height_at(x0 + t * (x1 - x0), y0 + t * (y1 - y0))
    mid = len(t) // 2
    relief = np.abs(line[mid - 10:mid + 11] - np.median(line)).max()
    assert relief > 0.35  # a hill or pit of tens of centimetres midway
    gy, gx = np.gradient(grid.heights, grid.resolution)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    gxx, gyy = np.meshgrid(grid.xs, grid.ys)
    near_line = (np.abs(gyy) < 0.5) & (np.abs(gxx) < 2.0)
    assert slope[near_line].max() > 12.0
    # A side corridor 4 m off the line (well inside the 7 m patch) stays gentle.
    for side in (-1.0, 1.0):
        corridor = (np.abs(gyy - 4.0 * side) < 0.5) & (np.abs(gxx) < 5.0)
        assert slope[corridor].max() < 10.0


def test_default_terrain_is_hazard_seed_zero():
    path = default_terrain_path()
    assert path.is_file() and path.stat().st_size < 1_000_000
    grid = load_terrain(path)
    reference = make_terrain('hazard', seed=0)
    assert grid.origin == reference.origin and grid.resolution == reference.resolution
    np.testing.assert_allclose(grid.heights, reference.heights, atol=1e-6)
