"""ROS message types to and from plain numbers and arrays; the only module with message types.

Thin by design: PointCloud2 bytes go through :mod:`uneven_planner.nav.cloud_codec`, rotations
through :mod:`uneven_planner.nav.transforms` (R = Rz(yaw) Ry(pitch) Rx(roll), quaternions
x, y, z, w), so the logic stays testable without rclpy. Everything a sender can get wrong
(NaN, a zero quaternion, a negative time) raises ``ValueError`` (``CloudError`` for clouds,
itself a ``ValueError``), which a node logs and drops.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from sensor_msgs.msg import Imu, PointCloud2, PointField

from uneven_planner.nav.attitude import ImuSample
from uneven_planner.nav.cloud_codec import check_layout, CloudError, decode_xyz, DEFAULT_MAX_POINTS
from uneven_planner.nav.cloud_codec import encode_xyz
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.transforms import matrix_to_rpy, quat_to_matrix, rpy_to_quat
from uneven_planner.nav.transforms import validate_quaternion

__all__ = [
    'CloudError', 'OdomState', 'check_cloud', 'cloud_to_xyz', 'xyz_to_cloud', 'odometry_to_state',
    'make_odometry', 'pose_stamped_to_xy', 'twist_to_vw', 'twist_stamped_to_vw', 'make_twist',
    'make_twist_stamped', 'stamp_to_sec', 'sec_to_stamp', 'path_msg', 'imu_to_sample',
    'make_imu',
]

_NANO = 1_000_000_000
_MAX_STAMP_SEC = 2 ** 31 - 1  # builtin_interfaces/Time.sec is an int32


def stamp_to_sec(stamp: Time) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(seconds: float) -> Time:
    """Return float seconds (finite, >= 0) as a builtin_interfaces/Time, rounded to 1 ns."""
    if not math.isfinite(seconds) or seconds < 0.0 or seconds > _MAX_STAMP_SEC:
        raise ValueError(f'a ROS time must be finite and in 0..2^31 s, got {seconds!r}')
    total = round(seconds * _NANO)
    return Time(sec=total // _NANO, nanosec=total % _NANO)


def cloud_to_xyz(msg: PointCloud2, max_points: int = DEFAULT_MAX_POINTS) -> np.ndarray:
    """Return the finite x, y, z of a PointCloud2 as (M, 3) float64; raise CloudError."""
    return decode_xyz(msg.fields, msg.point_step, msg.row_step, msg.width, msg.height,
                      msg.is_bigendian, msg.data, max_points=max_points)


def check_cloud(msg: PointCloud2, max_points: int = DEFAULT_MAX_POINTS) -> None:
    """Check a PointCloud2's fields and sizes without reading its points; raise CloudError."""
    check_layout(msg.fields, msg.point_step, msg.row_step, msg.width, msg.height, msg.data,
                 max_points=max_points)


def xyz_to_cloud(points: np.ndarray, frame_id: str, stamp: Time) -> PointCloud2:
    """Pack (M, 3) points into an unorganised float32 x, y, z PointCloud2 (height 1)."""
    points = np.asarray(points)
    fields, point_step, row_step, data = encode_xyz(points)
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.height = 1
    msg.width = points.shape[0]
    msg.fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
                  for f in fields]
    msg.is_bigendian = False
    msg.point_step = point_step
    msg.row_step = row_step
    msg.is_dense = bool(np.all(np.isfinite(points)))
    msg.data = data  # bytes: the fast path (a list or memoryview takes 100x longer)
    return msg


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{what} has non-finite values: {array.tolist()}')
    return array


def odometry_to_state(msg: Odometry) -> OdomState:
    """Convert nav_msgs/Odometry (twist in the child frame, per REP-105) to an OdomState.

    Raises ValueError for a NaN / zero / non-unit quaternion or a non-finite position or twist.
    """
    pose = msg.pose.pose
    q = pose.orientation
    rotation = quat_to_matrix((q.x, q.y, q.z, q.w))
    position = _finite((pose.position.x, pose.position.y, pose.position.z), 'odometry position')
    linear, angular = msg.twist.twist.linear, msg.twist.twist.angular
    body_v = _finite((linear.x, linear.y, linear.z), 'odometry linear velocity')
    body_w = _finite((angular.x, angular.y, angular.z), 'odometry angular velocity')
    roll, pitch, yaw = matrix_to_rpy(rotation)
    world_v = rotation @ body_v
    # ZYX Euler rates: yaw' = (sin(roll) w_y + cos(roll) w_z) / cos(pitch), body rates w.
    cos_pitch = max(math.cos(pitch), 1e-6)
    yaw_rate = (math.sin(roll) * body_w[1] + math.cos(roll) * body_w[2]) / cos_pitch
    return OdomState(x=float(position[0]), y=float(position[1]), z=float(position[2]),
                     roll=roll, pitch=pitch, yaw=yaw, vx=float(world_v[0]),
                     vy=float(world_v[1]), yaw_rate=float(yaw_rate),
                     stamp=stamp_to_sec(msg.header.stamp))


