"""Projected gradient descent: lowers the cost, meets the constraints, compiles once."""

import jax
import numpy as np
import pytest
from uneven_planner.core import costs
from uneven_planner.core import trajectory as tr
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.planner_gd import (detour_directions, GDSettings, GradientPlanner,
                                            null_space_projector)
from uneven_planner.core.planning_problem import PlanningProblem
from uneven_planner.core.pose import terrain_grid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.sim.terrains import make_terrain

BASIS = tr.make_basis()
VEHICLE = Vehicle()
BOX = ((-4.4, -4.4), (4.4, 4.4))
evaluate = jax.jit(costs.evaluate_xi, static_argnums=(3, 4, 6))


@pytest.fixture(scope='module')
def planner():
    """One planner for the module (each new planner compiles its step)."""
    return GradientPlanner(BASIS, VEHICLE, costs.CostConfig())


@pytest.fixture(scope='module')
def hazard():
    """Hazard patch (a steep hill or pit between start and goal) as a grid."""
    return terrain_grid(fit_patch(make_terrain('hazard', seed=0), (0.0, 0.0)))


def _problem(start=(-3.5, 0.0), vel=(0.0, 0.0), acc=(0.0, 0.0), goal=(3.5, 0.0), box=BOX):
    return PlanningProblem(start, vel, acc, goal, *box)


def _assert_feasible(xi, problem):
    pos, vel, acc = (np.asarray(a) for a in tr.evaluate(BASIS, xi))
    assert np.hypot(*(pos[0] - problem.start_pos)) < 0.01
    assert np.hypot(*(pos[-1] - problem.goal_pos)) < 0.01
    np.testing.assert_allclose(vel[0], problem.start_vel, atol=1e-4)
    np.testing.assert_allclose(acc[0], problem.start_acc, atol=1e-4)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-4)
    assert np.all(pos >= np.array(problem.lower_xy) - 1e-6)
    assert np.all(pos <= np.array(problem.upper_xy) + 1e-6)


def test_descent_lowers_the_cost_and_stays_feasible(planner, hazard):
    problem = _problem()
    solution = planner.solve(hazard, problem)
    straight = problem.initial_guess(BASIS)
    before = float(evaluate(straight, BASIS, hazard, VEHICLE, planner.cost).total)
    after = float(solution.evaluation.total)
    assert after < 0.5 * before
    assert solution.history[-1] < solution.history[0]
    assert 1 <= solution.iterations <= planner.settings.iterations
    _assert_feasible(solution.xi, problem)
    # The evaluation is of the returned xi (cold pose solve).
    np.testing.assert_allclose(solution.evaluation.pos, tr.evaluate(BASIS, solution.xi)[0],
                               atol=1e-12)


def test_active_bounds_hold(hazard):
    # A corridor narrower than the detour the descent wants: the projection clips it. (With
    # point contacts the descent wants ~1 m here; the one-sided default, ~0.1 m.)
    planner = GradientPlanner(BASIS, VEHICLE, costs.CostConfig(pose_model='reduced'))
    problem = _problem(box=((-4.4, -0.6), (4.4, 0.6)))
    solution = planner.solve(hazard, problem)
    _assert_feasible(solution.xi, problem)
    assert np.max(np.abs(solution.evaluation.pos[:, 1])) > 0.55


def test_warm_start_is_reprojected_onto_new_boundary_conditions(planner, hazard):
    first = planner.solve(hazard, _problem())
    moved = _problem(start=(-3.2, 0.05), vel=(0.3, 0.02), acc=(0.05, 0.0))
    second = planner.solve(hazard, moved, warm=first.xi)
    _assert_feasible(second.xi, moved)
    a_eq, b_eq = (np.asarray(a) for a in moved.boundary_constraints(BASIS))
    candidates = planner.candidates(moved, b_eq, np.asarray(moved.initial_guess(BASIS)),
                                    warm=first.xi)
    assert candidates.shape == (len(planner.settings.detours) + 2, 22)
    for xi in candidates:
        _assert_feasible(xi, moved)
    # The last candidate is the previous plan moved onto the new start state: the
    # coefficients the boundary conditions leave free are (about) those of the old plan.
    free = null_space_projector(BASIS)
    assert np.max(np.abs(free @ (candidates[-1] - first.xi))) < 0.3


def test_a_warm_started_solve_stops_at_replan_iterations(planner, hazard):
    cold = planner.solve(hazard, _problem())
    again = planner.solve(hazard, _problem(), warm=cold.xi)
    assert again.iterations <= planner.settings.replan_iterations < cold.iterations
    # The best iterate is kept: a re-plan from the last solution is no worse than it.
    total = float(cold.evaluation.total)
    assert float(again.evaluation.total) <= total + 1e-3 * abs(total)


def test_compiles_once_per_shape(planner, hazard):
    other = terrain_grid(fit_patch(make_terrain('hills', seed=3), (0.0, 0.0)))
    planner.solve(hazard, _problem())
    planner.solve(other, _problem(goal=(2.0, 3.0)))
    assert planner._step.signatures() == 1
    assert planner._rank.signatures() == 1  # the candidates and the result, one xi each


def test_flat_ground_keeps_the_straight_path(planner):
    flat = terrain_grid(fit_patch(make_terrain('slope', seed=1), (0.0, 0.0)))
    problem = _problem(start=(-1.0, -1.0), goal=(1.0, 1.0))
    solution = planner.solve(flat, problem)
    _assert_feasible(solution.xi, problem)
    # A gentle incline: no reason for a detour of more than a few decimetres.
    pos = solution.evaluation.pos
    offset = np.abs(pos[:, 0] - pos[:, 1]) / np.sqrt(2.0)
    assert offset.max() < 0.5


def test_null_space_projector():
    projector = null_space_projector(BASIS)
    a_eq = np.asarray(tr.boundary_constraints(BASIS, (0, 0), (0, 0), (0, 0), (0, 0))[0])
    np.testing.assert_allclose(a_eq @ projector, 0.0, atol=1e-9)
    np.testing.assert_allclose(projector @ projector, projector, atol=1e-12)
    assert round(np.trace(projector)) == 22 - 12


def test_detour_direction_is_lateral_and_free():
    problem = _problem(start=(0.0, 0.0), goal=(3.0, 4.0))
    bend = detour_directions(BASIS, problem)
    a_eq = np.asarray(problem.boundary_constraints(BASIS)[0])
    np.testing.assert_allclose(a_eq @ bend, 0.0, atol=1e-12)
    pos = np.asarray(tr.evaluate(BASIS, bend)[0])
    assert np.max(np.hypot(pos[:, 0], pos[:, 1])) == pytest.approx(1.0)
    np.testing.assert_allclose(pos @ np.array([3.0, 4.0]), 0.0, atol=1e-12)  # normal to travel


@pytest.mark.parametrize('kwargs', [{'iterations': 0}, {'learning_rate': 0.0},
                                    {'momentum': 1.0}, {'final_lr_fraction': 0.0},
                                    {'xtol': float('nan')}])
def test_settings_reject_bad_values(kwargs):
    with pytest.raises(ValueError):
        GDSettings(**kwargs)
