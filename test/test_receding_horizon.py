"""Receding-horizon navigation without ROS: synthetic clouds, a kinematic robot, safety stops."""

from dataclasses import dataclass, replace
import math
from types import SimpleNamespace

import numpy as np
import pytest

from uneven_planner.core import trajectory
from uneven_planner.core.planner import transform_xi, WORLD
from uneven_planner.core.planner_gd import packed, timing
from uneven_planner.core.planning_problem import PlanningError
from uneven_planner.core.projection import ProjectionError, Projector
from uneven_planner.core.terrain import height
from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.coverage import CoverageGrid
from uneven_planner.nav.goal_heading import heading_error
from uneven_planner.nav.horizon_config import RecedingHorizonConfig
from uneven_planner.nav.pose_history import footprint_points, PoseHistory, sensor_to_odom
from uneven_planner.nav.receding_horizon import RecedingHorizonPlanner
from uneven_planner.nav.transforms import Extrinsics
from uneven_planner.nav.warm_up import warm_up
from uneven_planner.sim.terrains import make_terrain

VEHICLE = Vehicle()


@dataclass(frozen=True)
class State:
    """The OdomState fields the receding-horizon planner reads."""

    x: float
    y: float
    z: float = 0.14493  # base_link over level ground at height 0 (VEHICLE.base_link_height)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    vx: float = 0.0
    vy: float = 0.0


class KinematicPlanner:
    """Test double of the planner facade: the minimum-acceleration trajectory, projected.

    Real boundary conditions, horizon and region (OSQP, in the query's frame), heights from
    the fitted terrain, flat attitude; ``override`` replaces result fields and ``fail``
    raises, to provoke each safety case; ``recheck`` replaces the margins of a re-checked
    plan and ``rest(x, y, yaw)`` the at-rest judgement.
    """

    def __init__(self, num_steps: int = 100, dt: float = 0.2) -> None:
        self.basis = trajectory.make_basis(num_steps, dt)
        self.projector = Projector(self.basis)
        self.problems = []
        self.frames = []
        self.warms = []
        self.override = {}
        self.recheck = None
        self.rest = None
        self.fail = None
        self.clock = None  # a FakeClock that plan() advances by ``delay``
        self.delay = 0.0

    def plan(self, terrain, problem, warm=None, frame=None):
        self.problems.append(problem)
        self.frames.append(frame)
        self.warms.append(warm)
        if self.clock is not None:
            self.clock.t += self.delay
        if self.fail is not None:
            raise self.fail
        scale, _ = timing(self.basis, problem)
        start, vel, acc, goal = packed(problem, scale)
        b_eq = trajectory.boundary_constraints(self.basis, start, vel, acc, goal)[1]
        guess = trajectory.initial_guess(self.basis, start, vel, acc, goal)
        xi = self.projector.project(guess, b_eq, problem.lower_xy, problem.upper_xy)
        xi = transform_xi(xi, frame, WORLD)
        pos, vel, acc = (np.asarray(a) for a in trajectory.evaluate(self.basis, xi, scale))
        k = self.basis.num_steps
        yaw = np.asarray(trajectory.robust_heading(vel))
        poses = flat_poses(terrain, pos, yaw)
        fields = {'times': np.asarray(self.basis.times) / scale, 'pos': pos, 'vel': vel,
                  'acc': acc, 'yaw': yaw,
                  'poses': poses, 'theta': np.full((k, 4), 0.6), 'ok': True, 'xi': xi,
                  'problem': problem, 'frame': WORLD}
        fields.update(self.override)
        return SimpleNamespace(**fields)

    def evaluate(self, terrain, result):
        theta = result.theta if self.recheck is None else self.recheck
        return SimpleNamespace(theta=theta, pose=result.poses)

    def prepare(self, terrain):
        return terrain

    def compile_ahead(self):
        pass  # nothing compiles

    def at_rest(self, terrain, x, y, yaw):
        x, y, yaw = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, yaw)))
        if self.rest is not None:
            margin, residual = self.rest(x, y, yaw)
        else:
            margin, residual = np.full(np.shape(x), 40.0), np.zeros(np.shape(x))
        return margin, residual, flat_poses(terrain, np.column_stack([x, y]), yaw)


