"""The baseline's traversability costmap: flat is free, steep or stepped ground is lethal."""

import math

import numpy as np
import pytest
from uneven_planner.nav.baseline.costmap import CostmapConfig, downsample, LETHAL
from uneven_planner.nav.baseline.costmap import rasterize, traversability

CELL = 0.1


def _grid(height_of, half=3.0):
    """Rasterise map cell centres with heights ``height_of(x, y)`` around the origin."""
    centres = (np.arange(-int(half / CELL) - 2, int(half / CELL) + 2) + 0.5) * CELL
    x, y = np.meshgrid(centres, centres)
    points = np.column_stack([x.ravel(), y.ravel(), height_of(x, y).ravel()])
    return rasterize(points, (0.0, 0.0), half, CELL)


def test_flat_ground_is_free_and_known():
    costmap = traversability(_grid(lambda x, y: 0.0 * x))
    assert costmap.known.all()
    assert np.nanmax(costmap.cost) == pytest.approx(0.0, abs=1e-6)
    assert not costmap.lethal.any()


@pytest.mark.parametrize('angle', [10.0, 30.0])
def test_a_ramp_has_its_slope_and_30_degrees_is_lethal(angle):
    costmap = traversability(_grid(lambda x, y: math.tan(math.radians(angle)) * (x + y) / 2**0.5))
    assert np.nanmedian(costmap.slope_deg) == pytest.approx(angle, abs=0.1)
    if angle > 20.0:
        assert costmap.lethal.all()
    else:
        assert not costmap.lethal.any()
        assert 0.1 < np.nanmedian(costmap.cost) < LETHAL


def test_a_step_is_lethal_along_its_edge_and_inflation_widens_it():
    config = CostmapConfig()
    costmap = traversability(_grid(lambda x, y: np.where(x > 1.0, 0.2, 0.0)), config)
    xs = costmap.grid.centre(np.zeros(costmap.cost.shape[1], int),
                             np.arange(costmap.cost.shape[1]))[0]
    row = costmap.cost.shape[0] // 2
    raw = xs[costmap.lethal[row]]
    assert raw.min() > 0.7 and raw.max() < 1.3  # only at the edge
    inflated = xs[costmap.cost[row] >= LETHAL]
    assert inflated.min() <= raw.min() - config.inscribed_radius + CELL
    assert inflated.max() >= raw.max() + config.inscribed_radius - CELL
    beyond = costmap.cost[row][(xs > inflated.max()) & (xs < raw.max() + config.inflation_radius)]
    assert beyond.size and np.all((beyond > 0.0) & (beyond < LETHAL))  # the decaying halo
    assert costmap.cost[row][np.argmin(np.abs(xs + 1.5))] == pytest.approx(0.0, abs=1e-6)


def test_a_small_step_costs_but_is_not_lethal():
    costmap = traversability(_grid(lambda x, y: np.where(x > 1.0, 0.05, 0.0)))
    assert not costmap.lethal.any()
    assert 0.0 < np.nanmax(costmap.cost) < LETHAL


def test_rough_ground_is_lethal_by_roughness():
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.08, size=(70, 70))
    costmap = traversability(_grid(lambda x, y: noise[:x.shape[0], :x.shape[1]]),
                             CostmapConfig(max_step_m=10.0, max_slope_deg=89.0))
    assert np.nanmedian(costmap.roughness_m) > CostmapConfig().max_roughness_m
    assert costmap.lethal.mean() > 0.5


def test_unobserved_cells_are_unknown_and_downsampling_keeps_the_worst():
    costmap = traversability(_grid(lambda x, y: np.where(x > 0.0, np.nan,
                                                         np.where(x < -1.0, 0.3, 0.0))))
    row = costmap.cost.shape[0] // 2
    assert np.isnan(costmap.cost[row, -5])
    assert costmap.cost_at(-0.7, 0.0) == pytest.approx(LETHAL)  # inflated step at x = -1
    coarse, grid = downsample(costmap, 2)
    assert grid.cell == pytest.approx(2 * CELL)
    r, c = grid.index(-1.0, 0.0)
    assert coarse[r, c] == LETHAL
    assert np.isnan(coarse[grid.index(2.0, 0.0)])


def test_bad_thresholds_are_refused():
    with pytest.raises(ValueError):
        CostmapConfig(max_slope_deg=0.0)
    with pytest.raises(ValueError):
        CostmapConfig(inscribed_radius=1.0, inflation_radius=0.5)
