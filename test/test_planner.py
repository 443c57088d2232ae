"""Planner facade: configuration, plans that meet the query, JSON, plots, benchmarks."""

import json

import numpy as np
import pytest
from uneven_planner.core.patch import fit_patch, footprint_reach
from uneven_planner.core.planner import (goal_aligned_problem, plan_result_to_json, Planner,
                                         PlannerConfig, PlanResult, transform_xi, WORLD)
from uneven_planner.core.planning_problem import patch_bounds, PlanningError, PlanningProblem
from uneven_planner.core.pose import terrain_grid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.experiments.plots import plot_plan
from uneven_planner.sim.terrains import make_terrain

VEHICLE = Vehicle()
START, GOAL = (-3.5, 0.0), (3.5, 0.0)


def _problem(center=(0.0, 0.0), **kwargs):
    lower, upper = patch_bounds(center, margin=footprint_reach(VEHICLE))
    values = {'start_pos': START, 'start_vel': (0.0, 0.0), 'start_acc': (0.0, 0.0),
              'goal_pos': GOAL, 'lower_xy': lower, 'upper_xy': upper}
    values.update(kwargs)
    return PlanningProblem(**values)


@pytest.fixture(scope='module')
def hazard():
    """The hazard terrain (a steep hill or pit midway) and its patch fitted around (0, 0)."""
    grid = make_terrain('hazard', seed=2)
    return grid, fit_patch(grid, (0.0, 0.0))


@pytest.fixture(scope='module')
def planner():
    """The default (GD) planner, compiled once for the module."""
    planner = Planner(PlannerConfig(), VEHICLE)
    planner.warmup()
    return planner


@pytest.fixture(scope='module')
def plan(planner, hazard):
    """The default plan across the hazard."""
    return planner.plan(hazard[1], _problem())


def _assert_meets(result, problem):
    assert result.ok
    assert np.hypot(*(result.pos[0] - problem.start_pos)) < 0.01
    assert np.hypot(*(result.pos[-1] - problem.goal_pos)) < 0.01
    assert np.all(result.pos >= np.array(problem.lower_xy) - 1e-6)
    assert np.all(result.pos <= np.array(problem.upper_xy) + 1e-6)


def test_plan_meets_the_query(plan):
    _assert_meets(plan, _problem())
    assert plan.method == 'gd' and plan.batch == 0 and plan.use_stability
    assert plan.times.shape == (100,) and plan.pos.shape == (100, 2)
    assert plan.theta.shape == (100, 4) and plan.poses.contacts.shape == (100, 4, 3)
    assert plan.min_tipover_angle_deg == pytest.approx(np.degrees(plan.theta.min()))
    assert plan.total_cost == pytest.approx(plan.kinematic_cost + plan.stability_cost)
    assert 1 <= plan.iterations <= PlannerConfig().iterations
    assert plan.compile_time_s > 0.0 and plan.solve_time_s > 0.0
    assert np.all(plan.poses.converged)


def test_plan_from_a_moving_start_warm_started(planner, hazard, plan):
    problem = _problem(start_pos=(-3.2, 0.1), start_vel=(0.4, 0.05), start_acc=(0.1, 0.0))
    second = planner.plan(hazard[1], problem, warm=plan)
    _assert_meets(second, problem)
    np.testing.assert_allclose(second.vel[0], problem.start_vel, atol=1e-4)
    np.testing.assert_allclose(second.acc[0], problem.start_acc, atol=1e-4)
    again = planner.plan(hazard[1], problem, warm=second.xi)  # a bare xi works too
    _assert_meets(again, problem)


def test_grid_input_gives_the_same_plan(planner, hazard, plan):
    # A float64 grid instead of the facade's float32-built one: the same plan to ~1e-3.
    on_grid = planner.plan(terrain_grid(hazard[1]), _problem())
    assert on_grid.min_tipover_angle_deg == pytest.approx(plan.min_tipover_angle_deg, abs=0.05)


def test_goal_aligned_frame(planner, hazard, plan):
    # A diagonal query 6.2 m long: outside the axis-aligned square of the patch, inside the
    # rectangle elongated towards the goal.
    start, goal = (-2.2, -2.2), (2.2, 2.2)
    problem, frame = goal_aligned_problem((0.0, 0.0), start, (0.0, 0.0), (0.0, 0.0), goal,
                                          margin=footprint_reach(VEHICLE))
    assert frame == pytest.approx((0.0, 0.0, np.pi / 4))
    assert problem.start_pos == pytest.approx((-np.hypot(2.2, 2.2), 0.0))
    half = np.asarray(problem.upper_xy)
    assert np.hypot(*half) == pytest.approx(7.0 - footprint_reach(VEHICLE))
    assert half[0] > 6.0 and half[1] == pytest.approx(2.0)
    result = planner.plan(hazard[1], problem, warm=plan, frame=frame)  # warm from the world
    assert result.ok and result.frame == frame
    assert np.hypot(*(result.pos[0] - start)) < 0.01  # the trajectory is in the world
    assert np.hypot(*(result.pos[-1] - goal)) < 0.01
    local = transform_xi(result.xi, frame, WORLD)
    np.testing.assert_allclose(local.reshape(2, -1)[:, 0], start, atol=1e-6)
    assert plan_result_to_json(result)['frame'] == pytest.approx(list(frame))
    with pytest.raises(PlanningError):
        goal_aligned_problem((0.0, 0.0), (0.0, 0.0), (0, 0), (0, 0), (7.1, 0.0))


