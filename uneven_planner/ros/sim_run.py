"""``uneven-planner sim``: the sim and the planner as separate processes, one goal, a report.

Both nodes are started as child processes (their console scripts ``husky_sim_node`` and
``planner_node --ros-args ...`` or, for ``SimRun.planner == 'baseline'``, ``baseline_node``;
else ``python -m uneven_planner.ros.<node>``) on a private ROS_DOMAIN_ID (``ros_domain_id``,
claimed machine-wide for the run by ``ros.domain_claim``), so they talk over real ROS 2
topics exactly as on a robot;
this process only watches the topics (and records them with ``--bag``), sends the goal on
``goal_pose`` once the planner drives ``cmd_vel`` (it does so only after its JAX functions
are compiled), and ends the run on reached, tipped, the planner giving the goal up
(``goal_unsafe``, ``unreachable``, ``stuck``: its diagnostics say so) or timeout. Every
child is stopped for sure: SIGINT, a bounded wait, then SIGKILL of its whole process group.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import IO, Optional

import numpy as np

from uneven_planner.errors import UserError
from uneven_planner.nav.run_metrics import executed_tipover_deg, path_length
from uneven_planner.nav.stats import percentiles
from uneven_planner.ros.domain_claim import claim_domain

STARTUP_TIMEOUT_S = 900.0  # wall seconds for both nodes to come up (a cold JAX compile included)
STOP_GRACE_S = 5.0
LOCALIZER_RATE_HZ = 10.0  # the localiser stand-in's rate with SimRun.localizer (GPS-like)
# The node that drives the robot: (console script, module, params file).
PLANNERS = {'planner': ('planner_node', 'uneven_planner.ros.planner_node', 'planner.yaml'),
            'baseline': ('baseline_node', 'uneven_planner.ros.baseline_node', 'baseline.yaml')}
BAG_TOPICS = ('odom', 'points', 'plan', 'cmd_vel', 'goal_pose', 'sim/status', 'diagnostics',
              '/clock')


@dataclass(frozen=True)
class SimRun:
    """One closed-loop run: terrain, start, goal, the driving node and how to end it.

    ``planner`` names the node (a key of ``PLANNERS``; ``use_stability`` is passed to the
    planner only); ``planner_params`` replaces its params file. ``ros_domain_id`` None draws
    a free one (1-200); either is held for the run (``ros.domain_claim``). ``localizer``
    turns on the sim's localiser stand-in (10 Hz unless ``sim_overrides`` say otherwise) and
    the planner's ``use_localizer``; the goal then goes in ``map`` (the sim's world) and
    "reached" means at rest within ``goal_tolerance_m`` of it by the exact pose.
    """

    terrain_file: str
    start: tuple[float, float, float]
    goal: tuple[float, float]
    timeout_s: float = 180.0
    use_stability: bool = True
    goal_tolerance_m: float = 0.5
    sim_params: Optional[str] = None
    planner_params: Optional[str] = None
    planner_overrides: dict = field(default_factory=dict)
    sim_overrides: dict = field(default_factory=dict)
    bag_dir: Optional[str] = None
    log_dir: Optional[str] = None
    planner: str = 'planner'
    ros_domain_id: Optional[int] = None
    localizer: bool = False


def _config_file(name: str) -> str:
    from importlib.resources import files
    return str(files('uneven_planner').joinpath('config', name))


def _ros_value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_ros_value(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(float(value))
    return str(value)


class _Child:
    """A node process in its own process group, with its output in a log file."""

    def __init__(self, name: str, module: str, params_file: str, overrides: dict,
                 env: dict, log: IO[bytes]) -> None:
        script = Path(sys.executable).with_name(name)  # the console script, as a user runs it
        launcher = [str(script)] if script.is_file() else [sys.executable, '-m', module]
        cmd = launcher + ['--ros-args', '--params-file', params_file]
        for key, value in overrides.items():
            cmd += ['-p', f'{key}:={_ros_value(value)}']
        self.name = name
        self.log = log
        self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout=STOP_GRACE_S)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            pass
        self.log.close()


def _tail(path: Path, lines: int = 5) -> str:
    try:
        text = path.read_text(errors='replace').strip().splitlines()
    except OSError:
        return ''
    return ' | '.join(text[-lines:])


def run_sim(run: SimRun) -> dict:
    """Run one closed-loop episode and return the REPORT.json dict (DESIGN.md ``sim``)."""
    from uneven_planner.core.terrain_file import load_terrain
    from uneven_planner.sim.terrains import default_terrain_path

    if run.planner not in PLANNERS:
        raise UserError(f'unknown planner {run.planner!r} (one of {", ".join(PLANNERS)})')
    if run.localizer and run.planner != 'planner':
        raise UserError(f"the localiser input is planner_node's; {run.planner} has none")
    terrain_file = run.terrain_file or str(default_terrain_path())
    grid = load_terrain(terrain_file)
    for what, xy in (('start', run.start[:2]), ('goal', run.goal)):
        if not bool(grid.contains(xy[0], xy[1], margin=1.0)):
            raise UserError(f'{what} ({xy[0]:.2f}, {xy[1]:.2f}) is off the terrain '
                            f'{terrain_file} (or within 1 m of its edge)')
    log_dir = Path(run.log_dir or os.path.join(os.getcwd(), 'sim_logs'))
    log_dir.mkdir(parents=True, exist_ok=True)
    with claim_domain(run.ros_domain_id) as domain:
        return _run_on(run, terrain_file, log_dir, domain)


def _run_on(run: SimRun, terrain_file: str, log_dir: Path, domain: int) -> dict:
    """Start both nodes on ``domain`` (held by this run), watch, stop them; the report."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    sim_overrides = {'terrain_file': os.path.abspath(terrain_file),
                     'start_pose': [float(v) for v in run.start], 'use_sim_time': True}
    planner_overrides = {'use_sim_time': True}
    if run.planner == 'planner':
        planner_overrides['use_stability'] = run.use_stability
    if run.localizer:
        sim_overrides['localizer_rate_hz'] = LOCALIZER_RATE_HZ
        planner_overrides['use_localizer'] = True
    sim_overrides.update(run.sim_overrides)
    planner_overrides.update(run.planner_overrides)
    name, module, params = PLANNERS[run.planner]
    children = []
    try:
        children.append(_Child('husky_sim_node', 'uneven_planner.ros.husky_sim_node',
                               run.sim_params or _config_file('sim.yaml'), sim_overrides, env,
                               open(log_dir / 'husky_sim_node.log', 'wb')))
        children.append(_Child(name, module, run.planner_params or _config_file(params),
                               planner_overrides, env, open(log_dir / f'{name}.log', 'wb')))
        return _watch(run, children, log_dir)
    finally:
        for child in children:
            child.stop()