def flat_poses(terrain, pos, yaw):
    """Level poses on the terrain's height under each position, wheels on that plane."""
    k = len(pos)
    ground = np.asarray(height(terrain, pos[:, 0], pos[:, 1]))
    wheels = VEHICLE.wheel_centers()[:, :2]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    contacts = np.stack([pos[:, :1] + c * wheels[:, 0] - s * wheels[:, 1],
                         pos[:, 1:] + s * wheels[:, 0] + c * wheels[:, 1],
                         np.repeat(ground[:, None], 4, axis=1)], -1)
    return SimpleNamespace(z=ground + VEHICLE.base_link_height, roll=np.zeros(k),
                           pitch=np.zeros(k), residual=np.zeros(k), contacts=contacts)


def world_goal(planner, index=-1):
    """The goal of the planner's ``index``-th query in odom."""
    problem, frame = planner.problems[index], planner.frames[index]
    c, s = math.cos(frame[2]), math.sin(frame[2])
    gx, gy = problem.goal_pos
    return (frame[0] + c * gx - s * gy, frame[1] + s * gx + c * gy)


def world_start(planner, index=-1):
    """The start position and velocity of the planner's ``index``-th query in odom."""
    problem, frame = planner.problems[index], planner.frames[index]
    c, s = math.cos(frame[2]), math.sin(frame[2])
    px, py = problem.start_pos
    vx, vy = problem.start_vel
    return ((frame[0] + c * px - s * py, frame[1] + s * px + c * py),
            (c * vx - s * vy, s * vx + c * vy))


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
    # The stand-in's poses are level: on a slope their belly would be in the hill, so the
    # clearance gate is off unless a test turns it on (on level ground, where they are true).
    config.setdefault('min_body_clearance_m', 0.0)
    return RecedingHorizonPlanner(planner or KinematicPlanner(), VEHICLE,
                                  RecedingHorizonConfig(**config),
                                  clock=lambda: 1e-3 * next(ticks))


def feed(rh, grid, robot, now):
    state = robot.state()
    rh.on_odom(state, now)
    rh.on_cloud(grid_cloud(grid, (state.x, state.y)), now)


def drive(rh, grid, robot, goal, limit_s=120.0, yaw=None):
    """Close the loop in simulated time; return the cycle reports, stopping once reached."""
    rh.set_goal(goal, 0.0, yaw=yaw)
    dt, now, reports = 0.05, 0.0, []
    while now < limit_s:
        if round(now / dt) % 10 == 0:  # clouds at 2 Hz
            feed(rh, grid, robot, now)
        else:
            rh.on_odom(robot.state(), now)
        if round(now / dt) % 10 == 0:  # re-plan every 0.5 s
            reports.append(rh.cycle(now))
        v, omega, status = rh.command(now)
        if status.reason == 'reached':
            break
        assert status.reason in ('ok', 'planning'), (now, status)
        robot.step(v, omega, dt)
        now += dt
    assert math.hypot(robot.x - goal[0], robot.y - goal[1]) <= 0.3, (now, reports[-1])
    # Reached: the robot brakes to rest at brake_decel, no faster (an ordinary stop).
    speeds = [abs(rh.command(now + k * dt)[0]) for k in range(1, 21)]
    assert speeds[-1] == 0.0 and all(b <= a for a, b in zip(speeds, speeds[1:])), speeds
    assert all(a - b <= rh.config.brake_decel * dt + BRAKE_SNAP
               for a, b in zip(speeds, speeds[1:]))
    return reports


BRAKE_SNAP = 0.05  # m/s: a braking command this slow becomes zero (nav.braking)


def assert_brakes(rh, now, dt=0.05):
    """Assert the commands from ``now`` ramp down at brake_decel to rest, not faster."""
    speeds = [abs(rh.command(now + k * dt)[0]) for k in range(0, 41)]
    assert speeds[-1] == 0.0, speeds
    for a, b in zip(speeds, speeds[1:]):
        assert b <= a and a - b <= rh.config.brake_decel * dt + BRAKE_SNAP, speeds
    return speeds


