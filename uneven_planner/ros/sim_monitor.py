"""The watching node of ``uneven-planner sim``: records topics, sends the goal, tracks outcome.

Two poses are kept: the sim's exact one (``sim/ground_truth``) for what happened to the robot
(the executed track, margins, roll and pitch, path length), and the robot's belief (``odom``,
which drifts like a real base's wheel odometry) for whether it arrived: the goal is given in the
odom frame, as a user gives it, and with no localisation the robot can do no better than stop
where its odometry says the goal is. The report says how far that was from the true goal.
With the localiser stand-in (``localizer``) the goal goes in ``map`` (the sim's world) and
arrival is judged on the exact pose: within the tolerance in truth.
"""

from __future__ import annotations

import math
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, PointCloud2

from uneven_planner.nav.gates import TERMINAL
from uneven_planner.nav.stats import RateMeter
from uneven_planner.nav.transforms import quat_to_rpy
from uneven_planner.ros.conversions import odometry_to_state, stamp_to_sec

MAX_PLAN_SNAPSHOTS = 60
REST_SPEED = 0.05  # m/s
REST_HOLD_S = 1.0  # sim seconds at rest near the goal to count as reached
GOAL_RESEND_S = 2.0  # wall seconds between goal re-sends while the planner ignores it

TOPIC_TYPES = {
    'odom': Odometry, 'sim/ground_truth': Odometry, 'localization': Odometry, 'imu': Imu,
    'points': PointCloud2,
    'plan': Path, 'cmd_vel': Twist,
    'goal_pose': PoseStamped, 'sim/status': DiagnosticArray, 'diagnostics': DiagnosticArray,
    '/clock': Clock,
}
SENSOR_TOPICS = ('points', 'imu')  # published with the sensor-data QoS (best effort)


def _type_name(msg_type) -> str:
    module = msg_type.__module__.split('.')[0]
    return f'{module}/msg/{msg_type.__name__}'


def contact_spells(changes: list[tuple[float, bool]], since: float,
                   until: float) -> list[tuple[float, float]]:
    """Return the (begin, end) sim times in [since, until] of each spell of chassis contact.

    ``changes`` are the sim's (sim time, chassis on the ground) reports, sent on every change,
    in the order received (sorted by time, ties kept in that order); a spell still on at
    ``until`` ends there, one begun before ``since`` begins there.
    """
    spells, on_since = [], None
    for stamp, contact in sorted(changes, key=lambda change: change[0]) + [(until, False)]:
        stamp = min(max(stamp, since), until)
        if on_since is not None and not contact:
            if stamp > on_since:
                spells.append((on_since, stamp))
            on_since = None
        elif contact and on_since is None:
            on_since = stamp
    return spells


