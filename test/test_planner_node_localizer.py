"""planner_node with a localiser over real topics: a map goal held fixed while odometry drifts.

A kinematic robot (``tools.soak.PlannerHarness``) drives on the node's cmd_vel; its odometry
drifts (``sim.odometry_drift``: 5 % scale error, 3 deg of yaw per metre, so a few metres end
tens of cm off) and its clouds come in base_link, placed by that odometry as on a robot.
A localiser publishes the true pose in ``map`` (= the harness's world) with 2 cm of noise at
10 Hz. Before the first localiser pose a map goal is dropped with the reason; with the
localiser the goal is accepted, re-expressed in odom as the odometry drifts, and the robot
stops at the goal in truth; a silent localiser turns 'stale' and the last map -> odom stays.
"""

import math

from claimed_domains import free_domain
import numpy as np
import pytest

from uneven_planner.nav.map_odom import goal_in_odom, odom_in_map, Planar
from uneven_planner.nav.transforms import rotation_matrix
from uneven_planner.sim.odometry_drift import OdometryDrift
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.tools.soak import PlannerHarness, READY_TIMEOUT_S, running_planner

START = (-3.0, 0.0, 0.0)
GOAL = (2.5, 1.0)  # in map
TOLERANCE = 0.3  # the node's goal_tolerance
LOCALIZER_PERIOD_S = 0.1


class DriftingHarness(PlannerHarness):
    """The harness with drifting odometry, clouds in base_link and a map-frame localiser."""

    def __init__(self, *args, **kwargs):
        """Start the drift at the true start pose; publish the localiser on localization."""
        super().__init__(*args, **kwargs)
        from nav_msgs.msg import Odometry
        from rclpy.qos import qos_profile_sensor_data
        self.drift = OdometryDrift((self.x, self.y, self.yaw), scale_error=0.05,
                                   yaw_drift_deg_per_m=3.0, seed=1)
        self.loc_pub = self.node.create_publisher(Odometry, 'localization',
                                                  qos_profile_sensor_data)
        self.publish_localizer = False
        self._next_loc = 0.0
        self._noise = np.random.default_rng(7)

    def odom_msg(self):
        """Return the drifted odometry (the truth advanced into the drift model first)."""
        ox, oy, oyaw = self.drift.update(self.x, self.y, self.yaw)
        z = float(self.grid.height_at(self.x, self.y)) + self._base_height
        return self.conv.make_odometry(self.stamp(), 'odom', 'base_link', (ox, oy, z),
                                       (0.0, 0.0, oyaw), (self.v, 0.0, 0.0),
                                       (0.0, 0.0, self.omega))

    def cloud_msg(self, frame='odom'):
        """Return the terrain around the true pose in base_link (placed by the odometry)."""
        z = float(self.grid.height_at(self.x, self.y)) + self._base_height
        points = self.cloud_points_near() - np.array([self.x, self.y, z])
        local = points @ rotation_matrix(0.0, 0.0, self.yaw)  # R^T p, row-wise
        return self.conv.xyz_to_cloud(local, 'base_link', self.stamp())

    def tick(self):
        """Publish the localiser's noisy true pose every LOCALIZER_PERIOD_S while on."""
        import time
        wall = time.monotonic()
        if self.publish_localizer and wall >= self._next_loc:
            self._next_loc = wall + LOCALIZER_PERIOD_S
            dx, dy = self._noise.normal(0.0, 0.02, size=2)
            z = float(self.grid.height_at(self.x, self.y)) + self._base_height
            self.loc_pub.publish(self.conv.make_odometry(
                self.stamp(), 'map', 'base_link', (self.x + dx, self.y + dy, z),
                (0.0, 0.0, self.yaw)))

    def odom_in_map(self):
        """Return the exact pose of the drifting odom frame in map."""
        return odom_in_map(Planar(self.x, self.y, self.yaw), Planar(*self.drift.pose))


def _goal(values):
    """Return the node's goal in odom from its diagnostics, or None."""
    text = values.get('goal', 'none')
    return None if text == 'none' else tuple(float(v) for v in text.split(','))


@pytest.fixture
def harness(tmp_path):
    grid = make_terrain('hills', seed=3, size=20.0, resolution=0.1)
    with running_planner(tmp_path / 'planner_node.log',
                         ['use_localizer:=true', 'localizer_timeout_s:=1.0',
                          'localizer_window_s:=1.0', 'replan_period_s:=0.5',
                          f'goal_tolerance:={TOLERANCE}'],
                         lambda: DriftingHarness(grid, START), free_domain(range(150, 200)),
                         READY_TIMEOUT_S) as h:
        yield h


@pytest.mark.slow
def test_map_goal_dropped_without_a_localiser_pose_then_held_fixed_as_odometry_drifts(harness):
    h = harness
    log = h.log_path.read_text
    # No localiser pose yet: the map goal is dropped, with the reason.
    h.send_goal(GOAL, frame='map')
    assert h.spin(10.0, until=lambda: h.last_diag().get('goals_dropped') == '1'), h.last_diag()
    assert h.last_diag()['localizer'] == 'waiting' and _goal(h.last_diag()) is None
    assert 'no localiser pose received' in log()

    # With the localiser: accepted, followed in odom while the odometry drifts, reached in truth.
    h.publish_localizer = True
    assert h.spin(10.0, until=lambda: h.last_diag().get('localizer') == 'ok', every=h.tick)
    h.send_goal(GOAL, frame='map')
    errors, goals_seen = [], []

    def watch():
        h.tick()
        goal = _goal(h.last_diag())
        if goal is not None and h.last_diag().get('localizer') == 'ok':
            expected = goal_in_odom(h.odom_in_map(), *GOAL, None)[0]
            errors.append(math.hypot(goal[0] - expected[0], goal[1] - expected[1]))
            goals_seen.append(goal)

    def arrived():
        return (h.last_diag().get('status') == 'reached'
                and math.hypot(h.x - GOAL[0], h.y - GOAL[1]) <= TOLERANCE + 0.1)

    assert h.spin(60.0, until=arrived, every=watch), (h.last_diag(), (h.x, h.y), log()[-3000:])
    h.spin(1.0, every=watch)
    truth_error = math.hypot(h.x - GOAL[0], h.y - GOAL[1])
    odom_error = math.hypot(h.drift.pose[0] - h.x, h.drift.pose[1] - h.y)
    print(f'true final distance {truth_error:.3f} m; odometry {odom_error:.3f} m off the '
          f'truth; goal in odom moved {math.dist(goals_seen[0], goals_seen[-1]):.3f} m; '
          f'goal vs exact map -> odom: median {np.median(errors):.3f} m, last {errors[-1]:.3f}')
    assert odom_error > 0.3  # the odometry alone would have stopped this far off
    assert truth_error <= TOLERANCE + 0.1
    assert math.dist(goals_seen[0], goals_seen[-1]) > 0.2  # re-expressed as odom drifted
    assert errors[-1] < 0.1
    assert h.last_diag()['goals_dropped'] == '1'

    # A silent localiser is stale in the diagnostics; the last map -> odom is kept.
    h.publish_localizer = False
    assert h.spin(5.0, until=lambda: h.last_diag().get('localizer') == 'stale')
    kept = h.last_diag()['map_to_odom']
    h.spin(2.5)
    assert h.last_diag()['localizer'] == 'stale' and h.last_diag()['map_to_odom'] == kept
    assert _goal(h.last_diag()) is not None
    assert h.spin(2.0, until=lambda: 'localiser stale' in log())
