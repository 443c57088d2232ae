"""The start lane: never-seen ground round the start carries the body only ahead of the start.

A LiDAR stand-in returns the ground only between ``BLIND`` and ``RANGE`` of the robot, as the
Husky's mast LiDAR does; the planner double (``test_receding_horizon.KinematicPlanner``) plans
minimum-acceleration paths and the closed loop drives a unicycle on them.
"""

from dataclasses import replace
import math

import numpy as np
import pytest

from test_receding_horizon import KinematicPlanner, make_rh, Robot, VEHICLE
from uneven_planner.nav.horizon_config import RecedingHorizonConfig
from uneven_planner.nav.occlusion import ViewHistory
from uneven_planner.nav.start_lane import StartLane
from uneven_planner.sim.terrains import make_terrain

BLIND, RANGE = 2.7, 7.0  # m: the stand-in LiDAR's blind disc and range (view_min_range 2.6)
LANE = 0.45  # m, start_lane_half_width (off by default)


@pytest.fixture(scope='module')
def level():
    grid = make_terrain('hills', seed=3, size=30.0, resolution=0.1)
    return replace(grid, heights=np.zeros_like(grid.heights))


def lidar(grid, x, y):
    """The grid's points between ``BLIND`` and ``RANGE`` of (x, y): what the mast sees."""
    points = grid.points()[::2]
    reach = np.hypot(points[:, 0] - x, points[:, 1] - y)
    return points[(reach >= BLIND) & (reach <= RANGE)]


def body(x, y, yaw):
    """The wheel centres and chassis corners of the robot at (x, y, yaw), (8, 2)."""
    offsets = np.vstack([VEHICLE.wheel_centers()[:, :2],
                         np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
                         * [VEHICLE.chassis_half_length, VEHICLE.chassis_half_width]])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * offsets[:, 0] - s * offsets[:, 1],
                            y + s * offsets[:, 0] + c * offsets[:, 1]])


def test_the_lane_runs_ahead_of_the_start_and_exits_beyond_the_blind_disc():
    lane = StartLane.ahead_of(np.array([1.0, 2.0, math.pi / 2]), LANE, VEHICLE, 2.6, 0.2)
    assert lane.contains(np.array([[1.0, 2.0], [1.4, 5.0], [0.6, 1.5]])).all()
    assert not lane.contains(np.array([[1.5, 3.0], [1.0, 1.0], [0.5, 8.0]])).any()
    assert not lane.contains(np.array([[1.4, 5.0]]), slack=0.1)[0]
    exit_xy = lane.exit_point()
    assert exit_xy == pytest.approx([1.0, 2.0 + lane.exit_distance])
    corner = math.hypot(VEHICLE.chassis_half_length, VEHICLE.chassis_half_width)
    assert lane.exit_distance >= 2.6 + corner + 0.1
    assert lane.short_of_exit([1.0, 4.0]) and not lane.short_of_exit(exit_xy + [0.0, 0.01])


def test_never_seen_cells_are_the_first_blind_disc_until_a_view_reaches_them():
    view = ViewHistory(cell=0.2, half_size=8.0, min_range=2.6, max_range=4.5)
    view.observe(np.zeros(2), 0.3)
    assert view.start == pytest.approx([0.0, 0.0, 0.3])
    probe = np.array([[1.0, 1.0], [-1.1, 0.0], [3.5, 0.0], [0.1, 0.1]])
    ground = np.array([[0.1, 0.1, 0.0]])  # a return under the robot (its footprint)
    never = view.hidden(ground, np.zeros(2), 7.0).never_at(probe)
    assert never.tolist() == [True, True, False, False]
    view.observe(np.array([3.0, 0.0]), 0.0)  # (-1.1, 0) is now 4.1 m away: in view
    never = view.hidden(ground, np.array([3.0, 0.0]), 7.0).never_at(probe)
    assert never.tolist() == [True, False, False, False]
    view.observe(np.array([3.0, 3.0]), 0.0)  # (1, 1) is now 2.8 m away: in view
    assert not view.hidden(ground, np.array([3.0, 3.0]), 7.0).never_at(probe).any()
    far = np.array([[8.5, 0.0]])  # in no disc round the start: never 'never' (later discs
    view.observe(np.array([8.0, 0.0]), 0.0)  # were seen on the way to them)
    assert not view.hidden(ground, np.array([8.0, 0.0]), 7.0).never_at(far).any()
    view.clear()
    assert view.start is None


