"""planner_node: the rclpy shell around the receding-horizon planner.

Subscribes ``points`` (sensor_msgs/PointCloud2, sensor-data QoS), ``odom`` (nav_msgs/Odometry)
and ``goal_pose`` (geometry_msgs/PoseStamped); publishes ``plan`` (nav_msgs/Path in the odom
frame, 6-DoF poses with the predicted z, roll and pitch), ``cmd_vel`` (geometry_msgs/Twist, or
TwistStamped with ``twist_stamped``), ``~/markers`` (visualization_msgs/MarkerArray: the fitted
patch coloured by height, the predicted wheel contacts coloured by tip-over margin, the local
goal) and ``diagnostics`` (diagnostic_msgs/DiagnosticArray).

Threads: the executor (SingleThreadedExecutor, main thread) runs the subscriptions and three
timers on the steady clock (so commands keep coming when sim time stalls): ``cmd_vel`` at
``control_rate_hz``, the map update at ``map_update_rate_hz`` (the newest cloud only: a cloud
callback replaces any unprocessed one, so nothing queues) and diagnostics. One planning
thread compiles the JAX functions at start-up (``receding_horizon.warm_up`` runs every kind
of replan once on synthetic ground, so nothing compiles after 'planner ready'), then re-plans
every ``replan_period_s`` of ROS time; a long solve therefore delays neither commands nor
the map. The logic is in :mod:`uneven_planner.nav.receding_horizon`; this module parses,
transforms and publishes.

Clouds in a frame other than the odom frame are mapped into it with tf2 where it is
importable (a full ROS install), else with the odometry pose nearest to the cloud's stamp and
the ``lidar_xyz`` / ``lidar_rpy`` extrinsics (for ``lidar_frame_id``; identity for
``base_frame_id``). Malformed messages are logged (the first of each kind, then at most every
10 s) and dropped.
"""

from __future__ import annotations

from dataclasses import fields, MISSING
import math
from pathlib import Path
import signal
import sys
import threading
import time
import traceback
from typing import Any, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Twist, TwistStamped
import jax
from nav_msgs.msg import Odometry, Path as PathMsg
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA
from uneven_planner.core.planner import Planner, PlannerConfig
from uneven_planner.core.terrain import height
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.cloud_codec import CloudError
from uneven_planner.nav.pose_history import base_extrinsics
from uneven_planner.nav.receding_horizon import CycleReport
from uneven_planner.nav.receding_horizon import RecedingHorizonConfig, RecedingHorizonPlanner
from uneven_planner.nav.receding_horizon import Status
from uneven_planner.nav.stats import RateMeter
from uneven_planner.nav.transforms import Extrinsics, quat_to_rpy
from uneven_planner.nav.warm_up import warm_up
from uneven_planner.ros.conversions import cloud_to_xyz, make_twist, make_twist_stamped
from uneven_planner.ros.conversions import odometry_to_state, path_msg, pose_stamped_to_xy
from uneven_planner.ros.conversions import sec_to_stamp, stamp_to_sec
from uneven_planner.ros.params import ParamSpec
from visualization_msgs.msg import Marker, MarkerArray

try:  # a full ROS 2 install has tf2; the PyPI wheels do not
    import tf2_ros
except ImportError:
    tf2_ros = None

NODE_NAME = 'planner_node'
LOG_REPEAT_S = 10.0  # a repeated kind of bad input is logged at most this often
PLANNING_POLL_S = 0.05  # wall seconds between checks whether a planning cycle is due
DEFAULT_CACHE_DIR = Path('~/.cache/uneven_planner/jax')
_OK_REASONS = ('ok', 'reached', 'no_goal', 'recovering')
_ERROR_REASONS = ('infeasible', 'unsafe', 'planner_error', 'goal_unsafe', 'unreachable', 'stuck')


NODE_PARAMETERS = (
    ParamSpec('odom_frame_id', 'odom', 'world frame: plans, markers and clouds are in it'),
    ParamSpec('base_frame_id', 'base_link', 'robot frame (odometry child frame)'),
    ParamSpec('lidar_frame_id', 'lidar_link', 'frame of clouds that lidar_xyz / lidar_rpy '
              'map into base_link'),
    ParamSpec('lidar_xyz', [0.0, 0.0, 0.495], 'LiDAR origin in base_link [x, y, z], m'),
    ParamSpec('lidar_rpy', [0.0, 0.0, 0.0],
              'LiDAR orientation in base_link [roll, pitch, yaw], rad, R = Rz Ry Rx'),
    ParamSpec('twist_stamped', False,
              'publish cmd_vel as geometry_msgs/TwistStamped instead of Twist'),
    ParamSpec('control_rate_hz', 25.0, 'cmd_vel rate (steady clock)', 20.0, 200.0),
    ParamSpec('replan_period_s', 0.5, 'ROS-time seconds between planning cycles (each checks '
              'the inputs and re-plans when due)', 0.1, 60.0),
    ParamSpec('map_update_rate_hz', 10.0, 'how often the newest cloud is added to the map '
              '(older unprocessed ones are dropped)', 0.5, 100.0),
    ParamSpec('cloud_pose_max_gap_s', 0.1, 'largest time between a sensor-frame cloud and '
              'the odometry used to transform it', 0.001, 5.0),
    ParamSpec('max_cloud_points', 500000, 'larger clouds are dropped', 1000, 10000000),
    ParamSpec('publish_markers', True, 'publish ~/markers (patch, contacts, local goal)'),
    ParamSpec('marker_spacing', 0.25, 'grid step of the patch marker, m', 0.05, 2.0),
    ParamSpec('diagnostics_period_s', 1.0, 'seconds between diagnostics (steady clock; '
              'plus one on every status change)', 0.1, 60.0),
    ParamSpec('jax_cache_dir', '', 'JAX persistent compilation cache; empty: '
              '~/.cache/uneven_planner/jax, "none": no cache'),
)

