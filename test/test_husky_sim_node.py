"""husky_sim_node as a child process, probed over real ROS 2 topics on a private domain."""

import collections
import math
import os
import signal
import subprocess
import sys
import time

from claimed_domains import free_domain
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, PointCloud2
from uneven_planner.core.terrain_file import save_terrain, TerrainGrid
from uneven_planner.nav.attitude import roll_pitch_from_gravity
from uneven_planner.nav.transforms import quat_to_rpy, rotation_matrix
from uneven_planner.ros import conversions
from uneven_planner.ros import husky_sim_node
from uneven_planner.sim.lidar import DEFAULT_MOUNT
from uneven_planner.sim.terrains import make_terrain
import yaml

pytestmark = pytest.mark.slow

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STARTUP_S = 40.0  # rclpy + JAX + PyBullet imports and the heightfield, on a busy 2-core box
CMD_TIMEOUT_S = 0.5
BASE_LINK_HEIGHT = 0.14493  # base_link above the ground contact plane (husky.urdf)
# config/sim.yaml senses as a real Husky (2-D drifting odometry, a noisy LiDAR); these tests
# compare odom and the points with the exact pose, so they switch that off.
EXACT_SENSING = ('odom_2d:=false', 'lidar_range_noise_m:=0.0', 'lidar_dropout:=0.0',
                 'odom_scale_error:=0.0', 'odom_yaw_drift_deg_per_m:=0.0')


def _gentle_terrain(path):
    grid = make_terrain('hills', 3, size=12.0)
    grid = TerrainGrid(grid.heights * 0.3, grid.resolution, grid.origin)  # slopes <= ~5 deg
    save_terrain(path, grid)
    return grid


def _tilted_terrain(path, roll_deg):
    """Plane rising towards +y: a robot heading along +x stands at ``roll_deg`` roll."""
    coords = np.arange(-40, 41) * 0.1
    gx, gy = np.meshgrid(coords, coords)
    grid = TerrainGrid.centered(gy * math.tan(math.radians(roll_deg)), 0.1)
    save_terrain(path, grid)
    return grid


class SimProcess:
    """The node under test plus a probe node in this process, on one random domain."""

    def __init__(self, log_path, terrain_path, *params):
        self.domain = free_domain()
        os.environ['ROS_DOMAIN_ID'] = str(self.domain)
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        args = ['-p', f'terrain_file:={terrain_path}', '-p', 'start_pose:=[0.0, 0.0, 0.0]',
                '-p', f'cmd_timeout_s:={CMD_TIMEOUT_S}']
        for param in params:
            args += ['-p', param]
        self.log_path = log_path
        self._log = open(log_path, 'w')
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'uneven_planner.ros.husky_sim_node', '--ros-args',
             '--params-file', os.path.join(REPO, 'config', 'sim.yaml')] + args,
            env=env, stdout=self._log, stderr=subprocess.STDOUT)
        try:
            self.context = rclpy.Context()
            rclpy.init(context=self.context, domain_id=self.domain)
            self.node = rclpy.create_node('sim_probe', context=self.context)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
            self.odom = collections.deque(maxlen=500)
            self.clock = collections.deque(maxlen=500)
            self.clouds = collections.deque(maxlen=5)
            self.status = collections.deque(maxlen=50)
            self.truth = collections.deque(maxlen=500)
            self.imu = collections.deque(maxlen=500)
            self.clouds_odom = collections.deque(maxlen=5)
            self.node.create_subscription(Odometry, 'sim/ground_truth',
                                          lambda m: self.truth.append(m), 50)
            self.node.create_subscription(Imu, 'imu', lambda m: self.imu.append(m),
                                          qos_profile_sensor_data)
            self.node.create_subscription(PointCloud2, 'points_odom',
                                          lambda m: self.clouds_odom.append(m),
                                          qos_profile_sensor_data)
            self.node.create_subscription(Odometry, 'odom', lambda m: self.odom.append(m), 50)
            self.node.create_subscription(Clock, '/clock', lambda m: self.clock.append(m), 50)
            self.node.create_subscription(PointCloud2, 'points',
                                          lambda m: self.clouds.append(m),
                                          qos_profile_sensor_data)
            self.node.create_subscription(DiagnosticArray, 'sim/status',
                                          lambda m: self.status.append(m), 10)
        except BaseException:
            self.process.kill()
            self.process.wait(timeout=10)
            self._log.close()
            raise

    def spin_until(self, predicate, timeout):
        """Spin the probe until ``predicate()`` holds; fail after ``timeout`` wall seconds."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if self.process.poll() is not None:
                pytest.fail(f'husky_sim_node exited ({self.process.returncode}):\n{self.log()}')
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s; sim log:\n{self.log()}')
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds):
        """Spin the probe for ``seconds`` wall seconds."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def sim_time(self):
        return conversions.stamp_to_sec(self.clock[-1].clock) if self.clock else -1.0

    def wait_sim(self, seconds, timeout):
        """Spin until the sim clock has advanced ``seconds``."""
        self.spin_until(lambda: bool(self.clock), STARTUP_S)
        end = self.sim_time() + seconds
        self.spin_until(lambda: self.sim_time() >= end, timeout)

    def log(self):
        self._log.flush()
        with open(self.log_path) as stream:
            return stream.read()[-4000:]

    def close(self):
        try:
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)
        finally:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
            self.process.kill()  # no-op if it exited; SIGKILL if it hung
            self.process.wait(timeout=10)
            self._log.close()


