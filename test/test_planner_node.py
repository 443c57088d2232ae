"""planner_node as a child process over real ROS 2 topics: plans, cmd_vel, safety, bad input.

The test process plays the robot: it publishes odometry (integrating the commanded cmd_vel
kinematically) and point clouds sampled from a generated terrain, first in the LiDAR frame
(with non-trivial extrinsics given to the node as parameters), then in the odom frame. Later
tests re-send and move the goal while driving, change parameters at run time, stop the robot
through ~/stop (topic and service) and end the node with SIGTERM.
"""

import math
import os
import re
import signal
import subprocess
import sys
import time

from claimed_domains import free_domain
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Empty
from std_srvs.srv import Trigger

from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.transforms import Extrinsics, quat_to_rpy
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.tools.soak import READY_TIMEOUT_S, ros_domain
from visualization_msgs.msg import MarkerArray
import yaml

LIDAR_XYZ = (0.2, -0.1, 0.6)
LIDAR_RPY = (0.05, 0.1, 0.3)
START = (-4.0, -1.0, 0.3)
GOAL = (2.0, 1.0)
BASE_HEIGHT = Vehicle().base_link_height


class Harness:
    """The test's ROS side: a kinematic robot on a terrain, and what the node publishes."""

    def __init__(self, grid):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data

        from uneven_planner.ros import conversions
        self.rclpy, self.conv, self.grid = rclpy, conversions, grid
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('planner_node_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odom_pub = self.node.create_publisher(Odometry, 'odom', 10)
        self.cloud_pub = self.node.create_publisher(PointCloud2, 'points',
                                                    qos_profile_sensor_data)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', 10)
        self.plans, self.cmds, self.diags = [], [], []
        self.node.create_subscription(Path, 'plan', self.plans.append, 10)
        self.sent = []  # each command's source timestamp, s of the system clock
        self.node.create_subscription(Twist, 'cmd_vel', self._on_cmd, 50)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, 50)
        self.markers = []
        self.node.create_subscription(MarkerArray, '/planner_node/markers', self.markers.append,
                                      10)
        self.stop_pub = self.node.create_publisher(Empty, '/planner_node/stop', 10)
        self.stop_client = self.node.create_client(Trigger, '/planner_node/stop')
        self.param_client = self.node.create_client(SetParameters,
                                                    '/planner_node/set_parameters')
        self.x, self.y, self.yaw = START
        self.v = self.omega = 0.0
        self.cloud_frame = 'lidar_link'
        self.publish_odom = True
        self._last_step = time.monotonic()

    def _on_cmd(self, msg, info):
        self.cmds.append((time.monotonic(), msg))
        self.sent.append(info['source_timestamp'] * 1e-9)

    def _on_diag(self, msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            values['message'] = status.message
            if 'status' in values:
                self.diags.append(values)

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def base(self):
        z = float(self.grid.height_at(self.x, self.y)) + BASE_HEIGHT
        return Extrinsics((self.x, self.y, z), (0.0, 0.0, self.yaw))

    def odom_msg(self):
        base = self.base()
        return self.conv.make_odometry(self.conv.sec_to_stamp(self.now()), 'odom', 'base_link',
                                       base.xyz, base.rpy, (self.v, 0.0, 0.0),
                                       (0.0, 0.0, self.omega))

    def cloud_msg(self):
        points = self.grid.points()[::2]
        near = np.hypot(points[:, 0] - self.x, points[:, 1] - self.y) <= 10.0
        points = points[near]
        if self.cloud_frame == 'lidar_link':  # odom -> sensor: invert mount then base
            sensor = Extrinsics(LIDAR_XYZ, LIDAR_RPY).then(self.base())
            points = (points - np.asarray(sensor.xyz)) @ sensor.matrix
        return self.conv.xyz_to_cloud(points, self.cloud_frame,
                                      self.conv.sec_to_stamp(self.now()))

    def far_goal(self):
        """Return START or GOAL, whichever is farther (>= 3 m): a goal the robot drives to."""
        return max((START[:2], GOAL), key=lambda g: math.hypot(g[0] - self.x, g[1] - self.y))

    def send_goal(self, xy, frame='odom'):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.conv.sec_to_stamp(self.now())
        msg.pose.position.x, msg.pose.position.y = float(xy[0]), float(xy[1])
        msg.pose.orientation.w = 0.0  # no heading
        self.goal_pub.publish(msg)

    def spin(self, seconds, until=None):
        """Play the robot for up to ``seconds``; return True once ``until()`` holds."""
        end = time.monotonic() + seconds
        next_odom = next_cloud = time.monotonic()
        while time.monotonic() < end:
            wall = time.monotonic()
            dt, self._last_step = wall - self._last_step, wall
            if self.cmds:
                msg = self.cmds[-1][1]
                self.v, self.omega = msg.linear.x, msg.angular.z
            self.x += self.v * math.cos(self.yaw) * dt
            self.y += self.v * math.sin(self.yaw) * dt
            self.yaw += self.omega * dt
            if self.publish_odom and wall >= next_odom:
                next_odom = wall + 0.02
                self.odom_pub.publish(self.odom_msg())
            if self.cloud_frame and wall >= next_cloud:
                next_cloud = wall + 0.2
                self.cloud_pub.publish(self.cloud_msg())
            self.executor.spin_once(timeout_sec=0.005)
            if until is not None and until():
                return True
        return until is None

    def call(self, client, request, seconds=10.0):
        """Call a service while playing the robot; return the response."""
        assert client.wait_for_service(timeout_sec=seconds)
        future = client.call_async(request)
        assert self.spin(seconds, until=future.done)
        return future.result()

    def set_parameters(self, **values):
        """Set parameters of the node (dots written as __); return the SetParametersResults."""
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[
            Parameter(name.replace('__', '.'), value=value).to_parameter_msg()
            for name, value in values.items()])
        return self.call(self.param_client, request).results

    def moving(self):
        return (self.diags and self.diags[-1]['status'] == 'ok'
                and any(abs(m.linear.x) > 0.02 for _, m in self.cmds[-5:]))

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def _node_command(*overrides):
    cmd = [sys.executable, '-m', 'uneven_planner.ros.planner_node', '--ros-args',
           '--params-file', 'config/planner.yaml',
           '-p', 'lidar_xyz:=[%s]' % ','.join(repr(v) for v in LIDAR_XYZ),
           '-p', 'lidar_rpy:=[%s]' % ','.join(repr(v) for v in LIDAR_RPY),
           '-p', 'replan_period_s:=0.5']
    for override in overrides:
        cmd += ['-p', override]
    return cmd


