"""planner_node: lifecycle, clocks and exceptions.

A child planner_node with ``autostart:=false`` and ``use_sim_time:=true`` is driven through
lifecycle_msgs services only (get_state, change_state) while this process plays the robot
(uneven_planner.tools.soak.PlannerHarness) and publishes ``/clock``: diagnostics come before
configure, configure answers within seconds while the warm-up goes on (diagnostics
``warming_up``), activate waits for it, odometry stamped on another clock is reported with
what to set, the sim clock jumps back and a cloud comes from the future (the map is cleared,
the robot drives on), deactivation commands zero once and then nothing, and shutdown ends the
process. Child nodes whose warm-up (``PlannerNode._compile``) is replaced in the child by one
that fails or never ends show that a failed warm-up refuses activation with its reason, and
that SIGTERM or the lifecycle's shutdown during the warm-up ends the process promptly. Two
more tests run the node in this process: a goal in ``map`` follows the (faked tf2)
transform, and callbacks that raise stop the robot. Every node under test is a child
process or in this process, never forked from it.
"""

from contextlib import contextmanager
from importlib.resources import files
import os
import random
import signal
import subprocess
import sys
import time

from claimed_domains import free_domain
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest
from rosgraph_msgs.msg import Clock
from tf_stand_in import FakeTfBuffer

from uneven_planner.sim.terrains import make_terrain
from uneven_planner.tools.soak import PlannerHarness, PlannerProcess, READY_TIMEOUT_S, ros_domain

CONFIGURE_S = 10.0  # configure answers within this (no compile), on 2 shared cores
STOP_S = 10.0  # a stopped node has exited within this, warm-up or not
START = (-4.0, -1.0, 0.3)
GOAL = (3.0, 1.0)


class SimClockHarness(PlannerHarness):
    """The robot on a simulated clock that this process publishes on /clock (once started)."""

    def __init__(self, grid, start):
        super().__init__(grid, start)
        self.clock_pub = self.node.create_publisher(Clock, '/clock', 10)
        self.get_state = self.node.create_client(GetState, '/planner_node/get_state')
        self.change_state = self.node.create_client(ChangeState, '/planner_node/change_state')
        self.sim_clock = False  # False: stamps are this process's wall time
        self.offset = 100.0 - time.monotonic()

    def now(self):
        if not self.sim_clock:
            return super().now()
        return time.monotonic() + self.offset

    def _tick(self):
        if self.sim_clock:
            self.clock_pub.publish(Clock(clock=self.stamp()))

    def spin(self, seconds, until=None):
        return super().spin(seconds, until, every=self._tick)

    def call(self, client, request, seconds):
        assert client.wait_for_service(timeout_sec=30.0)
        future = client.call_async(request)
        assert self.spin(seconds, until=future.done), f'no answer from {client.srv_name}'
        return future.result()

    def state(self):
        """The node's lifecycle state, asked up to three times (get_state is idempotent).

        A reply sent before the server has matched this client's reply reader is dropped
        (the child logs "failed to send response (timeout): client will not receive
        response"; seen on the first call after ``wait_for_service`` in a clean-clone run).
        """
        assert self.get_state.wait_for_service(timeout_sec=30.0)
        for _ in range(3):
            future = self.get_state.call_async(GetState.Request())
            if self.spin(10.0, until=future.done):
                return future.result().current_state.label
        raise AssertionError(f'no answer from {self.get_state.srv_name} in three tries')

    def transition(self, transition_id, seconds=30.0):
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return self.call(self.change_state, request, seconds).success

    def cmds_after(self, wall):
        return [m for t, m in self.cmds if t > wall]