@pytest.fixture(scope='module')
def gentle(tmp_path_factory):
    folder = tmp_path_factory.mktemp('sim')
    grid = _gentle_terrain(folder / 'gentle.npz')
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', '0')  # restored afterwards; SimProcess picks its own
        sim = SimProcess(folder / 'sim.log', folder / 'gentle.npz', *EXACT_SENSING)
        try:
            sim.spin_until(lambda: sim.odom and sim.clouds and sim.status, STARTUP_S)
            yield sim, grid
        finally:
            sim.close()


def odom_and_truth(sim):
    """The latest odom and sim/ground_truth states of one stamp (both published together)."""
    truth = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in sim.truth}
    for msg in reversed(sim.odom):
        match = truth.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if match is not None:
            return conversions.odometry_to_state(msg), conversions.odometry_to_state(match)
    pytest.fail('no odom message has a sim/ground_truth message of the same stamp')


def _expected_attitude(grid, x, y, yaw):
    """Height, roll and pitch of the plane through the terrain under the four wheels."""
    corners = np.array([[0.256, 0.2854], [-0.256, 0.2854], [-0.256, -0.2854], [0.256, -0.2854]])
    c, s = math.cos(yaw), math.sin(yaw)
    planar = corners @ np.array([[c, s], [-s, c]]) + [x, y]
    ground = grid.height_at(planar[:, 0], planar[:, 1])
    design = np.column_stack([np.ones(4), planar[:, 0] - x, planar[:, 1] - y])
    z0, gx, gy = np.linalg.lstsq(design, ground, rcond=None)[0]
    # Slope along the heading (nose up = negative pitch) and across it (left up = positive).
    along = gx * c + gy * s
    across = -gx * s + gy * c
    pitch = -math.atan(along)
    roll = math.atan(across * math.cos(pitch))
    return z0, roll, pitch


def _odom_points(sim, cloud, state, mount_xyz=DEFAULT_MOUNT):
    points = conversions.cloud_to_xyz(cloud)
    body = rotation_matrix(state.roll, state.pitch, state.yaw)
    in_base = points + np.asarray(mount_xyz)
    return in_base @ body.T + [state.x, state.y, state.z]


def _on_terrain_error(grid, points):
    inside = grid.contains(points[:, 0], points[:, 1])
    assert inside.sum() > 300
    pts = points[inside]
    return np.abs(pts[:, 2] - grid.height_at(pts[:, 0], pts[:, 1]))


