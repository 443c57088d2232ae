"""Residual terrain model: robot-scale accuracy, an exact grid, holes, shapes, the planner's."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core import pose as pose_model
from uneven_planner.core.planner import PlannerConfig
from uneven_planner.core.terrain import height, height_and_gradient
from uneven_planner.core.terrain_fit import (
    empty_terrain, fit_residual, fit_ridge, fit_terrain, MODEL_FREQUENCIES)
from uneven_planner.sim.terrains import make_terrain

CENTER = (1.0, -0.5)


@pytest.fixture(scope='module')
def rocks():
    grid = make_terrain('rocks', 1, size=20.0)
    points = grid.points_in_disc(CENTER, 7.0)
    return grid, points, fit_residual(points, CENTER)


def test_resolves_rocks_the_fourier_series_cannot(rocks):
    grid, points, fitted = rocks
    series = fit_ridge(points, CENTER)
    err = np.asarray(height(fitted, points[:, 0], points[:, 1])) - points[:, 2]
    err_series = np.asarray(height(series, points[:, 0], points[:, 1])) - points[:, 2]
    assert np.sqrt(np.mean(err ** 2)) < 1e-3 < 5e-3 < np.sqrt(np.mean(err_series ** 2))
    # Between the grid's points too (the truth there: the grid's bilinear interpolation).
    rng = np.random.default_rng(0)
    q = np.asarray(CENTER) + rng.uniform(-4.0, 4.0, (2000, 2))
    between = np.asarray(height(fitted, q[:, 0], q[:, 1])) - grid.height_at(q[:, 0], q[:, 1])
    assert np.sqrt(np.mean(between ** 2)) < 2e-3
    assert fitted.num_frequencies == MODEL_FREQUENCIES['residual']


def test_gradient_is_the_derivative_of_the_height(rocks):
    _, _, fitted = rocks
    rng = np.random.default_rng(1)
    x, y = np.asarray(CENTER)[:, None] + rng.uniform(-5.0, 5.0, (2, 200))
    _, dzdx, dzdy = height_and_gradient(fitted, x, y)
    step = 1e-5
    fx = (height(fitted, x + step, y) - height(fitted, x - step, y)) / (2 * step)
    fy = (height(fitted, x, y + step) - height(fitted, x, y - step)) / (2 * step)
    np.testing.assert_allclose(dzdx, fx, atol=1e-6)
    np.testing.assert_allclose(dzdy, fy, atol=1e-6)


def test_the_planner_grid_is_exact(rocks):
    _, _, fitted = rocks
    grid = pose_model.terrain_grid(fitted)
    assert float(grid.resolution) == pytest.approx(0.1)
    rng = np.random.default_rng(2)
    x, y = np.asarray(CENTER)[:, None] + rng.uniform(-4.9, 4.9, (2, 2000))  # inside the disc
    for got, want in zip(pose_model.surface(grid, x, y), height_and_gradient(fitted, x, y)):
        np.testing.assert_allclose(got, want, atol=2e-5)
    # Built in float32 as the planner builds it: within 1e-4 m and 1e-3 in slope.
    fast = pose_model.terrain_grid(fitted, table_dtype=jnp.float32)
    assert fast.table.dtype == jnp.float64
    for got, want, tol in zip(pose_model.surface(fast, x, y), height_and_gradient(fitted, x, y),
                              (1e-4, 1e-3, 1e-3)):
        np.testing.assert_allclose(got, want, atol=tol)


def test_a_hole_in_the_data_falls_back_to_the_series_without_a_step(rocks):
    grid, points, _ = rocks
    hole = np.hypot(points[:, 0] - 3.0, points[:, 1] - 1.0) < 1.5
    fitted = fit_residual(points[~hole], CENTER)
    series = fit_ridge(points[~hole], CENTER, num_frequencies=MODEL_FREQUENCIES['residual'])
    gx, gy = np.meshgrid(np.linspace(1.0, 5.0, 81), np.linspace(-1.0, 3.0, 81))
    _, dzdx, dzdy = height_and_gradient(fitted, gx, gy)
    # No cliff at the hole's edge: nowhere steeper than the terrain itself (25 deg).
    assert np.degrees(np.arctan(np.hypot(dzdx, dzdy).max())) < 26.0
    # Deep inside the hole the model is the series.
    centre = np.asarray(height(fitted, 3.0, 1.0)) - np.asarray(height(series, 3.0, 1.0))
    assert abs(float(centre)) < 1e-6


def test_every_fit_has_the_shapes_of_the_empty_terrain(rocks):
    _, points, fitted = rocks
    moved = fit_residual(points + np.array([0.037, -0.021, 0.0]), (1.3, -0.2))
    empty = empty_terrain(model='residual')
    for other in (moved, empty):
        assert jax.tree.structure(other) == jax.tree.structure(fitted)
        assert [a.shape for a in jax.tree.leaves(other)] == \
            [a.shape for a in jax.tree.leaves(fitted)]
    assert empty_terrain(model='fourier').residual is None


def test_model_names_are_checked():
    with pytest.raises(ValueError, match='unknown terrain model'):
        fit_terrain(np.zeros((10, 3)), (0.0, 0.0), model='spline')
    with pytest.raises(ValueError, match='unknown terrain model'):
        PlannerConfig(terrain_model='spline')
    assert PlannerConfig().terrain_model == 'residual'
    assert fit_terrain(make_terrain('hills', 0, size=16.0).points_in_disc((0, 0), 7.0),
                       (0.0, 0.0), model='fourier').num_frequencies == 100
