"""The safety envelope of the receding-horizon planner, by fault injection, without ROS.

Each test provokes one way the robot could move on a plan nothing checked lately, or keep
moving after it was told to stop: a stalled cycle, a stop or a new goal while a cycle runs,
an emergency stop, a back-off towards a hidden drop or onto unobserved ground, a turn in
place onto ground where the robot cannot stand, braking that would tip it, a drop whose
evidence is lost. A property test interleaves goals, stops, cancels and cycles.
"""

from dataclasses import replace
import math
from types import SimpleNamespace

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from test_receding_horizon import (feed, grid_cloud, KinematicPlanner, make_rh, Robot,
                                   started, State)
from uneven_planner.core.clearance import body_clearance
from uneven_planner.core.stability import static_tip_angle
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.body_clearance import model_heights
from uneven_planner.nav.braking import Brake, braking_margins
from uneven_planner.nav.coverage import model_residual
from uneven_planner.nav.occlusion import ViewHistory
from uneven_planner.sim.terrains import make_terrain

VEHICLE = Vehicle()


@pytest.fixture(scope='module')
def terrain_grid():
    return make_terrain('hills', seed=3, size=30.0, resolution=0.1)


def _driving(grid, **config):
    """Return (rh, robot, planner, now) with the robot driving towards (9, 0) at speed."""
    rh, robot, planner = started(grid, **config)
    rh.set_goal((9.0, 0.0), 10.0)
    now = 10.0
    for _ in range(40):  # 2 s of driving, a cycle every 0.5 s
        if round(now / 0.05) % 10 == 0:
            feed(rh, grid, robot, now)
            rh.cycle(now)
        else:
            rh.on_odom(robot.state(), now)
        v, omega, _ = rh.command(now)
        robot.step(v, omega, 0.05)
        now += 0.05
    assert robot.v > 0.3
    return rh, robot, planner, now


def test_a_stalled_planning_cycle_brakes_to_rest_within_the_check_age(terrain_grid):
    rh, robot, _, now = _driving(terrain_grid)
    last_check = now - 0.05 - (now - 0.05) % 0.5  # the last cycle ran on a 0.5 s tick
    reasons, stopped_at = [], None
    while now < last_check + 5.0:  # the planning thread stalls 5 s; the sensors do not
        if round(now / 0.05) % 10 == 0:
            feed(rh, terrain_grid, robot, now)
        rh.on_odom(robot.state(), now)
        v, omega, status = rh.command(now)
        reasons.append(status.reason)
        robot.step(v, omega, 0.05)
        if stopped_at is None and v == 0.0 and omega == 0.0:
            stopped_at = now
        now += 0.05
    assert 'stale_check' in reasons and reasons[-1] == 'stale_check', reasons
    assert rh.last_report is not None and 'checked' in rh.command(now)[2].message
    # At rest within 1 s of max_check_age_s, braking (not an instant stop).
    assert stopped_at is not None
    assert stopped_at - last_check <= rh.config.max_check_age_s + 1.0
    assert stopped_at - last_check > rh.config.max_check_age_s + 0.1
    assert robot.v == 0.0


class _Interleaving(KinematicPlanner):
    """The planner double, running ``during()`` inside its solve (a concurrent callback)."""

    during = None

    def plan(self, terrain, problem, warm=None, frame=None):
        if self.during is not None:
            self.during()
        return super().plan(terrain, problem, warm, frame)


def test_a_stop_during_a_cycle_is_not_undone_by_it(terrain_grid):
    planner = _Interleaving()
    rh, robot, _ = started(terrain_grid)
    rh.planner = planner
    rh.set_goal((9.0, 0.0), 10.0)
    goal_id = rh.goal_state()[0]
    planner.during = lambda: rh.clear_goal('stopped by the test')
    report = rh.cycle(10.5)
    assert not report.planned
    for k in range(20):
        rh.on_odom(robot.state(), 10.5 + 0.05 * k)
        v, omega, status = rh.command(10.5 + 0.05 * k)
        assert (v, omega) == (0.0, 0.0) and status.reason == 'no_goal'
    # A moved fixed-frame goal computed before the stop is refused, not re-armed.
    assert not rh.set_goal((8.0, 1.0), 11.0, expect=goal_id)
    assert rh.goal is None