def test_a_route_keeps_the_body_off_never_seen_ground_but_for_the_lane_ahead():
    view = ViewHistory(cell=0.2, half_size=8.0, min_range=2.6, max_range=4.5)
    view.observe(np.zeros(2), 0.0)
    ground = np.array([[0.1, 0.0, 0.0]])
    hidden = view.hidden(ground, np.zeros(2), 7.0)
    lane = StartLane.ahead_of(np.zeros(3), LANE, VEHICLE, 2.6, 0.2)
    out = lane.keep_out(hidden, np.array([1.0, 0.0]))

    def kept_out(x, y):
        return bool((np.hypot(out[:, 0] - x, out[:, 1] - y) < 0.15).any())

    assert not kept_out(2.1, 0.1) and not kept_out(1.1, -0.1)  # the lane ahead of the robot
    assert kept_out(0.5, 0.1)  # the lane behind it: no plan has room to come back down it
    assert kept_out(1.1, 0.7) and kept_out(-1.5, 0.0)  # beside the lane, behind the start
    assert kept_out(2.7, 1.3)  # seen, but within the body's reach of never-seen ground
    assert not kept_out(3.5, 2.0)  # seen, beyond that reach


@pytest.mark.parametrize('goal', [(0.0, 5.0), (1.0, -5.0), (-4.0, 3.0)])
def test_a_goal_off_the_heading_is_reached_by_creeping_out_of_the_blind_disc_first(level,
                                                                                   goal):
    # From rest, facing +x, with nothing seen within BLIND: every pose the robot drives keeps
    # its body either in the lane ahead of the start or on ground some view has reached.
    planner = KinematicPlanner()
    rh = make_rh(planner, start_lane_half_width=LANE)
    robot = Robot(level, 0.0, 0.0, yaw=0.0)
    lane = StartLane.ahead_of(np.zeros(3), rh.config.start_lane_half_width, VEHICLE,
                              rh.config.view_min_range, rh.config.view_cell)
    views = [np.zeros(2)]
    rh.set_goal(goal, 0.0)
    dt, now, first = 0.05, 0.0, None
    while now < 60.0:
        step = round(now / dt)
        rh.on_odom(robot.state(), now)
        if step % 10 == 0:
            rh.on_cloud(lidar(level, robot.x, robot.y), now)
            views.append(np.array([robot.x, robot.y]))
            report = rh.cycle(now)
            first = first or (report.status.message if report.planned else None)
        v, omega, status = rh.command(now)
        if status.reason == 'reached':
            break
        robot.step(v, omega, dt)
        points = body(robot.x, robot.y, robot.yaw)
        start_disc = np.hypot(*points.T) <= rh.config.view_min_range - 0.3
        seen = np.zeros(len(points), dtype=bool)
        for view in views:
            reach = np.hypot(*(points - view).T)
            seen |= (reach >= rh.config.view_min_range + 0.3) & (reach <= 4.2)
        off = start_disc & ~seen & ~lane.contains(points)
        assert not off.any(), (now, points[off], robot.x, robot.y)
        now += dt
    assert status.reason == 'reached', (now, status)
    assert 'straight out of the blind disc round the start' in first
    # Each creep (the plans in a band narrower than the region) went to a point on the lane's
    # centre line, within a band that holds the body inside the lane.
    body_half_width = max(VEHICLE.half_width, VEHICLE.chassis_half_width)
    creeps = [(problem, frame) for problem, frame in zip(planner.problems, planner.frames)
              if problem.upper_xy[1] < rh.config.region_half_width]
    assert creeps
    for problem, frame in creeps:
        assert problem.upper_xy[1] <= LANE - body_half_width
        goal_xy = to_world(problem.goal_pos, frame)
        assert lane.centred(goal_xy) == pytest.approx(goal_xy, abs=1e-9)


