"""Soak run of planner_node: full-size clouds at sensor rate for a while, then a report.

:func:`run_soak` starts ``planner_node`` as a child process (its console script, else
``python -m uneven_planner.ros.planner_node``) on a private ROS_DOMAIN_ID and plays the robot
from this process over real topics: odometry at 50 Hz of a kinematic robot that follows the
node's ``cmd_vel`` on a generated terrain, clouds of ``points`` terrain points around it at
``rate_hz``, and a goal, swapped for the opposite one whenever the robot gets close, so the
node keeps planning. The clock starts once the node reports ready (its JAX compilation is not
soaked). The report holds the node's resident memory growth (VmRSS from /proc, sampled once a
second, last sample minus the one after the warm-up), the replan latencies the node reported,
the cmd_vel rate this process received, the clouds sent, the node's cloud counters (a backlog
would show as superseded clouds) and whether it stayed alive. The child is stopped for sure:
SIGINT, a bounded wait, then SIGKILL of its process group.

:class:`PlannerHarness` is the robot side, shared with the planner's bad-input tests.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, IO, Iterator, Optional, Sequence, Union

import numpy as np

from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.stats import percentiles
from uneven_planner.ros.domain_claim import claim_domain
from uneven_planner.sim.terrains import make_terrain

# A cold start compiles every JAX function: 110-140 s on these 2 cores, and past 300 s with a
# full test run beside it (2026-12-21); a wait, not a speed goal (that is bench's).
READY_TIMEOUT_S = 900.0
STOP_GRACE_S = 10.0
ODOM_PERIOD_S = 0.02
RSS_PERIOD_S = 1.0
CLOUD_RADIUS_M = 10.0
GOALS = ((-8.0, -6.0), (8.0, 6.0))  # the soak drives between these, on a 30 m terrain
GOAL_SWAP_M = 1.5


def node_command(overrides: Sequence[str] = (), name: str = 'planner_node',
                 params_file: str = 'planner.yaml') -> list[str]:
    """Return a node's command line with the package's ``params_file`` and ``-p`` overrides.

    The console script ``name`` next to the interpreter, else ``python -m
    uneven_planner.ros.<name>``.
    """
    from importlib.resources import files
    script = Path(sys.executable).with_name(name)
    launcher = [str(script)] if script.is_file() else [
        sys.executable, '-m', f'uneven_planner.ros.{name}']
    params = str(files('uneven_planner').joinpath('config', params_file))
    cmd = launcher + ['--ros-args', '--params-file', params]
    for override in overrides:
        cmd += ['-p', override]
    return cmd


@contextlib.contextmanager
def ros_domain(domain_id: Union[int, str]) -> Iterator[None]:
    """Set ROS_DOMAIN_ID in this process while inside, then restore what it was.

    The harness's rclpy context reads it when created; the node's process gets its own
    (``PlannerProcess``), so a test's traffic stays on a domain of its own.
    """
    previous = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = previous


class PlannerProcess:
    """A node (planner_node by default) as a child in its own process group, logging to a file."""

    def __init__(self, domain_id: int, log: IO[bytes], overrides: Sequence[str] = (),
                 name: str = 'planner_node', params_file: str = 'planner.yaml') -> None:
        """Start the node on ``domain_id``, writing stdout and stderr to ``log``."""
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
        self.proc = subprocess.Popen(node_command(overrides, name, params_file), env=env,
                                     stdout=log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)

    def alive(self) -> bool:
        """Return whether the process is still running."""
        return self.proc.poll() is None

    def rss_mb(self) -> Optional[float]:
        """Return the resident memory (VmRSS) in MiB, or None once the process is gone."""
        try:
            with open(f'/proc/{self.proc.pid}/status') as status:
                for line in status:
                    if line.startswith('VmRSS:'):
                        return int(line.split()[1]) / 1024.0
        except OSError:
            return None
        return None

    def stop(self, grace_s: float = STOP_GRACE_S) -> Optional[int]:
        """SIGINT, wait up to ``grace_s``, then SIGKILL the group; return the exit code."""
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout=grace_s)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
        code = self.proc.poll()
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.kill()
        try:
            self.proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            pass
        return code


class PlannerHarness:
    """The robot side of a planner_node: a kinematic robot on a terrain, and what it hears.

    The robot integrates the newest ``cmd_vel``; :meth:`spin` publishes its odometry every
    20 ms and a cloud every ``cloud_period_s`` (``cloud_points`` terrain points within 10 m,
    in the odom frame) while ``publish_odom`` / ``publish_clouds`` hold, and records
    ``cmd_vel`` (wall time, message), ``diagnostics`` values (wall time, dict) and plans.
    Create it after ROS_DOMAIN_ID is set; :meth:`close` ends its rclpy context.
    """

    def __init__(self, grid: TerrainGrid, start: Sequence[float], cloud_points: int = 0,
                 cloud_period_s: float = 0.2, seed: int = 0) -> None:
        """Create the node, publishers and subscriptions; ``cloud_points`` 0: every 2nd."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, Twist
        from nav_msgs.msg import Odometry, Path as PathMsg
        from sensor_msgs.msg import PointCloud2
        from uneven_planner.ros import conversions

        self._rclpy, self.conv, self.grid = rclpy, conversions, grid
        self._pose_type = PoseStamped
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('planner_harness', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.odom_pub = self.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self.cloud_pub = self.node.create_publisher(PointCloud2, 'points',
                                                    qos_profile_sensor_data)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', 10)
        self.cmds: list[tuple[float, Any]] = []
        self.diags: list[tuple[float, dict]] = []
        self.plans: list[Any] = []
        self.node.create_subscription(
            Twist, 'cmd_vel', lambda m: self.cmds.append((time.monotonic(), m)), 50)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, 50)
        self.node.create_subscription(PathMsg, 'plan', self.plans.append, 10)
        self.x, self.y, self.yaw = (float(v) for v in start)
        self.v = self.omega = 0.0
        self.publish_odom = True
        self.publish_clouds = True
        self.cloud_points = int(cloud_points)
        self.cloud_period_s = float(cloud_period_s)
        self.clouds_sent = 0
        self._rng = np.random.default_rng(seed)
        self._all_points = grid.points()
        self._base_height = Vehicle().base_link_height
        self._last_step = time.monotonic()

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'status' in values:
                self.diags.append((time.monotonic(), values))

    def now(self) -> float:
        """Return this process's ROS time in seconds."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def stamp(self) -> Any:
        """Return the current time as a builtin_interfaces/Time."""
        return self.conv.sec_to_stamp(self.now())

    def odom_msg(self) -> Any:
        """Return the robot's odometry: on the terrain surface, level, with its twist."""
        z = float(self.grid.height_at(self.x, self.y)) + self._base_height
        return self.conv.make_odometry(self.stamp(), 'odom', 'base_link', (self.x, self.y, z),
                                       (0.0, 0.0, self.yaw), (self.v, 0.0, 0.0),
                                       (0.0, 0.0, self.omega))

    def cloud_points_near(self) -> np.ndarray:
        """Return the (M, 3) terrain points within 10 m of the robot for one cloud."""
        points = self._all_points
        near = points[np.hypot(points[:, 0] - self.x, points[:, 1] - self.y) <= CLOUD_RADIUS_M]
        if not self.cloud_points:
            return near[::2]
        index = self._rng.integers(0, near.shape[0], size=self.cloud_points)
        jitter = self._rng.normal(scale=0.005, size=(self.cloud_points, 3))
        return near[index] + jitter

    def cloud_msg(self, frame: str = 'odom') -> Any:
        """Return a valid PointCloud2 of the terrain around the robot, stamped now."""
        return self.conv.xyz_to_cloud(self.cloud_points_near(), frame, self.stamp())

    def send_goal(self, xy: Sequence[float], frame: str = 'odom') -> None:
        """Publish a goal PoseStamped at ``xy`` in ``frame``, with no heading."""
        msg = self._pose_type()
        msg.header.frame_id = frame
        msg.header.stamp = self.stamp()
        msg.pose.position.x, msg.pose.position.y = float(xy[0]), float(xy[1])
        msg.pose.orientation.w = 0.0  # all zeros: no heading (the identity would be yaw 0)
        self.goal_pub.publish(msg)

    def last_diag(self) -> dict:
        """Return the newest diagnostics values ({} before any)."""
        return self.diags[-1][1] if self.diags else {}

    def spin(self, seconds: float, until: Optional[Callable[[], bool]] = None,
             every: Optional[Callable[[], None]] = None) -> bool:
        """Play the robot for up to ``seconds``; return True once ``until()`` holds.

        ``every`` is called once per loop (for example to sample memory or swap goals).
        Without ``until`` it returns True after the full time.
        """
        end = time.monotonic() + seconds
        next_odom = next_cloud = time.monotonic()
        while time.monotonic() < end:
            wall = time.monotonic()
            dt, self._last_step = min(wall - self._last_step, 0.2), wall
            if self.cmds:
                msg = self.cmds[-1][1]
                if math.isfinite(msg.linear.x) and math.isfinite(msg.angular.z):
                    self.v, self.omega = msg.linear.x, msg.angular.z
            self.x += self.v * math.cos(self.yaw) * dt
            self.y += self.v * math.sin(self.yaw) * dt
            self.yaw += self.omega * dt
            if self.publish_odom and wall >= next_odom:
                next_odom = wall + ODOM_PERIOD_S
                self.odom_pub.publish(self.odom_msg())
            if self.publish_clouds and wall >= next_cloud:
                next_cloud = wall + self.cloud_period_s
                self.cloud_pub.publish(self.cloud_msg())
                self.clouds_sent += 1
            self.executor.spin_once(timeout_sec=0.005)
            if every is not None:
                every()
            if until is not None and until():
                return True
        return until is None

    def ready(self) -> bool:
        """Return whether the node has reported ``ready`` in its diagnostics."""
        return any(values.get('ready') == 'true' for _, values in self.diags)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _number(values: dict, key: str) -> Optional[float]:
    """Return a diagnostics value as a float, None when absent or 'nan'."""
    try:
        value = float(values[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


@contextlib.contextmanager
def running_planner(log_path: Path, overrides: Sequence[str],
                    make_harness: Callable[[], PlannerHarness], domain_id: int,
                    ready_timeout_s: float = READY_TIMEOUT_S) -> Iterator[PlannerHarness]:
    """A planner_node on a domain of its own and the harness that plays its robot, ready.

    The node writes to ``log_path``; the harness (``make_harness()``, created once the
    domain is set) knows it as ``proc`` and ``log_path``. Raises RuntimeError (with the
    log's tail) if the node dies or is not ready within ``ready_timeout_s``; on leaving,
    the harness is closed and the node stopped.
    """
    with ros_domain(domain_id), open(log_path, 'wb') as log:
        child = PlannerProcess(domain_id, log, overrides)
        harness = None
        try:
            harness = make_harness()
            harness.proc, harness.log_path = child, Path(log_path)
            if not (harness.spin(ready_timeout_s, until=lambda: not child.alive()
                                 or harness.ready()) and child.alive()):
                raise RuntimeError('planner_node not ready:\n'
                                   + Path(log_path).read_text()[-3000:])
            yield harness
        finally:
            if harness is not None:
                harness.close()
            child.stop(grace_s=5.0)


def run_soak(duration_s: float = 60.0, points: int = 100_000, rate_hz: float = 10.0,
             log_path: Optional[str] = None, warmup_s: Optional[float] = None,
             ready_timeout_s: float = READY_TIMEOUT_S) -> dict:
    """Soak planner_node for ``duration_s`` wall seconds; print and return the report dict.

    Args:
        duration_s: soak time after the node is ready, wall seconds.
        points: points per cloud.
        rate_hz: cloud rate.
        log_path: where the node's output goes (default: a temporary file, named in the
            report).
        warmup_s: memory samples before this are the warm-up (default: a quarter of the
            run, at most 10 s); growth is the last sample minus the first after it.
        ready_timeout_s: longest wait for the node to report ready.

    Returns:
        The report: ``alive``, ``ready``, ``duration_s``, ``rss_mb`` {start, after_warmup,
        last, max, growth}, ``replan_latency_ms`` {p50, p95, max} (each replan's latency as
        reported during the soak; ``node_replan_latency_ms`` is the node's own summary),
        ``replans``, ``cmd_vel_rate_hz``, ``cmd_vel_max_gap_s``, ``clouds_sent``,
        ``node_counters`` (clouds received / superseded / dropped, odometry and goals dropped),
        ``statuses`` (diagnostics status counts), ``goals_sent`` and ``log``.
    """
    if duration_s <= 0.0 or points < 1 or rate_hz <= 0.0:
        raise ValueError('duration_s and rate_hz must be > 0 and points >= 1')
    warmup = min(10.0, duration_s / 4.0) if warmup_s is None else float(warmup_s)
    if log_path is None:
        handle, log_path = tempfile.mkstemp(prefix='soak_planner_node_', suffix='.log')
        os.close(handle)
    with claim_domain() as domain, ros_domain(str(domain)):
        grid = make_terrain('hills', seed=3, size=30.0, resolution=0.05)
        start = (GOALS[0][0], GOALS[0][1], math.atan2(GOALS[1][1] - GOALS[0][1],
                                                      GOALS[1][0] - GOALS[0][0]))
        report: dict[str, Any] = {'duration_s': float(duration_s), 'points': int(points),
                                  'rate_hz': float(rate_hz), 'log': str(log_path)}
        log = open(log_path, 'wb')
        child = PlannerProcess(domain, log, ['replan_period_s:=1.0'])
        harness = None
        try:
            harness = PlannerHarness(grid, start, cloud_points=points,
                                     cloud_period_s=1.0 / rate_hz)
            h = harness
            h.publish_clouds = False  # no 12 MB/s before the node listens: only odometry
            ready = h.spin(ready_timeout_s, until=lambda: not child.alive() or h.ready())
            report['ready'] = bool(ready and child.alive())
            if not report['ready']:
                report['alive'] = child.alive()
                return report
            h.publish_clouds = True
            goal_index = 1
            h.send_goal(GOALS[goal_index])
            goals_sent = 1
            samples: list[tuple[float, float]] = []
            t0 = time.monotonic()
            first_cmd, first_diag, clouds0 = len(h.cmds), len(h.diags), h.clouds_sent
            next_sample = t0

            def tick() -> None:
                nonlocal next_sample, goal_index, goals_sent
                wall = time.monotonic()
                if wall >= next_sample:
                    next_sample = wall + RSS_PERIOD_S
                    rss = child.rss_mb()
                    if rss is not None:
                        samples.append((wall - t0, rss))
                goal = GOALS[goal_index]
                if math.hypot(h.x - goal[0], h.y - goal[1]) < GOAL_SWAP_M:
                    goal_index = 1 - goal_index
                    h.send_goal(GOALS[goal_index])
                    goals_sent += 1

            h.spin(duration_s, until=lambda: not child.alive(), every=tick)
            elapsed = time.monotonic() - t0
            h.spin(1.5)  # the last diagnostics
            report['alive'] = child.alive()
            report['soaked_s'] = round(elapsed, 2)
            rss = [value for _, value in samples]
            after = [value for t, value in samples if t >= warmup] or rss[-1:]
            report['rss_mb'] = {
                'start': rss[0] if rss else None,
                'after_warmup': after[0] if after else None,
                'last': rss[-1] if rss else None,
                'max': max(rss) if rss else None,
                'growth': (rss[-1] - after[0]) if after else None,
                'warmup_s': warmup,
                'samples': len(rss),
            }
            diags = [values for _, values in h.diags[first_diag:]]
            per_replan = [_number(values, 'replan_latency_ms') for values in diags]
            cycles = {}
            for values, latency in zip(diags, per_replan):
                if latency is not None:
                    cycles[values.get('replans')] = latency  # one value per replan
            report['replan_latency_ms'] = percentiles(cycles.values())
            last = diags[-1] if diags else h.last_diag()
            report['node_replan_latency_ms'] = {
                key: _number(last, f'replan_latency_ms_{key}') for key in ('p50', 'p95', 'max')}
            report['replans'] = int(last.get('replans', 0))
            stamps = np.array([t for t, _ in h.cmds[first_cmd:] if t <= t0 + elapsed])
            report['cmd_vel_rate_hz'] = (float((len(stamps) - 1) / (stamps[-1] - stamps[0]))
                                         if len(stamps) > 1 else 0.0)
            report['cmd_vel_max_gap_s'] = (float(np.max(np.diff(stamps)))
                                           if len(stamps) > 1 else None)
            report['clouds_sent'] = h.clouds_sent - clouds0
            report['node_counters'] = {
                key: int(last[key]) for key in ('clouds', 'clouds_superseded', 'clouds_dropped',
                                                'odom_dropped', 'goals_dropped') if key in last}
            statuses: dict[str, int] = {}
            for values in diags:
                statuses[values['status']] = statuses.get(values['status'], 0) + 1
            report['statuses'] = statuses
            report['goals_sent'] = goals_sent
            report['distance_m'] = round(math.hypot(h.x - start[0], h.y - start[1]), 2)
            return report
        finally:
            if harness is not None:
                harness.close()
            report['exit_code'] = child.stop()
            log.close()
            print(json.dumps(report, indent=2))