def test_odom_pose_is_plausible(gentle):
    sim, grid = gentle
    msg = sim.odom[-1]
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    state = conversions.odometry_to_state(msg)
    assert math.hypot(state.x, state.y) < 0.05 and abs(state.yaw) < 0.02
    z0, roll, pitch = _expected_attitude(grid, state.x, state.y, state.yaw)
    assert state.z == pytest.approx(z0 + BASE_LINK_HEIGHT, abs=0.03)
    assert math.degrees(abs(state.roll - roll)) < 1.5
    assert math.degrees(abs(state.pitch - pitch)) < 1.5
    assert abs(state.vx) < 0.02 and abs(state.vy) < 0.02
    assert max(abs(math.degrees(roll)), abs(math.degrees(pitch))) > 0.3  # not trivially flat


def test_clock_advances_and_stamps_follow_it(gentle):
    sim, _ = gentle
    sim.clock.clear()
    start = time.monotonic()
    sim.spin_for(2.0)
    wall = time.monotonic() - start
    times = [conversions.stamp_to_sec(m.clock) for m in sim.clock]
    assert len(times) > 50
    assert all(b >= a for a, b in zip(times, times[1:]))
    assert times[-1] - times[0] > 0.4 * wall  # real time even on a loaded machine: ~1x
    odom_stamp = conversions.stamp_to_sec(sim.odom[-1].header.stamp)
    assert times[-1] - 0.5 < odom_stamp <= times[-1] + 1e-6


def test_points_lie_on_the_terrain(gentle):
    sim, grid = gentle
    cloud = sim.clouds[-1]
    assert cloud.header.frame_id == 'lidar_link'
    state = conversions.odometry_to_state(sim.odom[-1])  # at rest: any recent odom will do
    error = _on_terrain_error(grid, _odom_points(sim, cloud, state))
    assert np.median(error) < 0.03
    assert np.percentile(error, 90) < 0.06


def test_ground_truth_imu_and_odom_frame_cloud_agree_with_3d_odometry(gentle):
    sim, grid = gentle
    sim.spin_until(lambda: sim.truth and sim.imu and sim.clouds_odom, 10.0)
    odom, truth = sim.odom[-1], sim.truth[-1]
    state, exact = conversions.odometry_to_state(odom), conversions.odometry_to_state(truth)
    assert (state.z, state.roll, state.pitch) == pytest.approx(
        (exact.z, exact.roll, exact.pitch), abs=1e-4)  # at rest, 3-D odometry is the truth
    imu = sim.imu[-1]
    assert imu.header.frame_id == 'base_link' and imu.orientation_covariance[0] > 0.0
    sample = conversions.imu_to_sample(imu)
    roll, pitch, _ = quat_to_rpy(sample.orientation)
    assert (roll, pitch) == pytest.approx((exact.roll, exact.pitch), abs=1e-3)
    assert np.linalg.norm(sample.linear_acceleration) == pytest.approx(9.81, abs=0.2)
    assert roll_pitch_from_gravity(sample.linear_acceleration) == pytest.approx(
        (exact.roll, exact.pitch), abs=math.radians(1.0))
    assert np.abs(sample.angular_velocity).max() < 0.05
    cloud = sim.clouds_odom[-1]
    assert cloud.header.frame_id == 'odom'
    error = _on_terrain_error(grid, conversions.cloud_to_xyz(cloud))
    assert np.median(error) < 0.03


