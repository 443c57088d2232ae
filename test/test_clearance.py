"""Body clearance: the chassis' underside above the ground (core.clearance, nav.body_clearance)."""

from dataclasses import replace
import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core.clearance import body_clearance, underside_points, underside_world
from uneven_planner.core.terrain_fit import fit_terrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.body_clearance import check_body_clearance

VEHICLE = Vehicle()
FLOOR = VEHICLE.base_link_height - VEHICLE.chassis_floor  # 0.136 m over level ground


def level(xy):
    return np.zeros(len(xy))


def test_the_underside_spans_the_urdf_box_and_clears_level_ground_by_its_floor():
    points = underside_points(VEHICLE)
    assert points[:, 0].min() == pytest.approx(-0.5037) and points[:, 0].max() == 0.5037
    assert points[:, 1].min() == pytest.approx(-0.28545)
    gap = body_clearance(np.zeros(1), np.zeros(1), np.zeros(1),
                         np.full(1, VEHICLE.base_link_height), np.zeros(1), np.zeros(1), level)
    assert gap[0] == pytest.approx(FLOOR) and FLOOR == pytest.approx(0.136, abs=1e-3)


@pytest.mark.parametrize('pitch_deg', [-12.0, 5.0, 12.0])
@pytest.mark.parametrize('yaw', [0.0, 1.0, -2.5])
def test_a_pitched_body_lowers_one_end_by_its_reach(pitch_deg, yaw):
    pitch = math.radians(pitch_deg)
    z = np.full(1, VEHICLE.base_link_height)
    gap = body_clearance(np.zeros(1), np.zeros(1), np.full(1, yaw), z, np.zeros(1),
                         np.full(1, pitch), level)[0]
    # The low end: x = +-0.5037 at depth chassis_floor, rotated by the pitch.
    low = -0.5037 * abs(math.sin(pitch)) - VEHICLE.chassis_floor * math.cos(pitch)
    assert gap == pytest.approx(VEHICLE.base_link_height + low, abs=1e-9)
    world = np.asarray(underside_world(np.zeros(1), np.zeros(1), np.full(1, yaw), z,
                                       np.zeros(1), np.full(1, pitch),
                                       underside_points(VEHICLE)))
    # The underside turns with the yaw: its long axis points along the heading.
    along = world[0] @ np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert np.ptp(along) == pytest.approx(2 * 0.5037 * math.cos(pitch), abs=1e-9)


def test_the_gate_stays_in_numpy_and_agrees_with_the_programs_transform():
    """Check the gate's clearance without JAX: its pose count changes every cycle.

    Eager jax.numpy compiled each operation anew for each count (~1 s a cycle on a cold
    cache, seen in a clean-clone test run).
    """
    rng = np.random.default_rng(4)
    n = 17
    poses = [rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n), rng.uniform(-3.0, 3.0, n),
             np.full(n, VEHICLE.base_link_height), rng.uniform(-0.3, 0.3, n),
             rng.uniform(-0.3, 0.3, n)]
    with jax.transfer_guard('disallow'):  # no array may go to JAX's device
        gap = body_clearance(*poses, level)
        with pytest.raises(Exception, match='[Dd]isallowed'):  # what eager JAX would do
            underside_world(*poses, underside_points(VEHICLE))
    world = np.asarray(underside_world(*map(jnp.asarray, poses), underside_points(VEHICLE)))
    assert isinstance(gap, np.ndarray) and gap.shape == (n,)
    np.testing.assert_allclose(gap, world[..., 2].min(axis=1), atol=1e-9)


def _fit(points):
    return fit_terrain(points, center=(0.0, 0.0), radius=3.5)


def _ground(rock=None):
    """Level ground on 0.1 m cells, with a rock (x, y, height) 0.3 m across if given."""
    xs = np.arange(-4.0, 4.01, 0.1)
    gx, gy = np.meshgrid(xs, xs)
    points = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    if rock is not None:
        near = np.hypot(points[:, 0] - rock[0], points[:, 1] - rock[1]) < 0.15
        points[near, 2] = rock[2]
    return points


def _poses(n):
    return SimpleNamespace(z=np.full(n, VEHICLE.base_link_height), roll=np.zeros(n),
                           pitch=np.zeros(n))


def test_a_rock_under_the_belly_in_the_fit_refuses_the_plan():
    pos = np.column_stack([np.linspace(-2.0, 2.0, 41), np.zeros(41)])
    yaw, mask = np.zeros(41), np.ones(41, dtype=bool)
    assert check_body_clearance(_fit(_ground()), pos, yaw, _poses(41), mask, 0.05, VEHICLE,
                                'ahead') is None
    # A 0.25 m rock between the wheel tracks at x = 1.5, which the residual fit follows.
    rocky = _fit(_ground((1.5, 0.0, 0.25)))
    status = check_body_clearance(rocky, pos, yaw, _poses(41), mask, 0.05, VEHICLE, 'ahead')
    assert status.reason == 'unsafe' and 'chassis would clear the ground by' in status.message
    # Only the checked samples count; a limit of 0 turns the gate off.
    before = pos[:, 0] < 0.5
    assert check_body_clearance(rocky, pos, yaw, _poses(41), before, 0.05, VEHICLE,
                                'ahead') is None
    assert check_body_clearance(rocky, pos, yaw, _poses(41), mask, 0.0, VEHICLE,
                                'ahead') is None