def to_world(point, frame):
    """A point of a goal-aligned planning frame (x, y, yaw) in odom."""
    c, s = math.cos(frame[2]), math.sin(frame[2])
    return np.array([frame[0] + c * point[0] - s * point[1],
                     frame[1] + s * point[0] + c * point[1]])


def test_without_the_lane_the_first_plan_turns_off_at_once(level):
    # start_lane_half_width 0 (the default): the benefit of the doubt, the plan heads for
    # the goal.
    assert RecedingHorizonConfig().start_lane_half_width == 0.0
    for half_width, creeps in ((0.0, False), (LANE, True)):
        rh = make_rh(KinematicPlanner(), start_lane_half_width=half_width)
        rh.on_odom(Robot(level, 0.0, 0.0).state(), 1.0)
        rh.on_cloud(lidar(level, 0.0, 0.0), 1.0)
        rh.set_goal((0.0, 5.0), 1.0)
        report = rh.cycle(1.0)
        assert report.planned, report.status
        assert ('blind disc' in report.status.message) == creeps
        end = np.asarray(report.result.pos)[-1]
        assert (abs(end[1]) < 0.2) == creeps, end


def test_a_creep_whose_exit_cannot_stand_goes_to_the_centre_line(level):
    # The exit itself judged unsafe at rest: the safe point nearest it is a coverage cell's
    # centre off the lane's centre line; the creep goes to the centre line beside it.
    planner = KinematicPlanner()
    rh = make_rh(planner, start_lane_half_width=LANE)
    lane = StartLane.ahead_of(np.zeros(3), LANE, VEHICLE, rh.config.view_min_range,
                              rh.config.view_cell)
    exit_xy = lane.exit_point()

    def rest(x, y, yaw):
        near = np.hypot(x - exit_xy[0], y - exit_xy[1]) < 0.02
        return np.where(near, 0.0, 40.0), np.zeros(np.shape(x))

    planner.rest = rest
    rh.on_odom(Robot(level, 0.0, 0.0).state(), 1.0)
    rh.on_cloud(lidar(level, 0.0, 0.0), 1.0)
    rh.set_goal((0.0, 5.0), 1.0)
    report = rh.cycle(1.0)
    assert report.planned and 'blind disc' in report.status.message, report.status
    goal_xy = to_world(planner.problems[-1].goal_pos, planner.frames[-1])
    assert lane.centred(goal_xy) == pytest.approx(goal_xy, abs=1e-9)
    assert np.hypot(*(goal_xy - exit_xy)) > 0.02


def test_a_goal_straight_ahead_plans_as_before(level):
    rh = make_rh(KinematicPlanner(), start_lane_half_width=LANE)
    rh.on_odom(Robot(level, 0.0, 0.0).state(), 1.0)
    rh.on_cloud(lidar(level, 0.0, 0.0), 1.0)
    rh.set_goal((5.0, 0.0), 1.0)
    report = rh.cycle(1.0)
    assert report.planned and 'blind disc' not in report.status.message
    assert report.status.message == 'tracking a plan to the goal'


def test_a_blocked_lane_stops_the_robot_saying_why(level):
    # A wall across the lane 3 m ahead (seen: it is beyond the blind disc): the creep has
    # nowhere to go and no plan may turn off across never-seen ground.
    heights = np.where(np.abs(np.asarray(level.xs)[None, :] - 3.2) < 0.4, 1.0, 0.0)
    grid = replace(level, heights=np.broadcast_to(heights, level.heights.shape).copy())
    rh = make_rh(KinematicPlanner(), start_lane_half_width=LANE)
    rh.on_odom(Robot(grid, 0.0, 0.0).state(), 1.0)
    rh.on_cloud(lidar(grid, 0.0, 0.0), 1.0)
    rh.set_goal((0.0, 5.0), 1.0)
    report = rh.cycle(1.0)
    assert not report.planned and report.status.reason == 'unsafe', report.status
    assert 'creeping straight out of the blind disc instead' in report.status.message
    assert rh.command(1.0)[:2] == (0.0, 0.0)