@pytest.fixture(scope='module')
def harness(tmp_path_factory):
    domain = str(free_domain())
    with ros_domain(domain):
        log = tmp_path_factory.mktemp('planner_node') / 'planner_node.log'
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        with open(log, 'wb') as out:
            proc = subprocess.Popen(_node_command(), cwd=root, stdout=out,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True,
                                    env=dict(os.environ, ROS_DOMAIN_ID=domain,
                                             PYTHONUNBUFFERED='1'))
        h = Harness(make_terrain('hills', seed=3, size=30.0, resolution=0.1))
        h.proc, h.log = proc, log
        try:
            ready = h.spin(READY_TIMEOUT_S, until=lambda: proc.poll() is not None or any(
                d.get('ready') == 'true' for d in h.diags))
            assert ready and proc.poll() is None, log.read_text()[-3000:]
            yield h
        finally:
            h.close()
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def _pose_rows(path):
    rows = []
    for pose in path.poses:
        p, q = pose.pose.position, pose.pose.orientation
        rows.append((p.x, p.y, p.z) + tuple(quat_to_rpy((q.x, q.y, q.z, q.w))))
    return np.array(rows)


def _expected_attitude(grid, x, y, yaw, step=0.3):
    """Roll and pitch of a plane through the terrain around (x, y), along the heading."""
    c, s = math.cos(yaw), math.sin(yaw)
    ahead = (grid.height_at(x + step * c, y + step * s)
             - grid.height_at(x - step * c, y - step * s)) / (2 * step)
    left = (grid.height_at(x - step * s, y + step * c)
            - grid.height_at(x + step * s, y - step * c)) / (2 * step)
    return math.atan(left), -math.atan(ahead)


