"""planner_node's parameter validation, dynamic flags and clock checks, without a node."""

import math

import pytest

from uneven_planner.ros.planner_params import build_settings, SPECS, unknown_names
from uneven_planner.ros.startup import clock_mismatch, seconds_since_process_start

DEFAULTS = {name: spec.default for name, spec in SPECS.items()}
WALL = 1.797e9


def test_defaults_build_and_tuning_parameters_are_dynamic():
    settings = build_settings(DEFAULTS)
    assert settings.receding.goal_tolerance == DEFAULTS['goal_tolerance']
    assert settings.tracking['v_max'] == DEFAULTS['tracking.v_max']
    dynamic = {name for name, spec in SPECS.items() if spec.dynamic}
    assert {'tracking.v_max', 'tracking.omega_max', 'min_tipover_deg', 'odom_timeout_s',
            'goal_tolerance', 'w_theta', 'w_stability', 'replan_period_s'} <= dynamic
    assert not dynamic & {'patch_radius', 'num_frequencies', 'map_cell_size', 'map_reduce',
                          'pose_model', 'num_steps', 'vehicle.wheel_radius', 'odom_frame_id',
                          'control_rate_hz', 'autostart'}
    for name in ('patch_radius', 'tracking.v_max'):
        descriptor = SPECS[name].descriptor()
        assert descriptor.read_only is not SPECS[name].dynamic
        assert ('read-only' in descriptor.description) is descriptor.read_only


@pytest.mark.parametrize('name, value, words', [
    ('pose_model', 'bogus', 'pose_model must be one of paper, reduced, wheel, wheel3'),
    ('map_reduce', 'median', 'map_reduce must be one of mean, max'),
    ('method', 'adam', 'method must be one of gd, cem'),
    ('patch_margin', 8.0, 'patch_margin must be in [0, patch_radius)'),
    ('lidar_xyz', [0.0, 1.0], 'lidar_xyz must be three finite numbers'),
    ('odom_2d', 'sometimes', 'odom_2d must be one of auto, true, false'),
    ('imu_rpy', [0.0, 1.0], 'imu_rpy must be three finite numbers'),
])
def test_invalid_values_give_one_line_errors(name, value, words):
    with pytest.raises(ValueError) as error:
        build_settings(dict(DEFAULTS, **{name: value}))
    assert words in str(error.value) and '\n' not in str(error.value)


def test_unknown_names_are_the_misspelled_keys():
    assert unknown_names(['goal_tolerance', 'use_sim_time', 'tracking.vmax', 'goal_tol']) \
        == ['goal_tol', 'tracking.vmax']


@pytest.mark.parametrize('now, stamp, sim, words', [
    (WALL, 120.0, False, 'set use_sim_time:=true'),
    (0.0, WALL, True, 'no /clock received yet'),
    (300.0, WALL, True, 'set use_sim_time:=false, or publish /clock'),
    (WALL, WALL - 3600.0, True, 'odometry is on another clock'),
    (WALL, WALL + 3600.0, False, 'not synchronised'),
])
def test_clock_mismatch_says_what_to_set(now, stamp, sim, words):
    message = clock_mismatch(now, stamp, 0.5, sim)
    assert message is not None and words in message


def test_no_clock_mismatch_for_stale_or_slightly_early_odometry():
    assert clock_mismatch(WALL, WALL - 30.0, 0.5, False) is None  # stale, same clock
    assert clock_mismatch(100.0, 100.2, 0.5, True) is None
    assert clock_mismatch(WALL, WALL - 30.0, 2.0, False) is None


def test_seconds_since_process_start():
    elapsed = seconds_since_process_start()
    assert math.isfinite(elapsed) and 0.0 < elapsed < 24 * 3600.0
