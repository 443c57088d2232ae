"""Where a frame is in odom, for planner_node's clouds and goals: tf2, else odometry.

tf2 first where it is importable (a full ROS 2 install; the PyPI wheels have none); else the
base frame from the odometry nearest in time and the LiDAR frame through the configured
extrinsics. A goal in a frame on the robot (base, LiDAR) is taken relative to the robot when
it arrives; a goal in any other frame (``map``) is a :class:`WorldGoal`, re-expressed in odom
every planning cycle so it follows the map -> odom correction of a localisation.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Optional

import numpy as np
from rclpy.time import Time
from uneven_planner.nav.pose_history import base_extrinsics, OdomLike
from uneven_planner.nav.transforms import Extrinsics, quat_to_rpy

try:  # a full ROS 2 install has tf2; the PyPI wheels do not
    import tf2_ros
except ImportError:
    tf2_ros = None

GOAL_FOLLOW_M = 0.05  # a world-frame goal that moves this much in odom is re-planned to


@dataclass(frozen=True)
class WorldGoal:
    """A goal as sent, in a world-fixed frame other than odom."""

    frame: str
    x: float
    y: float


class Frames:
    """Pose of a frame in the odom frame at a stamp, or None when unknown."""

    def __init__(self, node: Any, odom: str, base: str, lidar: str, lidar_mount: Extrinsics,
                 pose_at: Callable[[Optional[float], float], Optional[OdomLike]]) -> None:
        """Listen to tf2 on ``node`` where available; ``pose_at`` is the odometry history."""
        self.odom, self.base, self.lidar = odom, base, lidar
        self._mount = lidar_mount
        self._pose_at = pose_at
        self.buffer = None
        if tf2_ros is not None:
            self.buffer = tf2_ros.Buffer()
            self._listener = tf2_ros.TransformListener(self.buffer, node)

    def on_robot(self, frame: str) -> bool:
        """Tell whether ``frame`` is odom or moves with the robot (base, LiDAR)."""
        return frame in (self.odom, self.base, self.lidar)

    def in_odom(self, frame: str, stamp: Optional[float], max_gap: float
                ) -> Optional[Extrinsics]:
        """Return the pose of ``frame`` in odom at ``stamp`` (None: the latest), or None."""
        if self.buffer is not None:
            try:
                when = Time() if stamp is None else Time(nanoseconds=int(stamp * 1e9))
                t = self.buffer.lookup_transform(self.odom, frame, when).transform
                q = t.rotation
                return Extrinsics((t.translation.x, t.translation.y, t.translation.z),
                                  quat_to_rpy((q.x, q.y, q.z, q.w)))
            except Exception:  # noqa: B902 - tf2's lookup errors share no base class here
                pass
        if frame == self.base:
            mount = Extrinsics()
        elif frame == self.lidar:
            mount = self._mount
        else:
            return None
        base = self._pose_at(stamp, max_gap)
        if base is None:
            return None
        return mount.then(base_extrinsics(base))

    def point_in_odom(self, frame: str, x: float, y: float) -> Optional[tuple[float, float]]:
        """Return a planar point of ``frame`` in odom with the latest transform, or None."""
        if frame == self.odom:
            return x, y
        pose = self.in_odom(frame, None, math.inf)
        if pose is None:
            return None
        px, py, _ = pose.apply(np.array([[x, y, 0.0]]))[0]
        return float(px), float(py)

    def follow(self, goal: Optional[WorldGoal], current: Optional[tuple[float, float]]
               ) -> Optional[tuple[float, float]]:
        """Return where a world-frame goal now is in odom if it moved GOAL_FOLLOW_M, else None."""
        if goal is None or current is None:
            return None
        xy = self.point_in_odom(goal.frame, goal.x, goal.y)
        if xy is None or math.hypot(xy[0] - current[0], xy[1] - current[1]) < GOAL_FOLLOW_M:
            return None
        return xy