def test_drives_to_a_far_goal_through_local_goals_and_stops(terrain_grid):
    planner = KinematicPlanner()
    rh = make_rh(planner)
    reports = drive(rh, terrain_grid, Robot(terrain_grid, -5.0, -1.0, yaw=0.3), (5.0, 1.0))
    planned = [r for r in reports if r.planned]
    local = [r for r in planned if not r.is_final]
    assert len(local) >= 2 and planned[-1].is_final
    assert len(planner.problems) == len(planned)  # every cycle re-plans
    for index, (report, problem) in enumerate(zip(planned, planner.problems)):
        if report.is_final:
            continue  # local goals lie in the planner's region, on observed ground
        assert world_goal(planner, index) == pytest.approx(report.local_goal)
        assert all(problem.lower_xy[i] <= problem.goal_pos[i] <= problem.upper_xy[i]
                   for i in range(2))
        assert report.coverage > 0.9
        # The horizon follows the distance at the nominal speed: no plan lingers.
        assert report.horizon_s < 12.0
    assert all(w is not None for w in planner.warms[1:len(local)])  # warm-started re-plans
    stats = rh.latency_ms()
    assert rh.replans == len(planned) and 0.0 < stats['p50'] <= stats['p95'] <= stats['max']


@pytest.mark.slow
def test_real_planner_closes_the_loop_on_hills(terrain_grid):
    from uneven_planner.core.planner import Planner, PlannerConfig
    from uneven_planner.core import program_cache
    planner = Planner(PlannerConfig(), VEHICLE)
    assert warm_up(planner, VEHICLE).is_final
    warmed = dict(program_cache.counts)
    # Latencies are wall time, the loop's clock is simulated: no lead from them here.
    rh = RecedingHorizonPlanner(planner, VEHICLE, clock=lambda: 0.0)
    # Facing 90 deg off the way and asked for a heading at the goal: both turns in place are
    # swept, and nothing the run does is traced or loaded after the warm-up (a trace on the
    # planning thread would stall the command timer through the GIL).
    robot = Robot(terrain_grid, -5.0, -1.0, yaw=0.2 + math.pi / 2)
    reports = drive(rh, terrain_grid, robot, (5.0, 1.0), yaw=-math.pi / 2)
    assert program_cache.counts == warmed, (program_cache.counts, warmed)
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


def test_local_goal_avoids_ground_unsafe_at_rest_and_an_unsafe_goal_ends_there():
    xs = np.arange(-12.0, 12.0, 0.1)
    gx, gy = np.meshgrid(xs, xs)
    cloud = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    planner = KinematicPlanner()

    def rest(x, y, yaw):  # a disc of radius 1.2 m around (-1, 0) cannot be stood on
        unsafe = np.hypot(np.asarray(x) + 1.0, np.asarray(y)) < 1.2
        return np.where(unsafe, 4.0, 40.0), np.zeros(np.shape(x))

    planner.rest = rest
    rh = make_rh(planner)
    rh.on_odom(State(-5.0, 0.0), 1.0)
    rh.on_cloud(cloud, 1.0)
    rh.set_goal((5.0, 0.0), 1.0)
    report = rh.cycle(1.0)
    assert report.planned and not report.is_final
    x, y = report.local_goal
    assert np.hypot(x + 1.0, y) >= 1.2 and x > -3.0  # towards the goal, not in the disc
    rh.set_goal((-1.0, 0.5), 1.0)  # an observed goal it cannot stand on
    report = rh.cycle(1.0)
    assert report.planned and 'the goal is unsafe' in report.status.message
    x, y = report.local_goal
    assert 1.2 <= np.hypot(x + 1.0, y) <= 1.9  # the closest safe point
    rh.on_odom(State(x, y), 1.5)  # there: nothing safe is closer
    rh.on_cloud(cloud, 1.5)
    rh.halt(rh.last_report.status)  # the plan is done
    report = rh.cycle(1.5)
    assert report.status.reason == 'goal_unsafe' and 'tip-over margin 4.0' in report.status.message
    assert rh.outcome.reason == 'goal_unsafe'
    assert rh.command(1.6)[:2] == (0.0, 0.0) and rh.command(1.6)[2].reason == 'goal_unsafe'
    rh.set_goal((5.0, 0.0), 2.0)  # a new goal starts afresh
    assert rh.outcome is None and rh.cycle(2.0).planned


def _flat_grid():
    return TerrainGrid(np.zeros((241, 241)), 0.1, (-12.0, -12.0))


def test_turns_in_place_onto_the_goal_heading_on_flat_ground():
    grid, planner = _flat_grid(), KinematicPlanner()
    rh = make_rh(planner)
    robot = Robot(grid, -3.0, 0.0)
    reports = drive(rh, grid, robot, (3.0, 0.0), yaw=math.pi / 2)
    assert abs(heading_error(math.pi / 2, robot.yaw)) <= rh.config.yaw_tolerance
    assert any('turning in place' in r.status.message and 'goal heading' in r.status.message
               for r in reports)
    assert rh.outcome.reason == 'reached' and 'heading' in rh.outcome.message
    assert 'not honoured' not in rh.outcome.message
    # The same goal without a heading: reached on arrival, facing the way it came.
    robot = Robot(grid, -3.0, 0.0)
    rh = make_rh(KinematicPlanner())
    drive(rh, grid, robot, (3.0, 0.0))
    assert abs(robot.yaw) < 0.3 and rh.outcome.message == 'goal reached'


