"""Message conversions: round trips and the malformed inputs a node must drop, no node needed."""

import math

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField

from uneven_planner.nav.transforms import rotation_matrix
from uneven_planner.ros import conversions
from uneven_planner.ros.conversions import CloudError


def test_stamp_round_trip_and_limits():
    for seconds in (0.0, 1e-9, 0.5, 12.25, 1234567.000000001):
        stamp = conversions.sec_to_stamp(seconds)
        assert 0 <= stamp.nanosec < 1_000_000_000
        assert conversions.stamp_to_sec(stamp) == pytest.approx(seconds, abs=1e-9)
    stamp = conversions.sec_to_stamp(2.9999999999)  # rounds up into the next second
    assert (stamp.sec, stamp.nanosec) == (3, 0)
    for bad in (-0.1, math.nan, math.inf, 2.0 ** 32):
        with pytest.raises(ValueError):
            conversions.sec_to_stamp(bad)


def test_cloud_round_trip():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(1000, 3)) * 5.0
    msg = conversions.xyz_to_cloud(points, 'lidar_link', conversions.sec_to_stamp(3.5))
    assert isinstance(msg, PointCloud2)
    assert (msg.height, msg.width, msg.point_step) == (1, 1000, 12)
    assert msg.header.frame_id == 'lidar_link' and msg.header.stamp.sec == 3
    assert msg.is_dense and not msg.is_bigendian
    assert [f.name for f in msg.fields] == ['x', 'y', 'z']
    decoded = conversions.cloud_to_xyz(msg)
    assert decoded.shape == (1000, 3)
    np.testing.assert_allclose(decoded, points.astype(np.float32), rtol=0, atol=0)


def test_cloud_with_nan_is_not_dense_and_drops_them():
    points = np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 0.0], [4.0, 5.0, 6.0]])
    msg = conversions.xyz_to_cloud(points, 'odom', conversions.sec_to_stamp(0.0))
    assert not msg.is_dense
    np.testing.assert_allclose(conversions.cloud_to_xyz(msg), points[[0, 2]])


def test_cloud_errors():
    msg = conversions.xyz_to_cloud(np.zeros((10, 3)), 'lidar_link',
                                   conversions.sec_to_stamp(0.0))
    with pytest.raises(CloudError) as error:
        conversions.cloud_to_xyz(msg, max_points=5)
    assert error.value.kind == 'too_large'
    msg.fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT32, count=1)]
    with pytest.raises(CloudError) as error:
        conversions.cloud_to_xyz(msg)
    assert error.value.kind == 'missing_field'
    with pytest.raises(CloudError):
        conversions.cloud_to_xyz(PointCloud2())
    with pytest.raises(ValueError):
        conversions.xyz_to_cloud(np.zeros((4, 2)), 'lidar_link', conversions.sec_to_stamp(0.0))


def test_odometry_round_trip_with_world_velocity():
    roll, pitch, yaw = 0.1, -0.2, 2.5
    body_v = np.array([0.7, 0.05, -0.02])
    body_w = np.array([0.01, -0.03, 0.4])
    msg = conversions.make_odometry(conversions.sec_to_stamp(7.25), 'odom', 'base_link',
                                    (1.0, -2.0, 0.3), (roll, pitch, yaw), body_v, body_w)
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    state = conversions.odometry_to_state(msg)
    assert (state.x, state.y, state.z) == pytest.approx((1.0, -2.0, 0.3))
    assert (state.roll, state.pitch, state.yaw) == pytest.approx((roll, pitch, yaw))
    world_v = rotation_matrix(roll, pitch, yaw) @ body_v
    assert (state.vx, state.vy) == pytest.approx(tuple(world_v[:2]))
    assert state.stamp == pytest.approx(7.25)
    # yaw_rate is d(yaw)/dt: compare with a finite difference of the rotation.
    dt = 1e-6
    skew = np.array([[0, -body_w[2], body_w[1]], [body_w[2], 0, -body_w[0]],
                     [-body_w[1], body_w[0], 0]])
    after = rotation_matrix(roll, pitch, yaw) @ (np.eye(3) + skew * dt)
    yaw_after = math.atan2(after[1, 0], after[0, 0])
    assert state.yaw_rate == pytest.approx((yaw_after - yaw) / dt, rel=1e-4)


