"""Bi-level objective: gradients through the pose NLS, terms, switches and diagnostics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from uneven_planner.core import costs
from uneven_planner.core import trajectory as tr
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.planner_gd import null_space_projector
from uneven_planner.core.pose import terrain_grid
from uneven_planner.core.stability import static_tip_angle
from uneven_planner.core.terrain import FourierTerrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.sim.terrains import make_terrain

BASIS = tr.make_basis()
VEHICLE = Vehicle()
CONFIG = costs.CostConfig()
START, GOAL = (-3.5, 0.0), (3.5, 0.0)
NULL = null_space_projector(BASIS)
# Jitted once per config: eager evaluation of the pose solver is op-by-op and slow, and each
# new config or shape is a compile of several seconds.
evaluate = jax.jit(costs.evaluate_xi, static_argnums=(3, 4, 6))
gradient = jax.jit(jax.grad(costs.total_cost), static_argnums=(3, 4, 6))


@pytest.fixture(scope='module')
def grid():
    """Fitted hazard patch around the origin, tabulated for the pose solver."""
    return terrain_grid(fit_patch(make_terrain('hazard', seed=0), (0.0, 0.0)))


def _bent(amplitude):
    """Straight start-goal path bent sideways (the boundary conditions still hold)."""
    xi = np.array(tr.initial_guess(BASIS, START, (0, 0), (0, 0), GOAL))
    xi[11 + 3:11 + 8] += amplitude * np.array([0.5, 1.0, 1.0, 1.0, 0.5])
    xi[3:8] += 0.3 * amplitude
    return jnp.asarray(xi)


def _flat():
    """The plane z = 0 (a FourierTerrain with zero weights) on the pose solver's grid."""
    zeros = jnp.zeros(4)
    return terrain_grid(FourierTerrain(
        cos_freqs=jnp.ones((4, 2)), a=zeros, sin_freqs=jnp.ones((4, 2)), b=zeros,
        center=jnp.zeros(2), radius=jnp.asarray(7.0)))


def _check_central_differences(xi, grid, config):
    grad = gradient(xi, BASIS, grid, VEHICLE, config)
    rng = np.random.default_rng(1)
    h = 1e-5
    for _ in range(3):
        direction = jnp.asarray(NULL @ rng.normal(size=22))
        direction = direction / jnp.linalg.norm(direction)
        fd = (evaluate(xi + h * direction, BASIS, grid, VEHICLE, config).total
              - evaluate(xi - h * direction, BASIS, grid, VEHICLE, config).total) / (2 * h)
        assert float(grad @ direction) == pytest.approx(float(fd), rel=2e-4, abs=1e-4)


def test_gradient_matches_central_differences(grid):
    _check_central_differences(_bent(0.8), grid, CONFIG)


@pytest.mark.slow
def test_gradient_matches_central_differences_wheel_model(grid):
    _check_central_differences(_bent(0.8), grid, costs.CostConfig(pose_model='wheel'))


def test_stability_gradient_reaches_xi(grid):
    # The pose NLS's implicit gradients reach xi: in the directions the planner may move
    # (the null space of the boundary conditions) c_s dominates the gradient over the hazard.
    full = NULL @ gradient(_bent(0.8), BASIS, grid, VEHICLE, CONFIG)
    kinematic = NULL @ jax.grad(tr.kinematic_cost, argnums=1)(BASIS, _bent(0.8))
    assert float(jnp.linalg.norm(full - kinematic)) > float(jnp.linalg.norm(kinematic))


def test_terms_and_switch(grid):
    xi = _bent(0.5)
    full = evaluate(xi, BASIS, grid, VEHICLE, CONFIG)
    kinematic = tr.kinematic_cost(BASIS, xi, eps=CONFIG.curvature_eps)
    assert float(full.kinematic) == pytest.approx(float(kinematic), rel=1e-12)
    assert float(full.total) == pytest.approx(float(full.kinematic + full.stability), rel=1e-12)
    assert float(full.stability) > 0.0
    plain = evaluate(xi, BASIS, grid, VEHICLE, costs.CostConfig(use_stability=False))
    assert float(plain.total) == pytest.approx(float(kinematic), rel=1e-12)
    # c_s is still reported for the no-stability plan.
    assert float(plain.stability) == pytest.approx(float(full.stability), rel=1e-12)


def test_flat_ground_at_rest_margins_are_static_tip_angles():
    # A path of a millimetre is at rest (no planar acceleration worth mentioning): on flat
    # ground every margin is the static tip angle of its edge.
    xi = tr.initial_guess(BASIS, (0.0, 0.0), (0, 0), (0, 0), (0.001, 0.0))
    evaluation = evaluate(xi, BASIS, _flat(), VEHICLE, CONFIG)
    expected = [static_tip_angle(VEHICLE, i) for i in range(4)]
    np.testing.assert_allclose(evaluation.theta, np.tile(expected, (100, 1)), atol=1e-5)
    np.testing.assert_allclose(evaluation.pose.roll, 0.0, atol=1e-9)
    assert float(evaluation.min_tipover_angle_deg) == pytest.approx(
        np.degrees(min(expected)), abs=1e-4)
    # The hinge is inactive on flat ground at rest; only the spread term is left.
    spread = sum((expected[i] - expected[(i + 1) % 4]) ** 2 for i in range(4))
    assert float(evaluation.stability) == pytest.approx(
        CONFIG.w_stability * CONFIG.w_theta * 100 * spread, rel=1e-4)