@pytest.mark.slow
def test_lifecycle_over_services_clock_jumps_and_sim_time(tmp_path):
    domain = free_domain()
    with ros_domain(str(domain)):
        log_path = tmp_path / 'planner_node.log'
        log = open(log_path, 'wb')
        child = PlannerProcess(domain, log, ['autostart:=false', 'use_sim_time:=true',
                                             'replan_period_s:=0.5', 'tracking.vmax:=0.5'])
        h = None
        try:
            h = SimClockHarness(make_terrain('hills', seed=3, size=30.0, resolution=0.1), START)
            assert h.state() == 'unconfigured'
            h.spin(1.5)
            assert h.cmds == [] and not h.ready()
            assert h.last_diag().get('lifecycle') == 'unconfigured', 'diagnostics from the start'
            assert 'ignoring unknown parameters' in log_path.read_text()
            assert 'tracking.vmax' in log_path.read_text()

            asked = time.monotonic()
            assert h.transition(Transition.TRANSITION_CONFIGURE, READY_TIMEOUT_S), \
                log_path.read_text()[-3000:]
            answered = time.monotonic()
            assert answered - asked < CONFIGURE_S, 'configure waited for the warm-up'
            assert h.state() == 'inactive'
            assert h.spin(5.0, until=lambda: any(
                t > answered and v.get('status') == 'warming_up' for t, v in h.diags)), \
                'no diagnostics while warming up'
            assert h.cmds == [] and not h.ready(), 'inactive: no cmd_vel'

            assert h.transition(Transition.TRANSITION_ACTIVATE, READY_TIMEOUT_S), \
                log_path.read_text()[-3000:]
            print(f'configure answered in {answered - asked:.2f} s, activate '
                  f'{time.monotonic() - answered:.1f} s after it')
            assert h.state() == 'active'
            assert 'warm-up done' in log_path.read_text()
            assert h.spin(5.0, until=h.ready)
            h.spin(1.5)
            assert len(h.cmds) == 1 and h.cmds[0][1].linear.x == 0.0, 'idle: one zero, then none'

            # Odometry on wall time, the node on sim time with no /clock yet: said, once.
            assert h.spin(5.0, until=lambda: 'use_sim_time' in h.last_diag().get('clock', '')), \
                h.last_diag()
            assert 'no /clock received yet' in h.last_diag()['clock']
            h.spin(1.0)
            text = log_path.read_text()
            assert text.count(']: clock mismatch: ') == 1, text[-2000:]

            h.sim_clock = True  # /clock from now on, every stamp sim time
            assert h.spin(5.0, until=lambda: h.last_diag().get('clock') == 'ok'), h.last_diag()
            h.send_goal(GOAL)
            assert h.spin(60.0, until=lambda: h.last_diag().get('status') == 'ok'
                          and any(abs(m.linear.x) > 0.02 for _, m in h.cmds[-5:])), h.last_diag()

            for jump in ('back', 'future cloud'):
                jumps = int(h.last_diag()['clock_jumps'])
                if jump == 'back':
                    h.offset -= 30.0  # a restarted simulator
                else:
                    cloud = h.cloud_msg()
                    cloud.header.stamp = h.conv.sec_to_stamp(h.now() + 30.0)
                    h.publish_clouds = False  # so the map update takes this one
                    h.cloud_pub.publish(cloud)
                assert h.spin(5.0, until=lambda: int(h.last_diag()['clock_jumps']) > jumps), \
                    h.last_diag()
                h.publish_clouds = True
                assert h.spin(30.0, until=lambda: h.last_diag().get('status') == 'ok'
                              and any(abs(m.linear.x) > 0.02 for _, m in h.cmds[-5:])), \
                    (jump, h.last_diag())
            text = log_path.read_text()
            assert 'the clock jumped back 2' in text or 'the clock jumped back 30' in text, text
            assert 'ahead of the clock of this node' in text, text[-3000:]

            plans = len(h.plans)
            assert h.transition(Transition.TRANSITION_DEACTIVATE)
            wall = time.monotonic()
            assert h.state() == 'inactive'
            last = h.cmds[-1][1]
            assert (last.linear.x, last.angular.z) == (0.0, 0.0)
            h.spin(1.5)
            assert h.cmds_after(wall + 0.2) == [], 'deactivated: no cmd_vel after one zero'
            assert any(len(p.poses) == 0 for p in h.plans[plans:])

            assert h.transition(Transition.TRANSITION_CLEANUP)
            assert h.state() == 'unconfigured'
            assert h.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
            assert h.spin(20.0, until=lambda: not child.alive())
            assert child.proc.wait(timeout=5) == 0, log_path.read_text()[-3000:]
        finally:
            if h is not None:
                h.close()
            child.stop(grace_s=5.0)
            log.close()