def test_level_odometry_yaw_rate_is_the_gyro_rate():
    msg = conversions.make_odometry(conversions.sec_to_stamp(0.0), 'odom', 'base_link',
                                    (0, 0, 0), (0, 0, -0.3), (0.5, 0, 0), (0, 0, 0.25))
    state = conversions.odometry_to_state(msg)
    assert state.yaw_rate == pytest.approx(0.25)
    assert (state.vx, state.vy) == pytest.approx((0.5 * math.cos(-0.3), 0.5 * math.sin(-0.3)))


@pytest.mark.parametrize('quaternion', [
    (0.0, 0.0, 0.0, 0.0),          # an uninitialised message
    (math.nan, 0.0, 0.0, 1.0),
    (0.0, 0.0, 0.0, 0.5),          # clearly not unit
    (0.0, 0.0, math.inf, 1.0),
])
def test_bad_quaternions_are_rejected(quaternion):
    msg = Odometry()
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = quaternion
    with pytest.raises(ValueError):
        conversions.odometry_to_state(msg)


def test_nearly_unit_quaternion_is_normalised_and_nan_twist_rejected():
    msg = Odometry()
    msg.pose.pose.orientation.w = 1.02
    assert conversions.odometry_to_state(msg).yaw == 0.0
    msg.twist.twist.linear.x = math.nan
    with pytest.raises(ValueError):
        conversions.odometry_to_state(msg)


def test_pose_stamped_to_xy():
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 3.0, -4.0, 9.0
    assert conversions.pose_stamped_to_xy(msg) == (3.0, -4.0)  # zero quaternion is fine
    msg.pose.position.y = math.nan
    with pytest.raises(ValueError):
        conversions.pose_stamped_to_xy(msg)


def test_twist_helpers():
    twist = conversions.make_twist(0.5, -0.25)
    assert conversions.twist_to_vw(twist) == (0.5, -0.25)
    stamped = conversions.make_twist_stamped(0.3, 0.1, 'base_link',
                                             conversions.sec_to_stamp(1.0))
    assert stamped.header.frame_id == 'base_link'
    assert conversions.twist_stamped_to_vw(stamped) == pytest.approx((0.3, 0.1))
    for field, axis in (('linear', 'x'), ('angular', 'z'), ('linear', 'y'), ('angular', 'x')):
        bad = Twist()
        setattr(getattr(bad, field), axis, math.inf if axis == 'y' else math.nan)
        with pytest.raises(ValueError):
            conversions.twist_to_vw(bad)


def test_path_msg_carries_full_orientations_and_times():
    rows = np.array([[0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
                     [1.0, 0.5, 0.2, 0.05, -0.1, 0.4],
                     [2.0, 1.5, 0.3, -0.2, 0.15, 1.2]])
    stamp = conversions.sec_to_stamp(10.0)
    path = conversions.path_msg('odom', stamp, rows)
    assert path.header.frame_id == 'odom' and len(path.poses) == 3
    for row, pose in zip(rows, path.poses):
        assert pose.header.frame_id == 'odom' and pose.header.stamp == stamp
        p, q = pose.pose.position, pose.pose.orientation
        assert (p.x, p.y, p.z) == pytest.approx(tuple(row[:3]))
        odom = Odometry()
        odom.pose.pose.orientation = q
        state = conversions.odometry_to_state(odom)
        assert (state.roll, state.pitch, state.yaw) == pytest.approx(tuple(row[3:]))
    timed = conversions.path_msg('odom', stamp, rows, times=[10.0, 10.2, 10.4])
    assert [conversions.stamp_to_sec(p.header.stamp) for p in timed.poses] == pytest.approx(
        [10.0, 10.2, 10.4])
    assert conversions.path_msg('odom', stamp, np.zeros((0, 6))).poses == []
    with pytest.raises(ValueError):
        conversions.path_msg('odom', stamp, rows[:, :3])
    with pytest.raises(ValueError):
        conversions.path_msg('odom', stamp, rows, times=[0.0])
    with pytest.raises(ValueError):
        conversions.path_msg('odom', stamp, rows * math.nan)