def test_a_goal_heading_the_ground_refuses_is_reached_in_position_saying_why():
    grid, planner = _flat_grid(), KinematicPlanner()

    def rest(x, y, yaw):  # only headings within 0.6 rad of +x stand safely at rest
        unsafe = np.abs(np.asarray(yaw)) > 0.6
        return np.where(unsafe, 5.0, 40.0), np.zeros(np.shape(x))

    planner.rest = rest
    rh = make_rh(planner)
    robot = Robot(grid, -3.0, 0.0)
    reports = drive(rh, grid, robot, (3.0, 0.0), yaw=math.pi / 2)
    assert abs(robot.yaw) < 0.3  # it never turned
    message = rh.outcome.message
    assert rh.outcome.reason == 'reached' and 'reached in position' in message, message
    assert 'tip-over margin 5.0 deg turning in place 90 deg onto the goal heading' in message
    assert reports[-1].status == rh.outcome  # the cycle that refused the turn says so


def _to_the_turn(rh, grid, robot, goal, yaw):
    """Drive to ``goal`` until the turn onto ``yaw`` is commanded; return the time."""
    rh.set_goal(goal, 0.0, yaw=yaw)
    dt, now = 0.05, 0.0
    while now < 60.0:
        feed(rh, grid, robot, now)
        if round(now / dt) % 10 == 0:
            rh.cycle(now)
        v, omega, status = rh.command(now)
        if 'onto the goal heading' in status.message:
            return now
        robot.step(v, omega, dt)
        now += dt
    raise AssertionError(status)


def test_the_turn_onto_the_heading_brakes_without_fresh_checks_and_ends_if_it_stalls():
    grid = _flat_grid()
    rh = make_rh(KinematicPlanner(), stuck_time_s=3.0)
    robot = Robot(grid, -3.0, 0.0)
    now = _to_the_turn(rh, grid, robot, (3.0, 0.0), math.pi / 2)
    assert rh.command(now + 0.05)[1] > 0.0  # turning left, in place
    # No planning cycle for longer than max_check_age_s: the turn is not commanded.
    late = now + rh.config.max_check_age_s + 0.1
    robot.yaw = 0.0
    feed(rh, grid, robot, late)
    assert rh.command(late)[2].reason == 'stale_check'
    # Wheels that spin in place (the yaw never changes): reached in position after 3 s.
    t, status = late, None
    while t < late + 5.0 and rh.outcome is None:
        t += 0.5
        feed(rh, grid, robot, t)
        status = rh.cycle(t).status
    assert rh.outcome is not None and status == rh.outcome, status
    assert 'not honoured: the turn onto it did not end within 3 s' in rh.outcome.message


def _standing_still(terrain_grid, planner, until, refusal=None, **settings):
    """Plan once towards (9, 0), then cycle every 0.5 s to ``until`` with the robot never moving.

    With ``refusal`` every new plan after the first raises it. Returns (rh, reasons).
    """
    rh = make_rh(planner, **settings)
    robot = Robot(terrain_grid, 0.0, 0.0)
    feed(rh, terrain_grid, robot, 10.0)
    rh.set_goal((9.0, 0.0), 10.0)
    assert rh.cycle(10.0).planned
    planner.fail = refusal
    now, reasons = 10.0, []
    while now < until and rh.outcome is None:  # the wheels spin: the robot never moves
        now += 0.5
        feed(rh, terrain_grid, robot, now)
        reasons.append(rh.cycle(now).status.reason)
        rh.command(now)
    return rh, reasons


def test_no_progress_backs_off_then_ends_the_goal(terrain_grid):
    planner = KinematicPlanner()
    rh, reasons = _standing_still(terrain_grid, planner, 30.0, stuck_time_s=3.0, recoveries=1)
    assert 'recovering' in reasons
    back = [i for i, p in enumerate(planner.problems)
            if world_goal(planner, i)[0] < world_start(planner, i)[0][0] - 0.5]
    assert back and planner.problems[back[0]].start_yaw == 0.0  # reversing, facing +x
    assert reasons[-1] == 'stuck' and rh.outcome.reason == 'stuck'
    assert 'no progress' in rh.outcome.message