@pytest.mark.slow
def test_plan_from_sensor_frame_clouds(harness):
    h = harness
    h.send_goal(GOAL)
    assert h.spin(60.0, until=lambda: len(h.plans) > 0), h.log.read_text()[-3000:]
    path = h.plans[0]
    assert path.header.frame_id == 'odom' and len(path.poses) == 100
    rows = _pose_rows(path)
    assert np.all(np.isfinite(rows))
    assert math.hypot(rows[0, 0] - START[0], rows[0, 1] - START[1]) < 0.3
    start_gap = math.hypot(GOAL[0] - rows[0, 0], GOAL[1] - rows[0, 1])
    end_gap = math.hypot(GOAL[0] - rows[-1, 0], GOAL[1] - rows[-1, 1])
    assert end_gap < start_gap - 2.0  # heads for the goal (a local goal 7 m away)
    terrain_z = h.grid.height_at(rows[:, 0], rows[:, 1]) + BASE_HEIGHT
    assert np.max(np.abs(rows[:, 2] - terrain_z)) < 0.06  # only with the right extrinsics
    for x, y, _, roll, pitch, yaw in rows[::5]:
        exp_roll, exp_pitch = _expected_attitude(h.grid, x, y, yaw)
        assert abs(roll - exp_roll) < math.radians(4.0)
        assert abs(pitch - exp_pitch) < math.radians(4.0)
    stamps = [p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in path.poses]
    assert np.all(np.diff(stamps) > 0.0)
    assert h.spin(5.0, until=lambda: len(h.markers) > 0)
    patch, contacts, local_goal, route = h.markers[0].markers
    assert patch.ns == 'patch' and len(patch.points) == len(patch.colors) > 1000
    patch_z = np.array([p.z for p in patch.points])
    patch_xy = np.array([(p.x, p.y) for p in patch.points])
    near = np.hypot(patch_xy[:, 0] - START[0], patch_xy[:, 1] - START[1]) < 4.0
    truth = h.grid.height_at(patch_xy[near, 0], patch_xy[near, 1])
    assert np.median(np.abs(patch_z[near] - truth)) < 0.02  # the fitted patch, coloured
    assert contacts.ns == 'contacts' and len(contacts.points) == len(contacts.colors) >= 200
    assert local_goal.ns == 'local_goal'
    assert route.ns == 'route' and len(route.points) > 10  # the way to the goal, 7 m away
    ends = np.array([(p.x, p.y) for p in (route.points[0], route.points[-1])])
    assert np.hypot(*(ends[0] - START[:2])) < 0.3 and np.hypot(*(ends[1] - GOAL)) < 0.3


@pytest.mark.slow
def test_cmd_vel_rate_and_motion(harness):
    h = harness
    h.cloud_frame = 'odom'
    h.spin(1.0)
    h.cmds.clear()
    first_diag = len(h.diags)
    h.spin(4.0)
    stamps = np.array([t for t, _ in h.cmds])
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate >= 20.0, rate
    assert max(abs(m.linear.x) for _, m in h.cmds) > 0.05  # it drives
    assert math.hypot(h.x - START[0], h.y - START[1]) > 0.2
    # Following a plan ('ok'); on a loaded machine a late cycle may brake it for a moment
    # ('stale_check'), so not necessarily at the window's last message.
    seen = [(d['status'], d['message']) for d in h.diags[first_diag:]]
    assert any(status == 'ok' for status, _ in seen), seen[-6:]
    assert float(h.diags[-1]['replan_latency_ms_p50']) > 0.0


@pytest.mark.slow
def test_stale_odometry_stops_and_recovers(harness):
    h = harness
    h.publish_odom = False

    def stopped():
        return (h.cmds and h.cmds[-1][1].linear.x == 0.0 and h.cmds[-1][1].angular.z == 0.0
                and h.diags and h.diags[-1]['status'] == 'stale_odom')

    assert h.spin(5.0, until=stopped), h.diags[-1:]
    h.spin(0.5)
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for _, m in h.cmds[-5:])
    h.publish_odom = True
    resumed = len(h.diags)
    assert h.spin(20.0, until=lambda: abs(h.cmds[-1][1].linear.x) > 0.02), h.diags[-1:]
    # Back to 'ok' once a plan is followed again; on a loaded machine a gate may stop it
    # once more on the way ('planning' after it), so the window is a replan or two long.
    assert h.spin(20.0, until=lambda: h.diags[-1]['status'] == 'ok'), \
        [(d['status'], d['message']) for d in h.diags[resumed:]][-6:]