def make_odometry(stamp: Time, frame_id: str, child_frame_id: str, xyz: Sequence[float],
                  rpy: Sequence[float], linear_body: Sequence[float] = (0.0, 0.0, 0.0),
                  angular_body: Sequence[float] = (0.0, 0.0, 0.0)) -> Odometry:
    """Build nav_msgs/Odometry: pose in ``frame_id``, twist in ``child_frame_id`` (body)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    position = msg.pose.pose.position
    position.x, position.y, position.z = (float(v) for v in xyz)
    orientation = msg.pose.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = (
        float(v) for v in rpy_to_quat(*rpy))
    linear, angular = msg.twist.twist.linear, msg.twist.twist.angular
    linear.x, linear.y, linear.z = (float(v) for v in linear_body)
    angular.x, angular.y, angular.z = (float(v) for v in angular_body)
    return msg


def imu_to_sample(msg: Imu) -> ImuSample:
    """Convert sensor_msgs/Imu to an ImuSample; no orientation when its covariance[0] is -1.

    Raises ValueError for a NaN or non-unit orientation or non-finite rates / accelerations.
    """
    orientation = None
    if msg.orientation_covariance[0] != -1.0:
        q = msg.orientation
        orientation = tuple(float(v) for v in validate_quaternion((q.x, q.y, q.z, q.w)))
    a, w = msg.linear_acceleration, msg.angular_velocity
    return ImuSample(stamp=stamp_to_sec(msg.header.stamp), orientation=orientation,
                     linear_acceleration=tuple(float(v) for v in _finite(
                         (a.x, a.y, a.z), 'imu linear acceleration')),
                     angular_velocity=tuple(float(v) for v in _finite(
                         (w.x, w.y, w.z), 'imu angular velocity')))


def make_imu(stamp: Time, frame_id: str, rpy: Optional[Sequence[float]],
             angular_velocity: Sequence[float], linear_acceleration: Sequence[float],
             variances: Sequence[float] = (1e-4, 1e-4, 1e-3)) -> Imu:
    """Build sensor_msgs/Imu; ``rpy`` None publishes no orientation (covariance[0] = -1).

    ``variances`` are the diagonal variances of orientation (rad^2), angular velocity
    ((rad/s)^2) and linear acceleration ((m/s^2)^2).
    """
    msg = Imu()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    if rpy is None:
        msg.orientation_covariance[0] = -1.0
    else:
        q = msg.orientation
        q.x, q.y, q.z, q.w = (float(v) for v in rpy_to_quat(*rpy))
        msg.orientation_covariance = _diagonal(variances[0])
    w, a = msg.angular_velocity, msg.linear_acceleration
    w.x, w.y, w.z = (float(v) for v in angular_velocity)
    a.x, a.y, a.z = (float(v) for v in linear_acceleration)
    msg.angular_velocity_covariance = _diagonal(variances[1])
    msg.linear_acceleration_covariance = _diagonal(variances[2])
    return msg


def _diagonal(variance: float) -> np.ndarray:
    """Return a row-major 3x3 covariance with ``variance`` on the diagonal, as a message wants."""
    return np.diag([float(variance)] * 3).ravel()


def pose_stamped_to_xy(msg: PoseStamped) -> tuple[float, float]:
    """Return the (x, y) of a PoseStamped (a planar goal: orientation and z are ignored)."""
    x, y = _finite((msg.pose.position.x, msg.pose.position.y), 'goal position')
    return float(x), float(y)


def twist_to_vw(msg: Twist) -> tuple[float, float]:
    """Return (forward speed linear.x, yaw rate angular.z); ValueError if any part is NaN/Inf.

    The other four components are ignored (a skid-steer base cannot follow them) but must be
    finite too, since a non-finite one marks the whole command as garbage.
    """
    _finite((msg.linear.x, msg.linear.y, msg.linear.z,
             msg.angular.x, msg.angular.y, msg.angular.z), 'twist')
    return float(msg.linear.x), float(msg.angular.z)


def twist_stamped_to_vw(msg: TwistStamped) -> tuple[float, float]:
    """Return (v, omega) of a TwistStamped, as :func:`twist_to_vw`."""
    return twist_to_vw(msg.twist)


def make_twist(v: float, omega: float) -> Twist:
    """Build a Twist with forward speed ``v`` (m/s) and yaw rate ``omega`` (rad/s)."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(omega)
    return msg


def make_twist_stamped(v: float, omega: float, frame_id: str, stamp: Time) -> TwistStamped:
    """Build a TwistStamped (frame usually base_link) with ``v`` and ``omega``."""
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.twist = make_twist(v, omega)
    return msg


def path_msg(frame_id: str, stamp: Time, poses_xyz_rpy: np.ndarray,
             times: Optional[Sequence[float]] = None) -> Path:
    """Build nav_msgs/Path from (K, 6) rows x, y, z, roll, pitch, yaw (full 6-DoF poses).

    ``times`` (K seconds, e.g. the trajectory's sample times in sim time) stamps each pose;
    without it every pose carries the path's stamp.
    """
    rows = _finite(poses_xyz_rpy, 'path poses')
    if rows.ndim != 2 or rows.shape[1] != 6:
        raise ValueError(f'path poses must have shape (K, 6), got {rows.shape}')
    if times is not None and len(times) != rows.shape[0]:
        raise ValueError(f'got {len(times)} times for {rows.shape[0]} path poses')
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    poses = []
    for k, (x, y, z, roll, pitch, yaw) in enumerate(rows.tolist()):
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.header.stamp = stamp if times is None else sec_to_stamp(float(times[k]))
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        q = pose.pose.orientation
        q.x, q.y, q.z, q.w = (float(v) for v in rpy_to_quat(roll, pitch, yaw))
        poses.append(pose)
    msg.poses = poses
    return msg