def test_a_stall_while_new_plans_are_refused_ends_unreachable_with_the_refusal(terrain_grid):
    # The first plan is followed; then every new plan is refused and the robot stands still
    # (the followed plan still passes): the verdict names the refusals, not 'stuck'.
    rh, _ = _standing_still(terrain_grid, KinematicPlanner(), 20.0,
                            PlanningError('goal outside the planning bounds'),
                            stuck_time_s=3.0, recoveries=0)
    assert rh.outcome.reason == 'unreachable', rh.outcome.message
    assert 'new plans refused' in rh.outcome.message
    assert 'infeasible: goal outside the planning bounds' in rh.outcome.message


def test_an_unobserved_goal_ends_unreachable(terrain_grid):
    rh = make_rh(stuck_time_s=2.0, recoveries=0)
    robot = Robot(terrain_grid, 0.0, 0.0)
    cloud = grid_cloud(terrain_grid, (0.0, 0.0))
    rh.on_odom(robot.state(), 1.0)
    rh.on_cloud(cloud[cloud[:, 0] < 0.0], 1.0)  # nothing seen towards the goal
    rh.set_goal((4.0, 0.0), 1.0)
    reasons = []
    for now in np.arange(1.0, 5.0, 0.5):
        rh.on_odom(robot.state(), now)
        rh.on_cloud(cloud[cloud[:, 0] < 0.0], now)
        reasons.append(rh.cycle(now).status.reason)
    assert reasons[0] == 'low_coverage' and reasons[-1] == 'unreachable'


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
    theta[70:] = math.radians(2.0)  # beyond 5 s
    planner.override = {'theta': theta}
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((9.0, 0.0), 11.0)  # not reachable in the patch: a local goal, not final
    report = rh.cycle(11.0)
    assert report.planned and not report.is_final and report.min_tipover_deg > 30.0
    rh.set_goal((3.0, 0.0), 11.0)  # a final plan is checked to its end
    assert rh.cycle(11.0).status.reason == 'unsafe'


def test_replan_continues_from_the_reference_state(terrain_grid):
    rh, robot, planner = started(terrain_grid, replan_lead_s=0.4, max_check_age_s=5.0)
    rh.set_goal((9.0, 0.0), 10.0)
    first = rh.cycle(10.0)
    assert first.planned and not first.is_final
    now = 10.0
    while now < 12.0:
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
    start_pos, start_vel = world_start(planner)
    assert start_pos == pytest.approx(expected_pos, abs=2e-3)
    assert start_vel == pytest.approx(expected_vel, abs=2e-3)
    assert np.hypot(*start_vel) > 0.1
    assert planner.problems[-1].start_yaw is not None  # moving: the body's heading
    assert planner.warms[-1] is first.result
    # The new plan takes over at its start time, not before.
    rh.on_odom(robot.state(), now + 0.2)
    rh.command(now + 0.2)
    assert rh._follower.reference.start_time == first.start_time
    rh.command(now + 0.4)
    assert rh._follower.reference.start_time == second.start_time


def test_lead_follows_recent_replan_latencies(terrain_grid):
    clock = FakeClock()
    planner = KinematicPlanner()
    planner.clock, planner.delay = clock, 0.8
    config = RecedingHorizonConfig(replan_lead_s=0.3)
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


def test_every_cycle_replans_and_the_followed_plan_is_rechecked(terrain_grid):
    rh, robot, planner = started(terrain_grid)
    rh.set_goal((9.0, 0.0), 10.0)
    assert rh.cycle(10.0).planned
    now, count = 10.0, len(planner.problems)
    for _ in range(4):
        v, omega, _ = rh.command(now)
        robot.step(v, omega, 0.5)
        now += 0.5
        feed(rh, terrain_grid, robot, now)
        assert rh.cycle(now).planned
    assert len(planner.problems) == count + 4
    # A new plan that fails its checks leaves the followed one, which still passes.
    rh.command(now)
    planner.override = {'ok': False}
    report = rh.cycle(now)
    assert report.status.reason == 'ok' and 'kept the followed plan' in report.status.message
    assert report.kept_min_tipover_deg == pytest.approx(math.degrees(0.6))
    assert rh.command(now + 0.05)[2].reason == 'ok'
    # The newest fit says the followed plan is unsafe too: stop.
    planner.recheck = np.full((100, 4), math.radians(3.0))
    report = rh.cycle(now + 0.1)
    assert report.status.reason == 'unsafe' and 'newest terrain' in report.status.message
    assert assert_brakes(rh, now + 0.15)[0] > 0.3  # an ordinary stop brakes from speed
    # A new plan that passes replaces a followed plan that no longer does.
    planner.override = {}
    assert rh.cycle(now + 0.2).planned