def _watch(run: SimRun, children: list, log_dir: Path) -> dict:
    import rclpy

    from uneven_planner.ros.executor import make_executor
    from uneven_planner.ros.sim_monitor import SimMonitor

    context = rclpy.Context()
    rclpy.init(context=context)
    monitor = SimMonitor(context, bag_dir=run.bag_dir)
    executor = make_executor(context)
    executor.add_node(monitor)
    try:
        wall0 = time.monotonic()
        while not monitor.ready():
            executor.spin_once(timeout_sec=0.1)
            for child in children:
                if not child.alive():
                    raise UserError(f'{child.name} exited during start-up: '
                                    f'{_tail(log_dir / (child.name + ".log"))}')
            if time.monotonic() - wall0 > STARTUP_TIMEOUT_S:
                raise UserError(f'the nodes did not come up within {STARTUP_TIMEOUT_S:.0f} s '
                                f'(logs in {log_dir})')
        startup_s = time.monotonic() - wall0
        monitor.send_goal(run.goal, 'map' if run.localizer else 'odom')
        t_goal = monitor.sim_time()
        wall_goal = time.monotonic()
        outcome = 'timeout'
        while True:
            executor.spin_once(timeout_sec=0.05)
            monitor.resend_goal_if_ignored(run.goal)
            elapsed = monitor.sim_time() - t_goal
            if monitor.tipped:
                outcome = 'tipped'
                break
            if monitor.at_rest_near(run.goal, run.goal_tolerance_m, in_truth=run.localizer):
                outcome = 'reached'
                break
            if monitor.planner_outcome is not None:
                outcome = monitor.planner_outcome
                break
            if elapsed > run.timeout_s or time.monotonic() - wall_goal > 3 * run.timeout_s + 60:
                break
            dead = [c.name for c in children if not c.alive()]
            if dead:
                outcome = 'crashed:' + ','.join(dead)
                break
        return _report(run, monitor, outcome, t_goal, startup_s,
                       time.monotonic() - wall_goal)
    finally:
        monitor.close_bag()
        executor.shutdown()
        monitor.destroy_node()
        rclpy.shutdown(context=context)