RECEDING_DESCRIPTIONS = {
    'patch_radius': ('radius of the terrain patch fitted around the robot, m', 2.0, 30.0),
    'num_frequencies': ('Fourier frequencies N of the terrain model', 10, 1000),
    'patch_margin': ('clearance of the planning box from the patch edge (>= the footprint '
                     'reach), m', 0.0, 5.0),
    'map_cell_size': ('rolling map cell edge, m', 0.02, 1.0),
    'map_keep_radius': ('map cells farther than this from the robot are forgotten, m',
                        1.0, 200.0),
    'map_reduce': ('height of a scan in a cell: mean or max', None, None),
    'footprint_points': ('add the ground under the robot (from odometry) to the map',
                         None, None),
    'coverage_cell': ('coarse cell edge on which coverage is measured, m', 0.05, 5.0),
    'min_patch_coverage': ('observed fraction of the patch needed to plan', 0.0, 1.0),
    'goal_check_radius': ('disc around a local goal that must be observed, m', 0.05, 10.0),
    'min_goal_coverage': ('observed fraction of that disc', 0.0, 1.0),
    'min_progress': ('a local goal must be this much closer to the goal than the start, m',
                     0.01, 5.0),
    'odom_timeout_s': ('older odometry stops the robot, s', 0.01, 60.0),
    'cloud_timeout_s': ('with no cloud stamped this recently the robot stops, s',
                        0.05, 600.0),
    'goal_tolerance': ('the goal is reached within this distance, m', 0.01, 10.0),
    'min_tipover_deg': ('smallest accepted force-angle margin ahead, deg', 0.0, 90.0),
    'max_residual_m': ('largest accepted four-wheel contact residual ahead, m', 1e-4, 10.0),
    'safety_horizon_s': ('how far ahead a plan is checked, s', 0.1, 600.0),
    'replan_lead_s': ('a new plan starts this long after its cycle began (~ the replan '
                      'latency), s', 0.0, 10.0),
    'max_attitude_deg': ('largest predicted roll or pitch accepted ahead, deg', 1.0, 90.0),
    'max_misfit_m': ('largest terrain-model misfit to the observed ground around a plan or '
                     'a goal, m', 0.001, 10.0),
    'region_half_width': ('half width of the planning region across the travel, m',
                          0.1, 10.0),
    'nominal_speed': ('speed a plan horizon is sized for, m/s (0: the fixed horizon)',
                      0.0, 10.0),
    'nominal_accel': ('ramps of that sizing, m/s^2', 0.01, 10.0),
    'min_horizon_s': ('shortest plan horizon, s', 0.1, 100.0),
    'stuck_time_s': ('no progress this long starts a recovery, then ends the goal, s',
                     0.5, 3600.0),
    'stuck_progress_m': ('what counts as progress towards the goal, m', 0.01, 10.0),
    'recoveries': ('back-off manoeuvres before a goal is given up', 0, 100),
    'recovery_distance': ('how far a recovery backs off, m', 0.05, 5.0),
    'max_tracking_error': ('farther from the reference, re-plan from odometry, m',
                           0.01, 100.0),
    'refit_distance': ('re-use the terrain fit within this distance when no cloud came, m',
                       0.0, 10.0),
    'accel_time_constant_s': ('low-pass time constant of the acceleration estimate, s',
                              0.001, 10.0),
    'max_start_accel': ('the acceleration estimate is clipped to this, m/s^2', 0.0, 20.0),
}