CHILD = """
import sys
import threading
import time

from uneven_planner.ros import planner_node

MODE = sys.argv.pop(1)


def stand_in_compile(self, planner, attitude, settings):
    if MODE == 'fail':  # late enough for a loaded machine's discovery to see warming_up
        time.sleep(8.0)
        raise RuntimeError('injected warm-up failure')
    threading.Event().wait()  # 'hang': a compile that never ends


planner_node.PlannerNode._compile = stand_in_compile
sys.exit(planner_node.main())
"""


class StandInChild:
    """planner_node in a child whose warm-up fails after 8 s ('fail') or never ends ('hang')."""

    def __init__(self, domain, log, mode, overrides=()):
        params = str(files('uneven_planner').joinpath('config', 'planner.yaml'))
        command = [sys.executable, '-c', CHILD, mode, '--ros-args', '--params-file', params]
        for override in overrides:
            command += ['-p', override]
        self.proc = subprocess.Popen(
            command, env=dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1'),
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True)

    def alive(self):
        return self.proc.poll() is None

    def terminate(self):
        os.killpg(self.proc.pid, signal.SIGTERM)

    def exit_within(self, seconds):
        """Return the seconds the child took to exit, None if it was still running."""
        start = time.monotonic()
        try:
            self.proc.wait(timeout=seconds)
        except subprocess.TimeoutExpired:
            return None
        return time.monotonic() - start

    def kill(self):
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)


@contextmanager
def stand_in(tmp_path, mode, overrides=()):
    """Yield (harness, child, log path) on a private domain; kill the child at the end."""
    domain = free_domain()
    with ros_domain(str(domain)):
        log_path = tmp_path / f'planner_node_{mode}_{random.randint(0, 10**6)}.log'
        log = open(log_path, 'wb')
        child = StandInChild(domain, log, mode, overrides)
        h = None
        try:
            h = SimClockHarness(make_terrain('hills', seed=3, size=12.0, resolution=0.2), START)
            yield h, child, log_path
        finally:
            if h is not None:
                h.close()
            child.kill()
            log.close()


def _status_seen(h, status):
    return any(values.get('status') == status for _, values in h.diags)


@pytest.mark.slow
def test_a_failed_warm_up_refuses_activation_with_its_reason(tmp_path):
    with stand_in(tmp_path, 'fail', ['autostart:=false']) as (h, child, log_path):
        assert h.state() == 'unconfigured'
        asked = time.monotonic()
        assert h.transition(Transition.TRANSITION_CONFIGURE), log_path.read_text()[-3000:]
        assert time.monotonic() - asked < CONFIGURE_S
        assert h.spin(10.0, until=lambda: _status_seen(h, 'warming_up')), h.last_diag()
        assert h.spin(30.0, until=lambda: h.last_diag().get('status') == 'warm_up_failed'), \
            h.last_diag()
        assert not h.transition(Transition.TRANSITION_ACTIVATE)
        assert h.state() == 'inactive'
        text = log_path.read_text()
        assert 'activation refused: planner warm-up failed: RuntimeError: injected warm-up ' \
            'failure' in text, text[-3000:]
        assert 'Traceback' in text
        assert h.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
        assert child.exit_within(STOP_S) is not None and child.proc.returncode == 0, \
            log_path.read_text()[-3000:]

    with stand_in(tmp_path, 'fail') as (h, child, log_path):  # autostart: a one-line error
        assert h.spin(30.0, until=lambda: _status_seen(h, 'warming_up')
                      or _status_seen(h, 'warm_up_failed')), 'no diagnostics'
        assert child.exit_within(60.0) is not None, log_path.read_text()[-3000:]
        assert child.proc.returncode == 1
        assert ('planner_node: error: activation refused: planner warm-up failed: '
                'RuntimeError: injected warm-up failure\n') in log_path.read_text()