def test_far_from_the_reference_plans_from_odometry(terrain_grid):
    rh, robot, planner = started(terrain_grid)
    rh.set_goal((9.0, 0.0), 10.0)
    rh.cycle(10.0)
    rh.command(10.0)
    pushed = replace(robot.state(), y=1.0, vx=0.2, vy=-0.1)
    rh.on_odom(pushed, 11.0)
    report = rh.cycle(11.0)
    assert report.planned and report.start_time == 11.0
    start_pos, start_vel = world_start(planner)
    assert start_pos == pytest.approx((0.0, 1.0))
    assert start_vel == pytest.approx((0.2, -0.1))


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
    assert report.local_goal == pytest.approx((4.0, 0.5))


def test_goal_change_during_planning_discards_the_plan(terrain_grid):
    rh, robot, planner = started(terrain_grid)

    class Interrupting(KinematicPlanner):
        def plan(self, terrain, problem, warm=None, frame=None):
            rh.set_goal((-3.0, 0.0), 11.0)
            return super().plan(terrain, problem, warm, frame)

    rh.planner = Interrupting()
    rh.on_odom(robot.state(), 11.0)
    rh.set_goal((3.0, 2.0), 11.0)
    report = rh.cycle(11.0)
    assert not report.planned
    rh.planner = planner
    report = rh.cycle(11.0)
    assert report.planned and report.local_goal == pytest.approx((-3.0, 0.0))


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


def test_warm_up_that_cannot_plan_says_why():
    planner = KinematicPlanner()
    planner.override = {'theta': np.full((100, 4), 0.01)}
    with pytest.raises(RuntimeError, match='warm-up: no plan .*tip-over margin'):
        warm_up(planner, VEHICLE)


def test_a_wall_the_fit_smooths_over_is_refused():
    xs = np.arange(-12.0, 12.0, 0.1)
    gx, gy = np.meshgrid(xs, xs)
    step = np.where(np.abs(gx - 1.0) < 0.3, 1.5, 0.0)  # a 1.5 m wall 0.6 m thick at x = 1
    cloud = np.column_stack([gx.ravel(), gy.ravel(), step.ravel()])
    rh = make_rh()
    rh.on_odom(State(-2.0, 0.0), 1.0)
    rh.on_cloud(cloud, 1.0)
    rh.set_goal((3.0, 0.0), 1.0)  # beyond the wall, within reach
    report = rh.cycle(1.0)
    # The fit's margins look fine (the double's), but the model misses the wall.
    assert report.status.reason == 'unsafe' and not report.planned
    assert 'misses the observed ground' in report.status.message
    assert rh.command(1.0)[:2] == (0.0, 0.0)


@pytest.mark.parametrize('check', [True, False])
def test_a_plan_over_a_hidden_drop_is_refused(check):
    # A pit's near wall the LiDAR never hit although the robot drove towards it, beside its
    # far wall's returns a metre down; the misfit check is off, so only occlusion stops it.
    xs = np.arange(-12.0, 12.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    hole = (gx > -1.6) & (gx < 0.6) & (np.abs(gy) < 1.6)
    low = np.where((gx >= 0.6) & (gx < 1.2) & (np.abs(gy) < 1.6), -1.0, 0.0)
    cloud = np.column_stack([gx[~hole], gy[~hole], low[~hole]])
    rh = make_rh(max_misfit_m=5.0, hidden_drop_check=check)
    rh.set_goal((3.0, 0.0), 0.0)
    for i, x in enumerate(np.arange(-6.0, -3.1, 0.4)):
        now = 1.0 + 0.5 * i
        rh.on_odom(State(x, 0.0), now)
        rh.on_cloud(cloud, now)
        report = rh.cycle(now)
    if check:
        assert report.status.reason == 'unsafe' and report.hidden_drop_cells > 20
        assert 'hidden drop ahead' in report.status.message
        assert rh.command(now)[:2] == (0.0, 0.0)
    else:
        assert report.hidden_drop_cells == 0
        assert 'hidden drop' not in report.status.message
