"""Every gate a motion passes: a new plan, a back-off, a turn in place, the followed plan.

``MotionChecks`` holds the checks the receding-horizon cycle (``nav.receding_horizon``) runs
on each motion before and while the robot drives it: the margins, residual and attitude
(``nav.gates``), the margin under braking (``nav.braking``), the terrain misfit around the
path and the chassis' clearance (``nav.body_clearance``), hidden drops and hidden ground
(``nav.occlusion``), never-seen ground off the start lane (``nav.start_lane``), and at rest
the turn onto a plan or onto the goal's heading. Each returns why a motion is refused, or
None. It is rebuilt when the settings change.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Sequence

import numpy as np

from uneven_planner.core.patch import footprint_reach
from uneven_planner.core.terrain import FourierTerrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.body_clearance import check_body_clearance
from uneven_planner.nav.braking import braking_margins
from uneven_planner.nav.coverage import CoverageGrid
from uneven_planner.nav.gates import check_attitude, check_hidden_drop, check_margins
from uneven_planner.nav.gates import check_misfit, check_result, margins_ahead, Status
from uneven_planner.nav.horizon_config import PlannerLike, RecedingHorizonConfig
from uneven_planner.nav.occlusion import HiddenDrops
from uneven_planner.nav.reference import Reference

MOVING = 0.05  # m/s: a start this fast keeps the body's heading (it may be reversing)
TURN_STEP = math.radians(10.0)  # a turn in place shorter than this is not swept
_TURN_SAMPLES = 19  # headings of that sweep, <= 10 deg apart (one shape: compiled once)


def _underway(vel: np.ndarray) -> np.ndarray:
    """Tell which samples of a plan's (K, 2) velocities come once it first moves.

    Before that the robot stands at the start with its own heading (the plan's yaw there is
    the heading it leaves in); the turn in place onto it is checked on its own.
    """
    moving = np.hypot(*np.asarray(vel).T) >= MOVING
    return np.cumsum(moving) > 0


def departure_yaw(result: Any) -> Optional[float]:
    """Return a plan's heading where it first moves (None: it never does)."""
    moving = np.flatnonzero(np.hypot(*np.asarray(result.vel).T) >= MOVING)
    return None if moving.size == 0 else float(np.asarray(result.yaw)[moving[0]])