def test_status_reports_an_upright_robot(gentle):
    sim, _ = gentle
    sim.status.clear()
    sim.spin_until(lambda: len(sim.status) >= 2, 10.0)
    status = sim.status[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    for key in ('tipped', 'chassis_contact', 'roll_deg', 'pitch_deg', 'sim_time',
                'real_time_factor_achieved'):
        assert key in values
    assert values['tipped'] == 'false' and values['chassis_contact'] == 'false'
    assert status.level != DiagnosticStatus.ERROR
    assert float(values['sim_time']) > 0.0


def test_nan_cmd_vel_is_dropped(gentle):
    sim, _ = gentle
    pub = sim.node.create_publisher(Twist, 'cmd_vel', 10)
    try:
        sim.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        before = conversions.odometry_to_state(sim.odom[-1])
        for value in (math.nan, math.inf):
            bad = Twist()
            bad.linear.x = value
            bad.angular.z = 0.3
            pub.publish(bad)
        sim.wait_sim(1.0, 20.0)
        after = conversions.odometry_to_state(sim.odom[-1])
        assert sim.process.poll() is None
        assert math.hypot(after.x - before.x, after.y - before.y) < 0.02
        assert 'dropped malformed cmd_vel' in sim.log()
    finally:
        sim.node.destroy_publisher(pub)


def test_drive_forward_then_stop_after_the_timeout(gentle):
    sim, _ = gentle
    pub = sim.node.create_publisher(Twist, 'cmd_vel', 10)
    try:
        sim.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        start = conversions.odometry_to_state(sim.odom[-1])
        t0 = sim.sim_time()
        deadline = time.monotonic() + 30.0
        while sim.sim_time() < t0 + 3.0:  # 0.5 m/s at 20 Hz (wall) for 3 sim seconds
            assert time.monotonic() < deadline, 'sim time stalled'
            pub.publish(conversions.make_twist(0.5, 0.0))
            sim.spin_for(0.05)
        t_last = sim.sim_time()
        cruise = [m for m in sim.odom
                  if conversions.stamp_to_sec(m.header.stamp) > t0 + 1.5]
        speeds = [m.twist.twist.linear.x for m in cruise]
        assert len(speeds) > 10
        assert np.mean(speeds) == pytest.approx(0.5, abs=0.08)
        assert np.max(np.abs([m.twist.twist.linear.y for m in cruise])) < 0.1
        moved = conversions.odometry_to_state(sim.odom[-1])
        forward = (moved.x - start.x) * math.cos(start.yaw) + (moved.y - start.y) * math.sin(
            start.yaw)
        assert 1.0 < forward < 1.6  # 3 s at 0.5 m/s less the acceleration ramp
        assert abs(moved.yaw - start.yaw) < 0.1

        # Silence: the base stops within the timeout plus the deceleration ramp (1.5 m/s^2).
        def stopped():
            return bool(sim.odom) and abs(sim.odom[-1].twist.twist.linear.x) < 0.02

        sim.spin_until(stopped, 20.0)
        t_stop = conversions.stamp_to_sec(sim.odom[-1].header.stamp)
        assert t_stop - t_last < CMD_TIMEOUT_S + 0.5 / 1.5 + 0.3
        assert t_stop - t_last > CMD_TIMEOUT_S - 0.1  # it kept going until the timeout
        rest = conversions.odometry_to_state(sim.odom[-1])
        sim.wait_sim(0.5, 20.0)
        final = conversions.odometry_to_state(sim.odom[-1])
        assert math.hypot(final.x - rest.x, final.y - rest.y) < 0.02
        # With the noise off, odom after the drive is the ground truth of the same instant.
        final, exact = odom_and_truth(sim)
        assert (final.x, final.y, final.z, final.roll, final.pitch, final.yaw) == pytest.approx(
            (exact.x, exact.y, exact.z, exact.roll, exact.pitch, exact.yaw), abs=1e-6)
    finally:
        sim.node.destroy_publisher(pub)


def test_sigterm_stops_the_node_cleanly(gentle):
    sim, _ = gentle
    sim.process.send_signal(signal.SIGTERM)
    try:
        assert sim.process.wait(timeout=15) == 0
    finally:
        sim.process.kill()
    assert 'real-time factor' in sim.log()


def test_a_chassis_strike_is_told_from_a_tip_over(tmp_path):
    # A 0.3 m kerb along x between the wheel tracks: the belly sits on it, upright.
    coords = np.arange(-40, 41) * 0.05
    gx, gy = np.meshgrid(coords, coords)
    save_terrain(tmp_path / 'kerb.npz',
                 TerrainGrid.centered(np.where(np.abs(gy) < 0.15, 0.3, 0.0), 0.05))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', '0')
        sim = SimProcess(tmp_path / 'sim.log', tmp_path / 'kerb.npz', *EXACT_SENSING)
        try:
            def struck(after=0.0):
                values = [{kv.key: kv.value for kv in s.status[0].values} for s in sim.status]
                return [v for v in values if v['chassis_contact'] == 'true'
                        and float(v['chassis_contact_s']) > after]

            sim.spin_until(struck, STARTUP_S)
            first = struck()[-1]
            sim.spin_until(lambda: struck(float(first['chassis_contact_s']) + 0.5), 10.0)
            last = sim.status[-1].status[0]
            values = {kv.key: kv.value for kv in last.values}
            assert values['tipped'] == 'false'
            assert last.level == DiagnosticStatus.WARN and 'chassis' in last.message
            assert 'chassis strike at' in sim.log() and 'tip-over at' not in sim.log()
        finally:
            sim.close()


def test_odom_frame_points_twist_stamped_and_tip_over(tmp_path):
    grid = _tilted_terrain(tmp_path / 'tilted.npz', 6.0)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', '0')
        sim = SimProcess(tmp_path / 'sim.log', tmp_path / 'tilted.npz', *EXACT_SENSING,
                         'points_in_odom_frame:=true', 'twist_stamped:=true',
                         'tip_roll_limit_deg:=4.0', 'lidar_azimuth_steps:=90')
        try:
            sim.spin_until(lambda: sim.odom and sim.clouds, STARTUP_S)
            state = conversions.odometry_to_state(sim.odom[-1])
            assert math.degrees(state.roll) == pytest.approx(6.0, abs=0.5)
            cloud = sim.clouds[-1]
            assert cloud.header.frame_id == 'odom'
            error = _on_terrain_error(grid, conversions.cloud_to_xyz(cloud))
            assert np.median(error) < 0.03

            def tipped():
                return any(s.status[0].level == DiagnosticStatus.ERROR for s in sim.status)

            sim.spin_until(tipped, 10.0)
            values = {kv.key: kv.value for kv in sim.status[-1].status[0].values}
            assert values['tipped'] == 'true'

            pub = sim.node.create_publisher(TwistStamped, 'cmd_vel', 10)
            sim.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
            t0 = sim.sim_time()
            while sim.sim_time() < t0 + 1.5:
                pub.publish(conversions.make_twist_stamped(
                    0.4, 0.0, 'base_link', conversions.sec_to_stamp(sim.sim_time())))
                sim.spin_for(0.05)
            moved = conversions.odometry_to_state(sim.odom[-1])
            assert moved.x - state.x > 0.3
            assert sim.log().count('tip-over at') == 1
        finally:
            sim.close()


def test_two_d_odometry_and_a_raw_imu_on_a_side_slope(tmp_path):
    _tilted_terrain(tmp_path / 'tilted.npz', 6.0)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', '0')
        sim = SimProcess(tmp_path / 'sim.log', tmp_path / 'tilted.npz', 'odom_2d:=true',
                         'imu_orientation:=false', 'publish_points_odom:=false',
                         'lidar_azimuth_steps:=90')
        try:
            sim.spin_until(lambda: sim.odom and sim.truth and len(sim.imu) > 20, STARTUP_S)
            state = conversions.odometry_to_state(sim.odom[-1])
            exact = conversions.odometry_to_state(sim.truth[-1])
            assert (state.z, state.roll, state.pitch) == (0.0, 0.0, 0.0)  # exactly: 2-D
            assert math.degrees(exact.roll) == pytest.approx(6.0, abs=0.5)
            assert (state.x, state.y, state.yaw) == pytest.approx(
                (exact.x, exact.y, exact.yaw), abs=0.01)
            assert sim.imu[-1].orientation_covariance[0] == -1.0
            assert conversions.imu_to_sample(sim.imu[-1]).orientation is None
            forces = np.array([conversions.imu_to_sample(m).linear_acceleration
                               for m in list(sim.imu)[-20:]])
            roll, pitch = roll_pitch_from_gravity(forces.mean(axis=0))
            assert (roll, pitch) == pytest.approx((exact.roll, exact.pitch),
                                                  abs=math.radians(0.5))
            sim.spin_for(1.0)
            assert not sim.clouds_odom and sim.clouds
        finally:
            sim.close()


def _run(*args, timeout=60):
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain()))
    return subprocess.run([sys.executable, '-m', 'uneven_planner.ros.husky_sim_node', *args],
                          env=env, capture_output=True, text=True, timeout=timeout)


