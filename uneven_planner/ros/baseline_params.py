"""baseline_node's parameters: declared specs and the settings built from their values."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Iterable, Mapping

from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.attitude import AttitudeEstimator, ODOM_2D_MODES
from uneven_planner.nav.baseline.costmap import CostmapConfig
from uneven_planner.nav.baseline.navigator import NavigatorConfig
from uneven_planner.nav.baseline.pure_pursuit import PursuitConfig
from uneven_planner.nav.transforms import Extrinsics
from uneven_planner.ros.params import ParamSpec

NODE_NAME = 'baseline_node'
VEHICLE_FIELDS = ('half_length', 'half_width', 'wheel_radius', 'base_link_height')

_NODE = (
    ParamSpec('odom_frame_id', 'odom', 'world frame of the map, the plan and the goal'),
    ParamSpec('base_frame_id', 'base_link', 'robot frame; goals in it are relative to the robot'),
    ParamSpec('lidar_frame_id', 'lidar_link', 'frame of clouds that lidar_xyz / lidar_rpy map'),
    ParamSpec('lidar_xyz', [0.0, 0.0, 0.495], 'LiDAR origin in base_link [x, y, z], m'),
    ParamSpec('lidar_rpy', [0.0, 0.0, 0.0], 'LiDAR orientation in base_link, rad, R = Rz Ry Rx'),
    ParamSpec('twist_stamped', False, 'publish cmd_vel as geometry_msgs/TwistStamped'),
    ParamSpec('control_rate_hz', 25.0, 'cmd_vel rate while a goal is active, Hz', 1.0, 200.0),
    ParamSpec('replan_period_s', 0.5, 'ROS-time s between replans', 0.05, 10.0),
    ParamSpec('map_update_rate_hz', 10.0, 'newest cloud into the map this often, Hz', 0.5, 100.0),
    ParamSpec('cloud_pose_max_gap_s', 0.1, 'a sensor-frame cloud needs odometry this close, s',
              0.0, 10.0),
    ParamSpec('max_cloud_points', 500000, 'larger clouds are dropped', 1, 100000000),
    ParamSpec('diagnostics_period_s', 1.0, 'diagnostics period (plus one per replan), s',
              0.05, 60.0),
    ParamSpec('odom_2d', 'auto', '2-D odometry (z, roll, pitch 0): auto | true | false',
              choices=ODOM_2D_MODES),
    ParamSpec('imu_rpy', [0.0, 0.0, 0.0], 'IMU (topic imu) orientation in base_link, rad'),
    ParamSpec('imu_timeout_s', 0.5, 'older IMU samples are unused, s', 0.01, 10.0),
    ParamSpec('imu_gravity_time_constant_s', 1.0, 'an IMU without orientation: how fast its '
              'attitude filter follows the accelerometer (the gyro carries it between), s',
              0.01, 10.0),
)
_NAVIGATOR = {
    'map_cell_size': ("rolling height map cells (the planner's), m", 0.02, 1.0),
    'map_keep_radius': ('m, cells farther from the robot are forgotten', 1.0, 100.0),
    'map_reduce': ("mean | max height of a scan's points in a cell", None, None),
    'footprint_points': ('the ground under the wheels (from odom) goes into the map', None,
                         None),
    'window_half_size': ('half side of the costmap window around the robot, m', 1.0, 50.0),
    'plan_downsample': ('A* cells are this many map cells on a side', 1, 10),
    'cost_weight': ('step cost = length x (1 + cost_weight x cell cost)', 0.0, 100.0),
    'escape_radius': ('m, a robot on a lethal cell may leave through lethal cells this near',
                      0.01, 5.0),
    'allow_unknown': ('A* may cross unobserved cells (Nav2 default true)', None, None),
    'unknown_cost': ('cell cost of unobserved cells when allowed', 0.0, 0.99),
    'goal_tolerance': ('m, goal reached', 0.01, 10.0),
    'goal_unsafe_cycles': ('replans in a row with the goal lethal before goal_unsafe', 1, 100),
    'goal_check_range': ('m, the goal is judged lethal only this near (dense scans)', 0.1,
                         50.0),
    'unreachable_time_s': ('s without a path before unreachable', 0.1, 600.0),
    'stuck_time_s': ('s the robot may stay within stuck_progress_m before stuck', 0.1, 600.0),
    'stuck_progress_m': ('m, the robot must move this far every stuck_time_s', 0.01, 10.0),
    'odom_timeout_s': ('older odometry: stop (stale_odom), s', 0.01, 10.0),
    'cloud_timeout_s': ('no cloud stamped within this: stop (no_cloud), s', 0.01, 60.0),
}
_COSTMAP = {
    'max_slope_deg': ('lethal slope of the plane fit, deg', 1.0, 89.0),
    'max_step_m': ('lethal step (max - min in step_window), m', 0.005, 5.0),
    'max_roughness_m': ('lethal plane-fit residual std, m', 0.001, 5.0),
    'weight_slope': ('weight of slope / max_slope_deg in the cost', 0.0, 100.0),
    'weight_step': ('weight of step / max_step_m in the cost', 0.0, 100.0),
    'weight_roughness': ('weight of roughness / max_roughness_m in the cost', 0.0, 100.0),
    'plane_window': ('side of the plane-fit window (about the wheel base), m', 0.05, 5.0),
    'step_window': ('side of the step window (about a wheel contact), m', 0.05, 5.0),
    'min_known_fraction': ('observed share of a window needed for an estimate', 0.01, 1.0),
    'inscribed_radius': ('m, cells this close to a lethal cell are lethal', 0.0, 5.0),
    'inflation_radius': ('m, inflation cost out to here', 0.0, 10.0),
    'cost_scaling': ('1/m, decay of the inflation cost', 0.01, 100.0),
}
_PURSUIT = {
    'max_speed': ('m/s, desired and largest speed', 0.01, 10.0),
    'max_accel': ('m/s^2, speed rate limit', 0.01, 20.0),
    'max_yaw_rate': ('rad/s, largest yaw rate', 0.01, 10.0),
    'max_yaw_accel': ('rad/s^2, yaw-rate rate limit', 0.01, 50.0),
    'lookahead_time': ('s, lookahead = speed x this', 0.01, 10.0),
    'min_lookahead': ('m', 0.01, 10.0),
    'max_lookahead': ('m', 0.01, 10.0),
    'regulated_min_radius': ('m, tighter arcs slow down in proportion', 0.01, 10.0),
    'min_regulated_speed': ('m/s, floor of the curvature and cost regulation', 0.0, 10.0),
    'cost_speed_gain': ('speed x (1 - gain x highest cost within the lookahead)', 0.0, 1.0),
    'rotate_min_angle': ('rad, carrot farther off the heading: rotate in place', 0.01, 3.2),
    'rotate_yaw_rate': ('rad/s of rotating in place', 0.01, 10.0),
    'approach_distance': ('m, slow down over the last stretch to the goal', 0.01, 10.0),
    'min_approach_speed': ('m/s, floor of the approach', 0.0, 10.0),
    'max_dt': ('s, time-step cap of the rate limits', 0.01, 10.0),
}


def _specs(prefix: str, cls: type, table: Mapping[str, tuple], default: Any) -> list[ParamSpec]:
    """Return the ParamSpecs of a config dataclass's fields named in ``table``."""
    specs = []
    for item in fields(cls):
        if item.name not in table:
            continue
        text, low, high = table[item.name]
        value = getattr(default, item.name)
        choices = ('mean', 'max') if item.name == 'map_reduce' else ()
        specs.append(ParamSpec(prefix + item.name, value, text, low, high, choices=choices))
    return specs