@pytest.mark.slow
def test_malformed_input_is_dropped_and_the_node_lives_on(harness):
    h = harness
    dropped = int(h.diags[-1]['clouds_dropped'])
    garbage = h.cloud_msg()
    garbage.data = bytes(range(256)) * 7  # wrong size for the layout
    no_z = h.cloud_msg()
    no_z.fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT32, count=1),
                   PointField(name='y', offset=4, datatype=PointField.FLOAT32, count=1)]
    h.cloud_frame = None  # only bad clouds for a while
    for bad in (garbage, no_z):
        h.cloud_pub.publish(bad)
        h.spin(0.3)
    h.send_goal((math.nan, 0.0))
    h.send_goal(GOAL, frame='map')
    h.spin(0.5)
    assert h.spin(3.0, until=lambda: int(h.diags[-1]['clouds_dropped']) >= dropped + 2
                  and int(h.diags[-1]['goals_dropped']) >= 2), h.diags[-1]
    h.cloud_frame = 'odom'
    count = len(h.cmds)
    # 25 Hz nominal, but beside CI's other tests on 2 cores a second held 5 commands while
    # the node re-planned (885f8dd's CI): what holds on every run is that it keeps commanding.
    assert h.spin(10.0, until=lambda: len(h.cmds) > count + 15), (len(h.cmds) - count)
    assert h.proc.poll() is None
    log = h.log.read_text()
    assert 'bad_size' in log and 'missing_field' in log and "unknown frame 'map'" in log


@pytest.mark.slow
def test_goal_in_the_base_frame_is_relative_to_the_robot(harness):
    h = harness
    h.spin(0.5)
    x, y, yaw = h.x, h.y, h.yaw
    h.send_goal((2.0, 0.5), frame='base_link')
    expected = (x + 2.0 * math.cos(yaw) - 0.5 * math.sin(yaw),
                y + 2.0 * math.sin(yaw) + 0.5 * math.cos(yaw))

    def moved():
        goal = [float(v) for v in h.diags[-1]['goal'].split(',')]
        return math.hypot(goal[0] - expected[0], goal[1] - expected[1]) < 0.1

    assert h.spin(3.0, until=moved), (expected, h.diags[-1]['goal'])


def _drive_with_resent_and_moved_goals(h):
    """Send the far goal, then (once on its way) it twice more and a moved one twice.

    Returns the commands sent while the robot was more than 1.5 m from the goal, their zero
    indices, the non-ok statuses since the resends began, and the replans before them.
    """
    def heading_there():  # on its way to this goal, not still turning from the last test's
        bearing = math.atan2(target[1] - h.y, target[0] - h.x)
        travel = h.yaw + (math.pi if h.v < 0.0 else 0.0)  # a goal behind may be backed to
        return (h.moving() and h.diags[-1]['goal'] == f'{target[0]:.2f},{target[1]:.2f}'
                and math.cos(bearing - travel) > 0.8
                and math.hypot(target[0] - h.x, target[1] - h.y) > 4.0)  # room to judge

    # On a loaded machine late cycles brake it (stale_check) now and then, and a goal can be
    # reached (or nearly) before a diagnostics message shows the robot on its way with room
    # left: then the other end.
    for _ in range(3):
        target = h.far_goal()
        h.send_goal(target)
        if h.spin(40.0, until=heading_there):
            break
    else:
        raise AssertionError(h.diags[-1])
    first, first_diag = len(h.cmds), len(h.diags)
    replans = int(h.diags[-1]['replans'])
    moved = (target[0], target[1] + 0.4)
    away = []  # the robot's distance to the goal as each command came

    def note():
        away.extend([math.hypot(goal[0] - h.x, goal[1] - h.y)] * (len(h.cmds) - first
                                                                  - len(away)))
        return False

    for goal in (target, target, moved, moved):
        h.send_goal(goal)
        h.spin(1.0, until=note)
    # Near the goal the plan ends and the robot brakes to rest: judge the drive before that.
    commands = [m for (_, m), d in zip(h.cmds[first:], away) if d > 1.5]
    assert len(commands) > 60, away
    zeros = [i for i, m in enumerate(commands) if m.linear.x == 0.0 and m.angular.z == 0.0]
    not_ok = [(d['status'], d['message']) for d in h.diags[first_diag:] if d['status'] != 'ok']
    return moved, zeros, not_ok, replans