@pytest.mark.slow
def test_a_stop_during_the_warm_up_ends_the_node_promptly(tmp_path):
    with stand_in(tmp_path, 'hang') as (h, child, log_path):  # autostart: activation waits
        assert h.spin(30.0, until=lambda: _status_seen(h, 'warming_up')), 'no diagnostics'
        assert h.spin(3.0, until=lambda: h.last_diag().get('status') == 'warming_up'
                      and float(h.last_diag()['warmup_s']) >= 1.0), h.last_diag()
        child.terminate()
        took = child.exit_within(STOP_S)
        assert took is not None, log_path.read_text()[-3000:]
        assert child.proc.returncode == 0, log_path.read_text()[-3000:]
        assert 'activation interrupted by a stop request' in log_path.read_text()
        print(f'autostart, SIGTERM while activation waits: exited in {took:.2f} s')

    with stand_in(tmp_path, 'hang', ['autostart:=false']) as (h, child, log_path):
        assert h.transition(Transition.TRANSITION_CONFIGURE)  # a manager: activate waits
        request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
        sent = time.monotonic()
        future = h.change_state.call_async(request)
        assert h.spin(10.0, until=lambda: any(  # the waiting activation publishes them
            t > sent + 1.0 and v.get('status') == 'warming_up' for t, v in h.diags)), h.diags[-3:]
        assert not future.done(), 'activate did not wait for the warm-up'
        child.terminate()
        took = child.exit_within(STOP_S)
        assert took is not None and child.proc.returncode == 0, log_path.read_text()[-3000:]
        print(f'manager, SIGTERM during activate: exited in {took:.2f} s')

    with stand_in(tmp_path, 'hang', ['autostart:=false']) as (h, child, log_path):
        assert h.transition(Transition.TRANSITION_CONFIGURE)
        asked = time.monotonic()
        assert h.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
        took = child.exit_within(STOP_S)
        assert took is not None and child.proc.returncode == 0, log_path.read_text()[-3000:]
        print(f'manager, shutdown transition during the warm-up: exited '
              f'{time.monotonic() - asked:.2f} s after the request')


class InProcess:
    """A planner_node in this process (autostart), a cmd_vel listener and their executor."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from geometry_msgs.msg import Twist
        from uneven_planner.ros.planner_node import PlannerNode
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=['--ros-args', '-p', 'replan_period_s:=0.2'])
        self.node = PlannerNode(context=self.context)
        self.listener = rclpy.create_node('listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.listener)
        self.cmds = []
        self.listener.create_subscription(Twist, 'cmd_vel', self.cmds.append, 50)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.shutdown()
        self.listener.destroy_node()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def in_process():
    run = InProcess()
    try:
        assert run.node.start(), run.node.failed
        yield run
    finally:
        run.close()


@pytest.mark.slow
def test_a_map_goal_follows_the_transform(in_process):
    from geometry_msgs.msg import PoseStamped
    node = in_process.node
    node.frames.buffer = FakeTfBuffer()
    try:
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x, goal.pose.position.y = 1.0, -0.5
        goal.pose.orientation.w = 1.0
        node._on_goal(goal)
        assert node.rh.goal == pytest.approx((3.0, 0.5))
        node.frames.buffer.offset = (2.5, 1.2)  # localisation corrected map -> odom
        in_process.spin(0.5)  # the planning thread re-expresses the goal
        assert node.rh.goal == pytest.approx((3.5, 0.7))
        node.frames.buffer.offset = (2.52, 1.2)  # below GOAL_FOLLOW_M: no re-plan
        assert node.frames.follow(node.rh.goal_state()[1], node.rh.goal) is None
        assert node.rh.goal == pytest.approx((3.5, 0.7))
        node.frames.buffer.offset = (3.0, 1.5)  # the map moves again, but the goal is
        node._stop_now('the test')  # cancelled: the planning thread must not re-arm it
        in_process.spin(0.5)
        assert node.rh.goal is None
    finally:
        node.frames.buffer = None
        node.rh.clear_goal()


@pytest.mark.slow
def test_exceptions_in_callbacks_and_the_planning_thread_stop_the_robot(in_process, capfd):
    run, node = in_process, in_process.node
    node.rh.set_goal((3.0, 0.0), 0.0)  # a goal: cmd_vel flows (zero: no odometry)

    def explode(*_):
        raise RuntimeError('injected fault')

    node.rh.command = explode
    run.spin(1.0)
    assert len(run.cmds) >= 10
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in run.cmds)
    assert node._counts['callback_errors'] >= 10
    del node.rh.command
    node.rh.cycle = explode
    run.spin(1.0)
    assert node._planning.alive()  # the planning thread lives on
    del node.rh.cycle
    node.close()
    assert node.finished
    out = capfd.readouterr()
    text = out.out + out.err
    assert 'control timer failed; stopping the robot' in text
    assert 'planning cycle failed; stopping the robot' in text
    assert 'RuntimeError: injected fault' in text and 'Traceback' in text
    assert text.count('control timer failed') == 1  # repeats are rate-limited
