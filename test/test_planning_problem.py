"""Planning query validation and the box inscribed in the terrain patch."""

import dataclasses
import re

import numpy as np
import pytest
from uneven_planner.core import trajectory as tr
from uneven_planner.core.planning_problem import patch_bounds, PlanningError, PlanningProblem
from uneven_planner.core.projection import Projector
from uneven_planner.errors import UserError

BASIS = tr.make_basis()


def _problem(**changes):
    lower, upper = patch_bounds((1.0, -2.0))
    values = {'start_pos': (1.0, -2.0), 'start_vel': (0.2, 0.0), 'start_acc': (0.0, 0.0),
              'goal_pos': (4.5, 1.0), 'lower_xy': lower, 'upper_xy': upper}
    values.update(changes)
    return PlanningProblem(**values)


def test_patch_bounds_inscribed_in_the_circle():
    lower, upper = patch_bounds((1.0, -2.0))
    half = 7.0 / np.sqrt(2.0)
    np.testing.assert_allclose(lower, [1.0 - half, -2.0 - half])
    np.testing.assert_allclose(upper, [1.0 + half, -2.0 + half])
    assert half == pytest.approx(4.95, abs=5e-3)
    corners = np.array([[lower[0], lower[1]], [upper[0], upper[1]], [lower[0], upper[1]]])
    np.testing.assert_allclose(np.linalg.norm(corners - [1.0, -2.0], axis=1), 7.0)


def test_patch_bounds_margin_keeps_a_footprint_inside():
    lower, upper = patch_bounds((0.0, 0.0), radius=7.0, margin=0.5)
    np.testing.assert_allclose(upper, 6.5 / np.sqrt(2.0))
    np.testing.assert_allclose(lower, -upper)
    # Any position in the box with a 0.5 m footprint around it stays within 7 m.
    assert np.linalg.norm(upper) + 0.5 == pytest.approx(7.0)


@pytest.mark.parametrize('kwargs', [{'center_xy': (np.nan, 0.0)}, {'center_xy': (1.0,)},
                                    {'center_xy': (0.0, 0.0), 'radius': -1.0},
                                    {'center_xy': (0.0, 0.0), 'margin': 7.0},
                                    {'center_xy': (0.0, 0.0), 'margin': -0.1}])
def test_patch_bounds_rejects_bad_input(kwargs):
    with pytest.raises(PlanningError):
        patch_bounds(**kwargs)


def test_problem_normalises_and_is_immutable():
    problem = _problem(goal_pos=np.array([4, 1]))
    assert problem.goal_pos == (4.0, 1.0) and isinstance(problem.goal_pos[0], float)
    assert problem == _problem(goal_pos=(4.0, 1.0))
    assert hash(problem) == hash(_problem(goal_pos=(4.0, 1.0)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        problem.goal_pos = (0.0, 0.0)


@pytest.mark.parametrize('changes, message', [
    ({'goal_pos': (6.5, 1.0)}, 'goal (6.50, 1.00) is outside the planning bounds'),
    ({'goal_pos': (1.0, -7.0)}, 'goal (1.00, -7.00) is outside'),
    ({'start_pos': (-5.0, -2.0)}, 'start (-5.00, -2.00) is outside'),
    ({'goal_pos': (np.inf, 0.0)}, 'goal_pos must be two finite numbers'),
    ({'start_vel': (0.0, 0.0, 0.0)}, 'start_vel must be two finite numbers'),
    ({'start_acc': 'fast'}, 'start_acc must be two numbers'),
    ({'lower_xy': (0.0, 0.0), 'upper_xy': (0.0, 5.0)}, 'empty planning bounds'),
])
def test_problem_rejects_unsolvable_queries(changes, message):
    with pytest.raises(PlanningError, match=re.escape(message)) as info:
        _problem(**changes)
    assert isinstance(info.value, ValueError) and isinstance(info.value, UserError)
    assert '\n' not in str(info.value)


def test_goal_on_the_boundary_is_accepted():
    lower, upper = patch_bounds((1.0, -2.0))
    problem = _problem(goal_pos=(upper[0], lower[1]))
    assert problem.goal_pos == (upper[0], lower[1])


def test_helpers_pose_the_projection_problem():
    problem = _problem()
    xi = np.asarray(problem.initial_guess(BASIS))
    a_eq, b_eq = problem.boundary_constraints(BASIS)
    a, b = problem.bound_constraints(BASIS)
    np.testing.assert_allclose(a_eq @ xi, b_eq, atol=1e-9)
    xi_bar = xi + np.random.default_rng(0).normal(scale=2.0, size=22)
    projected = Projector(BASIS).project(xi_bar, b_eq, problem.lower_xy, problem.upper_xy)
    np.testing.assert_allclose(a_eq @ projected, b_eq, atol=1e-6)
    assert np.max(a @ projected - b) <= 1e-6
    pos = np.asarray(tr.evaluate(BASIS, projected)[0])
    assert np.all(np.linalg.norm(pos - problem.start_pos, axis=1) <= 7.0 + 1e-6)
