"""The receding-horizon cycle's settings and the planner interface it drives.

``RecedingHorizonConfig`` holds every setting of ``nav.receding_horizon`` (the node declares
one ROS parameter per field, ``ros.planner_params``) and rejects values that cannot work;
``PlannerLike`` is what the cycle needs of ``core.planner.Planner``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Protocol

import numpy as np

from uneven_planner.core.planning_problem import PlanningProblem
from uneven_planner.core.terrain import FourierTerrain


@dataclass(frozen=True)
class RecedingHorizonConfig:
    """Receding-horizon settings; metres, seconds, degrees where named so.

    Attributes:
        patch_radius: radius of the terrain patch fitted around the robot (paper: 7 m).
        num_frequencies: N of the Fourier model (paper: 100; 50 under the residual spline of
            the default terrain model, as ``terrain_fit.MODEL_FREQUENCIES``).
        patch_margin: clearance of the planning region from the patch edge, at least the
            vehicle's footprint reach, so every wheel stays on modelled terrain.
        region_half_width: half width of the planning region across the direction of travel
            (narrowed for goals near the patch edge).
        map_cell_size: rolling map cell edge.
        map_keep_radius: cells farther than this from the robot are forgotten.
        map_reduce: 'mean' or 'max' height of a scan's points in a cell.
        footprint_points: add the ground under the robot (from odometry) to the map.
        coverage_cell: coarse cell edge on which coverage is measured.
        min_patch_coverage: observed fraction of the patch needed to plan.
        goal_check_radius: radius of the disc around a local goal that must be observed.
        min_goal_coverage: observed fraction of that disc.
        min_progress: a local goal must be this much closer to the goal than the start
            (by the route's cost-to-go with ``route``).
        route: rank local goals and judge progress by a route over the rolling map
            (``nav.route``: round hazards beyond the patch) instead of the straight line.
        route_half_size: half edge of the square window of the map the route covers, m.
        odom_timeout_s: odometry older than this stops the robot.
        cloud_timeout_s: no cloud stamped within this stops the robot.
        goal_tolerance: the goal is reached within this distance.
        yaw_tolerance: a goal with a heading is reached once the robot's yaw is this close
            to it, rad, turning in place where the ground allows (``nav.goal_heading``); pi:
            headings are ignored.
        min_tipover_deg: smallest accepted force-angle margin ahead (and at rest at a goal).
        max_residual_m: largest accepted four-wheel residual ahead (and at a goal).
        safety_horizon_s: how far ahead in a plan the limits are checked.
        max_attitude_deg: largest predicted roll or pitch accepted ahead (the base's grade:
            a head-on descent keeps a large tip-over margin on slopes no skid steer holds).
        max_misfit_m: largest accepted distance between observed points and the terrain
            model around a plan's path or at a goal (a steep wall the fit smooths over).
        hidden_drop_check: refuse plans whose footprint meets a hidden drop
            (``nav.occlusion``) within the safety horizon.
        view_cell: cell edge of the grid on which the LiDAR's view is recorded.
        view_min_range: nearest robot-relative range at which the ground counts as in the
            LiDAR's view (beyond its blind disc, ~2.4 m for the Husky's mast on level ground).
        view_max_range: farthest such range (where 1 m of range still holds a ring).
        view_sweep: a cell whose range in view varied this much has been crossed by the
            rings; with no return in it, it is hidden.
        start_lane_half_width: ground never in view round the start (the LiDAR's blind disc
            where the view began, ``nav.start_lane``) may carry the body only this close to
            the line ahead of the start pose; plans that need more first creep straight out
            of the disc along it (0, the default: never-seen ground is given the benefit of
            the doubt; 0.45 on the steep campaign: no strike, a third fewer courses reached).
        min_body_clearance_m: the chassis' underside at every predicted pose of a plan (the
            checked part) stands at least this high above the terrain model (0: not
            checked).
        hidden_drop_m: hidden cells are a drop where observed points within
            ``hidden_drop_radius`` lie this far below the terrain model, or the lowest
            observed ground there beyond them this far below the lowest before them.
        hidden_drop_radius: how far from hidden cells that evidence counts.
        hidden_drop_clearance: every footprint keeps this much more than its reach from a
            hidden drop's cells, and every wheel this much from hidden cells over the
            observed horizon (the wall's upper part is often hit, so the hidden cells begin
            past the rim).
        nominal_speed: the speed a plan's horizon is sized for, m/s (0: the planner's fixed
            horizon, the paper's 19.8 s).
        nominal_accel: the ramps of that sizing, m/s^2.
        min_horizon_s: the shortest horizon.
        replan_lead_s: a new plan starts at least this far after the cycle's time (more when
            recent replans took longer), so the old plan is followed while the solver runs.
        max_tracking_error: beyond this distance from the reference, plan from odometry
            (the plan then starts where the robot is, so what was checked is what it drives).
        observed_horizon_s: no wheel stands on hidden ground (in the LiDAR's view, never
            hit) over this much of a plan from now, nor, for a back-off, on unobserved
            ground over all of it: what the robot may reach before the next check, braking
            included, is never ground it could not see.
        max_check_age_s: a command is sent only while the followed plan passed its checks
            on a terrain fit at most this old (the node: 2 x ``replan_period_s``); past it
            the robot brakes to rest with 'stale_check' (a stalled or late planning cycle).
        brake_decel: ordinary stops brake at this rate, m/s^2 (``nav.braking``), and every
            plan's tip-over margin is checked under it; ``~/stop`` and the emergency stop
            stop hard.
        refit_distance: re-use the last terrain fit while the robot is within this distance
            of its centre and no cloud arrived since.
        accel_time_constant_s: low-pass time constant of the odometry acceleration estimate.
        max_start_accel: the estimate is clipped to this magnitude, m/s^2.
        stuck_time_s: no progress of ``stuck_progress_m`` towards the goal for this long
            starts a recovery (and after the last, ends the goal).
        stuck_progress_m: what counts as progress.
        recoveries: back-off manoeuvres before the goal is given up.
        recovery_distance: how far a recovery backs off, m.
    """

    patch_radius: float = 7.0
    num_frequencies: int = 50
    patch_margin: float = 0.6
    region_half_width: float = 2.0
    map_cell_size: float = 0.1
    map_keep_radius: float = 12.0
    map_reduce: str = 'mean'
    footprint_points: bool = True
    coverage_cell: float = 0.5
    min_patch_coverage: float = 0.25
    goal_check_radius: float = 1.0
    min_goal_coverage: float = 0.3
    min_progress: float = 0.25
    route: bool = True
    route_half_size: float = 12.0
    odom_timeout_s: float = 0.5
    cloud_timeout_s: float = 2.0
    goal_tolerance: float = 0.3
    yaw_tolerance: float = 0.25
    min_tipover_deg: float = 10.0
    max_residual_m: float = 0.08
    safety_horizon_s: float = 10.0
    max_misfit_m: float = 0.15
    max_attitude_deg: float = 30.0
    min_body_clearance_m: float = 0.05
    hidden_drop_check: bool = True
    view_cell: float = 0.2
    view_min_range: float = 2.6
    view_max_range: float = 4.5
    view_sweep: float = 1.0
    start_lane_half_width: float = 0.0
    hidden_drop_m: float = 0.2
    hidden_drop_radius: float = 1.5
    hidden_drop_clearance: float = 0.4
    nominal_speed: float = 0.8
    nominal_accel: float = 0.4
    min_horizon_s: float = 2.0
    replan_lead_s: float = 0.3
    max_tracking_error: float = 0.25
    max_check_age_s: float = 1.0
    observed_horizon_s: float = 2.0
    brake_decel: float = 1.0
    refit_distance: float = 0.5
    accel_time_constant_s: float = 0.3
    max_start_accel: float = 1.0
    stuck_time_s: float = 20.0
    stuck_progress_m: float = 0.3
    recoveries: int = 1
    recovery_distance: float = 1.0

    def __post_init__(self) -> None:
        """Reject settings that cannot work, with the field's name."""
        for name in ('patch_radius', 'map_cell_size', 'map_keep_radius', 'coverage_cell',
                     'goal_check_radius', 'min_progress', 'odom_timeout_s',
                     'cloud_timeout_s', 'goal_tolerance', 'yaw_tolerance', 'safety_horizon_s',
                     'max_tracking_error', 'accel_time_constant_s', 'max_residual_m',
                     'max_check_age_s', 'brake_decel', 'observed_horizon_s',
                     'region_half_width', 'nominal_accel', 'min_horizon_s', 'stuck_time_s',
                     'stuck_progress_m', 'recovery_distance', 'max_misfit_m',
                     'max_attitude_deg', 'view_cell', 'view_max_range', 'view_sweep',
                     'hidden_drop_m', 'hidden_drop_radius', 'route_half_size'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        for name in ('min_patch_coverage', 'min_goal_coverage'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], got {getattr(self, name)!r}')
        for name in ('min_tipover_deg', 'replan_lead_s', 'refit_distance', 'max_start_accel',
                     'nominal_speed', 'view_min_range', 'hidden_drop_clearance',
                     'min_body_clearance_m', 'start_lane_half_width'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be >= 0, got {value!r}')
        if not 0.0 <= self.patch_margin < self.patch_radius:
            raise ValueError('patch_margin must be in [0, patch_radius)')
        if self.num_frequencies < 1:
            raise ValueError('num_frequencies must be at least 1')
        if self.recoveries < 0:
            raise ValueError('recoveries must be >= 0')
        if not self.view_min_range < self.view_max_range:
            raise ValueError('view_min_range must be below view_max_range')

    @property
    def reach(self) -> float:
        """Return how far from the patch centre a local goal may lie (region half length)."""
        radius = self.patch_radius - self.patch_margin
        return math.sqrt(max(radius ** 2 - min(self.region_half_width, 0.5 * radius) ** 2,
                             0.0)) - 0.05


class PlannerLike(Protocol):
    """The planner facade's interface (``uneven_planner.core.planner.Planner``)."""

    basis: Any

    def plan(self, terrain: FourierTerrain, problem: PlanningProblem, warm: Any = None,
             frame: Any = None) -> Any:
        """Return a PlanResult for the problem on the terrain, warm-started from ``warm``."""

    def evaluate(self, terrain: FourierTerrain, result: Any) -> Any:
        """Return the Evaluation of a PlanResult's trajectory on another terrain."""

    def at_rest(self, terrain: FourierTerrain, x: np.ndarray, y: np.ndarray,
                yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
        """Return (margin deg, residual m, poses: z, roll, pitch, ...) of poses at rest."""

    def prepare(self, terrain: FourierTerrain) -> Any:
        """Return the terrain as the planner tabulated it for its pose solver."""

    def compile_ahead(self) -> None:
        """Start compiling what the first cycle judges and plans with, in the background."""
