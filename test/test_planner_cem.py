"""CEM baseline: deterministic per key, lowers the cost, samples meet the equalities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from uneven_planner.core import costs
from uneven_planner.core import trajectory as tr
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.planner_cem import CEMPlanner, CEMSettings
from uneven_planner.core.planning_problem import PlanningProblem
from uneven_planner.core.pose import terrain_grid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.sim.terrains import make_terrain

BASIS = tr.make_basis()
VEHICLE = Vehicle()
PROBLEM = PlanningProblem((-3.5, 0.0), (0.0, 0.0), (0.0, 0.0), (3.5, 0.0), (-4.4, -4.4),
                          (4.4, 4.4))
SETTINGS = CEMSettings(batch=20, iterations=12)


@pytest.fixture(scope='module')
def planner():
    """A small CEM (batch 20, 12 iterations) for the module: one compile."""
    return CEMPlanner(BASIS, VEHICLE, costs.CostConfig(), SETTINGS)


@pytest.fixture(scope='module')
def hazard():
    """Hazard patch as a grid."""
    return terrain_grid(fit_patch(make_terrain('hazard', seed=1), (0.0, 0.0)))


def test_fixed_key_is_deterministic_and_lowers_the_cost(planner, hazard):
    first = planner.solve(hazard, PROBLEM, jax.random.PRNGKey(7))
    again = planner.solve(hazard, PROBLEM, jax.random.PRNGKey(7))
    np.testing.assert_array_equal(first.xi, again.xi)
    assert first.history == again.history
    other = planner.solve(hazard, PROBLEM, jax.random.PRNGKey(8))
    assert np.max(np.abs(other.xi - first.xi)) > 1e-6
    straight = PROBLEM.initial_guess(BASIS)
    before = float(planner.evaluate(np.stack([straight, first.xi]), hazard,
                                    np.zeros(3)).total[0])
    assert float(first.evaluation.total) < 0.7 * before
    assert first.iterations == SETTINGS.iterations and len(first.history) == SETTINGS.iterations
    # The best sample of a batch never gets worse than the previous batches' best by much:
    # the distribution moves towards lower costs.
    assert min(first.history[-3:]) <= min(first.history[:3])


def test_result_is_feasible(planner, hazard):
    tight = PlanningProblem((-3.5, 0.0), (0.2, 0.0), (0.0, 0.0), (3.5, 0.0), (-4.4, -0.8),
                            (4.4, 0.8))
    solution = planner.solve(hazard, tight, jax.random.PRNGKey(0))
    pos, vel, _ = (np.asarray(a) for a in tr.evaluate(BASIS, solution.xi))
    assert np.hypot(*(pos[0] - tight.start_pos)) < 0.01
    assert np.hypot(*(pos[-1] - tight.goal_pos)) < 0.01
    np.testing.assert_allclose(vel[0], tight.start_vel, atol=1e-4)
    assert np.all(np.abs(pos[:, 1]) <= 0.8 + 1e-6)
    np.testing.assert_allclose(solution.evaluation.pos, pos, atol=1e-12)


def test_samples_meet_the_boundary_conditions(planner):
    xi0 = jnp.asarray(PROBLEM.initial_guess(BASIS))
    a_eq, b_eq = PROBLEM.boundary_constraints(BASIS)
    z, xis = planner.sample(jax.random.PRNGKey(3), xi0, jnp.zeros(10), jnp.full(10, 2.0))
    assert z.shape == (SETTINGS.batch, 10) and xis.shape == (SETTINGS.batch, 22)
    np.testing.assert_allclose(xis @ a_eq.T, np.tile(b_eq, (SETTINGS.batch, 1)), atol=1e-9)
    assert float(jnp.std(xis)) > 0.5  # they do spread out


def test_nan_costs_rank_last_and_bounds_are_penalised(planner, hazard):
    xi0 = np.asarray(PROBLEM.initial_guess(BASIS))
    outside = xi0.copy()
    outside[11 + 3:11 + 8] += 20.0  # far outside the box along y
    broken = xi0.copy()
    broken[5] = np.nan
    batch = jnp.asarray(np.stack([xi0, outside, broken]))
    total = np.asarray(jax.jit(planner.batch_cost)(
        batch, hazard, jnp.asarray(PROBLEM.lower_xy), jnp.asarray(PROBLEM.upper_xy),
        jnp.zeros(3)))
    assert np.isfinite(total[0]) and total[2] == np.inf
    assert total[1] > total[0] + planner.settings.bound_penalty


@pytest.mark.parametrize('kwargs', [{'batch': 1}, {'elite_fraction': 0.0},
                                    {'init_std': -1.0}, {'smoothing': 1.0},
                                    {'min_std': 5.0}])
def test_settings_reject_bad_values(kwargs):
    with pytest.raises(ValueError):
        CEMSettings(**kwargs)


def test_elite_count():
    assert CEMSettings(batch=100).num_elites == 10
    assert CEMSettings(batch=20, elite_fraction=0.01).num_elites == 2
