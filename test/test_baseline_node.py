"""baseline_node with husky_sim_node, both child processes, over real ROS 2 topics.

A flat terrain and a goal 2.5 m ahead: the baseline comes up, drops malformed clouds (and keeps
running), publishes a path and drives the simulated Husky to the goal, reporting 'reached'.
"""

import math
import os
import signal
import subprocess
import sys
import time

from claimed_domains import free_domain
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import PointCloud2, PointField
from uneven_planner.core.terrain_file import save_terrain, TerrainGrid
from uneven_planner.ros import baseline_node, baseline_params
import yaml

pytestmark = pytest.mark.slow

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOAL = (2.5, 0.5)
STARTUP_S = 90.0  # rclpy, PyBullet and the heightfield on a busy 2-core box, cold caches


def _malformed_cloud():
    """A cloud whose data is shorter than width x point_step says."""
    msg = PointCloud2()
    msg.header.frame_id = 'lidar_link'
    msg.height, msg.width = 1, 10
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate('xyz')]
    msg.point_step, msg.row_step = 12, 120
    msg.data = bytes(60)
    return msg


def _start(name, module, params_file, params, env, log):
    args = [sys.executable, '-m', module, '--ros-args', '--params-file', params_file]
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)


def _stop(process):
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
    process.kill()
    process.wait(timeout=10)


@pytest.fixture
def run(tmp_path):
    save_terrain(tmp_path / 'flat.npz', TerrainGrid.centered(np.zeros((121, 121)), 0.1))
    domain = free_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    log = open(tmp_path / 'nodes.log', 'w')
    config = os.path.join(REPO, 'config')
    procs = [_start('husky_sim_node', 'uneven_planner.ros.husky_sim_node',
                    os.path.join(config, 'sim.yaml'),
                    {'terrain_file': str(tmp_path / 'flat.npz'), 'use_sim_time': 'true',
                     'start_pose': '[0.0,0.0,0.0]'}, env, log),
             _start('baseline_node', 'uneven_planner.ros.baseline_node',
                    os.path.join(config, 'baseline.yaml'), {'use_sim_time': 'true'}, env, log)]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('baseline_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    seen = {'diag': [], 'truth': [], 'plan': [], 'cmd': []}
    node.create_subscription(DiagnosticArray, 'diagnostics', lambda m: seen['diag'].append(
        {kv.key: kv.value for kv in m.status[0].values}), 50)
    node.create_subscription(Odometry, 'sim/ground_truth', lambda m: seen['truth'].append(
        (m.pose.pose.position.x, m.pose.pose.position.y)), 50)
    node.create_subscription(Path, 'plan', lambda m: seen['plan'].append(m), QoSProfile(depth=5))
    node.create_subscription(Twist, 'cmd_vel', lambda m: seen['cmd'].append(m.linear.x), 50)
    cloud_pub = node.create_publisher(PointCloud2, 'points', qos_profile_sensor_data)
    goal_pub = node.create_publisher(PoseStamped, 'goal_pose', 10)

    def spin_until(predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate():
            dead = [p.args[2] for p in procs if p.poll() is not None]
            if dead or time.monotonic() > deadline:
                log.flush()
                text = (tmp_path / 'nodes.log').read_text()[-4000:]
                pytest.fail(f'{"exited: " + str(dead) if dead else "timed out"}:\n{text}')
            executor.spin_once(timeout_sec=0.05)

    try:
        yield seen, spin_until, cloud_pub, goal_pub
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for process in procs:
            _stop(process)
        log.close()


def test_drives_to_a_close_goal_and_drops_a_malformed_cloud(run):
    seen, spin_until, cloud_pub, goal_pub = run
    spin_until(lambda: seen['truth'] and any(d.get('ready') == 'true' for d in seen['diag']),
               STARTUP_S)
    bad = _malformed_cloud()
    deadline = time.monotonic() + 20.0
    # Dropped on arrival (the sim's own clouds cannot supersede it); resent until counted,
    # since best-effort clouds sent before discovery has matched this publisher are lost.
    while int(seen['diag'][-1].get('clouds_dropped', 0)) == 0:
        assert time.monotonic() < deadline, 'no malformed cloud was counted as dropped'
        cloud_pub.publish(bad)
        end = time.monotonic() + 0.3
        spin_until(lambda: time.monotonic() > end, 2.0)
    goal = PoseStamped()
    goal.header.frame_id = 'odom'
    goal.pose.position.x, goal.pose.position.y = GOAL
    goal.pose.orientation.w = 1.0
    goal_pub.publish(goal)
    spin_until(lambda: seen['diag'][-1]['status'] not in ('no_goal', 'no_odom'), 10.0)
    spin_until(lambda: seen['diag'][-1]['status'] == 'reached', 30.0)
    x, y = seen['truth'][-1]
    assert math.hypot(x - GOAL[0], y - GOAL[1]) < 0.6
    assert max(seen['cmd']) > 0.3
    assert any(len(p.poses) > 1 for p in seen['plan'])
    cycles = [int(d['cycle']) for d in seen['diag']]
    assert max(cycles) >= 2
    assert float(seen['diag'][-1]['replan_latency_ms']) > 0.0


def test_help_and_a_bad_parameter_are_one_line_answers(capsys):
    assert baseline_node.main(['--help']) == 0
    assert 'costmap.max_slope_deg' in capsys.readouterr().out
    result = subprocess.run(
        [sys.executable, '-m', 'uneven_planner.ros.baseline_node', '--ros-args', '-p',
         'costmap.max_slope_deg:=0.0'], capture_output=True, text=True, timeout=60,
        env=dict(os.environ, ROS_DOMAIN_ID=str(free_domain())))
    assert result.returncode == 1
    assert 'costmap.max_slope_deg' in result.stderr.strip().splitlines()[-1]


def test_baseline_yaml_sets_every_parameter_to_its_default():
    with open(os.path.join(REPO, 'config', 'baseline.yaml')) as stream:
        params = yaml.safe_load(stream)['/**']['ros__parameters']

    def flat(mapping, prefix=''):
        for key, value in mapping.items():
            if isinstance(value, dict):
                yield from flat(value, prefix + key + '.')
            else:
                yield prefix + key, value

    values = dict(flat(params))
    assert values == {spec.name: spec.default for spec in baseline_params.PARAMETERS}