class SimMonitor(Node):
    """Subscribes to what both nodes publish; publishes only the goal."""

    def __init__(self, context: rclpy.Context, bag_dir: Optional[str] = None) -> None:
        super().__init__('uneven_planner_sim_monitor', context=context)
        reliable = QoSProfile(depth=50)
        self.track: list[tuple[float, ...]] = []
        self.tipped = False
        self._contacts: list[tuple[float, bool]] = []  # (sim time, chassis on the ground)
        self.replan_latencies_ms: list[float] = []
        self._last_cycle: Optional[int] = None
        self._status_counts: dict[str, int] = {}
        self._planner_status = ''
        self.planner_outcome: Optional[str] = None  # a terminal status of the planner
        self.planner_message = ''
        self._planner_ready = False
        self.attitude_sources: set[str] = set()  # z, roll, pitch sources once a plan is out
        self._plans: list[dict] = []
        self._plan_count = 0
        self._clock = 0.0
        self._cmd_sim = RateMeter(window=None)
        self._cmd_wall = RateMeter(window=None)
        self._rest_since: Optional[float] = None
        self._goal_sent_wall: Optional[float] = None
        self._goal_msg: Optional[PoseStamped] = None
        self.belief: list[tuple[float, ...]] = []  # t, x, y, yaw, vx, vy from odom
        # The sim's exact pose: odom may be 2-D (z, roll, pitch zero) as on a real base.
        self.create_subscription(Odometry, 'sim/ground_truth', self._on_odom, reliable)
        self.create_subscription(Odometry, 'odom', self._on_belief, reliable)
        self.create_subscription(Clock, '/clock', self._on_clock, reliable)
        self.create_subscription(DiagnosticArray, 'sim/status', self._on_sim_status, reliable)
        self.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics, reliable)
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd, reliable)
        self.create_subscription(Path, 'plan', self._on_plan, reliable)
        self._goal_pub = self.create_publisher(PoseStamped, 'goal_pose', QoSProfile(depth=1))
        self._bag = None
        if bag_dir:
            self._open_bag(bag_dir)

    # Recording -------------------------------------------------------------------------
    def _open_bag(self, bag_dir: str) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self._bag = Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        self._bag.open()
        for topic, msg_type in TOPIC_TYPES.items():
            connection = self._bag.add_connection(topic.lstrip('/') if topic != '/clock'
                                                  else '/clock', _type_name(msg_type),
                                                  typestore=typestore)
            # Best-effort publishers (the sim's LiDAR and IMU) match best-effort readers only.
            qos = qos_profile_sensor_data if topic in SENSOR_TOPICS else QoSProfile(depth=50)
            self.create_subscription(msg_type, topic, self._recorder(connection), qos, raw=True)

    def _recorder(self, connection):
        def record(data: bytes) -> None:
            if self._bag is not None:
                self._bag.write(connection, time.time_ns(), data)
        return record

    def close_bag(self) -> None:
        """Finish the rosbag2 (mcap) file, if recording."""
        if self._bag is not None:
            bag, self._bag = self._bag, None
            bag.close()

    # Callbacks -------------------------------------------------------------------------
    def _on_clock(self, msg: Clock) -> None:
        self._clock = stamp_to_sec(msg.clock)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            s = odometry_to_state(msg)
        except ValueError:
            return
        self.track.append((s.stamp, s.x, s.y, s.z, s.roll, s.pitch, s.yaw, s.vx, s.vy))

    def _on_belief(self, msg: Odometry) -> None:
        try:
            s = odometry_to_state(msg)
        except ValueError:
            return
        self.belief.append((s.stamp, s.x, s.y, s.yaw, s.vx, s.vy))

    def _on_sim_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if values.get('tipped', '').lower() == 'true':
                self.tipped = True
            if 'chassis_contact' in values and 'sim_time' in values:
                try:
                    stamp = float(values['sim_time'])
                except ValueError:
                    continue
                self._contacts.append((stamp, values['chassis_contact'].lower() == 'true'))

    def chassis_contacts(self, since: float, until: float) -> list[tuple[float, float]]:
        """Return the spells of chassis contact in [since, until] (``contact_spells``)."""
        return contact_spells(self._contacts, since, until)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'replan_latency_ms' not in values and 'status' not in values:
                continue
            reason = values.get('status', status.message)
            self._planner_status = reason
            if reason in TERMINAL and self._goal_msg is not None:
                self.planner_outcome = reason
                self.planner_message = status.message
            self._planner_ready = self._planner_ready or values.get('ready') == 'true'
            # From the goal's first plan on: before it nothing was commanded, and the source
            # may still be 'level' for the few ms between activation and the first IMU sample.
            if (self._goal_msg is not None and self._plans and values.get('ready') == 'true'
                    and values.get('attitude_source', 'none') != 'none'):
                self.attitude_sources.add(values['attitude_source'])
            cycle = values.get('cycle')
            try:
                cycle_no = int(cycle) if cycle is not None else None
                latency = float(values.get('replan_latency_ms', 'nan'))
            except ValueError:
                continue
            if cycle_no is not None and cycle_no != self._last_cycle and math.isfinite(latency):
                self._last_cycle = cycle_no
                self.replan_latencies_ms.append(latency)
                self._status_counts[reason] = self._status_counts.get(reason, 0) + 1

    def _on_cmd(self, msg: Twist) -> None:
        self._cmd_sim.tick(self._clock)
        self._cmd_wall.tick(time.monotonic())

    def _on_plan(self, msg: Path) -> None:
        self._plan_count += 1
        if len(msg.poses) == 0:
            return
        xy = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        rpy = [quat_to_rpy((p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                            p.pose.orientation.w)) for p in msg.poses]
        snap = {'t': stamp_to_sec(msg.header.stamp), 'x': [p[0] for p in xy],
                'y': [p[1] for p in xy], 'z': [p.pose.position.z for p in msg.poses],
                'roll': [a[0] for a in rpy], 'pitch': [a[1] for a in rpy],
                'yaw': [a[2] for a in rpy],
                'stamps': [stamp_to_sec(p.header.stamp) for p in msg.poses]}
        if len(self._plans) >= MAX_PLAN_SNAPSHOTS:
            self._plans = self._plans[::2]
        self._plans.append(snap)

    # Queries ---------------------------------------------------------------------------
    def ready(self) -> bool:
        """Both nodes are up: the sim publishes odometry, the planner is compiled and active."""
        return bool(self.track) and bool(self.belief) and self._planner_ready

    def sim_time(self) -> float:
        """Latest sim time seen (clock or odometry)."""
        return max(self._clock, self.track[-1][0] if self.track else 0.0)

    def send_goal(self, goal: tuple[float, float], frame: str = 'odom') -> None:
        """Publish the goal on ``goal_pose`` in ``frame``, with no heading."""
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
        msg.pose.orientation.w = 0.0  # all zeros: no heading (the identity would be yaw 0)
        self._goal_msg = msg
        self._goal_sent_wall = time.monotonic()
        self._goal_pub.publish(msg)

    def resend_goal_if_ignored(self, goal: tuple[float, float]) -> None:
        """Re-publish the goal while the planner still reports having none (discovery races)."""
        if (self._goal_msg is not None and self._planner_status in ('', 'no_goal')
                and time.monotonic() - self._goal_sent_wall > GOAL_RESEND_S):
            self.send_goal(goal, self._goal_msg.header.frame_id)

    def at_rest_near(self, goal: tuple[float, float], tolerance: float,
                     in_truth: bool = False) -> bool:
        """The robot has stood within ``tolerance`` of the goal REST_HOLD_S.

        By its odometry, or with ``in_truth`` by the exact pose (the goal then in the world).
        """
        if in_truth:
            if not self.track:
                return False
            t, x, y, _, _, _, _, vx, vy = self.track[-1]
        elif not self.belief:
            return False
        else:
            t, x, y, _, vx, vy = self.belief[-1]
        if math.hypot(x - goal[0], y - goal[1]) <= tolerance and math.hypot(vx, vy) < REST_SPEED:
            if self._rest_since is None:
                self._rest_since = t
            return t - self._rest_since >= REST_HOLD_S
        self._rest_since = None
        return False

    def final_errors(self, goal: tuple[float, float], in_truth: bool = False) -> dict:
        """Final distances to ``goal`` (believed and true) and the odometry's error then.

        ``final_distance_m`` is judged in the odom frame (what ``reached`` means; with
        ``in_truth``, a goal in the world, it is the true distance, as ``reached`` is then),
        ``true_final_distance_m`` from the exact pose; ``odom_error_m`` and
        ``odom_yaw_error_deg`` compare the last odometry with the exact pose of the same stamp
        (the nearest one recorded). NaN where a pose is missing.
        """
        nan = float('nan')
        if not self.belief or not self.track:
            return {'final_distance_m': nan, 'true_final_distance_m': nan,
                    'odom_error_m': nan, 'odom_yaw_error_deg': nan}
        t, x, y, yaw = self.belief[-1][:4]
        truth = min(self.track[-200:], key=lambda row: abs(row[0] - t))
        yaw_error = math.atan2(math.sin(yaw - truth[6]), math.cos(yaw - truth[6]))
        true_distance = math.hypot(truth[1] - goal[0], truth[2] - goal[1])
        return {'final_distance_m': (true_distance if in_truth else
                                     math.hypot(x - goal[0], y - goal[1])),
                'true_final_distance_m': true_distance,
                'odom_error_m': math.hypot(x - truth[1], y - truth[2]),
                'odom_yaw_error_deg': math.degrees(yaw_error)}

    def track_array(self, since: float = -math.inf) -> np.ndarray:
        """(K, 9) t, x, y, z, roll, pitch, yaw, vx, vy from odometry at or after ``since``."""
        rows = [r for r in self.track if r[0] >= since]
        return np.asarray(rows, dtype=float).reshape(-1, 9)

    def cmd_rates(self) -> tuple[float, float]:
        """Mean cmd_vel rate in sim time and in wall time, Hz."""
        return self._cmd_sim.rate(), self._cmd_wall.rate()

    def plan_snapshots(self) -> list[dict]:
        """Planned paths seen (thinned to at most MAX_PLAN_SNAPSHOTS)."""
        return list(self._plans)

    def status_counts(self) -> dict[str, int]:
        """Planner cycles per reported status."""
        return dict(self._status_counts)