class MotionChecks:
    """The checks of every motion under one configuration, planner and vehicle."""

    def __init__(self, config: RecedingHorizonConfig, planner: PlannerLike,
                 vehicle: Vehicle) -> None:
        """Keep the settings; the footprint's reach and the wheels come from the vehicle."""
        self.config = config
        self.planner = planner
        self.vehicle = vehicle
        self._footprint = footprint_reach(vehicle)
        self._wheels = vehicle.wheel_centers()[:, :2]
        corners = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
        self._body = np.vstack([self._wheels, corners * [vehicle.chassis_half_length,
                                                         vehicle.chassis_half_width]])

    def check_plan(self, result: Any, mask: np.ndarray, snap: dict,
                   drops: Optional[HiddenDrops], what: str, seen: np.ndarray,
                   backing: bool = False
                   ) -> tuple[Optional[Status], Optional[float], Optional[float]]:
        """Every gate a motion passes: (why it is refused or None, its margin, its residual).

        Margins, residual and attitude over ``mask`` (``nav.gates.check_result``), the margin
        under braking, the misfit around its path (footprint dilated by the tracking error),
        the chassis' clearance over ``mask`` (``nav.body_clearance``), no hidden drop along
        all of it, no wheel on hidden ground over ``seen`` (for a back-off also none on
        unobserved ground), and, going forward, the body off never-seen ground outside the
        start lane over ``mask``.
        """
        cfg = self.config
        status, margin, residual = check_result(result, mask, cfg.min_tipover_deg,
                                                cfg.max_residual_m, cfg.max_attitude_deg)
        pos = np.asarray(result.pos)
        if status is None:
            status = self._braking(result.poses, pos, np.asarray(result.yaw),
                                   np.asarray(result.vel), np.asarray(result.acc), mask, what)
        if status is None:
            status = check_misfit(self._misfit(snap['coverage'], pos[mask], snap['slack']),
                                  cfg.max_misfit_m, what)
        if status is None:
            status = check_body_clearance(self.planner.prepare(snap['terrain']), pos,
                                          np.asarray(result.yaw),
                                          result.poses, mask, cfg.min_body_clearance_m,
                                          self.vehicle, what)
        if status is None:
            status = self._hidden_drop(drops, pos, what)
        if status is None:
            status = self.unseen(snap, pos[seen], np.asarray(result.yaw)[seen], what,
                                 backing=backing)
        if status is None and not backing:
            underway = mask & _underway(np.asarray(result.vel))
            status = self.off_lane(snap, pos[underway], np.asarray(result.yaw)[underway],
                                   what)
        return status, margin, residual

    def recheck(self, now: float, reference: Optional[Reference], terrain: FourierTerrain,
                snap: dict, drops: Optional[HiddenDrops], base: dict) -> Optional[Status]:
        """Check the followed plan from ``now`` on against the newest fit; None if it holds."""
        if reference is None or reference.result is None:
            return None
        cfg = self.config
        evaluation = self.planner.evaluate(terrain, reference.result)
        horizon = math.inf if reference.final else cfg.safety_horizon_s
        ahead = reference.ahead(now, horizon)
        margin, residual = margins_ahead(evaluation.theta, evaluation.pose.residual, ahead)
        base['kept_min_tipover_deg'] = margin
        what = 'ahead of the followed plan on the newest terrain'
        rest = reference.ahead(now, math.inf)
        soon = reference.ahead(now, cfg.observed_horizon_s)
        going = ahead & _underway(reference.vel)
        return (check_margins(margin, residual, cfg.min_tipover_deg, cfg.max_residual_m, what)
                or check_attitude(evaluation.pose, ahead, cfg.max_attitude_deg, what)
                or self._braking(evaluation.pose, reference.pos, reference.yaw,
                                 reference.vel, reference.acc, ahead, what)
                or check_misfit(self._misfit(snap['coverage'], reference.pos[ahead],
                                             snap['slack']), cfg.max_misfit_m, what)
                or check_body_clearance(self.planner.prepare(terrain), reference.pos,
                                        reference.yaw,
                                        evaluation.pose, ahead, cfg.min_body_clearance_m,
                                        self.vehicle, what)
                or self._hidden_drop(drops, reference.pos[rest], what)
                or self.unseen(snap, reference.pos[soon], reference.yaw[soon], what,
                               backing=reference.backing)
                or (None if reference.backing else
                    self.off_lane(snap, reference.pos[going], reference.yaw[going], what)))

    def turn_in_place(self, terrain: FourierTerrain, snap: dict, start: Sequence[float],
                      yaw: float, result: Any) -> Optional[Status]:
        """Check the turn in place onto a plan that leaves from rest; None if it holds.

        The controller turns the robot from its heading onto the plan's before it drives
        off (``turn_to``).
        """
        target = departure_yaw(result)
        if target is None:
            return None
        return self.turn_to(terrain, snap, start, yaw, target, 'onto the plan')

    def turn_to(self, terrain: FourierTerrain, snap: dict, start: Sequence[float], yaw: float,
                target: float, onto: str) -> Optional[Status]:
        """Check a turn in place at ``start`` from ``yaw`` to ``target``; None if it holds.

        Every heading of that sweep must stand at rest (margin, residual) with the chassis
        clear of the ground, and the terrain model must fit the observed ground within the
        footprint's reach, which every heading's footprint lies in: a turn sweeps the
        bumpers round a circle, into a boulder beside the robot that a straight path passes
        (seen: three strikes while turning in place beside one, 2026-12-21). A turn shorter
        than 10 deg is not swept. A fixed number of headings: a new array length would
        compile the pose model anew on the planning thread, stalling it (and, through the
        GIL, the command timer) for seconds.
        """
        cfg = self.config
        turn = (target - yaw + math.pi) % (2 * math.pi) - math.pi
        if abs(turn) < TURN_STEP:
            return None
        yaws = yaw + turn * np.linspace(0.0, 1.0, _TURN_SAMPLES)
        x, y = np.full(yaws.shape, float(start[0])), np.full(yaws.shape, float(start[1]))
        margin, residual, poses = self.planner.at_rest(terrain, x, y, yaws)
        worst = int(np.argmin(margin))
        what = f'turning in place {math.degrees(turn):.0f} deg {onto}'
        position = np.array([[float(start[0]), float(start[1])]])
        return (check_margins(float(margin[worst]), float(np.max(residual)),
                              cfg.min_tipover_deg, cfg.max_residual_m, what)
                or check_misfit(self._misfit(snap['coverage'], position, snap['slack']),
                                cfg.max_misfit_m, what)
                or check_body_clearance(self.planner.prepare(terrain),
                                        np.column_stack([x, y]), yaws, poses,
                                        np.ones(yaws.shape, dtype=bool),
                                        cfg.min_body_clearance_m, self.vehicle, what)
                or self.off_lane(snap, np.column_stack([x, y]), yaws, what))

    def unseen(self, snap: dict, pos: np.ndarray, yaw: np.ndarray, what: str,
               backing: bool = False) -> Optional[Status]:
        """Return 'unsafe' where a wheel at the poses would stand on ground not seen.

        Hidden ground of an open shadow (in the LiDAR's view, never hit, and running into
        ground never in view: beyond an edge or a crest, however deep), or within
        ``hidden_drop_clearance`` (plus the tracking error) of it, for every motion; unobserved
        ground (no map point in its coverage cell) for a back-off, which drives into the blind
        disc. Ground never in view ahead (the blind disc at the start) gets the benefit of the
        doubt.
        """
        wheels = self.wheel_points(pos, yaw)
        bad = np.zeros(len(wheels), dtype=bool)
        if snap['hidden'] is not None:
            bad |= snap['hidden'].at(wheels, self.config.hidden_drop_clearance + snap['slack'],
                                     open_only=True)
        kind = 'ground the LiDAR had in view but never hit'
        if backing and not bad.any():
            bad = ~snap['coverage'].observed_at(wheels)
            kind = 'unobserved ground'
        if not bad.any():
            return None
        x, y = wheels[int(np.argmax(bad))]
        return Status('unsafe', f'a wheel would stand on {kind} at ({x:.2f}, {y:.2f}) {what}')

    def off_lane(self, snap: dict, pos: np.ndarray, yaw: np.ndarray,
                 what: str) -> Optional[Status]:
        """Return 'unsafe' where the body at the poses meets never-seen ground off the lane.

        The body: its wheel centres and the chassis' corners; never-seen: the cells of the
        blind disc where the view began that no view reached and no return hit
        (``nav.occlusion``); the lane: ``nav.start_lane``'s, narrowed by the tracking error.
        """
        lane, hidden = snap['lane'], snap['hidden']
        if lane is None or hidden is None or not hidden.never.any() or len(pos) == 0:
            return None
        points = self._points(self._body, np.asarray(pos)[:, :2], np.asarray(yaw))
        bad = hidden.never_at(points) & ~lane.contains(points, snap['slack'])
        if not bad.any():
            return None
        x, y = points[int(np.argmax(bad))]
        return Status('unsafe', f'the body would cross ground never in view at ({x:.2f}, '
                      f'{y:.2f}) {what}, off the {lane.half_width:g} m lane the robot '
                      'started facing (the LiDAR cannot see the ground round its start)')

    def wheel_points(self, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """Return the (M * 4, 2) wheel centres of the (M, 2) poses with headings ``yaw``."""
        return self._points(self._wheels, xy, yaw)

    @staticmethod
    def _points(offsets: np.ndarray, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """Return the (M * B, 2) odom points of the (B, 2) body ``offsets`` at M poses."""
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        bx, by = offsets[:, 0][None], offsets[:, 1][None]
        points = np.stack([xy[:, :1] + c * bx - s * by, xy[:, 1:2] + s * bx + c * by], -1)
        return points.reshape(-1, 2)

    def _misfit(self, coverage: CoverageGrid, pos: np.ndarray, slack: float) -> float:
        """Return the largest model misfit within the footprint (plus ``slack``) of positions."""
        return float(coverage.misfit_at(pos, self._footprint + slack).max(initial=0.0))

    def _hidden_drop(self, drops: Optional[HiddenDrops], pos: np.ndarray,
                     what: str) -> Optional[Status]:
        """Return 'unsafe' where a footprint at the positions meets a hidden drop, or None."""
        if drops is None:
            return None
        return check_hidden_drop(drops.at(pos), pos, drops.depth_m, self.config.hidden_drop_m,
                                 what)

    def _braking(self, poses: Any, pos: np.ndarray, yaw: np.ndarray, vel: np.ndarray,
                 acc: np.ndarray, mask: np.ndarray, what: str) -> Optional[Status]:
        """Return 'unsafe' where braking at ``brake_decel`` would tip the robot, or None."""
        cfg = self.config
        margins = braking_margins(poses, pos, yaw, vel, acc, cfg.brake_decel, self.vehicle)
        margin = float(np.min(margins[mask]))
        if margin < cfg.min_tipover_deg:
            return Status('unsafe', f'tip-over margin {margin:.1f} deg when braking at '
                          f'{cfg.brake_decel:g} m/s^2 {what} (limit {cfg.min_tipover_deg:g} '
                          'deg)')
        return None
