"""Closed loop on 2-D odometry (z, roll, pitch zero, as a real base's localisation publishes).

`uneven-planner sim --odom-2d` as in test_closed_loop.py, with the planner's z, roll and pitch
from the IMU or, with ``--no-imu``, from its pose model on the fitted terrain. The roll and
pitch of its plans (what its margins are computed from) are compared with the sim's exact
pose (``sim/ground_truth``) where the robot drove over them. Measured on this course (hills
seed 4; roll up to 6 deg): roll / pitch error median 0.15 / 0.2 deg with 3-D odometry and
with the IMU, 1.6 / 0.7 deg without it (the start's 1.5 deg roll is taken as level), and
3.4 / 0.7 deg (p95 6.9 deg roll) with the odometry's zeros used as they are.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from test_closed_loop import _processes_mentioning
from uneven_planner.core.terrain_file import save_terrain
from uneven_planner.sim.terrains import make_terrain


def _plan_attitude_errors_deg(report, radius=0.25):
    """|roll|, |pitch| error (K, 2) of the plan in force against the truth at each sample."""
    executed = report['executed']
    plans = sorted(report['plans'], key=lambda plan: plan['t'])
    errors = []
    for t, x, y, roll, pitch in zip(executed['t'], executed['x'], executed['y'],
                                    executed['roll'], executed['pitch']):
        active = [plan for plan in plans if plan['t'] <= t]
        if not active:
            continue
        plan = active[-1]
        distance = np.hypot(np.asarray(plan['x']) - x, np.asarray(plan['y']) - y)
        k = int(np.argmin(distance))
        if distance[k] <= radius:
            errors.append((plan['roll'][k] - roll, plan['pitch'][k] - pitch))
    return np.degrees(np.abs(np.asarray(errors)))


@pytest.mark.slow
@pytest.mark.parametrize('imu, source, median_deg, p95_deg', [
    (True, 'imu', 0.5, 1.0),
    (False, 'terrain', 2.5, 4.5),
])
def test_two_d_odometry_reaches_the_goal_with_true_roll_and_pitch(tmp_path, imu, source,
                                                                  median_deg, p95_deg):
    terrain = tmp_path / 'closed_loop_2d_hills.npz'
    save_terrain(terrain, make_terrain('hills', seed=4, size=24.0))
    report_path = tmp_path / 'report.json'
    proc = subprocess.run(
        [sys.executable, '-m', 'uneven_planner', 'sim', '--terrain', str(terrain),
         '--start', '-4.5,0,0', '--goal', '4.5,0.5', '--timeout', '150', '--odom-2d',
         '--out', str(report_path)] + ([] if imu else ['--no-imu']),
        capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(report_path.read_text())
    assert report['reached'], report['outcome']
    assert not report['tipped'] and report['final_distance_m'] <= 0.5
    assert source in report['attitude_sources']
    assert 'odometry' not in report['attitude_sources']  # the zeros were never taken as is
    assert report['max_abs_roll_deg'] > 4.0  # the sim's truth: a course that is not level
    errors = _plan_attitude_errors_deg(report)
    assert len(errors) > 500  # the plans cover the drive
    assert np.all(np.median(errors, axis=0) <= median_deg), np.median(errors, axis=0)
    assert np.all(np.percentile(errors, 95, axis=0) <= p95_deg), np.percentile(errors, 95, 0)
    assert _processes_mentioning(str(terrain)) == []
