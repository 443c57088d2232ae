"""The receding-horizon planner's state under one lock, and what changes it between cycles.

``PlannerState`` holds the rolling map, the odometry and its history, the view, the goal
(``nav.goal_state``), the followed plan (``nav.plan_follower``), the emergency stop and the
stall clock. The node's callbacks change them through the inputs (``on_cloud``, ``on_odom``,
``set_goal``, ``clear_goal``, ``emergency_stop``, ``reset``, ``reconfigure``, ``halt``); the
input gate (``nav.gates``) and the arrival at the goal are judged here, and ``command`` turns
the followed plan into (v, omega) at the control rate. The planning cycle that builds on this
state is ``nav.receding_horizon``; how a cycle ends, ``nav.cycle_outcome``.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from uneven_planner.core.patch import footprint_reach
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.cycle_report import CycleReport
from uneven_planner.nav.gates import input_gate, Status
from uneven_planner.nav.give_up import PlanVerdicts
from uneven_planner.nav.goal_heading import arrival_note, heading_error, HeadingTurn
from uneven_planner.nav.goal_state import GoalState, parse_goal
from uneven_planner.nav.horizon_config import PlannerLike, RecedingHorizonConfig
from uneven_planner.nav.local_goal import LocalGoal
from uneven_planner.nav.local_map import RollingMap
from uneven_planner.nav.motion_checks import MotionChecks
from uneven_planner.nav.occlusion import ViewHistory
from uneven_planner.nav.odometry import filter_accel
from uneven_planner.nav.plan_follower import PlanFollower
from uneven_planner.nav.pose_history import OdomLike, PoseHistory
from uneven_planner.nav.progress import ProgressMonitor
from uneven_planner.nav.replan_latency import ReplanLatencies
from uneven_planner.nav.terrain_patch import PatchFits
from uneven_planner.nav.tracking import TrackingController


class PlannerState:
    """Rolling map, odometry, goal, current plan and tracking controller of one robot."""

    def __init__(self, planner: PlannerLike, vehicle: Vehicle = Vehicle(),
                 config: RecedingHorizonConfig = RecedingHorizonConfig(),
                 tracking: Optional[Mapping[str, float]] = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        """Wrap a planner; ``tracking`` holds TrackingController keyword arguments.

        ``clock`` measures the replan latency (wall time by default); it is not the clock
        of ``now``.
        """
        self.planner = planner
        self.vehicle = vehicle
        self.config = config
        tracking = dict(tracking or {})
        tracking.setdefault('goal_tolerance', config.goal_tolerance)
        self._clock = clock
        self._lock = threading.RLock()
        self.map = RollingMap(cell_size=config.map_cell_size,
                              keep_radius=config.map_keep_radius, reduce=config.map_reduce)
        self.history = PoseHistory()
        self.view = ViewHistory(cell=config.view_cell, half_size=config.patch_radius + 1.0,
                                min_range=config.view_min_range,
                                max_range=config.view_max_range, sweep=config.view_sweep)
        self._follower = PlanFollower(tracking, config.brake_decel)
        self._footprint = footprint_reach(vehicle)
        self._checks = MotionChecks(config, planner, vehicle)
        self._progress = ProgressMonitor(config.stuck_time_s, config.stuck_progress_m,
                                         config.recoveries)
        self._odom: Optional[OdomLike] = None
        self._odom_stamp = -math.inf
        self._accel = np.zeros(2)
        self._goal = GoalState()
        self._estop = False
        self._last_cycle = -math.inf  # when the last cycle past the input gate began
        self._plan_for_old_goal = False  # the followed plan leads to a goal since replaced
        self._last_local: Optional[LocalGoal] = None
        # Each cycle's verdict on a new plan over the last stuck_time_s (``nav.give_up``).
        self._verdicts = PlanVerdicts()
        self._cloud_stamp = -math.inf
        self._fits = PatchFits()
        self._latencies = ReplanLatencies()
        self.last_report: Optional[CycleReport] = None

    # ------------------------------------------------------------------ inputs

    def on_cloud(self, points_odom: np.ndarray, stamp: float) -> int:
        """Add a scan already in the odom frame; return the map cells it hit."""
        with self._lock:
            hit = self.map.add(points_odom, stamp)
            self._cloud_stamp = max(self._cloud_stamp, float(stamp))
            self._fits.clouds += 1
            return hit

    def on_odom(self, state: OdomLike, stamp: float) -> None:
        """Take the latest odometry; updates the acceleration estimate and the pose history."""
        with self._lock:
            stamp = float(stamp)
            previous = self._odom
            if previous is not None and stamp > self._odom_stamp:
                self._accel = filter_accel(self._accel, previous, state,
                                           stamp - self._odom_stamp,
                                           self.config.accel_time_constant_s,
                                           self.config.max_start_accel)
            elif previous is not None and stamp < self._odom_stamp:
                self._accel = np.zeros(2)  # the clock went back: a restarted sim or bag
            self._odom = state
            self._odom_stamp = stamp
            self.history.add(state, stamp)

    def set_goal(self, xy: Sequence[float], stamp: float, tag: Any = None,
                 expect: Optional[int] = None, yaw: Optional[float] = None) -> bool:
        """Set the goal (odom x, y; heading ``yaw`` or None); False for a re-sent current goal.

        A moved goal keeps the current plan: the next cycle re-plans from its reference, so
        a goal re-published while driving causes no stop. A reached goal sent again counts
        as new (the robot returns to it if it has left the tolerance), and so does a goal
        that ended with a terminal outcome (the robot tries it again). ``tag`` is kept with
        the goal (``goal_state``); with ``expect`` the goal is set only while the goal id is
        still that one (a moved fixed-frame goal never replaces a newer goal or a stop). A
        goal with a heading is reached once the robot also turned onto it
        (``nav.goal_heading``); a changed heading is a moved goal.
        """
        goal = parse_goal(xy, yaw)
        with self._lock:
            if expect is not None and expect != self._goal.goal_id:
                return False
            self._goal.tag = tag
            if self._goal.resent(goal, yaw):
                return False
            restart = self._goal.ended or not self._follower.following
            self._goal.replace(goal, yaw, tag)
            self._plan_for_old_goal = True
            self._follower.recovering_until = -math.inf
            self._last_local = None
            self._verdicts.clear()
            self._progress.reset(float(stamp))
            if restart:  # else the next cycle re-plans from the followed plan: no stop
                self._stop(Status('planning', 'new goal: waiting for a plan'))
            return True

    def clear_goal(self, message: str = 'no goal received yet', hard: bool = True) -> None:
        """Forget the goal: the robot stops; ``message`` is the 'no_goal' status's text.

        ``hard`` (a stop or cancel) commands (0, 0) at once; else the robot brakes to rest.
        """
        with self._lock:
            self._goal.clear(message)
            self._stop(Status('planning', 'no goal'))
            if hard:
                self._follower.brake.halt()

    def goal_state(self) -> tuple[int, Any, Optional[tuple[float, float]]]:
        """Return (goal id, tag, odom x and y or None) of the current goal, read together."""
        with self._lock:
            return self._goal.goal_id, self._goal.tag, self._goal.xy

    def emergency_stop(self, engaged: bool, now: float) -> bool:
        """Engage or release the emergency stop; return whether that changed it.

        Engaged: (0, 0) at once, the plan dropped, no planning, the stall clock frozen.
        Released: the goal (kept) is planned to afresh from odometry, with a full stall window.
        """
        with self._lock:
            if engaged == self._estop:
                return False
            self._estop = engaged
            self._follower.brake.halt()
            self._verdicts.clear()
            self._progress.hold(float(now))
            self._last_cycle = float(now)  # the stall clock starts afresh, not paused again
            if self._goal.turn is not None:
                self._goal.turn.started = float(now)
            self._stop(Status('emergency_stop', 'emergency stop engaged: holding, planning '
                              'nothing') if engaged else
                       Status('planning', 'emergency stop released: waiting for a plan'))
            return True

    def reset(self, message: str) -> None:
        """Forget the map, the fit, the odometry and every stamp (a clock jump); keep the goal.

        After the clock jumps back (a restarted simulator, a looped bag) or data stamped far
        in the future, the held stamps would make new scans look older than old ones.
        """
        with self._lock:
            self.map.clear()
            self.view.clear()
            self.history = PoseHistory()
            self._odom = None
            self._odom_stamp = -math.inf
            self._accel = np.zeros(2)
            self._cloud_stamp = -math.inf
            self._fits.clear()
            self._follower.recovering_until = -math.inf
            self._last_cycle = -math.inf
            self._goal.turn = None  # begun again on the new clock at the goal's position
            self._progress.hold(-math.inf)  # its clock restarts at the next cycle
            self._stop(Status('planning', message))

    def reconfigure(self, config: RecedingHorizonConfig,
                    tracking: Mapping[str, float], planner: Optional[PlannerLike] = None
                    ) -> None:
        """Take new settings (run-time parameters); the map's own settings must not change."""
        tracking = dict(tracking)
        tracking.setdefault('goal_tolerance', config.goal_tolerance)
        TrackingController(**tracking)  # validates before anything changes
        with self._lock:
            self.config = config
            self._follower.retune(tracking, config.brake_decel)
            if planner is not None:
                self.planner = planner
                self._follower.warm = None
            self._checks = MotionChecks(config, self.planner, self.vehicle)

    def halt(self, status: Status) -> None:
        """Stop the robot and drop the plan; the next good cycle resumes."""
        with self._lock:
            self._stop(status)

    @property
    def goal(self) -> Optional[tuple[float, float]]:
        """Return the current goal as odom x and y, or None."""
        with self._lock:
            return self._goal.xy

    @property
    def outcome(self) -> Optional[Status]:
        """Return how the current goal ended ('reached' or a terminal reason), or None."""
        with self._lock:
            return self._goal.outcome

    @property
    def recoveries(self) -> int:
        """Return the back-offs asked for since the goal was set (``nav.progress``)."""
        with self._lock:
            return self._progress.used

    @property
    def no_goal_message(self) -> str:
        """Return why there is no goal (the 'no_goal' status's text: a stop, deactivation)."""
        with self._lock:
            return self._goal.no_goal_message

    def pose_at(self, stamp: Optional[float], max_gap: float) -> Optional[OdomLike]:
        """Return the odometry state nearest to ``stamp`` within ``max_gap`` s, or None.

        ``stamp`` None asks for the newest state, however old.
        """
        with self._lock:
            if stamp is None:
                return self.history.latest()
            return self.history.nearest(stamp, max_gap)

    # ------------------------------------------------------------------ safety gate

    def _gate(self, now: float) -> Optional[Status]:
        """Return the problem that forbids motion at ``now``, or None (lock held)."""
        cfg, goal = self.config, self._goal
        if self._estop:
            return Status('emergency_stop', 'emergency stop engaged: holding, planning nothing')
        gate = input_gate(now, self._odom, self._odom_stamp, goal.point, self._cloud_stamp,
                          cfg.odom_timeout_s, math.inf, goal.no_goal_message)
        if gate is not None:
            return gate
        distance = float(np.hypot(goal.point[0] - self._odom.x, goal.point[1] - self._odom.y))
        if not goal.reached and goal.turn is None and distance <= cfg.goal_tolerance:
            self._arrive(now)
        if goal.turn is not None:
            error = heading_error(goal.turn.target, self._odom.yaw)
            if abs(error) <= cfg.yaw_tolerance:
                self._reach(arrival_note(error, cfg.yaw_tolerance))
        if goal.reached:
            return Status('reached', f'{goal.reached_note} ({distance:.2f} m away)')
        if goal.terminal is not None:
            return goal.terminal
        return input_gate(now, self._odom, self._odom_stamp, goal.point, self._cloud_stamp,
                          cfg.odom_timeout_s, cfg.cloud_timeout_s, goal.no_goal_message)

    def _arrive(self, now: float) -> None:
        """At the goal's position: reached, or first the turn onto its heading (lock held)."""
        if self._goal.yaw is None:
            self._reach('goal reached')
            return
        self._goal.turn = HeadingTurn(self._goal.yaw, float(now))
        self._stop(Status('planning', "at the goal's position: checking the turn onto its "
                          'heading'))

    def _reach(self, note: str) -> None:
        """Count the goal reached, ``note`` saying how (lock held)."""
        self._goal.reach(note)
        self._stop(Status('reached', note))

    def _stop(self, status: Status) -> None:
        """Drop the plan and the controller's state; commands are (0, 0) (lock held)."""
        if self._goal.turn is not None:
            self._goal.turn.checked = False
        self._plan_for_old_goal = False
        self._follower.stop(status)

    def _give_up(self, status: Status) -> None:
        """End the goal with a terminal status: the robot stays stopped (lock held)."""
        self._goal.terminal = status
        self._stop(status)

    # ------------------------------------------------------------------ control

    def command(self, now: float) -> tuple[float, float, Status]:
        """Return (v m/s, omega rad/s, status) for time ``now``.

        The controller's command only while the inputs are fresh and the followed plan
        passed its checks on a fit at most ``max_check_age_s`` old; otherwise the robot
        brakes to rest (``nav.braking``), or stops at once after a hard stop.
        """
        with self._lock:
            gate, follower = self._gate(now), self._follower
            turn = self._goal.turn
            turning = turn is not None and turn.checked
            following = follower.following or turning
            age = now - follower.checked_at
            if gate is None and following and age > self.config.max_check_age_s:
                gate = Status('stale_check', f'the followed plan was last checked {age:.2f} s '
                              f'ago (limit {self.config.max_check_age_s:g} s): the planning '
                              'cycle is late; braking to rest')
                self._stop(gate)
            elif gate is not None and following:
                self._stop(gate if gate.terminal else Status(
                    'planning', f'waiting for a new plan after {gate.reason}'))
            if gate is not None:
                return (*follower.brake.command(now), gate)
            if turning:
                return (*follower.turn(now, heading_error(turn.target, self._odom.yaw)),
                        follower.status)
            return (*follower.track(now, self._odom), follower.status)

    # ------------------------------------------------------------------ statistics

    def latency_ms(self) -> dict[str, Optional[float]]:
        """Return p50 / p95 / max of the recorded replan latencies in milliseconds."""
        with self._lock:
            return self._latencies.percentiles_ms()

    @property
    def replans(self) -> int:
        """Return the number of replans so far (the statistics cover the last 1000)."""
        with self._lock:
            return self._latencies.count
