"""Receding-horizon navigation without ROS: synthetic clouds, a kinematic robot, safety stops."""

from dataclasses import dataclass, replace
import math
from types import SimpleNamespace

import numpy as np
import pytest

from uneven_planner.core import trajectory
from uneven_planner.core.planning_problem import PlanningError
from uneven_planner.core.projection import ProjectionError, Projector
from uneven_planner.core.terrain import height, height_and_gradient
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.receding_horizon import CoverageGrid, footprint_points, PoseHistory
from uneven_planner.nav.receding_horizon import RecedingHorizonConfig, RecedingHorizonPlanner
from uneven_planner.nav.receding_horizon import sensor_to_odom, warm_up
from uneven_planner.nav.transforms import Extrinsics
from uneven_planner.sim.terrains import make_terrain

VEHICLE = Vehicle()


@dataclass(frozen=True)
class State:
    """The OdomState fields the receding-horizon planner reads."""

    x: float
    y: float
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    vx: float = 0.0
    vy: float = 0.0


class KinematicPlanner:
    """Test double of the planner facade: the minimum-acceleration trajectory, projected.

    Real boundary conditions and box (OSQP), heights from the fitted terrain, flat attitude;
    ``override`` replaces result fields and ``fail`` raises, to provoke each safety case.
    """

    def __init__(self, num_steps: int = 100, dt: float = 0.2) -> None:
        self.basis = trajectory.make_basis(num_steps, dt)
        self.projector = Projector(self.basis)
        self.problems = []
        self.warms = []
        self.override = {}
        self.fail = None
        self.clock = None  # a FakeClock that plan() advances by ``delay``
        self.delay = 0.0

    def plan(self, terrain, problem, warm=None):
        self.problems.append(problem)
        self.warms.append(warm)
        if self.clock is not None:
            self.clock.t += self.delay
        if self.fail is not None:
            raise self.fail
        b_eq = problem.boundary_constraints(self.basis)[1]
        xi = self.projector.project(problem.initial_guess(self.basis), b_eq, problem.lower_xy,
                                    problem.upper_xy)
        pos, vel, acc = (np.asarray(a) for a in trajectory.evaluate(self.basis, xi))
        k = self.basis.num_steps
        poses = SimpleNamespace(z=np.asarray(height(terrain, pos[:, 0], pos[:, 1])),
                                roll=np.zeros(k), pitch=np.zeros(k), residual=np.zeros(k))
        fields = {'times': np.asarray(self.basis.times), 'pos': pos, 'vel': vel, 'acc': acc,
                  'yaw': np.asarray(trajectory.robust_heading(vel)), 'poses': poses,
                  'theta': np.full((k, 4), 0.6), 'ok': True, 'xi': xi}
        fields.update(self.override)
        return SimpleNamespace(**fields)


class FakeClock:
    """A latency clock that only the planner double moves."""

    t = 0.0

    def __call__(self):
        return self.t


def grid_cloud(grid, center, radius=10.0, stride=2):
    """Grid cell centres within ``radius`` of ``center`` (every ``stride``-th), as a cloud."""
    points = grid.points()[::stride]
    keep = np.hypot(points[:, 0] - center[0], points[:, 1] - center[1]) <= radius
    return points[keep]


class Robot:
    """Unicycle integrating (v, omega) exactly, standing on the terrain grid."""

    def __init__(self, grid, x, y, yaw=0.0):
        self.grid, self.x, self.y, self.yaw, self.v = grid, x, y, yaw, 0.0

    def step(self, v, omega, dt):
        self.v = v
        self.x += v * math.cos(self.yaw) * dt
        self.y += v * math.sin(self.yaw) * dt
        self.yaw += omega * dt

    def state(self):
        z = float(self.grid.height_at(self.x, self.y)) + VEHICLE.base_link_height
        return State(self.x, self.y, z, yaw=self.yaw, vx=self.v * math.cos(self.yaw),
                     vy=self.v * math.sin(self.yaw))


@pytest.fixture(scope='module')
def terrain_grid():
    return make_terrain('hills', seed=3, size=30.0, resolution=0.1)


def make_rh(planner=None, **config):
    ticks = iter(range(10 ** 9))  # a latency clock stepping 1 ms a call: deterministic leads
    return RecedingHorizonPlanner(planner or KinematicPlanner(), VEHICLE,
                                  RecedingHorizonConfig(**config),
                                  clock=lambda: 1e-3 * next(ticks))