TRACKING_PARAMETERS = (
    ParamSpec('tracking.v_max', 1.0, 'largest commanded speed, m/s', 0.01, 10.0),
    ParamSpec('tracking.omega_max', 1.5, 'largest commanded yaw rate, rad/s', 0.01, 10.0),
    ParamSpec('tracking.a_max', 1.0, 'largest change of speed, m/s^2', 0.01, 20.0),
    ParamSpec('tracking.alpha_max', 3.0, 'largest change of yaw rate, rad/s^2', 0.01, 50.0),
    ParamSpec('tracking.k_x', 1.0, 'along-track gain, 1/s', 0.0, 50.0),
    ParamSpec('tracking.k_y', 4.0, 'cross-track gain, 1/m^2', 0.0, 100.0),
    ParamSpec('tracking.k_yaw', 4.0, 'heading gain (scaled by speed), 1/m', 0.0, 100.0),
    ParamSpec('tracking.k_heading', 1.0, 'speed-independent heading gain, 1/s', 0.0, 50.0),
    ParamSpec('tracking.k_approach', 1.5, 'turn gain towards the end point after the '
              'reference, 1/s', 0.0, 50.0),
    ParamSpec('tracking.approach_speed', 0.3, 'speed bound after the reference, m/s',
              0.01, 5.0),
    ParamSpec('tracking.max_dt', 0.5, 'time step cap of the acceleration limits, s',
              0.01, 5.0),
)

VEHICLE_DESCRIPTIONS = {
    'half_length': 'wheel centres at x = +-half_length in base_link, m',
    'half_width': 'wheel centres at y = +-half_width in base_link, m',
    'wheel_radius': 'wheel radius, m',
    'wheel_center_z': 'wheel centres above the base_link origin, m',
    'base_link_height': 'base_link above the contact plane at rest, m',
    'mass': 'vehicle mass, kg',
    'com': 'centre of mass in base_link [x, y, z], m',
}


def _ros_value(value: Any) -> Any:
    """Return a dataclass default as a ROS parameter value (tuples become lists)."""
    if isinstance(value, tuple):
        return [float(v) if isinstance(v, (int, float)) else v for v in value]
    return value


def _field_default(field: Any) -> Any:
    """Return a dataclass field's default value."""
    if field.default is not MISSING:
        return field.default
    return field.default_factory()


def _dataclass_specs(prefix: str, cls: type, descriptions: dict) -> tuple[ParamSpec, ...]:
    """Return ParamSpecs for the fields of a dataclass that ROS can hold, under ``prefix``."""
    specs = []
    for field in fields(cls):
        default = _ros_value(_field_default(field))
        if default is None:
            continue  # a ROS parameter needs a type; None means "the class decides"
        described = descriptions.get(field.name)
        if isinstance(described, tuple):
            text, low, high = described
        else:
            text, low, high = described or f'{cls.__name__}.{field.name}', None, None
        specs.append(ParamSpec(prefix + field.name, default, text, low, high))
    return tuple(specs)


PLANNER_DESCRIPTIONS = {
    'method': 'optimiser: gd (projected gradient descent, the paper) or cem (baseline)',
    'iterations': ('gd: most outer iterations', 1, 10000),
    'learning_rate': ('gd: initial Adam step, m of control-point motion', 1e-6, 100.0),
    'momentum': ('gd: Adam b1', 0.0, 0.999),
    'batch': ('cem: samples per iteration (paper: 100 and 20)', 2, 100000),
    'elite_fraction': ('cem: elite share', 0.001, 1.0),
    'cem_iterations': ('cem: iterations', 1, 10000),
    'cem_init_std': ('cem: initial sigma, m', 1e-6, 100.0),
    'seed': ('cem: PRNG seed', 0, 2 ** 31 - 1),
    'w_theta': ('weight evening out the four tip-over margins (paper: 0.05, 0.2)', 0.0, 1e6),
    'epsilon': ('tip-over margin below which the stability cost rises, rad', 0.0, 3.2),
    'w_stability': ('weight of the stability cost against the kinematic one', 0.0, 1e9),
    'w_acc': ('weight of the acceleration term of the kinematic cost', 0.0, 1e9),
    'w_curv': ('weight of the squared-curvature term of the kinematic cost', 0.0, 1e9),
    'use_stability': 'optimise the stability cost (false: kinematic cost only)',
    'pose_model': 'pose predictor: paper | reduced | wheel | wheel3',
    'warm_iterations': ('gd: Gauss-Newton iterations from the previous poses', 1, 100),
    'detours': 'gd: lateral offsets (m) of the candidate starts besides the straight path',
    'starts': ('gd: candidate starts that descend side by side', 1, 64),
    'num_steps': ('trajectory samples K (paper: 100)', 11, 10000),
    'dt': ('seconds between samples (paper: 0.2)', 0.001, 10.0),
    'order': ('polynomial degree per axis (paper: 10)', 5, 30),
    'rtol': ('gd: relative cost change of the stopping rule', 1e-12, 1.0),
    'xtol': ('gd: coefficient step of the stopping rule, m', 1e-9, 10.0),
    'float32_grid': 'tabulate the fitted terrain in float32 for the pose solver',
    'terrain_model': 'terrain model of the patch: residual (Fourier + 0.1 m spline) | fourier',
}
PLANNER_PARAMETERS = _dataclass_specs('', PlannerConfig, PLANNER_DESCRIPTIONS)
RECEDING_PARAMETERS = _dataclass_specs('', RecedingHorizonConfig, RECEDING_DESCRIPTIONS)
VEHICLE_PARAMETERS = _dataclass_specs('vehicle.', Vehicle, VEHICLE_DESCRIPTIONS)
PARAMETERS = (NODE_PARAMETERS + RECEDING_PARAMETERS + TRACKING_PARAMETERS
              + VEHICLE_PARAMETERS + PLANNER_PARAMETERS)