PARAMETERS: tuple[ParamSpec, ...] = (
    *_NODE,
    *_specs('', NavigatorConfig, _NAVIGATOR, NavigatorConfig()),
    *_specs('costmap.', CostmapConfig, _COSTMAP, CostmapConfig()),
    *_specs('pursuit.', PursuitConfig, _PURSUIT, PursuitConfig()),
    *[ParamSpec('vehicle.' + name, getattr(Vehicle(), name), f'Husky {name}, m', 0.001, 5.0)
      for name in VEHICLE_FIELDS],
)
SPECS = {spec.name: spec for spec in PARAMETERS}


@dataclass(frozen=True)
class Settings:
    """What the node runs with, built and checked from the parameter values."""

    values: dict
    navigator: NavigatorConfig
    vehicle: Vehicle
    lidar: Extrinsics
    attitude: Mapping[str, Any]


def _section(values: Mapping[str, Any], prefix: str, table: Mapping) -> dict:
    """Return the values of one prefixed section, keyed by field name."""
    return {name: values[prefix + name] for name in table}


def build_settings(values: Mapping[str, Any]) -> Settings:
    """Check the values together and build the settings; ValueError names the problem."""
    for spec in PARAMETERS:
        spec.check_choice(values[spec.name])
    vehicle = Vehicle(**{name: float(values['vehicle.' + name]) for name in VEHICLE_FIELDS})
    costmap = CostmapConfig(**_section(values, 'costmap.', _COSTMAP))
    pursuit = PursuitConfig(**_section(values, 'pursuit.', _PURSUIT))
    navigator = NavigatorConfig(**_section(values, '', _NAVIGATOR), costmap=costmap,
                                pursuit=pursuit)
    triples = []
    for name in ('lidar_xyz', 'lidar_rpy', 'imu_rpy'):
        triple = tuple(float(v) for v in values[name])
        if len(triple) != 3:
            raise ValueError(f'parameter {name} must hold three numbers, got {values[name]!r}')
        triples.append(triple)
    attitude = {'vehicle': vehicle, 'mode': str(values['odom_2d']), 'imu_rpy': triples[2],
                'imu_timeout_s': values['imu_timeout_s'],
                'gravity_time_constant_s': values['imu_gravity_time_constant_s']}
    AttitudeEstimator(**attitude)  # raises ValueError naming the parameter
    return Settings(dict(values), navigator, vehicle, Extrinsics(triples[0], triples[1]),
                    attitude)


def unknown_names(names: Iterable[str]) -> list[str]:
    """Return the names that are no parameter of the node (misspelled keys in a YAML file)."""
    return sorted(set(names) - set(SPECS) - {'use_sim_time'})


def usage() -> str:
    """Return the ``--help`` text with every parameter and its default."""
    lines = [
        f'usage: {NODE_NAME} [--help] [--ros-args --params-file config/baseline.yaml '
        '[-p NAME:=VALUE ...]]',
        '',
        'The "usual way" baseline for evaluation: a traversability costmap (slope, step,',
        "roughness, inflation) of the planner's rolling height map, A* and regulated pure",
        'pursuit. Subscribes points (sensor_msgs/PointCloud2, sensor-data QoS), odom, goal_pose',
        'and imu (roll and pitch of 2-D odometry); publishes plan (nav_msgs/Path), cmd_vel and',
        'diagnostics. Run with use_sim_time:=true against the simulator.',
        '',
        'parameters (default):',
    ]
    lines += [f'  {spec.name} ({spec.default!r}): {spec.description}' for spec in PARAMETERS]
    return '\n'.join(lines)
