"""Receding-horizon navigation: map, terrain fit, local goal, re-plan, check, track; no rclpy.

Every planning cycle (:meth:`RecedingHorizonPlanner.cycle`, every ``replan_period_s`` in the
node, 0.5 s) prunes the rolling map around the robot, fits the Fourier terrain over the patch
centred on it from the newest clouds, re-checks the plan being followed against that fit, picks
the goal or a local goal towards it (``nav.local_goal``), plans from the current plan's
reference state warm-started from the last plan, checks the result (``nav.motion_checks``) and
hands it to the tracking controller. :meth:`~RecedingHorizonPlanner.command` (>= 20 Hz) turns
the plan and the latest odometry into (v, omega), or (0, 0) with a reason. Inputs arrive
through ``on_cloud`` / ``on_odom`` / ``set_goal``; all times are seconds on one clock (ROS time
in the node, sim time under ``use_sim_time``). The pieces live in their own modules: the state
under the lock, the inputs and ``command`` (``nav.planner_state``), how a cycle ends
(``nav.cycle_outcome``), the goal (``nav.goal_state``), where a plan starts
(``nav.plan_start``), coverage (``nav.coverage``), the fit's misfit and hidden drops
(``nav.terrain_patch``), the reference (``nav.reference``), gates and checks (``nav.gates``,
``nav.motion_checks``), the local goal (``nav.local_goal``), progress (``nav.progress``), the
back-off (``nav.recovery``), giving up (``nav.give_up``), the heading at the goal
(``nav.goal_heading``), odometry history (``nav.pose_history``), occlusion (``nav.occlusion``),
latencies (``nav.replan_latency``), compilation (``nav.warm_up``), the settings
(``nav.horizon_config``) and what a cycle reports (``nav.cycle_report``).

Decisions the paper leaves open:

- Horizon: a plan lasts ``core.planner.horizon_duration`` of the distance to its local goal
  at ``nominal_speed`` (``nominal_accel`` for the ramps), so re-planning every cycle keeps the
  robot at that speed; with a fixed horizon each new plan would linger near its start and
  save its speed for later (measured: 1.5 m in 150 s on ``hills`` when re-planning each
  second with the paper's 19.8 s). ``nominal_speed`` 0 keeps the paper's fixed horizon.
- Region: the rectangle of ``goal_aligned_problem`` in the patch disc less ``patch_margin``,
  aligned with the local goal, so local goals lie up to ~6 m ahead in any direction.
- The robot's own footprint is added to the map from the odometry pose (its wheels stand on
  the ground there): a LiDAR on a mast does not see the ~2 m around itself.
- Continuity: a new plan starts on the followed plan, ahead of the solve (``nav.plan_start``).
- Safety: a new plan replaces the old one only if it passes ``nav.gates``' checks; the old
  one is re-checked on every new fit and kept only while it passes, else the robot stops.
- Occlusion: ground the LiDAR had in view but never hit, beside observed ground well below
  the terrain model, is a hidden drop (``nav.occlusion``), and no plan's footprint may meet one.
- No dead ends: an observed goal the robot cannot stand on is replaced by the closest safe
  point, and once there (or when nothing closer is safe) the goal ends as 'goal_unsafe'.
  Without progress the robot backs off (``nav.recovery``) and re-plans, and at last ends the
  goal with a named outcome (``nav.give_up``).

Thread safety: one lock guards the inputs, the plan and the controller; the terrain fit and
the solve run outside it, so a node may call ``command`` from its executor while another
thread runs ``cycle``.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from uneven_planner.core.planner import goal_aligned_problem, horizon_duration
from uneven_planner.core.planning_problem import PlanningError
from uneven_planner.core.projection import ProjectionError
from uneven_planner.core.terrain import FourierTerrain
from uneven_planner.nav.coverage import CoverageGrid
from uneven_planner.nav.cycle_outcome import CycleOutcomes
from uneven_planner.nav.cycle_report import CycleReport
from uneven_planner.nav.gates import check_margins, Status
from uneven_planner.nav.give_up import give_up_status
from uneven_planner.nav.goal_heading import heading_error, refusal_note
from uneven_planner.nav.local_goal import choose_local_goal, LocalGoal, STOP_ROOM_M
from uneven_planner.nav.motion_checks import departure_yaw, MOVING, TURN_STEP
from uneven_planner.nav.occlusion import HiddenDrops
from uneven_planner.nav.plan_start import plan_start
from uneven_planner.nav.pose_history import footprint_points, OdomLike
from uneven_planner.nav.recovery import plan_back_off
from uneven_planner.nav.reference import Reference
from uneven_planner.nav.route import route_field, RouteConfig, RouteField
from uneven_planner.nav.start_lane import StartLane
from uneven_planner.nav.terrain_patch import blocked_test, fit_patch, measure_fit


def _from_rest(start: tuple) -> bool:
    """Tell whether a plan from ``start`` (``plan_start``'s) leaves from rest, turning first."""
    return start[4] is None and bool(np.hypot(*start[2]) < MOVING)


class RecedingHorizonPlanner(CycleOutcomes):
    """One robot's receding-horizon planner: the planning cycle on ``PlannerState``."""

    def cycle(self, now: float) -> CycleReport:
        """Run one planning cycle at time ``now``; see the module docstring."""
        cfg = self.config
        gate, snap = self._snapshot(now)
        if gate is not None:
            return self._report(CycleReport(now, gate, map_cells=snap['map_cells']))
        coverage, robot, reference = snap['coverage'], snap['robot'], snap['reference']
        base = {'map_cells': snap['map_cells'], 'coverage': coverage.patch_fraction}
        odom, goal, token = snap['odom'], snap['goal'], snap['token']
        if snap['recovering']:
            return self._recheck_recovery(now, snap, base)
        if snap['turn'] is not None:
            return self._check_turn(now, snap, base)
        to_goal = float(np.hypot(*(goal - robot)))
        started = self._clock()
        route = self._route(snap)
        if route is not None:
            base.update(route_time_s=self._clock() - started,
                        route_to_goal_m=float(route.to_goal(robot[None])[0]),
                        route=route.path())
        action = self._progress.update(now, robot, route.to_goal if route is not None else
                                       lambda p: np.hypot(*(np.asarray(p) - goal).T))
        if action == 'give_up':
            with self._lock:
                verdicts = self._verdicts.recent(now, cfg.stuck_time_s)
            return self._finish(now, token, give_up_status(
                to_goal, self._last_local, verdicts, cfg.stuck_time_s, cfg.recoveries), base)
        if coverage.patch_fraction < cfg.min_patch_coverage:
            return self._fail(now, token, Status(
                'low_coverage', f'only {100 * coverage.patch_fraction:.0f}% of the '
                f'{cfg.patch_radius:g} m patch observed (need '
                f'{100 * cfg.min_patch_coverage:.0f}%)'), base)
        try:
            terrain, fit_time, drops = self._ground(snap)
        except ValueError as error:
            return self._fail(now, token,
                              Status('low_coverage', f'terrain fit failed: {error}'), base)
        base.update(fit_time_s=fit_time, terrain=terrain,
                    hidden_drop_cells=0 if drops is None else drops.cells)
        if action == 'recover':
            return self._recover(now, odom, snap, terrain, drops, base)
        kept = self._checks.recheck(now, reference, terrain, snap, drops, base)
        # A plan to a goal since replaced is re-planned from, never fallen back on.
        fallback = None if snap['old_goal_plan'] else reference
        start = plan_start(now, odom, self._accel, reference,
                           self._latencies.lead(cfg.replan_lead_s), cfg.max_tracking_error)
        local = choose_local_goal(np.asarray(start[1]), goal, coverage, cfg.reach,
                                  lambda x, y, yaw: self.planner.at_rest(terrain, x, y, yaw)[:2],
                                  cfg.goal_check_radius, cfg.min_goal_coverage,
                                  cfg.min_progress, cfg.min_tipover_deg, cfg.max_residual_m,
                                  cfg.max_misfit_m, self._footprint,
                                  blocked_test(snap['hidden'], drops, self._checks.wheel_points),
                                  route)
        with self._lock:
            self._last_local = local
        creep, why = None, None
        if local.point is None:
            # Nowhere to go from inside the start lane: leave the blind disc along it first.
            creep = self._creep_goal(snap, local, start, terrain, drops)
            why = local.message
            local = creep or local
        if local.point is None:
            following = fallback is not None and kept is None and now < fallback.end_time
            if local.goal_unsafe is not None and not following:
                return self._finish(now, token, Status(
                    'goal_unsafe', f'{local.goal_unsafe}; stopped at the closest safe point, '
                    f'{to_goal:.2f} m from the goal'), base)
            return self._keep_or_fail(now, token, kept, fallback, Status(
                'low_coverage', local.message), base, self._clock() - started)
        status, result = self._plan_to(local, start, snap, terrain, drops, base)
        if status is not None and creep is None and self._leaves_lane(snap, result, start):
            creep = self._creep_goal(snap, local, start, terrain, drops)
            if creep is not None:
                # Refused off the start lane: creep along it out of the blind disc instead.
                why = status.message
                status, result = self._plan_to(creep, start, snap, terrain, drops, base)
                local = creep
        if status is not None and why is not None:
            status = Status(status.reason, f'{why}; creeping straight out of the blind disc '
                            f'instead: {status.message}')
        latency = self._clock() - started
        if status is not None:
            return self._keep_or_fail(now, token, kept, fallback, status, base, latency)
        plan = Reference.from_result(result, start[0], final=local.final)
        target = ('the goal' if local.final else
                  f'local goal ({local.point[0]:.2f}, {local.point[1]:.2f})')
        if local.creep:
            target += ', straight out of the blind disc round the start'
        elif local.goal_unsafe is not None:
            target += ', the closest safe point (the goal is unsafe)'
        return self._accept(now, token, plan, result,
                            Status('ok', f'tracking a plan to {target}'), base, latency)

    def _plan_to(self, local: LocalGoal, start: tuple, snap: dict, terrain: FourierTerrain,
                 drops: Optional[HiddenDrops], base: dict) -> tuple[Optional[Status], Any]:
        """Solve from ``start`` (``plan_start``'s) to ``local`` and check the plan.

        Returns why it is refused (None: it passed) and the planner's result (None when the
        solve failed); ``base`` gains the report's fields of the attempt.
        """
        cfg = self.config
        start_time, start_pos, start_vel, start_acc, start_yaw = start
        base.update(local_goal=(float(local.point[0]), float(local.point[1])),
                    is_final=local.final)
        distance = float(np.hypot(*(local.point - np.asarray(start_pos))))
        if cfg.nominal_speed > 0.0:
            horizon = horizon_duration(distance, float(np.hypot(*start_vel)),
                                       cfg.nominal_speed, cfg.nominal_accel,
                                       self.planner.basis.duration, cfg.min_horizon_s)
        else:
            horizon = None
        half_width = cfg.region_half_width
        if local.creep:  # planned within the lane, not planned freely and refused off it
            body = max(self.vehicle.half_width, self.vehicle.chassis_half_width)
            half_width = snap['lane'].creep_band(start_pos, body + snap['slack'])
        try:
            problem, frame = goal_aligned_problem(
                tuple(snap['robot']), start_pos, start_vel, start_acc, tuple(local.point),
                radius=cfg.patch_radius, margin=cfg.patch_margin,
                half_width=half_width, duration=horizon, start_yaw=start_yaw)
            solve_start = self._clock()
            # A creep starts cold: warm from a plan that turned off, it would turn off too.
            warm = None if local.creep else snap['warm']
            result = self.planner.plan(terrain, problem, warm=warm, frame=frame)
            solve_time = self._clock() - solve_start
        except (PlanningError, ProjectionError) as error:
            return Status('infeasible', str(error)), None
        except (ValueError, ArithmeticError, RuntimeError) as error:
            return Status('planner_error', f'{type(error).__name__}: {error}'), None
        base.update(solve_time_s=solve_time, result=result, start_time=start_time,
                    horizon_s=float(result.times[-1]))
        times = np.asarray(result.times, dtype=float)
        mask = np.ones(times.shape, dtype=bool) if local.final else \
            times <= cfg.safety_horizon_s
        status, margin, residual = self._checks.check_plan(result, mask, snap, drops,
                                                           'along the new plan',
                                                           times <= cfg.observed_horizon_s)
        base.update(min_tipover_deg=margin, max_residual_m=residual)
        if status is None and _from_rest(start):
            status = self._checks.turn_in_place(terrain, snap, start_pos, snap['odom'].yaw,
                                                result)
        return status, result

    def _leaves_lane(self, snap: dict, result: Any, start: tuple) -> bool:
        """Tell whether a plan leaves the start lane: a wheel off it, or a turn in place first.

        True also where the solve failed (no plan to judge), False without a lane.
        """
        lane = snap['lane']
        if lane is None:
            return False
        if result is None:
            return True
        target = departure_yaw(result) if _from_rest(start) else None
        turns = target is not None and abs(heading_error(target, snap['odom'].yaw)) >= TURN_STEP
        wheels = self._checks.wheel_points(np.asarray(result.pos)[:, :2],
                                           np.asarray(result.yaw))
        return turns or not lane.contains(wheels).all()

    def _creep_goal(self, snap: dict, local: LocalGoal, start: tuple, terrain: FourierTerrain,
                    drops: Optional[HiddenDrops]) -> Optional[LocalGoal]:
        """Return the start lane's exit as the local goal, where the robot must creep to it.

        Where the plan starts in the lane short of its exit with never-seen ground round it
        (and the goal is not in the lane before the exit): the exit, or the safe point
        nearest to it (``nav.local_goal``); never the goal. None elsewhere, or where nothing
        there is safe to stand on.
        """
        cfg, lane, hidden = self.config, snap['lane'], snap['hidden']
        start_pos = np.asarray(start[1])
        if (lane is None or hidden is None or not hidden.never.any()
                or not lane.short_of_exit(start_pos)
                or (local.final and lane.short_of_exit(local.point))):
            return None
        creep = choose_local_goal(start_pos, lane.exit_point(), snap['coverage'], cfg.reach,
                                  lambda x, y, yaw: self.planner.at_rest(terrain, x, y,
                                                                         yaw)[:2],
                                  cfg.goal_check_radius, cfg.min_goal_coverage,
                                  cfg.min_progress, cfg.min_tipover_deg, cfg.max_residual_m,
                                  cfg.max_misfit_m, self._footprint,
                                  blocked_test(hidden, drops, self._checks.wheel_points))
        if creep.point is None:
            return None
        # On the lane's centre line, where a straight plan keeps the body in the lane (the
        # safe point nearest the exit is a coverage cell's centre, up to a quarter cell off
        # it: a creep there left the 0.45 m lane and was refused, 2026-12-21), judged there.
        point = lane.centred(creep.point)
        past = point + STOP_ROOM_M * np.array([math.cos(lane.heading), math.sin(lane.heading)])
        margin, residual = self.planner.at_rest(terrain, np.array([point[0], past[0]]),
                                                np.array([point[1], past[1]]),
                                                np.full(2, lane.heading))[:2]
        if check_margins(float(np.min(margin)), float(np.max(residual)), cfg.min_tipover_deg,
                         cfg.max_residual_m) is not None:
            return None
        return LocalGoal(point, False, creep=True)

    def _snapshot(self, now: float) -> tuple[Optional[Status], dict]:
        """Gate the inputs, update the map and take what the cycle needs (lock taken)."""
        cfg = self.config
        with self._lock:
            gate = self._gate(now)
            if gate is not None:
                return gate, {'map_cells': len(self.map)}
            gap = now - self._last_cycle
            if math.isfinite(gap) and gap > cfg.max_check_age_s:
                # No cycle ran for a while (a stalled thread, a compile, an emergency stop):
                # time without planning is not time without progress.
                self._progress.pause(gap - cfg.max_check_age_s)
            self._last_cycle = now
            odom = self._odom
            robot = np.array([odom.x, odom.y])
            self.map.prune(robot)
            if cfg.footprint_points:
                self.map.add(footprint_points(odom, self.vehicle, cfg.map_cell_size),
                             self._odom_stamp)
            points = self.map.points(robot, cfg.patch_radius)
            route_points = (self.map.points(robot, math.sqrt(2.0) * cfg.route_half_size)
                            if cfg.route else None)
            drops_seen = self.view.latched() if cfg.route else None
            coverage = CoverageGrid(points, robot, cfg.patch_radius, cfg.coverage_cell)
            hidden, lane = None, None
            if cfg.hidden_drop_check:
                self.view.observe(robot, odom.yaw)
                hidden = self.view.hidden(points, robot, cfg.patch_radius)
                if cfg.start_lane_half_width > 0.0:
                    lane = StartLane.ahead_of(self.view.start, cfg.start_lane_half_width,
                                              self.vehicle, cfg.view_min_range, cfg.view_cell)
            follower = self._follower
            reference = follower.pending or follower.reference
            # How far the robot is off the plan it follows: every footprint check is
            # dilated by it (the robot drives where it is, not where the plan says).
            slack = 0.0
            if follower.reference is not None:
                slack = float(np.hypot(*(follower.reference.state_at(now)[0] - robot)))
            return None, {
                'points': points, 'route_points': route_points, 'drops_seen': drops_seen,
                'odom': odom, 'robot': robot, 'goal': self._goal.point.copy(),
                'reference': reference, 'warm': follower.warm, 'slack': slack,
                'token': (follower.epoch, self._goal.goal_id), 'coverage': coverage,
                'map_cells': len(self.map), 'hidden': hidden, 'lane': lane,
                'recovering': now < follower.recovering_until, 'turn': self._goal.turn,
                'old_goal_plan': self._plan_for_old_goal}

    def _route(self, snap: dict) -> Optional[RouteField]:
        """Return the route from the robot to the goal over the map (None: ``route`` off).

        It keeps off the hidden drops latched by the cycles before, and off never-seen
        ground outside the start lane.
        """
        if snap['route_points'] is None:
            return None
        lane, robot = snap['lane'], snap['robot']
        unseen = (lane.keep_out(snap['hidden'], robot)
                  if lane is not None and not lane.short_of_exit(robot) else None)
        return route_field(snap['route_points'], robot, snap['goal'],
                           RouteConfig(half_size=self.config.route_half_size),
                           hazards=snap['drops_seen'], unseen=unseen)

    def _ground(self, snap: dict) -> tuple[FourierTerrain, float, Optional[HiddenDrops]]:
        """Fit the patch, measure its misfit and find the hidden drops (``nav.terrain_patch``).

        Keeps the fit in ``snap`` for the clearance gate.

        Raises:
            ValueError: the terrain fit failed.
        """
        terrain, fit_time = self._fit(snap['robot'])
        snap['terrain'] = terrain
        drops = measure_fit(terrain, self.planner.prepare(terrain), snap, self.config,
                            self._footprint)
        if drops is not None:
            with self._lock:
                self.view.latch(drops)
        return terrain, fit_time, drops

    def _fit(self, center: np.ndarray) -> tuple[FourierTerrain, float]:
        """Return the terrain patch around ``center`` and the fit's wall time (0 if re-used)."""
        cfg = self.config
        with self._lock:
            terrain = self._fits.reusable(center, cfg.refit_distance)
            if terrain is not None:
                return terrain, 0.0
            points = self.map.points(center, cfg.patch_radius)
            self._fits.clouds = 0
        started = self._clock()
        terrain = fit_patch(self.planner, points, center, cfg)
        elapsed = self._clock() - started
        with self._lock:
            self._fits.keep(terrain, center)
        return terrain, elapsed

    def _recover(self, now: float, odom: OdomLike, snap: dict, terrain: FourierTerrain,
                 drops: Optional[HiddenDrops], base: dict) -> CycleReport:
        """Start the back-off of ``nav.recovery`` once it passes its checks, else re-plan."""
        cfg = self.config
        result, refused = plan_back_off(self.planner, self._checks, cfg, terrain, snap,
                                        odom.yaw, drops)
        if refused is not None:
            return self._report(CycleReport(now, refused, **base))
        plan = Reference.from_result(result, now, final=False, backing=True)
        status = Status('recovering', f'no progress for {cfg.stuck_time_s:g} s: backing off '
                        f'{cfg.recovery_distance:g} m')
        with self._lock:
            if not self._current(snap['token']):
                return self._report(CycleReport(now, self._follower.status, **base))
            self._stop(status)
            self._follower.back_off(plan, now)
            self._progress.hold(plan.end_time)
        return self._report(CycleReport(now, status, **base))

    def _recheck_recovery(self, now: float, snap: dict, base: dict) -> CycleReport:
        """Re-check a running back-off on the newest fit: keep it, or stop the robot."""
        try:
            terrain, fit_time, drops = self._ground(snap)
        except ValueError as error:
            return self._fail(now, snap['token'],
                              Status('low_coverage', f'terrain fit failed: {error}'), base)
        base.update(fit_time_s=fit_time, terrain=terrain)
        reference = snap['reference']
        kept = self._checks.recheck(now, reference, terrain, snap, drops, base)
        if kept is not None:
            return self._fail(now, snap['token'], kept, base)
        with self._lock:
            if self._current(snap['token']):
                self._follower.checked_at = now
            return self._report(CycleReport(now, self._follower.status, **base))

    def _check_turn(self, now: float, snap: dict, base: dict) -> CycleReport:
        """Check the rest of the turn onto the goal's heading on the newest fit.

        Passed, the robot turns (until the next check); refused, the fit failed or the turn
        has lasted ``stuck_time_s``: the goal is reached in position, the status says why.
        """
        cfg, turn, odom = self.config, snap['turn'], snap['odom']
        if now - turn.started > cfg.stuck_time_s:
            why = f'the turn onto it did not end within {cfg.stuck_time_s:g} s'
        else:
            try:
                terrain, fit_time, _ = self._ground(snap)
                base.update(fit_time_s=fit_time, terrain=terrain)
                refused = self._checks.turn_to(terrain, snap, snap['robot'], odom.yaw,
                                               turn.target, 'onto the goal heading')
                why = None if refused is None else refused.message
            except ValueError as error:
                why = f'terrain fit failed: {error}'
        with self._lock:
            if not self._current(snap['token']) or self._goal.turn is not turn:
                return self._report(CycleReport(now, self._follower.status, **base))
            if why is not None:
                note = refusal_note(why)
                self._reach(note)
                return self._report(CycleReport(now, Status('reached', note), **base))
            if not turn.checked:  # the turn continues from the last command sent
                self._follower.resume(now)
            turn.checked = True
            self._follower.checked_at = now
            degrees = math.degrees(heading_error(turn.target, odom.yaw))
            self._follower.status = Status('ok', f'turning in place {degrees:.0f} deg onto '
                                           'the goal heading')
            return self._report(CycleReport(now, self._follower.status, **base))