class PlannerNodeError(ValueError):
    """A parameter the node cannot start with; ``str()`` is a one-line message."""


def usage() -> str:
    """Return the ``--help`` text, parameters and defaults included."""
    lines = [
        f'usage: {NODE_NAME} [--help] [--ros-args --params-file config/planner.yaml '
        '[-p NAME:=VALUE ...]]',
        '',
        'Receding-horizon planner on uneven terrain (bi-level trajectory optimisation).',
        'Subscribes points (sensor_msgs/PointCloud2, sensor-data QoS), odom (nav_msgs/Odometry)',
        'and goal_pose (geometry_msgs/PoseStamped); publishes plan (nav_msgs/Path), cmd_vel',
        '(geometry_msgs/Twist, TwistStamped with twist_stamped:=true), ~/markers',
        '(visualization_msgs/MarkerArray) and diagnostics (diagnostic_msgs/DiagnosticArray).',
        "Logs 'planner ready' once the JAX functions are compiled; run with",
        'use_sim_time:=true against a simulator publishing /clock.',
        '',
        'parameters (default):',
    ]
    for spec in PARAMETERS:
        lines.append(f'  {spec.name} ({spec.default!r}): {spec.description}')
    return '\n'.join(lines)


def _triple(value: Sequence[float], name: str) -> tuple[float, float, float]:
    """Return three finite floats, else PlannerNodeError naming the parameter."""
    values = tuple(float(v) for v in value)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise PlannerNodeError(f'{name} must be three finite numbers, got {list(value)}')
    return values


def configure_jax_cache(setting: str) -> Optional[Path]:
    """Enable JAX's persistent compilation cache (every program); return its directory.

    ``setting`` '' uses ~/.cache/uneven_planner/jax, 'none' disables the cache.
    """
    if setting.strip().lower() == 'none':
        return None
    directory = Path(setting or DEFAULT_CACHE_DIR).expanduser()
    directory.mkdir(parents=True, exist_ok=True)
    jax.config.update('jax_compilation_cache_dir', str(directory))
    jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)
    jax.config.update('jax_persistent_cache_min_entry_size_bytes', -1)
    return directory


def _ramp(value: float) -> ColorRGBA:
    """Return a blue-green-red colour for a value in [0, 1]."""
    value = min(max(value, 0.0), 1.0)
    return ColorRGBA(r=float(min(1.0, 2.0 * value)), g=float(1.0 - abs(2.0 * value - 1.0)),
                     b=float(min(1.0, 2.0 * (1.0 - value))), a=1.0)


def _margin_colour(margin_deg: float, limit_deg: float) -> ColorRGBA:
    """Return red at or below ``limit_deg``, green from three times it, yellow between."""
    span = max(2.0 * limit_deg, 1.0)
    value = min(max((margin_deg - limit_deg) / span, 0.0), 1.0)
    return ColorRGBA(r=float(min(1.0, 2.0 * (1.0 - value))), g=float(min(1.0, 2.0 * value)),
                     b=0.0, a=1.0)


