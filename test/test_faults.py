"""Faults over real topics: husky_sim_node + planner_node children, each killed and restarted.

Kill the planner mid-run: the sim's base stops within its cmd_timeout (odometry speed);
restart it: the robot drives on towards the goal. Kill the sim: the planner commands zero
(stale_odom); restart it: the planner drives again. Every child is SIGKILLed at the end.
"""

import math

from claimed_domains import free_domain
from diagnostic_msgs.msg import DiagnosticArray
import pytest

from uneven_planner.core.terrain_file import save_terrain
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.tools.soak import PlannerProcess, READY_TIMEOUT_S, ros_domain

START = (-4.5, 0.0, 0.0)
GOAL = (4.5, 0.5)


class Watch:
    """SimMonitor plus the planner's newest diagnostics values and cmd_vel messages."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from geometry_msgs.msg import Twist
        from uneven_planner.ros.sim_monitor import SimMonitor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.monitor = SimMonitor(self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.monitor)
        self.diag, self.cmds = {}, []
        self.monitor.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, 50)
        self.monitor.create_subscription(Twist, 'cmd_vel', self.cmds.append, 50)

    def _on_diag(self, msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'status' in values:
                self.diag = values

    def spin(self, seconds, until):
        import time
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
            if until():
                return True
        return False

    def speed(self):
        track = self.monitor.track
        return math.hypot(track[-1][7], track[-1][8]) if track else math.nan

    def close(self):
        self.executor.shutdown()
        self.monitor.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.mark.slow
def test_kill_and_restart_planner_then_sim(tmp_path):
    terrain = tmp_path / 'hills.npz'
    save_terrain(terrain, make_terrain('hills', seed=4, size=24.0))
    domain = free_domain()
    with ros_domain(str(domain)):
        sim_args = [f'terrain_file:={terrain}', 'start_pose:=[%r,%r,%r]' % START]
        planner_args = ['use_sim_time:=true']
        logs, children = [], []

        def start(name, args, params):
            log = open(tmp_path / f'{name}_{len(logs)}.log', 'wb')
            logs.append(log)
            child = PlannerProcess(domain, log, args, name=name, params_file=params)
            children.append(child)
            return child

        w = None
        try:
            sim = start('husky_sim_node', sim_args, 'sim.yaml')
            planner = start('planner_node', planner_args, 'planner.yaml')
            w = Watch()
            m = w.monitor
            assert w.spin(READY_TIMEOUT_S, until=m.ready), [p.name for p in tmp_path.iterdir()]
            m.send_goal(GOAL)
            assert w.spin(90.0, until=lambda: w.speed() > 0.15), w.diag

            planner.proc.kill()  # SIGKILL: no zero command on the way out
            t_kill = m.sim_time()
            assert w.spin(30.0, until=lambda: w.speed() < 0.03 and m.sim_time() > t_kill + 0.5)
            stop_s = m.sim_time() - t_kill
            assert stop_s < 0.5 + 1.5, stop_s  # cmd_timeout 0.5 s, then the base brakes
            x_stopped = m.track[-1][1]

            planner = start('planner_node', planner_args, 'planner.yaml')
            w.diag = {}
            assert w.spin(READY_TIMEOUT_S, until=lambda: w.diag.get('ready') == 'true')
            m.send_goal(GOAL)
            assert w.spin(90.0, until=lambda: m.track[-1][1] > x_stopped + 1.0), w.diag

            sim.proc.kill()
            stale = w.spin(10.0, until=lambda: w.diag.get('status') == 'stale_odom')
            w.cmds.clear()  # commands already on their way may still come in after this:
            assert w.spin(5.0, until=lambda: len(w.cmds) >= 20)  # judge the last ten
            speeds = sorted({round(c.linear.x, 3) for c in w.cmds[-10:]})
            # Under use_sim_time the dead sim's /clock freezes the node's time: the steady-clock
            # odometry watchdog must still stop the robot.
            assert stale, (f'sim killed: planner status stayed {w.diag.get("status")!r}, '
                           f'cmd_vel linear.x {speeds} (expected stale_odom and zero)')
            assert speeds == [0.0] and all(c.angular.z == 0.0 for c in w.cmds[-10:])

            track_len = len(m.track)
            sim = start('husky_sim_node', sim_args, 'sim.yaml')
            assert w.spin(120.0, until=lambda: len(m.track) > track_len + 10)
            assert w.spin(120.0, until=lambda: w.diag.get('status') == 'ok'
                          and any(abs(c.linear.x) > 0.05 for c in w.cmds[-5:])), w.diag
            assert w.spin(60.0, until=lambda: w.speed() > 0.1)
            assert planner.alive() and sim.alive()
            print(f'planner killed: base stopped {stop_s:.2f} sim s later; resumed after restarts')
        finally:
            if w is not None:
                w.close()
            for child in children:
                child.proc.kill()
                child.stop(grace_s=5.0)
            for log in logs:
                log.close()
