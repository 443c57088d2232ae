"""The baseline's loop without rclpy: map -> costmap -> A* -> pursuit, and its outcomes."""

import numpy as np
from uneven_planner.nav.baseline.navigator import BaselineNavigator, NavigatorConfig
from uneven_planner.nav.odometry import OdomState


def _cloud(height_of, half=8.0, cell=0.1):
    centres = (np.arange(-int(half / cell), int(half / cell)) + 0.5) * cell
    x, y = np.meshgrid(centres, centres)
    return np.column_stack([x.ravel(), y.ravel(), height_of(x, y).ravel()])


def _odom(x, y, stamp):
    return OdomState(stamp=stamp, x=x, y=y, z=0.14493, roll=0.0, pitch=0.0, yaw=0.0,
                     vx=0.0, vy=0.0, yaw_rate=0.0)


def _navigator(height_of, goal, config=NavigatorConfig()):
    nav = BaselineNavigator(config)
    nav.on_odom(_odom(0.0, 0.0, 1.0), 1.0)
    nav.on_cloud(_cloud(height_of), 1.0)
    nav.set_goal(goal, 1.0)
    return nav


def test_flat_ground_gives_a_path_to_the_goal_and_motion():
    nav = _navigator(lambda x, y: 0.0 * x, (3.0, 1.0))
    report = nav.replan(1.0)
    assert report.status.reason == 'following' and report.final
    assert np.allclose(report.path[-1, :2], (3.0, 1.0))
    assert np.allclose(report.path[:, 2], 0.0, atol=1e-6)  # z from the height map
    assert report.latency_s > 0.0 and nav.replans == 1
    for k in range(10):
        v, omega, status = nav.command(1.0 + 0.04 * k)
    assert v > 0.0 and status.reason == 'following'


def test_a_goal_on_a_lethal_step_is_unsafe_after_two_replans():
    nav = _navigator(lambda x, y: np.where(np.abs(x - 3.0) < 0.05, 0.4, 0.0), (3.0, 0.0))
    assert nav.replan(1.0).status.reason != 'goal_unsafe'
    report = nav.replan(1.5)
    assert report.status.reason == 'goal_unsafe'
    assert nav.command(1.6)[:2] == (0.0, 0.0)


def test_boxed_in_ends_unreachable_and_standing_still_ends_stuck():
    ring = lambda x, y: np.where(np.abs(np.hypot(x, y) - 2.0) < 0.3, 1.0, 0.0)  # noqa: E731
    nav = _navigator(ring, (5.0, 0.0), NavigatorConfig(unreachable_time_s=2.0))
    edge = nav.replan(1.0).path[-1]  # as near to the goal as the ring allows ...
    assert 0.5 < edge[0] < 1.7 and abs(edge[1]) < 0.3
    reasons = []
    for k in range(1, 8):
        t = 1.0 + 0.5 * k
        nav.on_odom(_odom(edge[0], edge[1], t), t)  # ... and there it finds no way on
        nav.on_cloud(np.empty((0, 3)), t)
        reasons.append(nav.replan(t).status.reason)
    assert reasons[-1] == 'unreachable', reasons
    stuck = _navigator(lambda x, y: 0.0 * x, (5.0, 0.0), NavigatorConfig(stuck_time_s=2.0))
    for k in range(8):
        t = 1.0 + 0.5 * k
        stuck.on_odom(_odom(0.0, 0.0, t), t)  # commanded forward, never moves
        stuck.on_cloud(np.empty((0, 3)), t)
        reason = stuck.replan(t).status.reason
    assert reason == 'stuck'


def test_ground_z_follows_the_seen_ground_and_is_none_where_unseen():
    nav = _navigator(lambda x, y: 0.2 * x, (3.0, 0.0))  # an 11 deg ramp
    assert abs(nav.ground_z(2.0, 1.0) - 0.4) < 0.02
    assert nav.ground_z(30.0, 0.0) is None


def test_2d_odometry_fills_only_unseen_cells_so_ground_z_follows_the_scans():
    nav = _navigator(lambda x, y: 0.2 * x, (3.0, 0.0))
    nav.on_odom(_odom(2.0, 1.0, 1.5), 1.5, planar=True)  # z 0.145: as if on flat ground
    nav.replan(1.5)
    assert abs(nav.ground_z(2.0, 1.0) - 0.4) < 0.02  # the scanned ramp, not odometry's z
    nav.on_odom(_odom(20.0, 0.0, 2.0), 2.0, planar=True)  # beyond the scans
    nav.replan(2.0)
    assert abs(nav.ground_z(20.0, 0.0)) < 0.02  # unseen ground: filled from odometry's z