def test_a_new_goal_during_a_cycle_is_not_given_up_for_the_old_one(terrain_grid):
    planner = _Interleaving()
    rh, robot, _ = started(terrain_grid)
    rh.planner = planner
    rh.on_odom(robot.state(), 10.5)
    # The old goal's local goals are all unsafe at rest: the cycle would end it.
    planner.rest = lambda x, y, yaw: (np.full(np.shape(x), 2.0), np.zeros(np.shape(x)))
    rh.set_goal((3.0, 0.0), 10.5)
    planner.during = None
    rh.halt(rh.last_report.status)
    fresh = {}

    def new_goal():
        fresh['id'] = rh.set_goal((-3.0, 0.0), 10.6)

    planner.rest = lambda x, y, yaw: (new_goal() or np.full(np.shape(x), 2.0),
                                      np.zeros(np.shape(x)))
    report = rh.cycle(10.6)
    assert fresh['id'] and report.status.reason == 'goal_unsafe'
    assert rh.outcome is None  # the new goal stands
    assert rh.goal == (-3.0, 0.0)


OPS = st.sampled_from(['goal', 'stop', 'cancel', 'cycle', 'stop_in_cycle', 'goal_in_cycle',
                       'follow_stale', 'estop', 'release', 'command'])


@settings(max_examples=25, deadline=None)
@given(st.lists(OPS, min_size=1, max_size=12))
def test_after_a_stop_nothing_moves_until_a_new_goal(ops):
    grid = _GRID
    planner = _Interleaving()
    rh = make_rh(planner)
    robot = Robot(grid, 0.0, 0.0)
    now, stopped, engaged, goal_id = 10.0, True, False, None
    feed(rh, grid, robot, now)
    for op in ops:
        now += 0.25
        feed(rh, grid, robot, now)
        planner.during = None
        if op == 'goal':
            rh.set_goal((4.0 + 0.5 * (now % 3), 0.5), now)
            stopped = False
            goal_id = rh.goal_state()[0]
        elif op in ('stop', 'cancel'):
            rh.clear_goal(f'{op} by the test')
            stopped = True
        elif op == 'stop_in_cycle':
            planner.during = lambda: rh.clear_goal('stopped inside the cycle')
            rh.cycle(now)
            stopped = True
        elif op == 'goal_in_cycle':
            planner.during = lambda: rh.set_goal((-4.0, 0.5), now)
            rh.cycle(now)
            stopped = stopped and rh.goal is None
        elif op == 'follow_stale' and goal_id is not None:
            rh.set_goal((3.0, -1.0), now, expect=goal_id)  # from before the latest change
            stopped = stopped and rh.goal is None
        elif op == 'estop':
            rh.emergency_stop(True, now)
            engaged = True
        elif op == 'release':
            rh.emergency_stop(False, now)
            engaged = False
        elif op == 'cycle':
            rh.cycle(now)
        for k in range(5):
            v, omega, status = rh.command(now + 0.05 * k)
            if stopped or engaged:
                assert (v, omega) == (0.0, 0.0), (op, status)
            robot.step(v, omega, 0.05)


_GRID = make_terrain('hills', seed=3, size=30.0, resolution=0.1)