def test_acceleration_shifts_the_margins():
    # Braking (acceleration against the motion) loads the front edge: nu = m (g - a).
    xi = tr.initial_guess(BASIS, (-3.0, 0.0), (0, 0), (0, 0), (3.0, 0.0))
    evaluation = evaluate(xi, BASIS, _flat(), VEHICLE, CONFIG)
    front = np.asarray(evaluation.theta[:, 3])
    ax = np.asarray(evaluation.acc[:, 0])
    assert front[ax < -0.01].min() < static_tip_angle(VEHICLE, 3) < front[ax > 0.01].min()


def test_warm_start_reaches_the_cold_solution(grid):
    cold = evaluate(_bent(1.0), BASIS, grid, VEHICLE, CONFIG)
    warm = evaluate(_bent(1.01), BASIS, grid, VEHICLE, CONFIG, costs.warm_start(cold), 2)
    reference = evaluate(_bent(1.01), BASIS, grid, VEHICLE, CONFIG)
    np.testing.assert_allclose(warm.pose.roll, reference.pose.roll, atol=1e-7)
    assert float(warm.total) == pytest.approx(float(reference.total), rel=1e-6)


def test_planning_frame_is_a_rigid_motion(grid):
    # xi written in a rotated, shifted frame gives the world trajectory of the moved xi,
    # and the same costs (c_r is invariant, c_s sees the same world poses).
    frame = jnp.array([0.4, -0.3, 0.6])
    c, s = np.cos(0.6), np.sin(0.6)
    local = np.asarray(_bent(0.7)).reshape(2, -1).T
    world = (np.array([0.4, -0.3]) + local @ np.array([[c, s], [-s, c]])).T.reshape(-1)
    a = evaluate(_bent(0.7), BASIS, grid, VEHICLE, CONFIG, None, None, frame)
    b = evaluate(jnp.asarray(world), BASIS, grid, VEHICLE, CONFIG)
    np.testing.assert_allclose(a.pos, b.pos, atol=1e-12)
    np.testing.assert_allclose(a.yaw, b.yaw, atol=1e-9)
    assert float(a.total) == pytest.approx(float(b.total), rel=1e-9)


def test_diagnostics(grid):
    one = evaluate(_bent(1.0), BASIS, grid, VEHICLE, CONFIG)
    report = costs.diagnostics(one)
    assert report['tipover_deg'].shape == (100, 4)
    assert float(report['min_tipover_angle_deg']) == pytest.approx(
        float(np.degrees(np.min(one.theta))), rel=1e-12)
    np.testing.assert_allclose(report['roll_deg'], np.degrees(one.pose.roll))
    assert float(report['total']) == float(one.total)


@pytest.mark.parametrize('kwargs', [{'w_theta': -1.0}, {'pose_model': 'tank'},
                                    {'epsilon': float('nan')}, {'min_speed': 0.0},
                                    {'pose_iterations': 0}])
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError):
        costs.CostConfig(**kwargs)


def test_vertical_acceleration_is_the_second_derivative_of_the_ground_height():
    from uneven_planner.core.pose import surface
    terrain = fit_patch(make_terrain('hazard', seed=2), (0.0, 0.0))
    t = np.linspace(0.0, 4.0, 4001)
    pos = np.column_stack([-2.0 + 0.9 * t + 0.05 * t ** 2, 0.3 * np.sin(t)])
    vel = np.column_stack([0.9 + 0.1 * t, 0.3 * np.cos(t)])
    acc = np.column_stack([0.1 * np.ones_like(t), -0.3 * np.sin(t)])
    z = np.asarray(surface(terrain, jnp.asarray(pos[:, 0]), jnp.asarray(pos[:, 1]))[0])
    numeric = np.gradient(np.gradient(z, t), t)
    for ground in (terrain, terrain_grid(terrain)):
        analytic = np.asarray(costs.vertical_acceleration(ground, jnp.asarray(pos),
                                                          jnp.asarray(vel), jnp.asarray(acc)))
        np.testing.assert_allclose(analytic[5:-5], numeric[5:-5], atol=0.02)
    assert np.max(np.abs(analytic)) > 0.2  # over the hazard it matters


def test_vertical_acceleration_lowers_the_margin_over_a_crest():
    terrain = fit_patch(make_terrain('hazard', seed=2), (0.0, 0.0))
    xi = tr.initial_guess(BASIS, (-3.5, 0.0), (0.0, 0.0), (0.0, 0.0), (3.5, 0.0))
    slow = evaluate(xi, BASIS, terrain, VEHICLE, CONFIG)
    fast = evaluate(xi, BASIS, terrain, VEHICLE, CONFIG, time_scale=2.5)
    assert float(jnp.max(jnp.abs(fast.vertical_acc))) > 4.0 * float(
        jnp.max(jnp.abs(slow.vertical_acc)))
    assert float(fast.limits) > 0.0 and float(slow.limits) == 0.0  # 1.9 m/s is too fast
