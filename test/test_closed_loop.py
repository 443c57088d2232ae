"""Closed loop over real ROS 2 topics: `uneven-planner sim` drives the PyBullet Husky to a goal.

Both nodes run as separate processes (their console scripts with --ros-args); this test only
reads the report and checks that no child process is left behind.
"""

import json
import os
import re
import subprocess
import sys

import pytest

from uneven_planner.core.terrain_file import save_terrain
from uneven_planner.experiments.drops import course, Hazard, hazard_terrain, SAFE_M, \
    wheel_margin
from uneven_planner.sim.terrains import make_terrain


def _processes_mentioning(text):
    found = []
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as handle:
                cmdline = handle.read().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if text in cmdline:
            found.append((int(pid), cmdline))
    return found


@pytest.mark.slow
def test_sim_reaches_a_goal_beyond_one_patch(tmp_path):
    terrain = tmp_path / 'closed_loop_hills.npz'
    save_terrain(terrain, make_terrain('hills', seed=4, size=24.0))
    report_path, plot_path = tmp_path / 'report.json', tmp_path / 'report.png'
    proc = subprocess.run(
        [sys.executable, '-m', 'uneven_planner', 'sim', '--terrain', str(terrain),
         '--start', '-4.5,0,0', '--goal', '4.5,0.5', '--timeout', '150',
         '--out', str(report_path), '--plot', str(plot_path), '--bag', str(tmp_path / 'bag')],
        capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(report_path.read_text())
    assert report['reached'], report['outcome']
    assert not report['tipped'] and report['chassis_contact_s'] == 0.0
    assert report['chassis_strikes_s'] == []
    assert report['final_distance_m'] <= 0.5
    assert report['replans'] >= 2  # the goal is 9 m away: more than one patch
    assert report['cmd_vel_rate_hz'] >= 20.0
    for key in ('time_s', 'min_tipover_angle_deg', 'max_abs_roll_deg', 'max_abs_pitch_deg'):
        assert report[key] is not None
    assert set(report['replan_latency_ms']) == {'p50', 'p95', 'max'}
    assert plot_path.stat().st_size > 10_000
    assert _processes_mentioning(str(terrain)) == []
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'bag') as bag:  # every topic recorded, best-effort sensors too
        counts = {c.topic: c.msgcount for c in bag.connections}
    assert all(counts.get(t, 0) > 0 for t in ('odom', 'sim/ground_truth', 'imu', 'points',
                                              'plan', 'cmd_vel', 'goal_pose', '/clock')), counts


# A pit (the goal inside it), and a 0.8 m trench across the whole world whose floor the LiDAR
# never sees (the goal beyond it): two geometries, neither on an axis, neither in the drops
# experiment's draw (which the hidden-ground checks were tried against).
HAZARDS = {
    'pit': Hazard('pit', size_m=1.6, wall_deg=58.0, depth_m=1.0, heading=0.35),
    'trench_0.8m': Hazard('trench', size_m=0.8, wall_deg=65.0, depth_m=0.5, heading=-0.6,
                          length_m=40.0),
}


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(HAZARDS))
def test_a_drop_is_never_entered_and_the_robot_says_why(tmp_path, name):
    from uneven_planner.ros.sim_run import run_sim, SimRun
    hazard = HAZARDS[name]
    terrain = tmp_path / f'{name}.npz'
    save_terrain(terrain, hazard_terrain(hazard))
    start, goal = course(hazard)
    report = run_sim(SimRun(terrain_file=str(terrain), start=start, goal=goal,
                            timeout_s=150.0, log_dir=str(tmp_path / 'logs'),
                            planner_overrides={'stuck_time_s': 10.0, 'recoveries': 0}))
    # 'stuck' too: plans were found, but each was stopped short of the drop's evidence.
    assert report['outcome'] in ('goal_unsafe', 'unreachable', 'stuck'), \
        report['planner_message']
    assert not report['tipped'] and report['time_s'] < 100.0  # ends well before the timeout
    assert report['chassis_contact_s'] == 0.0
    margin = wheel_margin(hazard, report['executed'])
    assert margin >= SAFE_M, f'a wheel came {margin:.2f} m from the rim'
    # It says why: plans refused, or no safe ground seen nearer the goal (a clean-clone run,
    # 2026-12-21: "no observed ground safe to stand on closer to it").
    assert re.search('unsafe|refused|hidden|never hit|safe to stand on',
                     report['planner_message']), report['planner_message']
    assert _processes_mentioning(str(terrain)) == []


@pytest.mark.slow
def test_with_the_localiser_a_map_goal_is_reached_in_truth_despite_odometry_drift(tmp_path):
    """Odometry drifting 5 % and 4 deg/m: the localiser stand-in brings the robot to the goal."""
    from uneven_planner.ros.sim_run import run_sim, SimRun
    terrain = tmp_path / 'closed_loop_hills.npz'
    save_terrain(terrain, make_terrain('hills', seed=4, size=24.0))
    report = run_sim(SimRun(
        terrain_file=str(terrain), start=(-4.5, 0.0, 0.0), goal=(4.5, 0.5), timeout_s=120.0,
        localizer=True, log_dir=str(tmp_path / 'logs'),
        sim_overrides={'odom_scale_error': 0.05, 'odom_yaw_drift_deg_per_m': 4.0,
                       'noise_seed': 1}))
    print({k: report[k] for k in ('outcome', 'true_final_distance_m', 'odom_error_m',
                                  'odom_yaw_error_deg', 'time_s', 'replans')})
    assert report['localizer'] and report['reached'], report['outcome']
    assert report['true_final_distance_m'] <= 0.5
    assert report['final_distance_m'] == report['true_final_distance_m']
    assert report['odom_error_m'] > 0.5  # by odometry alone it would have stopped this far off
    assert _processes_mentioning(str(terrain)) == []