class PlannerNode(Node):
    """Feeds the receding-horizon planner from topics and publishes its plans and commands."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters and create the planner, the topics and the timers.

        Raises:
            PlannerNodeError: for parameters the node cannot start with.
        """
        super().__init__(NODE_NAME, **kwargs)
        self._started_wall = time.monotonic()
        p = self._declare_parameters()
        self._p = p
        self._cache_dir = configure_jax_cache(p['jax_cache_dir'])
        try:
            self._lidar = Extrinsics(_triple(p['lidar_xyz'], 'lidar_xyz'),
                                     _triple(p['lidar_rpy'], 'lidar_rpy'))
            receding = RecedingHorizonConfig(**{
                spec.name: p[spec.name] for spec in RECEDING_PARAMETERS})
            vehicle_values = {spec.name.split('.', 1)[1]: p[spec.name]
                              for spec in VEHICLE_PARAMETERS}
            vehicle = Vehicle.from_mapping(vehicle_values)
            planner_config = PlannerConfig.from_mapping({
                spec.name: p[spec.name] for spec in PLANNER_PARAMETERS})
        except (TypeError, ValueError) as error:
            raise PlannerNodeError(str(error)) from None
        tracking = {spec.name.split('.', 1)[1]: p[spec.name] for spec in TRACKING_PARAMETERS}
        self.planner = Planner(planner_config, vehicle)
        self._tracking = tracking
        self.rh = RecedingHorizonPlanner(self.planner, vehicle, receding, tracking)
        self._ready = threading.Event()
        self._stop = threading.Event()
        self.failed: Optional[str] = None
        self._startup_s = math.nan
        self._warmup_s = math.nan
        self._cloud_lock = threading.Lock()
        self._cloud_msg: Optional[PointCloud2] = None
        self._counts = {'clouds': 0, 'clouds_superseded': 0, 'clouds_dropped': 0,
                        'odom_dropped': 0, 'goals_dropped': 0}
        self._logged: dict[str, float] = {}
        self._status = Status('starting', 'compiling the planner')
        self._odom_wall = -math.inf  # steady-clock time of the last valid odometry
        self._cmd_rate = RateMeter(window=5.0)
        self._next_diag = 0.0
        self._last_plan_report: Optional[CycleReport] = None  # the last cycle that planned
        self._tf_buffer = None
        if tf2_ros is not None:
            self._tf_buffer = tf2_ros.Buffer()
            self._tf_listener = tf2_ros.TransformListener(self._tf_buffer, self)

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._plan_pub = self.create_publisher(PathMsg, 'plan', latched)
        self._marker_pub = self.create_publisher(MarkerArray, '~/markers', latched)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        twist_type = TwistStamped if p['twist_stamped'] else Twist
        self._cmd_pub = self.create_publisher(twist_type, 'cmd_vel', 10)
        self.create_subscription(PointCloud2, 'points', self._on_cloud, qos_profile_sensor_data)
        self.create_subscription(Odometry, 'odom', self._on_odom, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / p['control_rate_hz'], self._on_control, clock=steady)
        self.create_timer(1.0 / p['map_update_rate_hz'], self._ingest_cloud, clock=steady)
        self.create_timer(min(0.1, p['diagnostics_period_s']), self._on_diagnostics,
                          clock=steady)
        self._thread = threading.Thread(target=self._planning_loop, name='planning',
                                        daemon=True)

    def start(self) -> None:
        """Start the planning thread (compiles, then plans)."""
        self._thread.start()

    def _declare_parameters(self) -> dict[str, Any]:
        """Declare every parameter; return their values by name."""
        values = {}
        for spec in PARAMETERS:
            try:
                param = self.declare_parameter(spec.name, spec.default, spec.descriptor())
            except InvalidParameterTypeException:
                raise PlannerNodeError(
                    f'parameter {spec.name} must be of the type of its default '
                    f'{spec.default!r} (write 1.0, not 1, for a double)') from None
            except InvalidParameterValueException:
                raise PlannerNodeError(
                    f'parameter {spec.name} must lie in [{spec.low}, {spec.high}]') from None
            values[spec.name] = param.value
        return values

    # ------------------------------------------------------------------ helpers

    def _now(self) -> float:
        """Return the node's ROS time (sim time under use_sim_time) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, kind: str, message: str) -> None:
        """Log the first input problem of a kind, then at most every LOG_REPEAT_S."""
        wall = time.monotonic()
        if wall - self._logged.get(kind, -math.inf) >= LOG_REPEAT_S:
            self._logged[kind] = wall
            self.get_logger().warning(message)

    # ------------------------------------------------------------------ subscriptions

    def _on_cloud(self, msg: PointCloud2) -> None:
        """Keep only the newest cloud; the planning thread processes it."""
        with self._cloud_lock:
            if self._cloud_msg is not None:
                self._counts['clouds_superseded'] += 1
            self._cloud_msg = msg
            self._counts['clouds'] += 1

    def _on_odom(self, msg: Odometry) -> None:
        """Pass valid odometry in the odom frame to the planner."""
        frame = msg.header.frame_id
        if frame not in ('', self._p['odom_frame_id']):
            self._counts['odom_dropped'] += 1
            self._warn('odom_frame', f'dropped odometry in frame {frame!r}, expected '
                       f'{self._p["odom_frame_id"]!r}')
            return
        try:
            state = odometry_to_state(msg)
        except ValueError as error:
            self._counts['odom_dropped'] += 1
            self._warn('odom_malformed', f'dropped malformed odometry: {error}')
            return
        self.rh.on_odom(state, state.stamp)
        self._odom_wall = time.monotonic()

    def _on_goal(self, msg: PoseStamped) -> None:
        """Take a goal in the odom frame (or base frame, or any frame tf2 knows)."""
        try:
            x, y = pose_stamped_to_xy(msg)
        except ValueError as error:
            self._counts['goals_dropped'] += 1
            self.get_logger().warning(f'dropped goal: {error}')
            return
        frame = msg.header.frame_id
        odom_frame = self._p['odom_frame_id']
        if frame not in ('', odom_frame):
            pose = self._frame_in_odom(frame, stamp_to_sec(msg.header.stamp), latest=True)
            if pose is None:
                self._counts['goals_dropped'] += 1
                self.get_logger().warning(f'dropped goal in unknown frame {frame!r} (use '
                                          f'{odom_frame!r} or {self._p["base_frame_id"]!r})')
                return
            x, y, _ = pose.apply(np.array([[x, y, 0.0]]))[0]
        try:
            changed = self.rh.set_goal((x, y), stamp_to_sec(msg.header.stamp))
        except ValueError as error:
            self._counts['goals_dropped'] += 1
            self.get_logger().warning(f'dropped goal: {error}')
            return
        if changed:
            self.get_logger().info(f'goal ({x:.2f}, {y:.2f}) in {odom_frame}')

    def _frame_in_odom(self, frame: str, stamp: float, latest: bool = False
                       ) -> Optional[Extrinsics]:
        """Return the pose of ``frame`` in the odom frame at ``stamp``, or None if unknown.

        tf2 first where it is importable; else the base frame from the nearest odometry
        (the latest with ``latest``) and the LiDAR frame through the configured extrinsics.
        """
        if self._tf_buffer is not None:
            try:
                when = Time() if latest else Time(nanoseconds=int(stamp * 1e9))
                t = self._tf_buffer.lookup_transform(self._p['odom_frame_id'], frame,
                                                     when).transform
                q = t.rotation
                return Extrinsics((t.translation.x, t.translation.y, t.translation.z),
                                  quat_to_rpy((q.x, q.y, q.z, q.w)))
            except Exception:  # noqa: B902 - tf2's lookup errors share no base class here
                pass
        if frame == self._p['base_frame_id']:
            mount = Extrinsics()
        elif frame == self._p['lidar_frame_id']:
            mount = self._lidar
        else:
            return None
        base = self.rh.pose_at(None if latest else stamp, self._p['cloud_pose_max_gap_s'])
        if base is None:
            return None
        return mount.then(base_extrinsics(base))

    # ------------------------------------------------------------------ timers

    def _on_control(self) -> None:
        """Publish cmd_vel: the controller's command, or zero with the reason."""
        if not self._ready.is_set():
            return  # nothing before 'planner ready': a supervisor takes cmd_vel as the signal
        now = self._now()
        v, omega, status = self.rh.command(now)
        silent = time.monotonic() - self._odom_wall
        if silent > self._p['odom_timeout_s'] and status.reason not in ('no_odom', 'stale_odom'):
            # With use_sim_time a dead simulator also stops /clock, so ROS time freezes and
            # odometry never looks stale by its stamps: the steady clock is the watchdog.
            v, omega = 0.0, 0.0
            status = Status('stale_odom', f'no odometry received for {silent:.1f} s '
                                          f'(steady clock)')
        if self._p['twist_stamped']:
            stamp = sec_to_stamp(max(now, 0.0))
            self._cmd_pub.publish(make_twist_stamped(v, omega, self._p['base_frame_id'],
                                                     stamp))
        else:
            self._cmd_pub.publish(make_twist(v, omega))
        self._cmd_rate.tick(time.monotonic())
        if status.reason != self._status.reason:
            # rclpy forbids two severities at one call site: one call per severity.
            if status.reason in _OK_REASONS + ('planning',):
                self.get_logger().info(f'{status.reason}: {status.message}')
            else:
                self.get_logger().warning(f'{status.reason}: {status.message}')
            self._next_diag = 0.0
        self._status = status

    def _on_diagnostics(self) -> None:
        """Publish the diagnostics when due (every period and on a status change)."""
        if time.monotonic() >= self._next_diag:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        """Publish one DiagnosticArray with the status, latencies and counters."""
        wall = time.monotonic()
        self._next_diag = wall + self._p['diagnostics_period_s']
        status = self._status
        level = (DiagnosticStatus.OK if status.reason in _OK_REASONS else
                 DiagnosticStatus.ERROR if status.reason in _ERROR_REASONS else
                 DiagnosticStatus.WARN)
        latency = self.rh.latency_ms()
        report = self._last_plan_report
        goal = self.rh.goal
        values = {
            'ready': str(self._ready.is_set()).lower(),
            'status': status.reason,
            'cycle': str(self.rh.replans),
            'replan_latency_ms_p50': _fmt(latency['p50']),
            'replan_latency_ms_p95': _fmt(latency['p95']),
            'replan_latency_ms_max': _fmt(latency['max']),
            'replans': str(self.rh.replans),
            'map_cells': str(len(self.rh.map)),
            'cmd_vel_rate_hz': f'{self._cmd_rate.rate(wall):.1f}',
            'startup_s': _fmt(self._startup_s, 2),
            'warmup_s': _fmt(self._warmup_s, 2),
            'goal': 'none' if goal is None else f'{goal[0]:.2f},{goal[1]:.2f}',
        }
        if report is not None:
            values.update({
                'replan_latency_ms': f'{1e3 * report.latency_s:.1f}',
                'last_replan_reason': report.status.reason,
                'coverage': f'{report.coverage:.2f}',
                'fit_ms': f'{1e3 * report.fit_time_s:.1f}',
                'solve_ms': f'{1e3 * report.solve_time_s:.1f}',
                'min_tipover_deg': _fmt(report.min_tipover_deg, 1),
                'max_residual_m': _fmt(report.max_residual_m, 4),
                'local_goal': ('none' if report.local_goal is None else
                               f'{report.local_goal[0]:.2f},{report.local_goal[1]:.2f}'),
            })
        values.update({key: str(count) for key, count in self._counts.items()})
        diag = DiagnosticStatus(level=level, name=f'{self.get_name()}: navigation',
                                message=f'{status.reason}: {status.message}',
                                hardware_id='uneven_planner')
        diag.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[diag])
        msg.header.stamp = sec_to_stamp(max(self._now(), 0.0))
        self._diag_pub.publish(msg)

    # ------------------------------------------------------------------ planning thread

    def _warmup(self) -> None:
        """Compile everything a planning cycle and the markers run, for their shapes."""
        started = time.monotonic()
        report = warm_up(self.planner, self.rh.vehicle, self.rh.config, self._tracking)
        if self._p['publish_markers']:
            self._patch_heights(report.terrain)
        self._warmup_s = time.monotonic() - started

    def _planning_loop(self) -> None:
        """Compile, report ready, then ingest clouds and run planning cycles until stopped."""
        try:
            self._warmup()
        except Exception as error:  # noqa: B902 - any failure here means no planner
            self.failed = f'planner warm-up failed: {type(error).__name__}: {error}'
            self.get_logger().error(self.failed + '\n' + traceback.format_exc())
            self._stop.set()
            return
        if self._stop.is_set():
            return
        self._startup_s = time.monotonic() - self._started_wall
        self._ready.set()
        self._status = Status('no_goal', 'ready')
        self._next_diag = 0.0
        cache = 'off' if self._cache_dir is None else str(self._cache_dir)
        self.get_logger().info(f'planner ready (warm-up {self._warmup_s:.1f} s, start-up '
                               f'{self._startup_s:.1f} s, JAX cache {cache})')
        last_cycle = -math.inf
        while not self._stop.wait(PLANNING_POLL_S):
            try:
                now = self._now()
                if now < last_cycle:
                    last_cycle = -math.inf  # the clock went back (a restarted sim)
                if now - last_cycle >= self._p['replan_period_s']:
                    last_cycle = now
                    self._after_cycle(self.rh.cycle(now))
            except Exception as error:  # noqa: B902 - the node must survive any input
                if self._stop.is_set():
                    return
                self.rh.halt(Status('planner_error', f'{type(error).__name__}: {error}'))
                self._warn('cycle_error', 'planning cycle failed: '
                           + traceback.format_exc())

    def _ingest_cloud(self) -> None:
        """Decode, transform and add the newest cloud to the map; drop bad ones with a log."""
        if not self._ready.is_set():
            return  # keep the newest for after the warm-up; the map is not needed before
        with self._cloud_lock:
            msg, self._cloud_msg = self._cloud_msg, None
        if msg is None:
            return
        try:
            points = cloud_to_xyz(msg, max_points=self._p['max_cloud_points'])
        except CloudError as error:
            self._counts['clouds_dropped'] += 1
            self._warn(f'cloud_{error.kind}', f'dropped malformed cloud ({error.kind}): '
                       f'{error}')
            return
        stamp = stamp_to_sec(msg.header.stamp)
        frame = msg.header.frame_id
        if frame not in ('', self._p['odom_frame_id']):
            pose = self._frame_in_odom(frame, stamp)
            if pose is None:
                self._counts['clouds_dropped'] += 1
                known = frame in (self._p['base_frame_id'], self._p['lidar_frame_id'])
                kind = 'cloud_no_pose' if known else 'cloud_unknown_frame'
                self._warn(kind, f'dropped cloud in frame {frame!r}: ' + (
                    f'no odometry within {self._p["cloud_pose_max_gap_s"]:g} s of its stamp'
                    if known else 'unknown frame (set lidar_frame_id)'))
                return
            points = pose.apply(points)
        try:
            self.rh.on_cloud(points, stamp)
        except ValueError as error:
            self._counts['clouds_dropped'] += 1
            self._warn('cloud_invalid', f'dropped cloud: {error}')

    def _after_cycle(self, report: CycleReport) -> None:
        """Publish the plan and markers of a cycle that planned; log status changes."""
        if report.latency_s > 0.0:
            self._last_plan_report = report
            self._publish_diagnostics()  # one per replan, with its latency
        if not report.planned:
            return
        result = report.result
        poses = result.poses
        rows = np.column_stack([np.asarray(result.pos), np.asarray(poses.z),
                                np.asarray(poses.roll), np.asarray(poses.pitch),
                                np.asarray(result.yaw)])
        times = report.start_time + np.asarray(result.times, dtype=float)
        stamp = sec_to_stamp(max(report.stamp, 0.0))
        self._plan_pub.publish(path_msg(self._p['odom_frame_id'], stamp, rows,
                                        times=np.maximum(times, 0.0)))
        if self._p['publish_markers']:
            self._marker_pub.publish(self._markers(report, stamp))

    # ------------------------------------------------------------------ markers

    def _patch_grid(self, center: Sequence[float]) -> np.ndarray:
        """Return the (M, 2) marker grid of the patch disc around ``center``."""
        radius = self.rh.config.patch_radius
        step = self._p['marker_spacing']
        offsets = np.arange(-radius, radius + 1e-9, step)
        gx, gy = np.meshgrid(offsets, offsets)
        inside = gx ** 2 + gy ** 2 <= radius * radius
        return np.column_stack([gx[inside], gy[inside]]) + np.asarray(center, dtype=float)

    def _patch_heights(self, terrain: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the marker grid around the terrain's centre and its heights."""
        xy = self._patch_grid(np.asarray(terrain.center))
        return xy, np.asarray(height(terrain, xy[:, 0], xy[:, 1]))

    def _markers(self, report: CycleReport, stamp: Any) -> MarkerArray:
        """Build the patch, contact and local-goal markers of a cycle."""
        frame = self._p['odom_frame_id']

        def marker(ident: int, kind: int, namespace: str, scale: float) -> Marker:
            m = Marker(id=ident, type=kind, action=Marker.ADD, ns=namespace)
            m.header.frame_id = frame
            m.header.stamp = stamp
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            return m

        xy, z = self._patch_heights(report.terrain)
        patch = marker(0, Marker.POINTS, 'patch', 0.6 * self._p['marker_spacing'])
        low, span = float(z.min()), max(float(np.ptp(z)), 1e-6)
        patch.points = [Point(x=float(a), y=float(b), z=float(c))
                        for a, b, c in zip(xy[:, 0], xy[:, 1], z)]
        patch.colors = [_ramp((float(c) - low) / span) for c in z]
        result = report.result
        contacts = np.asarray(result.poses.contacts, dtype=float)  # (K, 4, 3)
        theta = np.degrees(np.asarray(result.theta, dtype=float))  # (K, 4), edge i: i -> i+1
        wheel_margin = np.minimum(theta, np.roll(theta, 1, axis=1))  # both edges at a wheel
        stride = max(1, contacts.shape[0] // 50)
        wheels = marker(1, Marker.SPHERE_LIST, 'contacts', 0.08)
        limit = self.rh.config.min_tipover_deg
        for k in range(0, contacts.shape[0], stride):
            for i in range(4):
                wheels.points.append(Point(x=float(contacts[k, i, 0]),
                                           y=float(contacts[k, i, 1]),
                                           z=float(contacts[k, i, 2])))
                wheels.colors.append(_margin_colour(float(wheel_margin[k, i]), limit))
        goal = marker(2, Marker.SPHERE, 'local_goal', 0.3)
        gx, gy = report.local_goal
        goal.pose.position = Point(x=gx, y=gy, z=float(np.asarray(result.poses.z)[-1]))
        goal.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=0.8)
        return MarkerArray(markers=[patch, wheels, goal])

    # ------------------------------------------------------------------ shutdown

    def shutdown(self, timeout: float = 5.0) -> None:
        """Stop the planning thread, waiting up to ``timeout`` s for a cycle to end."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def summary(self) -> str:
        """Return the replan latency and cmd_vel statistics of the run."""
        latency = self.rh.latency_ms()
        return (f'{self.rh.replans} replans, latency p50 {_fmt(latency["p50"])} ms, p95 '
                f'{_fmt(latency["p95"])} ms; clouds {self._counts["clouds"]} received, '
                f'{self._counts["clouds_superseded"]} superseded, '
                f'{self._counts["clouds_dropped"]} dropped')


def _fmt(value: Optional[float], digits: int = 1) -> str:
    """Format a number, or 'nan' for None / NaN."""
    if value is None or not math.isfinite(value):
        return 'nan'
    return f'{value:.{digits}f}'


def main(argv: Optional[list[str]] = None) -> int:
    """Run the node until SIGINT / SIGTERM; ``--help`` prints the usage. Returns the exit code."""
    args = sys.argv[1:] if argv is None else list(argv)
    own = args[:args.index('--ros-args')] if '--ros-args' in args else args
    if '-h' in own or '--help' in own:
        print(usage())
        return 0
    if own:
        print(f'{NODE_NAME}: error: unknown arguments {own} (see --help)', file=sys.stderr)
        return 2
    try:
        # Own signal handling: a stop request ends the loop between callbacks.
        rclpy.init(args=[NODE_NAME] + args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as error:
        print(f'{NODE_NAME}: error: {str(error).split(", at ")[0]}', file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        node = PlannerNode()
        node.start()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and node.failed is None:
            executor.spin_once(timeout_sec=0.1)
        if node.failed is not None:
            print(f'{NODE_NAME}: error: {node.failed}', file=sys.stderr)
            code = 1
        else:
            node.get_logger().info(node.summary())
    except PlannerNodeError as error:
        print(f'{NODE_NAME}: error: {error}', file=sys.stderr)
        code = 1
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