def test_help_lists_usage_and_every_parameter():
    result = _run('--help')
    assert result.returncode == 0, result.stderr
    assert '--ros-args --params-file config/sim.yaml' in result.stdout
    for spec in husky_sim_node.PARAMETERS:
        assert spec.name in result.stdout


@pytest.mark.parametrize('args, message', [
    (('--ros-args', '-p', 'terrain_file:=/nonexistent/terrain.npz'), 'terrain'),
    (('--ros-args', '-p', 'physics_rate_hz:=240'), 'physics_rate_hz'),
    (('--ros-args', '-p', 'lidar_channels:=0'), 'lidar_channels'),
    (('--ros-args', '-p', 'start_pose:=[100.0, 0.0, 0.0]'), 'inside the terrain'),
    (('--bogus',), 'unknown arguments'),
])
def test_bad_configuration_is_a_one_line_error(args, message):
    result = _run(*args)
    assert result.returncode != 0
    assert 'Traceback' not in result.stderr
    errors = [line for line in result.stderr.splitlines() if 'husky_sim_node: error' in line]
    assert len(errors) == 1 and message in errors[0], result.stderr


def test_sim_yaml_sets_every_parameter_to_its_default():
    with open(os.path.join(REPO, 'config', 'sim.yaml')) as stream:
        params = yaml.safe_load(stream)['husky_sim_node']['ros__parameters']
    specs = {spec.name: spec.default for spec in husky_sim_node.PARAMETERS}
    assert set(params) == set(specs)
    for name, default in specs.items():
        assert params[name] == default and type(params[name]) is type(default), name
        if isinstance(default, list):  # a double array must not be written as integers
            assert all(type(v) is float for v in params[name]), name