@pytest.mark.slow
def test_a_resent_or_moved_goal_replans_without_stopping(harness):
    h = harness
    late = {'stale_odom', 'no_cloud', 'stale_check'}
    restarts = []
    for _ in range(3):
        moved, zeros, not_ok, replans = _drive_with_resent_and_moved_goals(h)
        restarts += [m for _, m in not_ok if m.startswith('new goal')]
        if not zeros or not late & {status for status, _ in not_ok}:
            break
        # The node stopped for inputs it got late (a clean-clone CI run on the 2-core machine
        # saw odometry 0.52 s old and a cloud 2.6 s old there) or cycles that came late
        # (stale_check, on both drives of ee5a94e's clean clone), not for the goals:
        # drive again.
    assert not restarts, restarts  # no resent or moved goal stopped the plan, on any drive
    assert not zeros or late & {status for status, _ in not_ok}, \
        (zeros, not_ok, h.log.read_text()[-2000:])
    assert int(h.diags[-1]['replans']) > replans  # the moved goal was planned to
    assert h.diags[-1]['goal'] == f'{moved[0]:.2f},{moved[1]:.2f}'


def _logged_at(h, text, seconds):
    """The stamp (s, system clock) of the node's first log line with ``text``, or None."""
    found = []

    def logged():
        found[:] = [line for line in h.log.read_text().splitlines() if text in line]
        return bool(found)

    if not h.spin(seconds, until=logged):
        return None
    return float(re.search(r'\[(\d+\.\d+)\]', found[0]).group(1))


@pytest.mark.slow
def test_parameters_change_at_run_time_and_read_only_ones_refuse(harness):
    h = harness
    h.send_goal(h.far_goal())
    assert h.spin(20.0, until=h.moving), h.diags[-1]
    result, = h.set_parameters(tracking__v_max=0.15)
    assert result.successful, result.reason
    applied = _logged_at(h, 'parameters applied: tracking.v_max = 0.15', 10.0)
    assert applied is not None, h.log.read_text()[-3000:]
    # Judged by when the node sent each command (a loaded test process reads them late):
    # from the change on the speed never rises past the limit, braking to it at the
    # deceleration limit (1 m/s^2: within 1 s), and it drives at up to the limit after that.
    assert h.spin(15.0, until=lambda: h.sent[-1] > applied + 4.0)
    after = [(sent, abs(m.linear.x)) for (_, m), sent in zip(h.cmds, h.sent) if sent > applied]
    rises = [(a, b) for (_, a), (_, b) in zip(after, after[1:]) if b > max(a, 0.15) + 1e-9]
    assert not rises, (rises, h.log.read_text()[-3000:])
    settled = [v for sent, v in after if sent > applied + 1.0]
    assert settled and max(settled) <= 0.15 + 1e-9 and max(settled) > 0.02, (
        settled, h.diags[-3:], h.log.read_text()[-3000:])
    result, = h.set_parameters(patch_radius=5.0)
    assert not result.successful and 'read-only' in result.reason
    result, = h.set_parameters(min_tipover_deg=-1.0)
    assert not result.successful and 'out of range' in result.reason
    results = h.set_parameters(tracking__a_max=0.5, tracking__v_max=1.0)
    assert all(r.successful for r in results), results


def _silent_after(h, wall):
    return [m for t, m in h.cmds if t > wall]


