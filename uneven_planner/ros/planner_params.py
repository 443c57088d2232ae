"""planner_node's parameters: specs, which ones change at run time, and their validation.

The receding-horizon, vehicle and optimiser parameters are the fields of their dataclasses
(``RecedingHorizonConfig``, ``Vehicle``, ``PlannerConfig``), so a field added there is a
parameter here with its default. Tuning parameters (weights, speeds, gains, margins,
tolerances, timeouts) are ``dynamic``: ``ros2 param set`` changes them on a running node,
validated as at start-up, and the planning thread applies them before its next cycle. The
others (frames, rates, map layout, trajectory shape, vehicle geometry) fix array shapes or
compiled functions and are read-only.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, MISSING
import math
from typing import Any, Iterable, Mapping, Sequence

from uneven_planner.core.planner import METHODS, PlannerConfig
from uneven_planner.core.pose import MODELS
from uneven_planner.core.terrain_fit import TERRAIN_MODELS
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.attitude import AttitudeEstimator
from uneven_planner.nav.horizon_config import RecedingHorizonConfig
from uneven_planner.nav.tracking import TrackingController
from uneven_planner.nav.transforms import Extrinsics
from uneven_planner.ros.params import ParamSpec

NODE_NAME = 'planner_node'

NODE_PARAMETERS = (
    ParamSpec('autostart', True, 'configure and activate at start-up; false: wait for a '
              'lifecycle manager (/planner_node/change_state)'),
    ParamSpec('odom_frame_id', 'odom', 'world frame: plans, markers and clouds are in it'),
    ParamSpec('base_frame_id', 'base_link', 'robot frame (odometry child frame)'),
    ParamSpec('lidar_frame_id', 'lidar_link', 'frame of clouds that lidar_xyz / lidar_rpy '
              'map into base_link'),
    ParamSpec('lidar_xyz', [0.0, 0.0, 0.495], 'LiDAR origin in base_link [x, y, z], m'),
    ParamSpec('lidar_rpy', [0.0, 0.0, 0.0],
              'LiDAR orientation in base_link [roll, pitch, yaw], rad, R = Rz Ry Rx'),
    ParamSpec('twist_stamped', False,
              'publish cmd_vel as geometry_msgs/TwistStamped instead of Twist'),
    ParamSpec('control_rate_hz', 25.0, 'cmd_vel rate while a goal is active (steady clock)',
              20.0, 200.0),
    ParamSpec('replan_period_s', 0.5, 'ROS-time seconds between planning cycles (each '
              're-plans from the newest fit)', 0.1, 60.0, dynamic=True),
    ParamSpec('max_check_age_s', 0.0, 'a command is sent only while the followed plan passed '
              'its checks on a fit at most this old, else the robot brakes to rest; 0: 2 x '
              'replan_period_s', 0.0, 60.0, dynamic=True),
    ParamSpec('map_update_rate_hz', 10.0, 'how often the newest cloud is added to the map '
              '(older unprocessed ones are dropped)', 0.5, 100.0),
    ParamSpec('cloud_pose_max_gap_s', 0.1, 'largest time between a sensor-frame cloud and '
              'the odometry used to transform it', 0.001, 5.0, dynamic=True),
    ParamSpec('max_cloud_points', 500000, 'larger clouds are dropped', 1000, 10000000,
              dynamic=True),
    ParamSpec('publish_markers', True,
              'publish ~/markers (patch, contacts, local goal) while subscribed', dynamic=True),
    ParamSpec('marker_spacing', 0.25, 'grid step of the patch marker, m', 0.05, 2.0),
    ParamSpec('diagnostics_period_s', 1.0, 'seconds between diagnostics (steady clock; '
              'plus one on every status change)', 0.1, 60.0, dynamic=True),
    ParamSpec('jax_cache_dir', '', 'exported programs and JAX persistent compilation '
              'cache; empty: ~/.cache/uneven_planner/jax, "none": no cache'),
    ParamSpec('odom_2d', 'auto', '2-D odometry (z, roll, pitch zero): auto (when all three '
              'are exactly 0), true or false; its z, roll, pitch then come from imu or the '
              'pose model on the fitted terrain', dynamic_typing=True),
    ParamSpec('use_localizer', False, 'subscribe localization (nav_msgs/Odometry of the base '
              "in map_frame_id, as robot_localization's global EKF publishes it) and keep "
              'map -> odom from it where tf2 has none: goals in map_frame_id are then held '
              'fixed while the odometry drifts'),
    ParamSpec('map_frame_id', 'map', 'fixed frame of the localiser and of goals held in it'),
    ParamSpec('localizer_window_s', 2.0, 'map -> odom is the mean of the estimates of the '
              'localiser poses of the last this many seconds (0: the newest only), s',
              0.0, 60.0),
    ParamSpec('localizer_timeout_s', 2.0, 'no localiser pose for this long (steady clock) is '
              "'stale' in the diagnostics; the last map -> odom is kept, s", 0.1, 600.0,
              dynamic=True),
    ParamSpec('imu_rpy', [0.0, 0.0, 0.0], 'IMU orientation in base_link [roll, pitch, yaw], rad'),
    ParamSpec('imu_timeout_s', 0.5, 'an IMU sample farther than this from the odometry stamp '
              'is not used (the pose model is), s', 0.01, 10.0),
    ParamSpec('imu_gravity_time_constant_s', 1.0, 'an IMU without orientation: how fast its '
              'attitude filter follows the accelerometer (the gyro carries it between), s',
              0.01, 10.0),
)

# name: (description, low, high, dynamic); a bare string is a description (read-only).
RECEDING_DESCRIPTIONS = {
    'patch_radius': ('radius of the terrain patch fitted around the robot, m', 2.0, 30.0,
                     False),
    'num_frequencies': ('Fourier frequencies N of the terrain model', 10, 1000, False),
    'patch_margin': ('clearance of the planning region from the patch edge (>= the footprint '
                     'reach), m', 0.0, 5.0, False),
    'map_cell_size': ('rolling map cell edge, m', 0.02, 1.0, False),
    'map_keep_radius': ('map cells farther than this from the robot are forgotten, m',
                        1.0, 200.0, False),
    'map_reduce': 'height of a scan in a cell: mean or max',
    'footprint_points': ('add the ground under the robot (from odometry) to the map',
                         None, None, True),
    'coverage_cell': ('coarse cell edge on which coverage is measured, m', 0.05, 5.0, False),
    'min_patch_coverage': ('observed fraction of the patch needed to plan', 0.0, 1.0, True),
    'goal_check_radius': ('disc around a local goal that must be observed, m', 0.05, 10.0,
                          True),
    'min_goal_coverage': ('observed fraction of that disc', 0.0, 1.0, True),
    'min_progress': ('a local goal must be this much closer to the goal than the start, m',
                     0.01, 5.0, True),
    'route': ('rank local goals and judge progress by a route over the rolling map (round '
              'hazards beyond the patch) instead of the straight line', None, None, True),
    'route_half_size': ('half edge of the square window of the map the route covers, m',
                        1.0, 100.0, True),
    'odom_timeout_s': ('older odometry stops the robot, s', 0.01, 60.0, True),
    'cloud_timeout_s': ('with no cloud stamped this recently the robot stops, s',
                        0.05, 600.0, True),
    'goal_tolerance': ('the goal is reached within this distance, m', 0.01, 10.0, True),
    'yaw_tolerance': ("a goal's heading (its orientation) is met within this, rad, turning "
                      'in place at the goal where the ground allows; 3.1416: ignored', 0.01,
                      3.1416, True),
    'min_tipover_deg': ('smallest accepted force-angle margin ahead, deg', 0.0, 90.0, True),
    'max_residual_m': ('largest accepted four-wheel contact residual ahead, m', 1e-4, 10.0,
                       True),
    'safety_horizon_s': ('how far ahead a plan is checked, s', 0.1, 600.0, True),
    'replan_lead_s': ('a new plan starts this long after its cycle began (~ the replan '
                      'latency), s', 0.0, 10.0, True),
    'max_attitude_deg': ('largest predicted roll or pitch accepted ahead, deg', 1.0, 90.0,
                         True),
    'min_body_clearance_m': ("least height of the chassis' underside above the terrain model "
                             'along a plan, m; 0: off', 0.0, 0.5, True),
    'max_misfit_m': ('largest terrain-model misfit to the observed ground around a plan or '
                     'a goal, m', 0.001, 10.0, True),
    'hidden_drop_check': ('refuse plans whose footprint meets a hidden drop (ground in the '
                          "LiDAR's view never hit, beside ground below the terrain model)",
                          None, None, True),
    'view_cell': ("cell edge of the grid recording the LiDAR's view, m", 0.05, 2.0, False),
    'view_min_range': ('nearest range at which the ground counts as in view (beyond the '
                       "LiDAR's blind disc), m", 0.0, 50.0, False),
    'view_max_range': ('farthest range at which the ground counts as in view, m', 0.1, 50.0,
                       False),
    'view_sweep': ('range change in view after which a cell with no return is hidden, m',
                   0.01, 20.0, False),
    'start_lane_half_width': ('ground never in view round the start may carry the body only '
                              'this close to the line ahead of the start pose, m (0: off)',
                              0.0, 5.0, True),
    'hidden_drop_m': ('hidden cells are a drop where observed ground nearby lies this far '
                      'below the terrain model, or the ground beyond them this far below the '
                      'ground before them, m', 0.001, 10.0, True),
    'hidden_drop_radius': ('how far from hidden cells that evidence counts, m', 0.05, 10.0,
                           True),
    'hidden_drop_clearance': ('every footprint keeps this much beyond its reach from a hidden '
                              "drop's cells, and every wheel from hidden ground ahead, m", 0.0,
                              5.0, True),
    'region_half_width': ('half width of the planning region across the travel, m',
                          0.1, 10.0, True),
    'nominal_speed': ('speed a plan horizon is sized for, m/s (0: the fixed horizon)',
                      0.0, 10.0, True),
    'nominal_accel': ('ramps of that sizing, m/s^2', 0.01, 10.0, True),
    'min_horizon_s': ('shortest plan horizon, s', 0.1, 100.0, True),
    'stuck_time_s': ('no progress this long starts a recovery, then ends the goal, s',
                     0.5, 3600.0, False),
    'stuck_progress_m': ('what counts as progress towards the goal, m', 0.01, 10.0, False),
    'recoveries': ('back-off manoeuvres before a goal is given up', 0, 100, False),
    'recovery_distance': ('how far a recovery backs off, m', 0.05, 5.0, True),
    'max_tracking_error': ('farther from the reference, re-plan from odometry, m',
                           0.01, 100.0, True),
    'observed_horizon_s': ('no wheel on hidden ground (in view, never hit) over this much '
                           'of a plan from now, s', 0.1, 60.0, True),
    'brake_decel': ('ordinary stops brake at this rate, and plans are checked under it, '
                    'm/s^2', 0.1, 10.0, True),
    'refit_distance': ('re-use the terrain fit within this distance when no cloud came, m',
                       0.0, 10.0, True),
    'accel_time_constant_s': ('low-pass time constant of the acceleration estimate, s',
                              0.001, 10.0, True),
    'max_start_accel': ('the acceleration estimate is clipped to this, m/s^2', 0.0, 20.0,
                        True),
}

TRACKING_PARAMETERS = tuple(ParamSpec(*row, dynamic=True) for row in (
    ('tracking.v_max', 1.0, 'largest commanded speed, m/s', 0.01, 10.0),
    ('tracking.omega_max', 1.5, 'largest commanded yaw rate, rad/s', 0.01, 10.0),
    ('tracking.a_max', 1.0, 'largest change of speed, m/s^2', 0.01, 20.0),
    ('tracking.alpha_max', 3.0, 'largest change of yaw rate, rad/s^2', 0.01, 50.0),
    ('tracking.k_x', 1.0, 'along-track gain, 1/s', 0.0, 50.0),
    ('tracking.k_y', 4.0, 'cross-track gain, 1/m^2', 0.0, 100.0),
    ('tracking.k_yaw', 4.0, 'heading gain (scaled by speed), 1/m', 0.0, 100.0),
    ('tracking.k_heading', 1.0, 'speed-independent heading gain, 1/s', 0.0, 50.0),
    ('tracking.k_approach', 1.5, 'turn gain towards the end point after the reference, 1/s',
     0.0, 50.0),
    ('tracking.approach_speed', 0.3, 'speed bound after the reference, m/s', 0.01, 5.0),
    ('tracking.max_dt', 0.5, 'time step cap of the acceleration limits, s', 0.01, 5.0),
))

VEHICLE_DESCRIPTIONS = {
    'half_length': 'wheel centres at x = +-half_length in base_link, m',
    'half_width': 'wheel centres at y = +-half_width in base_link, m',
    'wheel_radius': 'wheel radius, m',
    'wheel_center_z': 'wheel centres above the base_link origin, m',
    'base_link_height': 'base_link above the contact plane at rest, m',
    'mass': 'vehicle mass, kg',
    'com': 'centre of mass in base_link [x, y, z], m',
    'chassis_half_length': 'the chassis underside spans x = +-chassis_half_length, m',
    'chassis_half_width': 'the chassis underside spans y = +-chassis_half_width, m',
    'chassis_floor': 'the chassis underside lies this far below base_link, m',
}

PLANNER_DESCRIPTIONS = {
    'method': 'optimiser: gd (projected gradient descent, the paper) or cem (baseline)',
    'iterations': ('gd: most outer iterations', 1, 10000, False),
    'replan_iterations': ('gd: most outer iterations of a warm-started re-plan', 1, 10000,
                          False),
    'learning_rate': ('gd: initial Adam step, m of control-point motion', 1e-6, 100.0, False),
    'momentum': ('gd: Adam b1', 0.0, 0.999, False),
    'batch': ('cem: samples per iteration (paper: 100 and 20)', 2, 100000, False),
    'elite_fraction': ('cem: elite share', 0.001, 1.0, False),
    'cem_iterations': ('cem: iterations', 1, 10000, False),
    'cem_init_std': ('cem: initial sigma, m', 1e-6, 100.0, False),
    'seed': ('cem: PRNG seed', 0, 2 ** 31 - 1, False),
    'w_theta': ('weight evening out the four tip-over margins (paper: 0.05, 0.2)', 0.0, 1e6,
                True),
    'epsilon': ('tip-over margin below which the stability cost rises, rad', 0.0, 3.2, True),
    'w_stability': ('weight of the stability cost against the kinematic one', 0.0, 1e9, True),
    'w_acc': ('weight of the acceleration term of the kinematic cost', 0.0, 1e9, True),
    'w_curv': ('weight of the squared-curvature term of the kinematic cost', 0.0, 1e9, True),
    'use_stability': 'optimise the stability cost (false: kinematic cost only)',
    'pose_model': 'pose predictor: paper | reduced | wheel | wheel3',
    'warm_iterations': ('gd: Gauss-Newton iterations from the previous poses', 1, 100, False),
    'detours': 'gd: lateral offsets (m) of the candidate starts besides the straight path',
    'starts': ('gd: candidate starts that descend side by side', 1, 64, False),
    'num_steps': ('trajectory samples K (paper: 100)', 11, 10000, False),
    'dt': ('seconds between samples (paper: 0.2)', 0.001, 10.0, False),
    'order': ('polynomial degree per axis (paper: 10)', 5, 30, False),
    'rtol': ('gd: relative cost change of the stopping rule', 1e-12, 1.0, False),
    'xtol': ('gd: coefficient step of the stopping rule, m', 1e-9, 10.0, False),
    'float32_grid': 'tabulate the fitted terrain in float32 for the pose solver',
    'max_speed': ("the base's top speed, a plan limit, m/s", 0.05, 10.0, True),
    'max_accel': ('largest planned change of speed, m/s^2', 0.05, 20.0, True),
    'max_yaw_rate': ('largest planned yaw rate (skid steer), rad/s', 0.05, 10.0, True),
    'w_limits': ("weight of the limit cost (0: the paper's objective)", 0.0, 1e9, True),
    'w_clearance': ("weight of the body-clearance cost, 1/m (0: the paper's objective)",
                    0.0, 1e9, True),
    'clearance_margin': ('underside height above the ground below which the clearance cost '
                         'acts, m', 0.0, 1.0, True),
    'terrain_model': 'terrain model of the patch: residual (Fourier + 0.1 m spline) | fourier',
}

CHOICES = {'map_reduce': ('mean', 'max'), 'method': METHODS, 'pose_model': MODELS,
           'terrain_model': TERRAIN_MODELS}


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


def _dataclass_specs(prefix: str, cls: type, descriptions: dict,
                     skip: Sequence[str] = ()) -> tuple[ParamSpec, ...]:
    """Return ParamSpecs for the fields of a dataclass that ROS can hold, under ``prefix``.

    Fields named in ``skip`` are node parameters of their own (another default).
    """
    specs = []
    for field in fields(cls):
        default = _ros_value(_field_default(field))
        if default is None or field.name in skip:
            continue  # a ROS parameter needs a type; None means "the class decides"
        described = descriptions.get(field.name)
        if isinstance(described, tuple):
            text, low, high, dynamic = described
        else:
            text, low, high, dynamic = (described or f'{cls.__name__}.{field.name}', None,
                                        None, False)
        specs.append(ParamSpec(prefix + field.name, default, text, low, high, dynamic,
                               CHOICES.get(field.name, ())))
    return tuple(specs)


PLANNER_PARAMETERS = _dataclass_specs('', PlannerConfig, PLANNER_DESCRIPTIONS)
RECEDING_PARAMETERS = _dataclass_specs('', RecedingHorizonConfig, RECEDING_DESCRIPTIONS,
                                       skip=('max_check_age_s',))
VEHICLE_PARAMETERS = _dataclass_specs('vehicle.', Vehicle, VEHICLE_DESCRIPTIONS)
PARAMETERS = (NODE_PARAMETERS + RECEDING_PARAMETERS + TRACKING_PARAMETERS
              + VEHICLE_PARAMETERS + PLANNER_PARAMETERS)
SPECS = {spec.name: spec for spec in PARAMETERS}
PLANNER_NAMES = frozenset(spec.name for spec in PLANNER_PARAMETERS)


@dataclass(frozen=True)
class Settings:
    """Everything the node builds from its parameter values; raises ValueError if invalid."""

    values: Mapping[str, Any]
    lidar: Extrinsics
    receding: RecedingHorizonConfig
    vehicle: Vehicle
    planner: PlannerConfig
    tracking: Mapping[str, float]
    attitude: Mapping[str, Any]  # AttitudeEstimator's arguments (2-D odometry), checked


def _triple(value: Sequence[float], name: str) -> tuple[float, float, float]:
    """Return three finite floats, else ValueError naming the parameter."""
    values = tuple(float(v) for v in value)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f'{name} must be three finite numbers, got {list(value)}')
    return values


def build_settings(values: Mapping[str, Any]) -> Settings:
    """Validate parameter values together and build the configurations; ValueError if not.

    The ranges are the descriptors' (ROS enforces them); this adds the choices and what the
    dataclasses check across fields, each as a one-line message naming the parameter.
    """
    for spec in PARAMETERS:
        spec.check_choice(values[spec.name])
    try:
        lidar = Extrinsics(_triple(values['lidar_xyz'], 'lidar_xyz'),
                           _triple(values['lidar_rpy'], 'lidar_rpy'))
        receding = RecedingHorizonConfig(
            max_check_age_s=values['max_check_age_s'] or 2.0 * values['replan_period_s'],
            **{spec.name: values[spec.name] for spec in RECEDING_PARAMETERS})
        vehicle = Vehicle.from_mapping({spec.name.split('.', 1)[1]: values[spec.name]
                                        for spec in VEHICLE_PARAMETERS})
        planner = PlannerConfig.from_mapping({
            spec.name: values[spec.name] for spec in PLANNER_PARAMETERS})
    except TypeError as error:
        raise ValueError(str(error)) from None
    tracking = {spec.name.split('.', 1)[1]: float(values[spec.name])
                for spec in TRACKING_PARAMETERS}
    TrackingController(**dict(tracking, goal_tolerance=receding.goal_tolerance))
    attitude = {'vehicle': vehicle, 'mode': str(values['odom_2d']),
                'model': planner.pose_model, 'imu_rpy': values['imu_rpy'],
                'imu_timeout_s': values['imu_timeout_s'],
                'gravity_time_constant_s': values['imu_gravity_time_constant_s']}
    AttitudeEstimator(**attitude)  # raises ValueError naming the parameter
    return Settings(dict(values), lidar, receding, vehicle, planner, tracking, attitude)


def unknown_names(names: Iterable[str]) -> list[str]:
    """Return the names that are no parameter of the node (misspelled keys in a YAML file)."""
    return sorted(set(names) - set(SPECS) - {'use_sim_time'})


def usage() -> str:
    """Return the ``--help`` text, parameters and defaults included."""
    lines = [
        f'usage: {NODE_NAME} [--help] [--ros-args --params-file config/planner.yaml '
        '[--params-file FILE ...] [-p NAME:=VALUE ...]]',
        '',
        'Several --params-file apply in order, a later file winning (planner.yaml, then',
        'husky_a200.yaml, then yours, dotted keys); -p takes its place in that order: put it',
        'last. A Husky A200: launch/husky_a200.launch.py, or its ros2 run line in',
        'docs/planner_node.md.',
        '',
        'Receding-horizon planner on uneven terrain (bi-level trajectory optimisation), a',
        'managed (lifecycle) node. Subscribes points (sensor_msgs/PointCloud2, sensor-data',
        'QoS), odom (nav_msgs/Odometry), goal_pose (geometry_msgs/PoseStamped), imu',
        '(sensor_msgs/Imu, optional: roll and pitch of 2-D odometry) and ~/stop',
        '(std_msgs/Empty; also the std_srvs/Trigger service ~/stop); publishes plan',
        '(nav_msgs/Path), cmd_vel (geometry_msgs/Twist, TwistStamped with twist_stamped:=true),',
        '~/markers (visualization_msgs/MarkerArray) and diagnostics.',
        "Logs 'planner ready' once compiled and active; with autostart:=false it waits for",
        '/planner_node/change_state: configure returns at once, activate waits for the compile',
        "(under Nav2's lifecycle_manager without bondpy: bond_timeout: 0.0, see the docs).",
        'Run with use_sim_time:=true against a simulator or a bag',
        'publishing /clock. Parameters marked * change at run time (ros2 param set).',
        '',
        'parameters (default):',
    ]
    for spec in PARAMETERS:
        mark = '*' if spec.dynamic else ' '
        lines.append(f' {mark}{spec.name} ({spec.default!r}): {spec.description}')
    return '\n'.join(lines)