def feed(rh, grid, robot, now):
    state = robot.state()
    rh.on_odom(state, now)
    rh.on_cloud(grid_cloud(grid, (state.x, state.y)), now)


def drive(rh, grid, robot, goal, limit_s=120.0):
    """Close the loop in simulated time; return the cycle reports, stopping once reached."""
    rh.set_goal(goal, 0.0)
    dt, now, reports = 0.05, 0.0, []
    while now < limit_s:
        if round(now / dt) % 10 == 0:  # clouds at 2 Hz
            feed(rh, grid, robot, now)
        else:
            rh.on_odom(robot.state(), now)
        if round(now / dt) % 40 == 0:  # re-plan every 2 s
            reports.append(rh.cycle(now))
        v, omega, status = rh.command(now)
        if status.reason == 'reached':
            break
        assert status.reason in ('ok', 'planning'), (now, status)
        robot.step(v, omega, dt)
        now += dt
    assert math.hypot(robot.x - goal[0], robot.y - goal[1]) <= 0.3, (now, reports[-1])
    assert rh.command(now + dt)[:2] == (0.0, 0.0)
    return reports


def test_drives_to_a_far_goal_through_local_goals_and_stops(terrain_grid):
    planner = KinematicPlanner()
    rh = make_rh(planner)
    reports = drive(rh, terrain_grid, Robot(terrain_grid, -5.0, -1.0, yaw=0.3), (5.0, 1.0))
    planned = [r for r in reports if r.planned]
    local = [r for r in planned if not r.is_final]
    assert len(local) >= 2 and planned[-1].is_final
    assert len(planner.problems) == len(planned)  # skipped cycles ask the planner nothing
    for report, problem in zip(planned, planner.problems):
        if report.is_final:
            continue  # local goals lie in the planner's box, on observed ground
        assert problem.goal_pos == pytest.approx(report.local_goal)
        assert all(problem.lower_xy[i] <= report.local_goal[i] <= problem.upper_xy[i]
                   for i in range(2))
        assert report.coverage > 0.9
    assert all(w is not None for w in planner.warms[1:len(local)])  # warm-started re-plans
    stats = rh.latency_ms()
    assert rh.replans == len(planned) and 0.0 < stats['p50'] <= stats['p95'] <= stats['max']


@pytest.mark.slow
def test_real_planner_closes_the_loop_on_hills(terrain_grid):
    from uneven_planner.core.planner import Planner, PlannerConfig
    planner = Planner(PlannerConfig(), VEHICLE)
    assert warm_up(planner, VEHICLE).is_final
    # Latencies are wall time, the loop's clock is simulated: no lead from them here.
    rh = RecedingHorizonPlanner(planner, VEHICLE, clock=lambda: 0.0)
    reports = drive(rh, terrain_grid, Robot(terrain_grid, -5.0, -1.0, yaw=0.3), (5.0, 1.0))
    planned = [r for r in reports if r.planned]
    assert len([r for r in planned if not r.is_final]) >= 2 and planned[-1].is_final
    assert all(r.result.ok and r.min_tipover_deg >= 10.0 for r in planned)
    for report in planned:  # the predicted z follows the ground under the plan
        pos, z = report.result.pos, report.result.poses.z
        ground = terrain_grid.height_at(pos[:, 0], pos[:, 1]) + VEHICLE.base_link_height
        assert np.max(np.abs(z - ground)) < 0.08