@pytest.mark.slow
def test_stop_topic_and_service_halt_clear_and_go_silent(harness):
    h = harness
    for stop in ('topic', 'service'):
        h.send_goal(h.far_goal())
        assert h.spin(30.0, until=h.moving), h.diags[-1]
        plans, marker_msgs = len(h.plans), len(h.markers)
        if stop == 'topic':
            h.stop_pub.publish(Empty())
            assert h.spin(2.0, until=lambda: h.diags[-1]['goal'] == 'none')
        else:
            response = h.call(h.stop_client, Trigger.Request())
            assert response.success, response.message
        h.spin(0.3)
        last = h.cmds[-1][1]
        assert (last.linear.x, last.angular.z) == (0.0, 0.0)
        quiet = time.monotonic()
        h.spin(1.5)
        assert _silent_after(h, quiet) == [], 'idle: no cmd_vel after one zero'
        assert any(len(p.poses) == 0 for p in h.plans[plans:]), 'an empty plan clears RViz'
        assert any(m.action == m.DELETEALL for a in h.markers[marker_msgs:] for m in a.markers)
        assert h.diags[-1]['status'] == 'no_goal'


def _moving_cmd(msg):
    return abs(msg.linear.x) > 1e-9 or abs(msg.angular.z) > 1e-9


@pytest.mark.slow
def test_a_stalled_planning_cycle_brakes_the_robot_to_rest(harness):
    """No cycle for 10 s (replan_period_s 10): at rest within 1 s of max_check_age_s."""
    h = harness
    h.send_goal(h.far_goal())
    assert h.spin(30.0, until=h.moving), h.diags[-1]
    results = h.set_parameters(max_check_age_s=1.0, replan_period_s=10.0)
    assert all(r.successful for r in results), results
    stalled = time.monotonic()
    assert h.spin(6.0, until=lambda: h.diags[-1]['status'] == 'stale_check'), h.diags[-1]
    h.spin(1.5)
    moving = [t for t, m in h.cmds if t > stalled and _moving_cmd(m)]
    # The last check came at most one period (0.5 s) before the change.
    assert moving and moving[-1] - stalled <= 0.5 + 1.0 + 1.0, moving[-1] - stalled
    assert not _moving_cmd(h.cmds[-1][1])
    speeds = [abs(m.linear.x) for t, m in h.cmds if t > stalled]
    assert any(0.0 < v < max(speeds) for v in speeds[speeds.index(max(speeds)):]), \
        'it brakes through intermediate speeds, not at once'
    results = h.set_parameters(max_check_age_s=0.0, replan_period_s=0.5)
    assert all(r.successful for r in results), results
    assert h.spin(20.0, until=h.moving), (h.diags[-1], h.log.read_text()[-3000:])


