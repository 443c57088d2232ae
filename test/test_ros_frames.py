"""ros.frames on a real install: the sensor mount from tf2, the attitude from the odometry.

A tf buffer stand-in serves what a stock Husky publishes: the static base_link -> lidar_link
mount and a 2-D odom -> base_link (no z, roll or pitch, as from a 2-D EKF) while the robot
stands on a slope. Clouds must be placed by the mount and the attitude-completed odometry,
never by the 2-D transform.
"""

import math

import numpy as np
import pytest

from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.transforms import Extrinsics, rpy_to_quat
from uneven_planner.ros.frames import Frames

MOUNT = Extrinsics((0.1, 0.0, 0.6), (0.0, 0.05, 0.0))  # the real mount, in tf_static
PARAMETERS = Extrinsics((0.0, 0.0, 0.495), (0.0, 0.0, 0.0))  # lidar_xyz / lidar_rpy
ROBOT = OdomState(x=2.0, y=1.0, z=0.8, roll=0.15, pitch=-0.2, yaw=0.5, vx=0.0, vy=0.0,
                  yaw_rate=0.0, stamp=5.0)  # completed: z, roll and pitch of the slope


class SlopeTfBuffer:
    """tf2_ros.Buffer's lookup_transform with a static mount and a 2-D odom -> base_link."""

    def __init__(self, mount=True):
        self.mount = mount
        self.lookups = []

    def lookup_transform(self, target, source, when):
        from geometry_msgs.msg import TransformStamped
        self.lookups.append((target, source))
        t = TransformStamped()
        if (target, source) == ('base_link', 'lidar_link') and self.mount:
            xyz, rpy = MOUNT.xyz, MOUNT.rpy
        elif (target, source) == ('odom', 'base_link'):
            xyz, rpy = (ROBOT.x, ROBOT.y, 0.0), (0.0, 0.0, ROBOT.yaw)  # 2-D: flat
        elif (target, source) == ('odom', 'lidar_link') and self.mount:
            xyz, rpy = MOUNT.then(Extrinsics((ROBOT.x, ROBOT.y, 0.0), (0.0, 0.0, ROBOT.yaw))
                                  ).xyz, (0.0, 0.0, ROBOT.yaw)
        else:
            raise LookupError(f'{source} -> {target}')
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = xyz
        q = rpy_to_quat(*rpy)
        t.transform.rotation.x, t.transform.rotation.y = float(q[0]), float(q[1])
        t.transform.rotation.z, t.transform.rotation.w = float(q[2]), float(q[3])
        return t


class Log:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def warning(self, text):
        self.lines.append(('warning', text))


class Node:
    def __init__(self):
        self.log = Log()

    def get_logger(self):
        return self.log


def _frames(buffer):
    node = Node()
    frames = Frames(node, 'odom', 'base_link', 'lidar_link', PARAMETERS,
                    lambda stamp, gap: ROBOT)
    frames.buffer = buffer
    return frames, node.log


def _expected(mount):
    base = Extrinsics((ROBOT.x, ROBOT.y, ROBOT.z), (ROBOT.roll, ROBOT.pitch, ROBOT.yaw))
    return mount.then(base)


def test_a_cloud_is_placed_by_the_tf2_mount_and_the_completed_odometry():
    buffer = SlopeTfBuffer()
    frames, log = _frames(buffer)
    points = np.array([[3.0, 0.5, -0.6], [5.0, -1.0, -0.4]])
    got = frames.in_odom('lidar_link', 5.0, 0.1).apply(points)
    assert got == pytest.approx(_expected(MOUNT).apply(points), abs=1e-9)
    # The 2-D odom -> lidar chain would put them ~0.5 m off in z on this slope.
    flat = SlopeTfBuffer().lookup_transform('odom', 'lidar_link', None)
    assert abs(flat.transform.translation.z - _expected(MOUNT).xyz[2]) > 0.3
    assert ('odom', 'lidar_link') not in buffer.lookups
    # The mount is looked up once and logged.
    frames.in_odom('lidar_link', 5.1, 0.1)
    assert buffer.lookups.count(('base_link', 'lidar_link')) == 1
    assert [kind for kind, text in log.lines if 'from tf2' in text] == ['info']


def test_without_the_mount_in_tf2_the_parameters_are_used_with_a_warning():
    frames, log = _frames(SlopeTfBuffer(mount=False))
    points = np.array([[3.0, 0.5, -0.6]])
    got = frames.in_odom('lidar_link', 5.0, 0.1).apply(points)
    assert got == pytest.approx(_expected(PARAMETERS).apply(points), abs=1e-9)
    frames.in_odom('lidar_link', 5.0, 0.1)
    warnings = [text for kind, text in log.lines if kind == 'warning']
    assert len(warnings) == 1 and 'lidar_xyz' in warnings[0] and '/tf_static' in warnings[0]


def test_without_tf2_the_parameters_are_the_mount_and_said_once():
    frames, log = _frames(None)
    got = frames.in_odom('lidar_link', 5.0, 0.1)
    assert got.xyz == pytest.approx(_expected(PARAMETERS).xyz)
    assert [kind for kind, _ in log.lines] == ['info']
    assert frames.in_odom('camera_link', 5.0, 0.1) is None  # unknown without tf2


def test_a_goal_in_a_robot_frame_uses_the_odometry_and_in_map_uses_tf2():
    class MapBuffer(SlopeTfBuffer):
        def lookup_transform(self, target, source, when):
            if (target, source) == ('odom', 'map'):
                from geometry_msgs.msg import TransformStamped
                t = TransformStamped()
                t.transform.translation.x, t.transform.translation.y = 1.0, -2.0
                t.transform.rotation.w = 1.0
                return t
            return super().lookup_transform(target, source, when)

    frames, _ = _frames(MapBuffer())
    x, y = frames.point_in_odom('base_link', 1.0, 0.0)
    assert (x, y) == pytest.approx((ROBOT.x + math.cos(ROBOT.yaw) * math.cos(ROBOT.pitch),
                                    ROBOT.y + math.sin(ROBOT.yaw) * math.cos(ROBOT.pitch)))
    assert frames.point_in_odom('map', 3.0, 4.0) == pytest.approx((4.0, 2.0))
    assert frames.point_in_odom('nowhere', 0.0, 0.0) is None