def test_the_emergency_stop_halts_at_once_plans_nothing_and_freezes_the_stall_clock(
        terrain_grid):
    rh, robot, planner, now = _driving(terrain_grid, stuck_time_s=3.0)
    calls = len(planner.problems)
    assert rh.emergency_stop(True, now)
    assert rh.command(now)[:2] == (0.0, 0.0)  # hard: no braking ramp
    for k in range(1, 200):  # 10 s engaged: longer than the stall window
        t = now + 0.05 * k
        rh.on_odom(robot.state(), t)
        if k % 10 == 0:
            feed(rh, terrain_grid, robot, t)
            assert rh.cycle(t).status.reason == 'emergency_stop'
        v, omega, status = rh.command(t)
        assert (v, omega, status.reason) == (0.0, 0.0, 'emergency_stop')
    assert len(planner.problems) == calls  # nothing planned
    now += 10.0
    assert rh.emergency_stop(False, now) and not rh.emergency_stop(False, now)
    feed(rh, terrain_grid, robot, now)
    report = rh.cycle(now)
    assert report.planned, report.status  # no stall verdict: the clock was frozen
    assert rh.command(now + 0.1)[2].reason == 'ok'


def _pit_cloud():
    """A pit whose near wall the LiDAR never hit (x in (-1.6, 0.6)), far wall 1 m down."""
    xs = np.arange(-12.0, 12.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    hole = (gx > -1.6) & (gx < 0.6) & (np.abs(gy) < 1.6)
    low = np.where((gx >= 0.6) & (gx < 1.2) & (np.abs(gy) < 1.6), -1.0, 0.0)
    return np.column_stack([gx[~hole], gy[~hole], low[~hole]])


def _approach_pit(rh, cloud):
    """Drive the view towards the pit from x = -6 so its near wall is swept and never hit."""
    for i, x in enumerate(np.arange(-6.0, -3.1, 0.4)):
        now = 1.0 + 0.5 * i
        rh.on_odom(State(x, 0.0), now)
        rh.on_cloud(cloud, now)
        report = rh.cycle(now)
    return now, report


def test_a_back_off_towards_a_hidden_drop_is_refused():
    cloud = _pit_cloud()
    rh = make_rh(max_misfit_m=5.0, stuck_time_s=1.0, recoveries=1)
    rh.set_goal((3.0, 0.0), 0.0)  # beyond the pit: the view sweeps its near wall
    now, report = _approach_pit(rh, cloud)
    assert report.hidden_drop_cells > 20
    rh.set_goal((-9.0, 0.0), now)  # behind: the robot turns its back to the pit
    reasons = []
    for k in range(1, 8):  # it stands still facing away from the pit, its rim 1.0 m behind
        t = now + 0.5 * k
        rh.on_odom(State(-2.6, 0.0, yaw=math.pi), t)
        rh.on_cloud(cloud, t)
        report = rh.cycle(t)
        reasons.append((report.status.reason, report.status.message))
        assert rh.command(t)[2].reason != 'recovering' or 'refused' in report.status.message
    refused = [m for r, m in reasons if r == 'recovering']
    assert refused and all('back-off refused' in m and 'hidden drop' in m for m in refused), \
        reasons


def test_a_back_off_onto_unobserved_ground_is_refused(terrain_grid):
    # Only the ground ahead of the robot was ever observed (and its own footprint).
    points = terrain_grid.points()
    ahead = points[(points[:, 0] > -0.2) & (np.hypot(points[:, 0], points[:, 1]) < 9.0)]
    rh = make_rh(stuck_time_s=1.0, recoveries=1)
    rh.set_goal((9.0, 0.0), 10.0)
    reasons = []
    for k in range(8):
        t = 10.0 + 0.5 * k
        rh.on_odom(Robot(terrain_grid, 0.0, 0.0).state(), t)
        rh.on_cloud(ahead, t)
        report = rh.cycle(t)
        reasons.append((report.status.reason, report.status.message))
    refused = [m for r, m in reasons if r == 'recovering']
    assert refused and all('unobserved ground' in m for m in refused), reasons


def test_a_turn_in_place_onto_ground_it_cannot_stand_on_is_refused(terrain_grid):
    planner = KinematicPlanner()
    # Standing across the slope (heading near +-90 deg) the margin is 4 deg.
    planner.rest = lambda x, y, yaw: (np.where(np.abs(np.sin(yaw)) > 0.9, 4.0, 40.0),
                                      np.zeros(np.shape(x)))
    rh = make_rh(planner)
    robot = Robot(terrain_grid, 0.0, 0.0, yaw=math.pi)  # at rest, facing away from the goal
    feed(rh, terrain_grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert not report.planned and report.status.reason == 'unsafe'
    assert 'turning in place' in report.status.message
    robot.yaw = 0.0  # facing the goal: no turn, the plan stands
    feed(rh, terrain_grid, robot, 10.5)
    assert rh.cycle(10.5).planned


def test_a_turn_in_place_that_sweeps_the_chassis_into_a_boulder_is_refused():
    # Level ground with a smooth 0.2 m boulder 0.9 m to either side of the robot: driving
    # straight on to the goal clears both, but the half turn from facing away brings the
    # front bumper over one of them, whichever way it turns.
    grid = make_terrain('hills', seed=3, size=30.0, resolution=0.1)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    boulders = 0.2 * np.exp(-(gx ** 2 + (np.abs(gy) - 0.9) ** 2) / (2 * 0.3 ** 2))
    grid = replace(grid, heights=boulders)
    rh = make_rh(min_body_clearance_m=0.05)
    robot = Robot(grid, 0.0, 0.0, yaw=math.pi)
    feed(rh, grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert not report.planned and report.status.reason == 'unsafe', report.status
    assert 'turning in place' in report.status.message
    assert 'chassis would clear the ground' in report.status.message
    robot.yaw = 0.0  # facing the goal: no turn, and the straight path clears the boulder
    feed(rh, grid, robot, 10.5)
    assert rh.cycle(10.5).planned


@pytest.mark.parametrize('height, offset', [(0.2, 0.9), (0.2, 1.0), (0.3, 1.0), (0.2, 1.3),
                                            (0.3, 1.3)])
def test_the_half_turn_is_allowed_where_the_swept_chassis_clears_boulders_by_5_cm(height,
                                                                                  offset):
    # Boulders of several heights and distances either side: the half turn from facing away
    # is planned exactly where the level chassis, swept round, clears them by the 5 cm asked
    # (on the true ground); refused by one of the gates otherwise.
    grid = make_terrain('hills', seed=3, size=30.0, resolution=0.1)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    boulders = height * np.exp(-(gx ** 2 + (np.abs(gy) - offset) ** 2) / (2 * 0.3 ** 2))
    grid = replace(grid, heights=boulders)
    yaws = np.linspace(-math.pi, math.pi, 73)
    level = np.zeros_like(yaws)
    swept = body_clearance(level, level, yaws, level + VEHICLE.base_link_height, level, level,
                           lambda xy: grid.height_at(xy[:, 0], xy[:, 1]), VEHICLE).min()
    rh = make_rh(min_body_clearance_m=0.05)
    robot = Robot(grid, 0.0, 0.0, yaw=math.pi)
    feed(rh, grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert report.planned == (swept >= 0.05), (swept, report.status)
    assert report.planned or report.status.reason == 'unsafe', report.status


def test_braking_margins_tilt_the_front_edge_by_atan_decel_over_g():
    k = 5
    pos = np.column_stack([np.linspace(0.0, 2.0, k), np.zeros(k)])
    vel, acc, yaw = np.tile([0.8, 0.0], (k, 1)), np.zeros((k, 2)), np.zeros(k)
    poses = _flat(pos, yaw)
    slow = braking_margins(poses, pos, yaw, vel, acc, 1e-6, VEHICLE)
    hard = braking_margins(poses, pos, yaw, vel, acc, 5.0, VEHICLE)
    static = [math.degrees(static_tip_angle(VEHICLE, axis))
              for axis in ('left', 'rear', 'right', 'front')]
    front = static[3]
    assert slow == pytest.approx(np.full(k, min(static)), abs=1e-4)
    assert hard == pytest.approx(np.full(k, front - math.degrees(math.atan2(5.0, 9.81))),
                                 abs=1e-6)


def _flat(pos, yaw):
    """Level poses at z = base_link height on flat ground at z = 0."""
    k = len(pos)
    wheels = VEHICLE.wheel_centers()[:, :2]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    contacts = np.stack([pos[:, :1] + c * wheels[:, 0] - s * wheels[:, 1],
                         pos[:, 1:] + s * wheels[:, 0] + c * wheels[:, 1],
                         np.zeros((k, 4))], -1)
    return SimpleNamespace(z=np.full(k, VEHICLE.base_link_height), roll=np.zeros(k),
                           pitch=np.zeros(k), residual=np.zeros(k), contacts=contacts)


def test_a_plan_that_braking_would_tip_is_refused(terrain_grid):
    # Braking at 8 m/s^2 tilts the front edge's margin by 39 deg: below a 20 deg limit.
    planner = KinematicPlanner()
    rh = make_rh(planner, brake_decel=8.0, min_tipover_deg=20.0)
    robot = Robot(terrain_grid, 0.0, 0.0)
    feed(rh, terrain_grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert report.status.reason == 'unsafe' and 'when braking at 8' in report.status.message


def test_the_brake_keeps_the_arc_and_stops_turns_in_place():
    brake = Brake(decel=1.0, alpha=3.0)
    brake.track(0.0, 0.8, 0.4)
    v, omega = brake.command(0.1)
    assert v == pytest.approx(0.7) and omega / v == pytest.approx(0.5)
    steps = [brake.command(0.1 + 0.05 * k) for k in range(1, 30)]
    assert steps[-1] == (0.0, 0.0) and brake.at_rest
    brake.track(1.0, 0.0, 1.2)  # a turn in place
    assert brake.command(1.1) == (0.0, pytest.approx(0.9))
    brake.halt()
    assert brake.command(1.2) == (0.0, 0.0)


def test_a_hidden_drop_stays_latched_until_its_ground_is_hit():
    view = ViewHistory(cell=0.2, half_size=8.0)
    cloud = _pit_cloud()
    for x in np.arange(-6.0, -3.1, 0.4):
        view.observe(np.array([x, 0.0]))
    center = np.array([-3.2, 0.0])

    def drops(points, residual):
        found = view.hidden(points, center, 7.0).drops(points, residual, 0.2, 1.5, 0.5)
        view.latch(found)
        return found

    near = np.hypot(cloud[:, 0] - center[0], cloud[:, 1] - center[1]) <= 7.0
    points = cloud[near]
    first = drops(points, points[:, 2])  # the far wall lies 1 m below a flat model
    assert first.cells > 20 and first.at(np.array([[-1.0, 0.0]]))[0]
    # The evidence is gone (a subsample without the far wall): still latched.
    flat = points[points[:, 2] > -0.5]
    again = drops(flat, flat[:, 2])
    assert again.cells >= first.cells and again.at(np.array([[-1.0, 0.0]]))[0]
    assert again.depth_m == pytest.approx(first.depth_m)
    # The pit is filled in and its ground hit: the latch ends there.
    xs = np.arange(-1.55, 0.6, 0.1)
    filled = np.array([[x, y, 0.0] for x in xs for y in np.arange(-1.55, 1.6, 0.1)])
    seen = np.vstack([flat, filled])
    assert drops(seen, seen[:, 2]).cells == 0


def test_no_wheel_goes_onto_hidden_ground_within_the_observed_horizon():
    # A drop whose depth the fit hides (no evidence: hidden_drop_m 5 m): the ground past the
    # rim was in the LiDAR's view and never hit. Far from it the plan may lead there later;
    # within observed_horizon_s of driving, no wheel may stand within the clearance of it.
    cloud = _pit_cloud()
    rh = make_rh(max_misfit_m=5.0, hidden_drop_m=5.0)
    rh.set_goal((3.0, 0.0), 0.0)
    now, report = _approach_pit(rh, cloud)
    assert report.hidden_drop_cells == 0 and report.planned  # at x = -3.1: still clear
    rh.on_odom(State(-2.8, 0.0), now + 0.5)  # the rim 1.2 m ahead: 0.8 m in 2 s from rest
    rh.on_cloud(cloud, now + 0.5)
    report = rh.cycle(now + 0.5)
    assert not report.planned and 'never hit' in report.status.message, report.status


@pytest.mark.parametrize('rock', [(1.5, 0.0, 0.14), (2.2, 0.1, 0.13)])
def test_a_plan_over_a_rock_under_the_belly_is_refused(rock):
    # Level ground (where the double's level poses are exact) with a rock between the wheel
    # tracks, in the fit: below the misfit limit, above what the 0.136 m belly clears with
    # 5 cm to spare.
    xs = np.arange(-12.0, 12.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    cloud = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    rx, ry, top = rock
    near = np.hypot(cloud[:, 0] - rx, cloud[:, 1] - ry) < 0.15
    rocky = cloud.copy()
    rocky[near, 2] = top
    for points, refused in ((cloud, False), (rocky, True)):
        rh = make_rh(min_body_clearance_m=0.05)
        rh.on_odom(State(0.0, 0.0), 1.0)
        rh.on_cloud(points, 1.0)
        rh.set_goal((4.0, 0.0), 1.0)
        report = rh.cycle(1.0)
        assert report.planned != refused, report.status.message
        if refused:
            assert 'chassis would clear the ground by' in report.status.message
            assert rh.command(1.0)[:2] == (0.0, 0.0)


def _boulder_beside_the_way(offset):
    """Level ground, a steep-sided boulder ``offset`` m left of the way from (0, 0) to (4, 0).

    The boulder is an ellipsoid cap 0.3 m high and 1 m across.
    """
    grid = make_terrain('hills', seed=3, size=30.0, resolution=0.05)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    cap = np.clip(1.0 - ((gx - 2.0) ** 2 + (gy - offset) ** 2) / 0.5 ** 2, 0.0, None)
    return replace(grid, heights=0.3 * np.sqrt(cap))


@pytest.mark.parametrize('offset', [0.95, 1.05, 1.15])
def test_the_misfit_is_measured_on_the_surface_the_plan_was_checked_on(offset):
    # The fit's Fourier series alone misses the boulder's flanks by more than the 15 cm
    # limit; the series with its residual spline, the surface every pose and clearance is
    # predicted on, by a few cm: the way past it is planned. (No route: its costmap keeps
    # the way a metre off the boulder, which is not tested here.)
    grid = _boulder_beside_the_way(offset)
    rh = make_rh(route=False)
    robot = Robot(grid, 0.0, 0.0)
    feed(rh, grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert report.planned and report.is_final, report.status
    points = grid_cloud(grid, (0.0, 0.0), radius=rh.config.patch_radius - 0.5)
    series = np.abs(model_residual(report.terrain, points))
    surface = np.abs(points[:, 2] - model_heights(report.terrain, points[:, :2]))
    assert series.max() > rh.config.max_misfit_m > 0.12 > surface.max(), \
        (series.max(), surface.max())
    # The paper's model is the series alone: there the planner's surface misses the flanks.
    paper = KinematicPlanner()
    paper.config = SimpleNamespace(terrain_model='fourier')
    rh = make_rh(paper, route=False)
    feed(rh, grid, robot, 10.0)
    rh.set_goal((4.0, 0.0), 10.0)
    report = rh.cycle(10.0)
    assert not report.planned and 'misses the observed ground' in report.status.message, \
        report.status