def _report(run: SimRun, monitor, outcome: str, t_goal: float, startup_s: float,
            wall_s: float) -> dict:
    track = monitor.track_array(since=t_goal)
    theta = executed_tipover_deg(track)
    latency = percentiles(monitor.replan_latencies_ms)
    cmd_sim, cmd_wall = monitor.cmd_rates()
    duration = float(track[-1, 0] - t_goal) if len(track) else 0.0
    path = path_length(track)
    contacts = monitor.chassis_contacts(t_goal, float(track[-1, 0]) if len(track) else t_goal)
    return {
        'reached': outcome == 'reached',
        'tipped': outcome == 'tipped',
        'outcome': outcome,
        **monitor.final_errors(run.goal, in_truth=run.localizer),
        'time_s': duration,
        'path_length_m': path,
        'chassis_contact_s': sum(end - begin for begin, end in contacts),
        'chassis_strikes_s': [begin for begin, _ in contacts],
        'mean_speed_mps': path / duration if duration > 0 else 0.0,
        'replans_per_s': len(monitor.replan_latencies_ms) / duration if duration > 0 else 0.0,
        'planner_message': monitor.planner_message,
        'wall_time_s': wall_s,
        'startup_s': startup_s,
        'min_tipover_angle_deg': float(theta.min()) if len(theta) else None,
        'max_abs_roll_deg': float(np.degrees(np.abs(track[:, 4]).max())) if len(track) else None,
        'max_abs_pitch_deg': float(np.degrees(np.abs(track[:, 5]).max())) if len(track) else None,
        'replan_latency_ms': latency,
        'replans': len(monitor.replan_latencies_ms),
        'replan_latencies_ms': list(monitor.replan_latencies_ms),
        'cmd_vel_rate_hz': cmd_sim,
        'cmd_vel_rate_wall_hz': cmd_wall,
        'real_time_factor': ((float(track[-1, 0] - t_goal) / wall_s)
                             if len(track) and wall_s > 0 else None),
        'use_stability': run.use_stability,
        'localizer': run.localizer,
        'terrain': run.terrain_file or 'default',
        'start': list(run.start),
        'goal': list(run.goal),
        'executed': {'t': track[:, 0].tolist(), 'x': track[:, 1].tolist(),
                     'y': track[:, 2].tolist(), 'z': track[:, 3].tolist(),
                     'roll': track[:, 4].tolist(), 'pitch': track[:, 5].tolist(),
                     'yaw': track[:, 6].tolist(),
                     'tipover_min_deg': theta.min(axis=1).tolist() if len(theta) else []},
        'plans': monitor.plan_snapshots(),
        'planner_status': monitor.status_counts(),
        'attitude_sources': sorted(monitor.attitude_sources),
    }