def test_transform_xi_round_trip():
    rng = np.random.default_rng(0)
    xi = rng.normal(size=22)
    a, b = (1.0, -2.0, 0.7), (-0.5, 0.3, -2.1)
    np.testing.assert_allclose(transform_xi(transform_xi(xi, a, b), b, a), xi, atol=1e-12)
    moved = transform_xi(xi, WORLD, (1.0, 2.0, np.pi / 2))  # a frame at (1, 2), x along +y
    np.testing.assert_allclose(moved[:11], xi[11:] - 2.0, atol=1e-12)
    np.testing.assert_allclose(moved[11:], 1.0 - xi[:11], atol=1e-12)


def test_json_matches_design(plan):
    payload = plan_result_to_json(plan)
    text = json.dumps(payload, allow_nan=False)
    assert json.loads(text)['method'] == 'gd'
    rows = payload['trajectory']
    assert len(rows) == 100
    assert set(rows[0]) == {'t', 'x', 'y', 'z', 'yaw', 'roll', 'pitch', 'tipover_deg'}
    assert len(rows[0]['tipover_deg']) == 4
    assert rows[0]['x'] == pytest.approx(START[0], abs=0.01)
    assert rows[-1]['t'] == pytest.approx(19.8)
    for key in ('min_tipover_angle_deg', 'solve_time_s', 'compile_time_s', 'iterations',
                'method'):
        assert key in payload
    assert payload['min_tipover_angle_deg'] == pytest.approx(
        min(min(r['tipover_deg']) for r in rows))
    assert set(payload['costs']) == {'kinematic', 'stability', 'limits', 'clearance', 'total'}


def test_plot_writes_a_png(plan, hazard, tmp_path):
    grid, terrain = hazard
    path = tmp_path / 'plan.png'
    plot_plan(plan, grid, str(path), terrain=terrain)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    fitted = tmp_path / 'fitted.png'
    plot_plan(plan, terrain, str(fitted))
    assert fitted.stat().st_size > 10000


@pytest.mark.slow
def test_stability_cost_raises_the_worst_case_margin(hazard, plan):
    # Paper's Q2: without c_s the plan drives straight over the hazard.
    plain = Planner(PlannerConfig(use_stability=False), VEHICLE).plan(hazard[1], _problem())
    _assert_meets(plain, _problem())
    assert not plain.use_stability
    assert plan.min_tipover_angle_deg > plain.min_tipover_angle_deg + 5.0
    assert np.max(np.abs(plain.pos[:, 1])) < 0.3 < np.max(np.abs(plan.pos[:, 1]))


@pytest.mark.slow
def test_cem_through_the_facade_is_deterministic(hazard):
    config = PlannerConfig(method='cem', batch=20, cem_iterations=10, seed=3)
    cem = Planner(config, VEHICLE)
    first, again = (cem.plan(hazard[1], _problem()) for _ in range(2))
    _assert_meets(first, _problem())
    np.testing.assert_array_equal(first.xi, again.xi)
    assert first.method == 'cem' and first.batch == 20 and first.iterations == 10
    assert np.isnan(first.compile_time_s) and plan_result_to_json(first)['compile_time_s'] is None


def test_config_from_mapping():
    config = PlannerConfig.from_mapping({
        'method': 'cem', 'batch': 20, 'w_theta': 0.05, 'epsilon': 1, 'use_stability': False,
        'detours': [-2, 2], 'dt': 0.2})
    assert config.method == 'cem' and config.batch == 20 and config.w_theta == 0.05
    assert config.epsilon == 1.0 and isinstance(config.epsilon, float)
    assert config.detours == (-2.0, 2.0) and not config.use_stability
    assert config.cost_config().use_stability is False
    assert config.cem_settings().batch == 20
    assert PlannerConfig.from_mapping({}) == PlannerConfig()
    assert hash(config) == hash(PlannerConfig.from_mapping({
        'method': 'cem', 'batch': 20, 'w_theta': 0.05, 'epsilon': 1.0,
        'use_stability': False, 'detours': (-2.0, 2.0)}))


@pytest.mark.parametrize('values', [{'method': 'rrt'}, {'colour': 'red'}, {'batch': 2.5},
                                    {'use_stability': 'yes'}, {'w_theta': 'high'},
                                    {'w_theta': -1.0}, {'batch': 1}, {'iterations': 0},
                                    {'pose_model': 'tank'}])