@pytest.mark.slow
def test_the_emergency_stop_halts_at_once_and_releases(harness):
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Bool
    h = harness
    estop = h.node.create_publisher(
        Bool, 'emergency_stop', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        h.send_goal(h.far_goal())
        assert h.spin(30.0, until=h.moving), h.diags[-1]
        estop.publish(Bool(data=True))
        engaged = time.monotonic()
        assert h.spin(3.0, until=lambda: h.diags[-1]['status'] == 'emergency_stop'), \
            h.diags[-1]
        moving = [t for t, m in h.cmds if t > engaged and _moving_cmd(m)]
        assert not moving or moving[-1] - engaged < 0.3, 'hard stop: zero within a control tick'
        plans, replans = len(h.plans), int(h.diags[-1]['replans'])
        h.spin(3.0)
        assert not any(_moving_cmd(m) for t, m in h.cmds if t > engaged + 0.3)
        # A cycle in flight when it engaged still ends and counts its latency (seen on a
        # loaded machine, 8be0c44's clean clone), but installs and publishes nothing; none
        # starts after it.
        in_flight = int(h.diags[-1]['replans'])
        assert len(h.plans) == plans and in_flight <= replans + 1, 'plans nothing'
        h.spin(1.5)
        assert len(h.plans) == plans and int(h.diags[-1]['replans']) == in_flight, \
            'plans nothing'
        assert h.diags[-1]['goal'] != 'none', 'the goal is kept'
        estop.publish(Bool(data=False))
        assert h.spin(20.0, until=h.moving), h.diags[-1]
    finally:  # released whatever failed, or the module's later tests meet it engaged
        estop.publish(Bool(data=False))
        h.spin(0.3)
        h.node.destroy_publisher(estop)


@pytest.mark.slow
def test_a_given_up_goal_brakes_then_goes_silent(harness):
    h = harness
    h.send_goal(h.far_goal())
    assert h.spin(30.0, until=h.moving), h.diags[-1]
    result, = h.set_parameters(min_tipover_deg=80.0)  # no ground is safe to stand on
    assert result.successful, result.reason
    assert h.spin(10.0, until=lambda: h.diags[-1]['status'] == 'goal_unsafe'), h.diags[-1]
    h.spin(1.5)
    quiet = time.monotonic()
    h.spin(1.5)
    assert _silent_after(h, quiet) == [], 'a terminal outcome is idle: one zero, then silence'
    assert not _moving_cmd(h.cmds[-1][1])
    result, = h.set_parameters(min_tipover_deg=10.0)
    assert result.successful, result.reason


@pytest.mark.slow
def test_sigterm_stops_the_robot_and_exits_cleanly(harness):
    h = harness
    h.send_goal(h.far_goal())
    assert h.spin(30.0, until=h.moving), h.diags[-1]
    plans = len(h.plans)
    os.killpg(h.proc.pid, signal.SIGTERM)
    assert h.spin(20.0, until=lambda: h.proc.poll() is not None)
    h.spin(0.5)
    assert h.proc.wait(timeout=5) == 0, h.log.read_text()[-3000:]
    last = h.cmds[-1][1]
    assert (last.linear.x, last.angular.z) == (0.0, 0.0), 'zero on the way out'
    assert any(len(p.poses) == 0 for p in h.plans[plans:])
    assert 'replans, latency p50' in h.log.read_text()


def test_help_and_bad_arguments():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    module = [sys.executable, '-m', 'uneven_planner.ros.planner_node']
    done = subprocess.run(module + ['--help'], cwd=root, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and 'ros-args' in done.stdout and 'min_tipover_deg' in done.stdout
    done = subprocess.run(module + ['--bogus'], cwd=root, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and 'unknown arguments' in done.stderr
    for value, words in (('pose_model:=bogus', 'pose_model must be one of paper, reduced'),
                         ('map_reduce:=median', 'map_reduce must be one of mean, max')):
        done = subprocess.run(module + ['--ros-args', '-p', value], cwd=root, timeout=120,
                              capture_output=True, text=True,
                              env=dict(os.environ, ROS_DOMAIN_ID=str(free_domain())))
        assert done.returncode == 1 and words in done.stderr, done.stderr
        assert 'Traceback' not in done.stderr + done.stdout


def _flatten(tree, prefix=''):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _flatten(value, f'{prefix}{key}.')
        else:
            yield prefix + key, value


def test_planner_yaml_lists_every_parameter_with_its_type():
    from uneven_planner.ros.planner_params import PARAMETERS, PLANNER_PARAMETERS, unknown_names
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'config', 'planner.yaml')) as stream:
        values = dict(_flatten(yaml.safe_load(stream)['/**']['ros__parameters']))
    declared = {spec.name: spec.default for spec in PARAMETERS}
    assert set(values) == set(declared)
    for name, default in declared.items():
        assert type(values[name]) is type(default), name  # ROS parameters are strictly typed
        if isinstance(default, list):
            assert [type(v) for v in values[name]] == [type(v) for v in default], name
    for spec in PLANNER_PARAMETERS:  # the optimiser's tuning lives in PlannerConfig
        assert values[spec.name] == spec.default, f'update {spec.name} in planner.yaml'
    with open(os.path.join(root, 'config', 'husky_a200.yaml')) as stream:
        a200 = dict(_flatten(yaml.safe_load(stream)['/**']['ros__parameters']))
    assert unknown_names(a200) == []
    for name, value in a200.items():
        assert type(value) is type(declared[name]), name
    assert a200['vehicle.wheel_radius'] == 0.1651 and a200['vehicle.half_width'] == 0.2775
    assert unknown_names(['tracking.vmax', 'use_sim_time', 'goal_tolerance']) == ['tracking.vmax']