def started(grid, **config):
    """Return a planner with odometry, a cloud, a goal 4 m ahead and a first plan."""
    planner = KinematicPlanner()
    rh = make_rh(planner, **config)
    robot = Robot(grid, 0.0, 0.0)
    feed(rh, grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert report.planned and report.is_final, report
    return rh, robot, planner


def test_no_odometry_and_stale_odometry_stop_and_recover(terrain_grid):
    rh = make_rh()
    assert rh.command(0.0) == (0.0, 0.0, rh.command(0.0)[2])
    assert rh.command(0.0)[2].reason == 'no_odom'
    assert rh.cycle(0.0).status.reason == 'no_odom'
    rh, robot, _ = started(terrain_grid)
    assert rh.command(10.2)[2].reason == 'ok'
    v, omega, status = rh.command(10.8)  # odometry 0.8 s old
    assert (v, omega, status.reason) == (0.0, 0.0, 'stale_odom')
    assert 'old' in status.message
    rh.on_odom(robot.state(), 30.0)  # far in the future of the clock
    assert rh.command(10.9)[2].reason == 'stale_odom'
    rh.on_odom(robot.state(), 11.0)
    assert rh.command(11.0)[2].reason == 'planning'  # the old plan was dropped
    assert rh.cycle(11.0).planned
    rh.on_odom(robot.state(), 11.5)
    v, _, status = rh.command(11.5)
    assert status.reason == 'ok' and v > 0.0


def test_no_goal_no_cloud_and_stale_cloud_stop(terrain_grid):
    rh = make_rh()
    robot = Robot(terrain_grid, 0.0, 0.0)
    rh.on_odom(robot.state(), 1.0)
    assert rh.command(1.0)[2].reason == 'no_goal'
    rh.set_goal((3.0, 0.0), 1.0)
    assert rh.command(1.0)[2].reason == 'no_cloud'
    assert rh.cycle(1.0).status.reason == 'no_cloud'
    rh.on_cloud(grid_cloud(terrain_grid, (0.0, 0.0)), 1.0)
    assert rh.cycle(1.0).planned
    rh.on_odom(robot.state(), 3.4)
    v, omega, status = rh.command(3.4)  # newest cloud 2.4 s old
    assert (v, omega, status.reason) == (0.0, 0.0, 'no_cloud')
    rh.on_cloud(grid_cloud(terrain_grid, (0.0, 0.0)), 3.4)
    assert rh.cycle(3.4).planned and rh.command(3.5)[2].reason == 'ok'


def test_low_coverage_stops_and_local_goal_stays_on_observed_ground(terrain_grid):
    rh = make_rh()
    robot = Robot(terrain_grid, 0.0, 0.0)
    rh.on_odom(robot.state(), 1.0)
    rh.set_goal((6.0, 0.0), 1.0)
    rh.on_cloud(grid_cloud(terrain_grid, (0.0, 0.0), radius=1.5), 1.0)
    report = rh.cycle(1.0)
    assert report.status.reason == 'low_coverage' and not report.planned
    assert rh.command(1.0)[:2] == (0.0, 0.0)
    # Observed only in a half disc behind x = 2.5 m: the local goal is pulled back.
    cloud = grid_cloud(terrain_grid, (0.0, 0.0))
    rh.on_cloud(cloud[cloud[:, 0] < 2.5], 1.1)
    rh.on_odom(robot.state(), 1.1)
    report = rh.cycle(1.1)
    assert report.planned and not report.is_final
    assert 1.0 < report.local_goal[0] < 3.5 and abs(report.local_goal[1]) <= 0.25
    assert rh.command(1.2)[2].reason == 'ok'


def test_local_goal_avoids_steep_ground():
    xs = np.arange(-12.0, 12.0, 0.1)
    gx, gy = np.meshgrid(xs, xs)
    bump = 0.6 * np.exp(-((gx + 1.0) ** 2 + gy ** 2) / (2 * 0.8 ** 2))  # up to 24 deg
    cloud = np.column_stack([gx.ravel(), gy.ravel(), bump.ravel()])
    rh = make_rh()
    rh.on_odom(State(-5.0, 0.0), 1.0)
    rh.on_cloud(cloud, 1.0)
    rh.set_goal((5.0, 0.0), 1.0)
    report = rh.cycle(1.0)
    assert report.planned and not report.is_final
    x, y = report.local_goal
    assert x > -1.5 and abs(y) > 1.0  # beside the bump, not on its flank
    _, dzdx, dzdy = height_and_gradient(report.terrain, x, y)
    assert math.degrees(math.atan(math.hypot(dzdx, dzdy))) <= 12.0
    rh.set_goal((-1.0, 0.0), 1.0)  # the goal on the bump's top is flat: fine
    assert rh.cycle(1.0).is_final
    rh.set_goal((-1.6, 0.0), 1.0)  # on its flank: refused
    report = rh.cycle(1.0)
    assert report.status.reason == 'unsafe' and 'slope' in report.status.message


@pytest.mark.parametrize('error, reason', [
    (PlanningError('goal outside the planning bounds'), 'infeasible'),
    (ProjectionError('projection QP failed'), 'infeasible'),
    (RuntimeError('solver blew up'), 'planner_error'),
])
def test_planner_exceptions_stop_and_recover(terrain_grid, error, reason):
    rh, robot, planner = started(terrain_grid)
    assert rh.command(10.5)[2].reason == 'ok'
    planner.fail = error
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((9.0, 0.0), 11.0)  # a new goal forces a re-plan
    report = rh.cycle(11.0)
    assert report.status.reason == reason and str(error) in report.status.message
    assert rh.command(11.0) == (0.0, 0.0, report.status)
    planner.fail = None
    report = rh.cycle(11.05)
    assert report.planned and planner.warms[-1] is None  # no warm start from a failure
    assert rh.command(11.1)[2].reason == 'ok'


@pytest.mark.parametrize('override, reason, words', [
    ({'pos': np.full((100, 2), np.nan)}, 'planner_error', 'diverged'),
    ({'ok': False}, 'infeasible', 'no feasible'),
    ({'theta': np.full((100, 4), math.radians(5.0))}, 'unsafe', 'tip-over margin 5.0'),
    ({'poses': SimpleNamespace(z=np.zeros(100), roll=np.zeros(100), pitch=np.zeros(100),
                               residual=np.full(100, 0.2))}, 'unsafe', 'residual 20.0 cm'),
])
def test_bad_plans_are_rejected_and_stop(terrain_grid, override, reason, words):
    rh, robot, planner = started(terrain_grid)
    rh.command(10.5)
    planner.override = override
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((-4.0, 0.0), 11.0)  # a new goal forces a re-plan
    report = rh.cycle(11.0)
    assert report.status.reason == reason and words in report.status.message
    assert not report.planned and rh.command(11.0)[:2] == (0.0, 0.0)
    planner.override = {}
    assert rh.cycle(11.1).planned and rh.command(11.2)[2].reason == 'ok'


def test_unsafe_only_counts_within_the_safety_horizon(terrain_grid):
    rh, robot, planner = started(terrain_grid, safety_horizon_s=5.0)
    theta = np.full((100, 4), 0.6)
    theta[50:] = math.radians(2.0)  # beyond 10 s
    planner.override = {'theta': theta}
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((9.0, 0.0), 11.0)  # not reachable in the patch: a local goal, not final
    report = rh.cycle(11.0)
    assert report.planned and not report.is_final and report.min_tipover_deg > 30.0
    rh.set_goal((3.0, 0.0), 11.0)  # a final plan is checked to its end
    assert rh.cycle(11.0).status.reason == 'unsafe'


def test_replan_continues_from_the_reference_state(terrain_grid):
    rh, robot, planner = started(terrain_grid, replan_lead_s=0.4, replan_remaining_s=100.0)
    rh.set_goal((9.0, 0.0), 10.0)
    first = rh.cycle(10.0)
    assert first.planned and not first.is_final
    now = 10.0
    while now < 14.0:
        v, omega, status = rh.command(now)
        assert status.reason == 'ok'
        robot.step(v, omega, 0.05)
        now += 0.05
        feed(rh, terrain_grid, robot, now)
    second = rh.cycle(now)
    assert second.planned and second.start_time == pytest.approx(now + 0.4)
    tau = second.start_time - first.start_time
    expected_pos = [np.interp(tau, first.result.times, first.result.pos[:, i]) for i in (0, 1)]
    expected_vel = [np.interp(tau, first.result.times, first.result.vel[:, i]) for i in (0, 1)]
    problem = planner.problems[-1]
    assert problem.start_pos == pytest.approx(expected_pos, abs=2e-3)
    assert problem.start_vel == pytest.approx(expected_vel, abs=2e-3)
    assert np.hypot(*problem.start_vel) > 0.1
    assert planner.warms[-1] is first.result
    # The new plan takes over at its start time, not before.
    rh.on_odom(robot.state(), now + 0.2)
    rh.command(now + 0.2)
    assert rh._reference.start_time == first.start_time
    rh.command(now + 0.4)
    assert rh._reference.start_time == second.start_time


def test_lead_follows_recent_replan_latencies(terrain_grid):
    clock = FakeClock()
    planner = KinematicPlanner()
    planner.clock, planner.delay = clock, 0.8
    config = RecedingHorizonConfig(replan_lead_s=0.3, replan_remaining_s=100.0)
    rh = RecedingHorizonPlanner(planner, VEHICLE, config, clock=clock)
    feed(rh, terrain_grid, Robot(terrain_grid, 0.0, 0.0), 10.0)
    rh.set_goal((9.0, 0.0), 10.0)
    assert rh.cycle(10.0).start_time == 10.0  # from odometry: no lead
    rh.command(10.0)
    report = rh.cycle(10.05)
    assert report.latency_s == pytest.approx(0.8)
    assert report.start_time == pytest.approx(10.85)
    planner.delay = 0.1
    starts = []
    for now in (10.1, 10.15, 10.2):
        rh.command(now)
        starts.append(rh.cycle(now).start_time - now)
    assert starts == pytest.approx([0.8, 0.8, 0.45])  # medians of the recent latencies


def test_a_plan_to_a_local_goal_is_kept_until_its_end_nears(terrain_grid):
    rh, robot, planner = started(terrain_grid)
    rh.set_goal((9.0, 0.0), 10.0)
    first = rh.cycle(10.0)  # from the first plan's reference: it starts 0.3 s later
    assert first.planned and not first.is_final and first.start_time == pytest.approx(10.3)
    now, count = 10.0, len(planner.problems)
    while now < 20.1:
        v, omega, _ = rh.command(now)
        robot.step(v, omega, 0.05)
        now += 0.05
        feed(rh, terrain_grid, robot, now)
        if round(now / 0.05) % 20 == 0:
            report = rh.cycle(now)
            assert not report.planned and report.status.reason == 'ok'
            assert 'following' in report.status.message
    assert len(planner.problems) == count
    report = rh.cycle(now + 0.1)  # less than 10 s of the 19.8 s plan left
    assert report.planned and len(planner.problems) == count + 1


def test_far_from_the_reference_plans_from_odometry(terrain_grid):
    rh, robot, planner = started(terrain_grid)
    rh.set_goal((9.0, 0.0), 10.0)
    rh.cycle(10.0)
    rh.command(10.0)
    pushed = replace(robot.state(), y=1.0, vx=0.2, vy=-0.1)
    rh.on_odom(pushed, 11.0)
    report = rh.cycle(11.0)
    assert report.planned and report.start_time == 11.0
    assert planner.problems[-1].start_pos == (0.0, 1.0)
    assert planner.problems[-1].start_vel == pytest.approx((0.2, -0.1))


def test_reached_latches_until_a_new_goal(terrain_grid):
    rh, robot, _ = started(terrain_grid)
    rh.on_odom(replace(robot.state(), x=3.9), 11.0)
    assert rh.command(11.0)[:2] == (0.0, 0.0)
    assert rh.cycle(11.0).status.reason == 'reached'
    rh.on_odom(replace(robot.state(), x=3.0), 11.1)
    assert rh.command(11.1)[2].reason == 'reached'
    rh.set_goal((4.0, 0.0), 11.1)  # the reached goal sent again: the robot goes back to it
    rh.on_cloud(grid_cloud(terrain_grid, (3.0, 0.0)), 11.1)
    assert rh.cycle(11.1).planned and rh.command(11.2)[2].reason == 'ok'
    rh.set_goal((0.0, 0.0), 11.2)
    assert rh.cycle(11.2).planned and rh.command(11.3)[2].reason == 'ok'


def test_a_moved_goal_replans_from_the_reference_without_stopping(terrain_grid):
    rh, robot, planner = started(terrain_grid)
    assert rh.command(10.5)[2].reason == 'ok'
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((4.0, 0.5), 11.0)
    assert rh.command(11.0)[2].reason == 'ok'  # still driving the old plan
    report = rh.cycle(11.0)
    assert report.planned and report.start_time > 11.0  # from the reference, ahead
    assert planner.problems[-1].goal_pos == (4.0, 0.5)


def test_goal_change_during_planning_discards_the_plan(terrain_grid):
    rh, robot, planner = started(terrain_grid)

    class Interrupting(KinematicPlanner):
        def plan(self, terrain, problem, warm=None):
            rh.set_goal((-3.0, 0.0), 11.0)
            return super().plan(terrain, problem, warm)

    rh.planner = Interrupting()
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((3.0, 2.0), 11.0)
    report = rh.cycle(11.0)
    assert not report.planned
    rh.planner = planner
    assert rh.cycle(11.0).planned and planner.problems[-1].goal_pos == (-3.0, 0.0)


def test_pose_history_and_sensor_transform():
    history = PoseHistory(size=10)
    assert history.nearest(0.0, 1.0) is None and history.latest() is None
    for k in range(20):
        history.add(State(float(k), 0.0, yaw=0.1 * k), 0.1 * k)
    assert history.nearest(1.44, 0.1).x == 14.0 and history.latest().x == 19.0
    assert history.nearest(0.5, 0.1) is None  # older than the history
    assert history.nearest(5.0, 0.1) is None
    history.add(State(-1.0, 0.0), 0.0)  # clock reset
    assert history.nearest(1.9, 10.0).x == -1.0
    base = State(1.0, 2.0, 0.5, yaw=math.pi / 2)
    mount = Extrinsics((0.1, 0.0, 0.4), (0.0, 0.0, 0.0))
    out = sensor_to_odom(np.array([[1.0, 0.0, -0.9]]), mount, base)
    np.testing.assert_allclose(out, [[1.0, 3.1, 0.0]], atol=1e-12)


def test_footprint_lies_under_the_wheels():
    state = State(2.0, -1.0, 1.0 + VEHICLE.base_link_height, yaw=0.7)
    points = footprint_points(state, VEHICLE, 0.1)
    np.testing.assert_allclose(points[:, 2], 1.0, atol=1e-12)
    reach = np.hypot(points[:, 0] - 2.0, points[:, 1] + 1.0)
    assert reach.max() <= math.hypot(VEHICLE.half_length + VEHICLE.wheel_radius,
                                     VEHICLE.half_width) + 1e-9
    assert len(points) > 50


def test_coverage_grid_fractions():
    xs = np.arange(-5.0, 5.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    half = points[points[:, 0] < 0.0]
    grid = CoverageGrid(half, (0.0, 0.0), 4.0, 0.5)
    assert grid.patch_fraction == pytest.approx(0.5, abs=0.05)
    assert grid.fraction((-2.0, 0.0), 1.0) == 1.0
    assert grid.fraction((2.0, 0.0), 1.0) == 0.0
    assert grid.fraction((20.0, 0.0), 1.0) == 0.0
    assert CoverageGrid(points[:0], (0.0, 0.0), 4.0, 0.5).patch_fraction == 0.0


def test_config_is_validated():
    with pytest.raises(ValueError, match='odom_timeout_s'):
        RecedingHorizonConfig(odom_timeout_s=0.0)
    with pytest.raises(ValueError, match='min_goal_coverage'):
        RecedingHorizonConfig(min_goal_coverage=1.5)
    with pytest.raises(ValueError, match='patch_margin'):
        RecedingHorizonConfig(patch_margin=7.0)
    with pytest.raises(ValueError, match='goal'):
        make_rh().set_goal((math.nan, 0.0), 0.0)


def test_warm_up_runs_the_three_kinds_of_replan():
    """From rest to a local goal, warm-started from the plan's reference, to the goal."""
    planner = KinematicPlanner()
    report = warm_up(planner, VEHICLE)
    assert report.planned and report.is_final
    first, second, third = planner.problems
    assert planner.warms[0] is None and planner.warms[1] is not None
    assert first.start_vel == (0.0, 0.0) and np.hypot(*second.start_vel) > 0.1
    assert np.hypot(*np.subtract(third.goal_pos, third.start_pos)) < 2.5


def test_warm_up_when_every_cycle_replans():
    """replan_remaining_s beyond the horizon: the warm replan comes 0.5 s after the first."""
    planner = KinematicPlanner()
    config = RecedingHorizonConfig(replan_remaining_s=30.0)
    assert warm_up(planner, VEHICLE, config).is_final
    assert planner.warms[1] is not None


def test_warm_up_that_cannot_plan_says_why():
    planner = KinematicPlanner()
    planner.override = {'theta': np.full((100, 4), 0.01)}
    with pytest.raises(RuntimeError, match='warm-up: no plan .*tip-over margin'):
        warm_up(planner, VEHICLE)