def test_config_rejects_bad_values(values):
    with pytest.raises(ValueError):
        PlannerConfig.from_mapping(values)


def test_plan_result_is_frozen(plan):
    assert isinstance(plan, PlanResult)
    with pytest.raises(AttributeError):
        plan.ok = False


def test_a_short_horizon_plays_the_same_basis_faster_within_the_limits(planner, hazard):
    problem = _problem(start_pos=(-3.0, 0.5), goal_pos=(3.0, 0.5), start_vel=(0.6, 0.0),
                       duration=7.0)
    result = planner.plan(hazard[1], problem)
    _assert_meets(result, problem)
    assert result.times[-1] == pytest.approx(7.0)
    assert np.allclose(result.vel[0], (0.6, 0.0), atol=1e-3)  # in the plan's seconds
    speed = np.hypot(*result.vel.T)
    assert 0.8 < speed.max() <= 1.1  # up to max_speed (a soft limit), not far beyond
    # The accelerations are those of the positions at these times.
    numeric = np.gradient(result.vel[:, 0], result.times)
    assert np.max(np.abs(numeric[2:-2] - result.acc[2:-2, 0])) < 0.05
    # The kept plan re-evaluated on the same terrain gives the same margins.
    again = planner.evaluate(hazard[1], result)
    np.testing.assert_allclose(again.theta, result.theta, atol=1e-6)


def test_at_rest_margins_are_those_of_a_plan_standing_there(planner, hazard, plan):
    # The plan's first sample stands at rest (no acceleration): the same pose, the same margin.
    margin, residual, poses = planner.at_rest(hazard[1], plan.pos[:1, 0], plan.pos[:1, 1],
                                              plan.yaw[:1])
    assert margin.shape == residual.shape == poses.z.shape == (1,)
    assert margin[0] == pytest.approx(np.degrees(plan.theta[0].min()), abs=0.05)
    assert residual[0] == pytest.approx(plan.poses.residual[0], abs=1e-6)
    for key in ('z', 'roll', 'pitch'):
        assert getattr(poses, key)[0] == pytest.approx(getattr(plan.poses, key)[0], abs=1e-6)


def test_at_rest_judges_any_count_with_one_program(planner, hazard, plan):
    # 19 (a turn's sweep), the local goal's 192 and 400 poses: chunks of one shape, the same
    # answers as one pose at a time, in the arrays' shape.
    pos, yaw = plan.pos[::5], plan.yaw[::5]
    one = [planner.at_rest(hazard[1], p[0], p[1], w) for p, w in zip(pos, yaw)]
    assert one[0][0].shape == ()
    for count in (19, 192, 400):
        rows = np.arange(count) % len(pos)
        margin, residual, poses = planner.at_rest(hazard[1], pos[rows, 0], pos[rows, 1],
                                                  yaw[rows])
        assert margin.shape == residual.shape == poses.z.shape == (count,)
        assert poses.contacts.shape == (count, 4, 3)
        np.testing.assert_allclose(margin, [one[r][0] for r in rows], atol=1e-9)
        np.testing.assert_allclose(poses.z, [one[r][2].z for r in rows], atol=1e-12)
    grid = np.full((2, 3), 0.5)
    assert planner.at_rest(hazard[1], grid, 0.0, 0.0)[0].shape == (2, 3)
    assert planner._at_rest.signatures() == 1


def test_goal_aligned_region_reaches_six_metres_in_any_direction():
    for angle in np.radians([0.0, 45.0, 100.0, -160.0]):
        goal = 6.0 * np.array([np.cos(angle), np.sin(angle)])
        problem, frame = goal_aligned_problem((0.0, 0.0), (0.0, 0.0), (0, 0), (0, 0),
                                              tuple(goal), margin=footprint_reach(VEHICLE))
        assert frame[2] == pytest.approx(angle)
        assert problem.upper_xy[0] >= 6.0 and problem.upper_xy[1] >= 1.0
    with pytest.raises(PlanningError, match='beyond the planning region'):
        goal_aligned_problem((0.0, 0.0), (0.0, 0.0), (0, 0), (0, 0), (6.6, 0.0), margin=0.6)


def test_horizon_follows_distance_and_speed():
    from uneven_planner.core.planner import horizon_duration
    cruise = horizon_duration(6.0, 0.8, 0.8, 0.4, 19.8)
    assert cruise == pytest.approx(6.0 / 0.8 + 0.8 / (2 * 0.4))  # cruise, then stop
    assert horizon_duration(6.0, 0.0, 0.8, 0.4, 19.8) > cruise  # from rest: a ramp more
    assert horizon_duration(0.1, 0.0, 0.8, 0.4, 19.8) == 2.0  # clipped below
    assert horizon_duration(60.0, 0.0, 0.8, 0.4, 19.8) == 19.8  # and above
    short = horizon_duration(0.5, 0.0, 0.8, 0.4, 19.8, shortest=0.1)
    assert short == pytest.approx(2 * np.sqrt(0.5 / 0.4))  # a triangle