def test_the_validation_table_bins_predicted_clearance_by_contact():
    from uneven_planner.experiments.clearance import bin_table
    records = [{'map': c, 'contact': hit} for c, hit in
               ((-0.01, True), (0.01, True), (0.03, False), (0.06, False), (0.2, False),
                (0.01, False))]
    rows = bin_table(records, 'map')
    assert [r['samples'] for r in rows] == [1, 2, 1, 1, 1]
    assert [r['contact'] for r in rows] == [1, 1, 0, 0, 0]
    assert rows[0]['from_m'] is None and rows[-1]['to_m'] is None and rows[1]['rate'] == 0.5


def _boulder_grid(height, sigma, offset):
    """Level ground on 0.05 m cells with a round boulder at (0, offset) between the wheels."""
    from uneven_planner.sim.terrains import make_terrain
    grid = make_terrain('hills', seed=0, size=20.0, resolution=0.05)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    bump = height * np.exp(-(gx ** 2 + (gy - offset) ** 2) / (2.0 * sigma ** 2))
    return replace(grid, heights=bump)


def test_the_clearance_cost_is_zero_off_the_ground_and_pulls_the_belly_off_a_rock():
    import jax
    from uneven_planner.core.clearance import clearance_cost, COST_STEP
    from uneven_planner.core.patch import fit_patch
    from uneven_planner.core.pose import terrain_grid
    points = underside_points(VEHICLE, COST_STEP)
    assert len(points) == 28  # 7 along x 4 across
    z = np.full(3, VEHICLE.base_link_height)
    flat = terrain_grid(fit_patch(_boulder_grid(0.0, 0.1, 0.0), (0.0, 0.0)))
    zero = np.zeros(3)
    assert float(clearance_cost(flat, np.array([-1.0, 0.0, 1.0]), zero, zero, z, zero, zero,
                                points, 0.08)) == 0.0
    rock = terrain_grid(fit_patch(_boulder_grid(0.2, 0.12, 0.1), (0.0, 0.0)))

    def cost(y):
        return clearance_cost(rock, zero, y + zero, zero, z, zero, zero, points, 0.08)

    assert float(cost(0.05)) > 0.1  # 0.2 m under a 0.136 m floor: deep inside the margin
    assert float(cost(-0.6)) == 0.0  # the rock beside the body, outside its width
    step = 1e-5  # the pull is the cost's derivative (through the terrain's gradient)
    numeric = (float(cost(0.05 + step)) - float(cost(0.05 - step))) / (2.0 * step)
    assert float(jax.grad(cost)(0.05)) == pytest.approx(numeric, rel=1e-3, abs=1e-6)
    assert abs(numeric) > 0.1


@pytest.mark.parametrize('height, sigma, offset', [(0.18, 0.1, 0.0), (0.25, 0.12, 0.08),
                                                   (0.2, 0.15, -0.06)])
def test_the_planner_steers_its_belly_off_a_boulder_between_the_wheels(height, sigma, offset):
    """A boulder the wheels straddle: the wheels see level ground, c_s nothing, c_b all."""
    from uneven_planner.core.patch import fit_patch, footprint_reach
    from uneven_planner.core.planner import Planner, PlannerConfig
    from uneven_planner.core.planning_problem import patch_bounds, PlanningProblem
    grid = _boulder_grid(height, sigma, offset)

    def truth(xy):
        return grid.height_at(xy[:, 0], xy[:, 1])

    line = np.linspace(-3.5, 3.5, 100)
    level = np.full(100, VEHICLE.base_link_height)
    straight = body_clearance(line, np.zeros(100), np.zeros(100), level, np.zeros(100),
                              np.zeros(100), truth)
    assert straight.min() < 0.0  # driven straight, the belly meets the boulder
    lower, upper = patch_bounds((0.0, 0.0), margin=footprint_reach(VEHICLE))
    problem = PlanningProblem(start_pos=(-3.5, 0.0), start_vel=(0.0, 0.0),
                              start_acc=(0.0, 0.0), goal_pos=(3.5, 0.0), lower_xy=lower,
                              upper_xy=upper)
    result = Planner(PlannerConfig(), VEHICLE).plan(fit_patch(grid, (0.0, 0.0)), problem)
    assert result.ok
    gap = body_clearance(result.pos[:, 0], result.pos[:, 1], result.yaw, result.poses.z,
                         result.poses.roll, result.poses.pitch, truth)
    assert gap.min() >= 0.05, gap.min()  # clear of the gate's limit, on the true ground
