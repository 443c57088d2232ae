"""Closed loop on 2-D odometry (z, roll, pitch zero, as a real base's localisation publishes).

`uneven-planner sim` (``sim_run.run_sim``) as in test_closed_loop.py, with 2-D odometry that
does not drift and a LiDAR without noise (config/sim.yaml adds both; the plans are compared
with the truth place by place, which drifting odometry would shift): the planner takes roll
and pitch from
the simulator's IMU and z from its pose model on the fitted terrain. The roll, pitch and static
tip-over margin of its plans are compared with the sim's exact pose (``sim/ground_truth``)
where the robot drove over them. Measured on this course (hills seed 4; roll up to 6 deg),
median / p95 deg of roll, pitch, margin: 3-D odometry 0.15 / 0.3, 0.22 / 0.44, 0.22 / 0.44;
2-D with the IMU 0.16 / 0.31, 0.2 / 0.51, 0.2 / 0.51; 2-D odometry's zeros taken as they are
3.35 / 6.63, 0.69 / 2.97, 0.69 / 2.97. Without the IMU (``--no-imu``: the pose model alone)
the goal was reached too, but pitch p95 varied from 2.9 to 9.2 deg over three runs (the map and
the attitude feed each other), too loose a bound for a test: see docs/ros_real_husky_rviz.md.
"""

import numpy as np
import pytest
from test_closed_loop import _processes_mentioning
from uneven_planner.core.terrain_file import save_terrain
from uneven_planner.nav.run_metrics import executed_tipover_deg
from uneven_planner.ros.sim_run import run_sim, SimRun
from uneven_planner.sim.terrains import make_terrain


def _plan_attitude_errors_deg(report, radius=0.25):
    """|roll|, |pitch|, |static tip-over margin| errors (K, 3) of the plan against the truth.

    At each executed sample, the nearest pose of the plan in force (within ``radius``); the
    margins of both poses are computed at rest with the force-angle measure the planner uses.
    """
    executed = report['executed']
    plans = sorted(report['plans'], key=lambda plan: plan['t'])
    keys = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')
    planned, true = [], []
    for k, t in enumerate(executed['t']):
        active = [plan for plan in plans if plan['t'] <= t]
        if not active:
            continue
        plan = active[-1]
        x, y = executed['x'][k], executed['y'][k]
        distance = np.hypot(np.asarray(plan['x']) - x, np.asarray(plan['y']) - y)
        i = int(np.argmin(distance))
        if distance[i] <= radius:
            planned.append([plan[key][i] for key in keys])
            true.append([executed[key][k] for key in keys])
    planned, true = np.asarray(planned), np.asarray(true)

    def margins(poses):  # t, x, y, z, roll, pitch, yaw, vx, vy at rest
        track = np.column_stack([np.arange(len(poses)), poses, np.zeros((len(poses), 2))])
        return executed_tipover_deg(track).min(axis=1)

    attitude = np.degrees(np.abs(planned[:, 3:5] - true[:, 3:5]))
    return np.column_stack([attitude, np.abs(margins(planned) - margins(true))])


@pytest.mark.slow
def test_two_d_odometry_and_imu_reach_the_goal_with_true_margins(tmp_path):
    terrain = tmp_path / 'closed_loop_2d_hills.npz'
    save_terrain(terrain, make_terrain('hills', seed=4, size=24.0))
    exact_2d = {'odom_2d': True, 'lidar_range_noise_m': 0.0, 'lidar_dropout': 0.0,
                'odom_scale_error': 0.0, 'odom_yaw_drift_deg_per_m': 0.0}
    report = run_sim(SimRun(terrain_file=str(terrain), start=(-4.5, 0.0, 0.0), goal=(4.5, 0.5),
                            timeout_s=150.0, log_dir=str(tmp_path / 'logs'),
                            sim_overrides=exact_2d))
    assert report['reached'], report['outcome']
    assert not report['tipped'] and report['final_distance_m'] <= 0.5
    assert report['odom_error_m'] < 1e-3  # the noise-off odometry is the truth
    # The odometry's zeros were never taken: the IMU, or its last attitude held while a
    # sample was late.
    assert 'imu' in report['attitude_sources']
    assert set(report['attitude_sources']) <= {'imu', 'held'}, report['attitude_sources']
    # The sim's truth: a course that is not level (up to 6 deg of roll on the usual line; 2.8
    # where a clean-clone run's planner took another, 2026-12-21).
    assert report['max_abs_roll_deg'] > 2.0
    errors = _plan_attitude_errors_deg(report)
    # The plans cover the drive: at 1 m/s it lasts ~14 s, ~700 odometry samples, of which
    # 330-400 matched a plan point within the radius in two runs.
    assert len(errors) >= 0.35 * len(report['executed']['t']), len(errors)
    assert np.all(np.median(errors, axis=0) <= 0.5), np.median(errors, axis=0)
    # p95: 0.31-0.51 deg on an idle machine; 1.47 / 0.93 / 0.94 with two campaigns beside it
    # (2026-12-21: late plans, the robot off them by up to the matching radius on a rolling
    # slope). The odometry's zeros taken give 6.6 deg of roll at p95: 2 deg tells them apart.
    assert np.all(np.percentile(errors, 95, axis=0) <= 2.0), np.percentile(errors, 95, axis=0)
    assert _processes_mentioning(str(terrain)) == []