def test_localiser_stand_in_publishes_the_true_pose_in_map_with_noise(tmp_path):
    _gentle_terrain(tmp_path / 'gentle.npz')
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', '0')
        sim = SimProcess(tmp_path / 'sim.log', tmp_path / 'gentle.npz', 'localizer_rate_hz:=10.0',
                         'localizer_noise_m:=0.03', 'lidar_azimuth_steps:=90')
        try:
            poses = collections.deque(maxlen=200)
            sim.node.create_subscription(Odometry, 'localization', lambda m: poses.append(m), 50)
            sim.spin_until(lambda: len(poses) >= 30 and sim.truth, STARTUP_S)
            assert {m.header.frame_id for m in poses} == {'map'}
            stamps = [conversions.stamp_to_sec(m.header.stamp) for m in poses]
            assert np.median(np.diff(stamps)) == pytest.approx(0.1, abs=0.01)  # sim time
            truth = conversions.odometry_to_state(sim.truth[-1])  # standing still
            xy = np.array([[conversions.odometry_to_state(m).x,
                            conversions.odometry_to_state(m).y] for m in poses])
            spread = np.std(xy, axis=0)
            assert np.all((spread > 0.015) & (spread < 0.05))  # ~3 cm of noise
            assert np.linalg.norm(xy.mean(axis=0) - [truth.x, truth.y]) < 0.03  # no bias
        finally:
            sim.close()


def test_no_localiser_by_default(gentle):
    sim, _ = gentle
    assert sim.node.count_publishers('localization') == 0
