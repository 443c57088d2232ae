"""Receding-horizon navigation: map, terrain fit, local goal, re-plan, check, track; no rclpy.

Every planning cycle (:meth:`RecedingHorizonPlanner.cycle`) prunes the rolling map around the
robot, fits the Fourier terrain over the 7 m patch centred on it, picks the goal, or a local
goal towards it, inside the box the planner enforces, on observed and gentle ground, plans
from the current plan's reference state (or the odometry state after a stop), checks the
result, and hands it to the tracking controller. :meth:`~RecedingHorizonPlanner.command`
(>= 20 Hz) turns the plan and the latest odometry into (v, omega), or (0, 0) with a reason
when it is not safe to move. Inputs arrive through ``on_cloud`` / ``on_odom`` /
``set_goal``; all times are seconds on one clock (ROS time in the node, sim time under
``use_sim_time``).

Decisions the paper leaves open:

- Coverage is measured on coarse cells (``coverage_cell``, 0.5 m): a 16-channel LiDAR leaves
  rings of returns, so the map's 0.1 m cells are mostly empty even where the ground is well
  observed. The patch must be ``min_patch_coverage`` covered, the disc of
  ``goal_check_radius`` around the local goal ``min_goal_coverage``.
- The local goal is the goal when it passes these tests, else the coarse cell nearest to the
  goal that does and whose fitted slope is at most ``max_goal_slope_deg``, not a point on the
  straight ray (``nav.local_goal``): behind a hill or a ditch the ray's last observed point
  is on its near flank, and the plan would have to climb it.
- A plan is followed until only ``replan_remaining_s`` (10 s) of it remain, and a plan to the
  goal itself to its end; the robot re-plans earlier only if it strays from it. Re-planning
  every cycle stalls the robot: the horizon is a fixed 19.8 s and the cost sums per sample,
  so each new plan lingers near its start, where the margins are known to be good, and
  saves its speed for later (measured with the gradient planner on ``hills`` seed 3: 1.5 m
  in 150 s when re-planning each second, the 10 m goal in 48 s with the default; 45 s on
  ``hazard``). This is the paper's own suggestion: fit and plan over a stretch, then drive.
- The robot's own footprint is added to the map from the odometry pose (its wheels stand on
  the ground there): a LiDAR on a mast does not see the ~2 m around itself, and the ridge fit
  is unconstrained in that blind disc otherwise.
- Continuity: a new plan starts from the current plan's reference state at ``now + lead``
  and replaces it in the controller at that time, so the reference is continuous in
  position, velocity and acceleration while the solver runs; the lead is the median of the
  last five replan latencies, at least ``replan_lead_s``. After a stop, or
  with the robot farther than ``max_tracking_error`` from the reference, it starts from the
  odometry state (position, planar velocity, a low-pass acceleration estimate).
- A plan is accepted when it is finite, the planner says ok, and over the first
  ``safety_horizon_s`` the smallest tip-over margin is at least ``min_tipover_deg`` and the
  four-wheel residual at most ``max_residual_m``. Anything else stops the robot until a later
  cycle produces an acceptable plan.

Thread safety: one lock guards the inputs, the plan and the controller; the terrain fit and
the solve run outside it, so a node may call ``command`` from its executor while another
thread runs ``cycle``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import threading
import time
from typing import Any, Callable, Mapping, Optional, Protocol, Sequence

import numpy as np
from scipy import ndimage

from uneven_planner.core.planning_problem import patch_bounds, PlanningError, PlanningProblem
from uneven_planner.core.projection import ProjectionError
from uneven_planner.core.terrain import FourierTerrain, height_and_gradient
from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL, fit_terrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.local_map import RollingMap
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.stats import percentiles
from uneven_planner.nav.tracking import TrackingController
from uneven_planner.nav.transforms import Extrinsics

# Reasons, most urgent first; every one but 'ok' and 'planning' commands (0, 0).
REASONS = ('no_odom', 'stale_odom', 'no_goal', 'reached', 'no_cloud', 'low_coverage',
           'infeasible', 'unsafe', 'planner_error', 'planning', 'ok')
_LATENCY_WINDOW = 1000  # replans kept for the latency statistics
_HISTORY = 400  # odometry states kept for sensor-to-odom transforms (8 s at 50 Hz)
_SAME_GOAL = 0.01  # m: a re-sent goal this close is the same goal
_LEAD_WINDOW = 5  # recent replan latencies whose median sets the lead


class OdomLike(Protocol):
    """What ``on_odom`` reads: the base pose in odom and its planar velocity (OdomState)."""

    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float
    vx: float
    vy: float


@dataclass(frozen=True)
class Status:
    """Why the robot moves or not: a machine-readable ``reason`` and a human ``message``."""

    reason: str
    message: str

    @property
    def moving(self) -> bool:
        """Tell whether this status lets the controller command motion."""
        return self.reason == 'ok'


@dataclass(frozen=True)
class RecedingHorizonConfig:
    """Receding-horizon settings; metres, seconds, degrees where named so.

    Attributes:
        patch_radius: radius of the terrain patch fitted around the robot (paper: 7 m).
        num_frequencies: N of the Fourier model (paper: 100; 50 under the residual spline of
            the default terrain model, as ``terrain_fit.MODEL_FREQUENCIES``).
        patch_margin: clearance of the planning box from the patch edge, at least the
            vehicle's footprint reach, so every wheel stays on modelled terrain.
        map_cell_size: rolling map cell edge.
        map_keep_radius: cells farther than this from the robot are forgotten.
        map_reduce: 'mean' or 'max' height of a scan's points in a cell.
        footprint_points: add the ground under the robot (from odometry) to the map.
        coverage_cell: coarse cell edge on which coverage is measured.
        min_patch_coverage: observed fraction of the patch needed to plan.
        goal_check_radius: radius of the disc around a local goal that must be observed.
        min_goal_coverage: observed fraction of that disc.
        min_progress: a local goal must be this much closer to the goal than the start.
        max_goal_slope_deg: steepest fitted terrain slope accepted at a (local) goal.
        odom_timeout_s: odometry older than this stops the robot.
        cloud_timeout_s: no cloud stamped within this stops the robot.
        goal_tolerance: the goal is reached within this distance.
        min_tipover_deg: smallest accepted force-angle margin ahead.
        max_residual_m: largest accepted four-wheel residual ahead.
        safety_horizon_s: how far ahead in a plan the two limits are checked.
        replan_lead_s: a new plan starts at least this far after the cycle's time (more when
            recent replans took longer), so the old plan is followed while the solver runs.
        replan_remaining_s: a plan to a local goal is kept until at most this many seconds
            of it remain (more than the horizon: re-plan every cycle).
        max_tracking_error: beyond this distance from the reference, plan from odometry.
        refit_distance: re-use the last terrain fit while the robot is within this distance
            of its centre and no cloud arrived since.
        accel_time_constant_s: low-pass time constant of the odometry acceleration estimate.
        max_start_accel: the estimate is clipped to this magnitude, m/s^2.
    """

    patch_radius: float = 7.0
    num_frequencies: int = 50
    patch_margin: float = 0.6
    map_cell_size: float = 0.1
    map_keep_radius: float = 12.0
    map_reduce: str = 'mean'
    footprint_points: bool = True
    coverage_cell: float = 0.5
    min_patch_coverage: float = 0.25
    goal_check_radius: float = 1.0
    min_goal_coverage: float = 0.3
    min_progress: float = 0.25
    max_goal_slope_deg: float = 12.0
    odom_timeout_s: float = 0.5
    cloud_timeout_s: float = 2.0
    goal_tolerance: float = 0.3
    min_tipover_deg: float = 10.0
    max_residual_m: float = 0.08
    safety_horizon_s: float = 10.0
    replan_lead_s: float = 0.3
    replan_remaining_s: float = 10.0
    max_tracking_error: float = 0.75
    refit_distance: float = 0.5
    accel_time_constant_s: float = 0.3
    max_start_accel: float = 1.0

    def __post_init__(self) -> None:
        """Reject settings that cannot work, with the field's name."""
        for name in ('patch_radius', 'map_cell_size', 'map_keep_radius', 'coverage_cell',
                     'goal_check_radius', 'min_progress', 'odom_timeout_s',
                     'cloud_timeout_s', 'goal_tolerance', 'safety_horizon_s',
                     'max_tracking_error', 'accel_time_constant_s', 'max_residual_m'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        for name in ('min_patch_coverage', 'min_goal_coverage'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], got {getattr(self, name)!r}')
        for name in ('min_tipover_deg', 'replan_lead_s', 'refit_distance', 'max_start_accel',
                     'max_goal_slope_deg', 'replan_remaining_s'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be >= 0, got {value!r}')
        if not 0.0 <= self.patch_margin < self.patch_radius:
            raise ValueError('patch_margin must be in [0, patch_radius)')
        if self.num_frequencies < 1:
            raise ValueError('num_frequencies must be at least 1')


@dataclass(frozen=True)
class CycleReport:
    """What one planning cycle did; ``result`` and ``terrain`` are set when it planned.

    Attributes:
        stamp: the cycle's time ``now``.
        status: the outcome ('ok' when a plan was installed).
        planned: whether a plan was installed.
        latency_s: wall time of the fit and the solve (the replan latency), 0 if skipped.
        fit_time_s: wall time of the terrain fit (0 when the last one was re-used).
        solve_time_s: wall time of ``Planner.plan``.
        map_cells: cells in the rolling map.
        coverage: observed fraction of the patch on coarse cells.
        local_goal: the goal this cycle planned to, or None.
        is_final: whether ``local_goal`` is the goal itself.
        start_time: when the plan's sample 0 applies.
        min_tipover_deg: smallest margin within the safety horizon.
        max_residual_m: largest four-wheel residual within the safety horizon.
        result: the planner's PlanResult.
        terrain: the fitted patch.
    """

    stamp: float
    status: Status
    planned: bool = False
    latency_s: float = 0.0
    fit_time_s: float = 0.0
    solve_time_s: float = 0.0
    map_cells: int = 0
    coverage: float = 0.0
    local_goal: Optional[tuple[float, float]] = None
    is_final: bool = False
    start_time: Optional[float] = None
    min_tipover_deg: Optional[float] = None
    max_residual_m: Optional[float] = None
    result: Any = None
    terrain: Optional[FourierTerrain] = None


class PlannerLike(Protocol):
    """The planner facade's interface (``uneven_planner.core.planner.Planner``)."""

    def plan(self, terrain: FourierTerrain, problem: PlanningProblem, warm: Any = None) -> Any:
        """Return a PlanResult for the problem on the terrain, warm-started from ``warm``."""


class PoseHistory:
    """Recent odometry states by stamp, for the base pose at a cloud's stamp."""

    def __init__(self, size: int = _HISTORY) -> None:
        """Keep the last ``size`` states."""
        self._stamps: deque[float] = deque(maxlen=size)
        self._states: deque[Any] = deque(maxlen=size)

    def add(self, state: OdomLike, stamp: float) -> None:
        """Record a state; one stamped before the newest clears the history (a clock reset)."""
        if self._stamps and stamp < self._stamps[-1]:
            self._stamps.clear()
            self._states.clear()
        self._stamps.append(float(stamp))
        self._states.append(state)

    def latest(self) -> Optional[OdomLike]:
        """Return the newest state, or None."""
        return self._states[-1] if self._states else None

    def nearest(self, stamp: float, max_gap: float) -> Optional[OdomLike]:
        """Return the state nearest in time to ``stamp`` if within ``max_gap`` s, else None."""
        if not self._stamps:
            return None
        stamps = np.fromiter(self._stamps, dtype=float, count=len(self._stamps))
        index = int(np.argmin(np.abs(stamps - stamp)))
        if abs(stamps[index] - stamp) > max_gap:
            return None
        return self._states[index]


def base_extrinsics(state: OdomLike) -> Extrinsics:
    """Return the pose of ``base_link`` in odom of an odometry state as Extrinsics."""
    return Extrinsics((state.x, state.y, state.z), (state.roll, state.pitch, state.yaw))


def sensor_to_odom(points: np.ndarray, sensor_in_base: Extrinsics,
                   base: OdomLike) -> np.ndarray:
    """Map (M, 3) sensor-frame points into odom through the base pose ``base``."""
    return sensor_in_base.then(base_extrinsics(base)).apply(points)


def footprint_points(state: OdomLike, vehicle: Vehicle, spacing: float) -> np.ndarray:
    """Return (M, 3) odom points of the ground under the vehicle's footprint.

    The footprint is the rectangle through the wheels' outer edges, in the plane
    ``base_link_height`` below base_link along the body z axis (the contact plane at rest).
    """
    half_x = vehicle.half_length + vehicle.wheel_radius
    half_y = vehicle.half_width
    u = np.arange(-half_x, half_x + 1e-9, spacing)
    v = np.arange(-half_y, half_y + 1e-9, spacing)
    uu, vv = np.meshgrid(u, v)
    body = np.column_stack([uu.ravel(), vv.ravel(),
                            np.full(uu.size, -vehicle.base_link_height)])
    return base_extrinsics(state).apply(body)


class CoverageGrid:
    """Which coarse cells of a disc hold map points; the observed fraction of sub-discs."""

    def __init__(self, points: np.ndarray, center: Sequence[float], radius: float,
                 cell: float) -> None:
        """Bin the (M, 2+) points of the disc of ``radius`` around ``center``."""
        self.center = np.asarray(center, dtype=float)[:2]
        self.cell = float(cell)
        self._n = int(math.ceil(radius / cell)) + 1
        size = 2 * self._n
        self._occupied = np.zeros((size, size), dtype=bool)
        ij = np.floor((np.asarray(points)[:, :2] - self.center) / self.cell).astype(np.int64)
        ij += self._n
        inside = np.all((ij >= 0) & (ij < size), axis=1)
        self._occupied[ij[inside, 0], ij[inside, 1]] = True
        self.patch_fraction = self.fraction(self.center, radius)

    def fraction(self, xy: Sequence[float], radius: float) -> float:
        """Return the fraction of the cells centred within ``radius`` of ``xy`` that are hit."""
        local = (np.asarray(xy, dtype=float)[:2] - self.center) / self.cell + self._n
        span = int(math.ceil(radius / self.cell)) + 1
        lo = np.floor(local).astype(int) - span
        i = np.arange(lo[0], lo[0] + 2 * span + 1)
        j = np.arange(lo[1], lo[1] + 2 * span + 1)
        di, dj = i + 0.5 - local[0], j + 0.5 - local[1]
        disc = di[:, None] ** 2 + dj[None, :] ** 2 <= (radius / self.cell) ** 2
        total = int(np.count_nonzero(disc))
        if total == 0:
            return 0.0
        size = self._occupied.shape[0]
        ii, jj = np.meshgrid(i, j, indexing='ij')
        valid = disc & (ii >= 0) & (ii < size) & (jj >= 0) & (jj < size)
        hit = np.count_nonzero(self._occupied[ii[valid], jj[valid]])
        return float(hit) / total

    def centres(self) -> np.ndarray:
        """Return the (S, S, 2) odom x, y of every cell's centre."""
        offsets = (np.arange(self._occupied.shape[0]) - self._n + 0.5) * self.cell
        gx, gy = np.meshgrid(self.center[0] + offsets, self.center[1] + offsets,
                             indexing='ij')
        return np.stack([gx, gy], axis=-1)

    def fraction_map(self, radius: float) -> np.ndarray:
        """Return, for every cell, :meth:`fraction` of the disc of ``radius`` around it."""
        span = int(math.ceil(radius / self.cell))
        offsets = np.arange(-span, span + 1)
        disc = (offsets[:, None] ** 2 + offsets[None, :] ** 2
                <= (radius / self.cell) ** 2).astype(float)
        hits = ndimage.correlate(self._occupied.astype(float), disc, mode='constant', cval=0.0)
        return hits / disc.sum()


@dataclass(frozen=True)
class _Reference:
    """An installed plan's planar samples; sample k applies at ``start_time + t[k]``."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    start_time: float
    final: bool = False

    def state_at(self, when: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return position, velocity and acceleration at ``when`` (at rest after the end)."""
        tau = when - self.start_time
        t = self.t
        if tau >= t[-1]:
            return self.pos[-1].copy(), np.zeros(2), np.zeros(2)
        k = int(np.clip(np.searchsorted(t, tau, side='right') - 1, 0, t.size - 2))
        h = t[k + 1] - t[k]
        s = float(np.clip((tau - t[k]) / h, 0.0, 1.0))
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        p, v, a = self.pos, self.vel, self.acc
        pos = h00 * p[k] + h10 * h * v[k] + h01 * p[k + 1] + h11 * h * v[k + 1]
        vel = h00 * v[k] + h10 * h * a[k] + h01 * v[k + 1] + h11 * h * a[k + 1]
        acc = (1.0 - s) * a[k] + s * a[k + 1]
        return pos, vel, acc


def _finite_result(result: Any) -> bool:
    """Tell whether every trajectory and pose array of a PlanResult is finite."""
    arrays = [result.times, result.pos, result.vel, result.acc, result.yaw, result.theta,
              result.poses.z, result.poses.roll, result.poses.pitch, result.poses.residual]
    return all(np.all(np.isfinite(np.asarray(a))) for a in arrays)


class RecedingHorizonPlanner:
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
        self._tracking = dict(tracking or {})
        self._tracking.setdefault('goal_tolerance', config.goal_tolerance)
        self._clock = clock
        self._lock = threading.RLock()
        self.map = RollingMap(cell_size=config.map_cell_size,
                              keep_radius=config.map_keep_radius, reduce=config.map_reduce)
        self.history = PoseHistory()
        self._controller = TrackingController(**self._tracking)
        self._odom: Optional[OdomLike] = None
        self._odom_stamp = -math.inf
        self._accel = np.zeros(2)
        self._goal: Optional[np.ndarray] = None
        self._goal_stamp = -math.inf
        self._reached = False
        self._cloud_stamp = -math.inf
        self._clouds_since_fit = 0
        self._terrain: Optional[FourierTerrain] = None
        self._fit_center: Optional[np.ndarray] = None
        self._reference: Optional[_Reference] = None
        self._pending: Optional[_Reference] = None
        self._warm: Any = None
        self._epoch = 0  # incremented by every stop: a cycle begun before it is discarded
        self._plan_status = Status('planning', 'waiting for the first plan')
        self._latencies: deque[float] = deque(maxlen=_LATENCY_WINDOW)
        self._replans = 0
        self.last_report: Optional[CycleReport] = None

    # ------------------------------------------------------------------ inputs

    def on_cloud(self, points_odom: np.ndarray, stamp: float) -> int:
        """Add a scan already in the odom frame; return the map cells it hit."""
        with self._lock:
            hit = self.map.add(points_odom, stamp)
            self._cloud_stamp = max(self._cloud_stamp, float(stamp))
            self._clouds_since_fit += 1
            return hit

    def on_odom(self, state: OdomLike, stamp: float) -> None:
        """Take the latest odometry; updates the acceleration estimate and the pose history."""
        with self._lock:
            stamp = float(stamp)
            previous = self._odom
            if previous is not None and stamp > self._odom_stamp:
                dt = stamp - self._odom_stamp
                raw = (np.array([state.vx - previous.vx, state.vy - previous.vy]) / dt)
                gain = 1.0 - math.exp(-dt / self.config.accel_time_constant_s)
                self._accel = self._accel + gain * (raw - self._accel)
                norm = float(np.hypot(*self._accel))
                if norm > self.config.max_start_accel:
                    self._accel *= self.config.max_start_accel / norm
            elif previous is not None and stamp < self._odom_stamp:
                self._accel = np.zeros(2)  # the clock went back: a restarted sim or bag
            self._odom = state
            self._odom_stamp = stamp
            self.history.add(state, stamp)

    def set_goal(self, xy: Sequence[float], stamp: float) -> bool:
        """Set the goal (odom x, y); return False for a re-sent current goal (kept as is)."""
        goal = np.asarray(xy, dtype=float).reshape(-1)[:2]
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            raise ValueError(f'goal must be two finite numbers, got {xy!r}')
        with self._lock:
            if self._goal is not None and np.hypot(*(goal - self._goal)) < _SAME_GOAL:
                return False
            self._goal = goal
            self._goal_stamp = float(stamp)
            self._reached = False
            self._stop(Status('planning', 'new goal: waiting for a plan'))
            return True

    def clear_goal(self) -> None:
        """Forget the goal: the robot stops."""
        with self._lock:
            self._goal = None
            self._reached = False
            self._stop(Status('planning', 'no goal'))

    def halt(self, status: Status) -> None:
        """Stop the robot and drop the plan; the next good cycle resumes."""
        with self._lock:
            self._stop(status)

    @property
    def goal(self) -> Optional[tuple[float, float]]:
        """Return the current goal as odom x and y, or None."""
        with self._lock:
            return None if self._goal is None else (float(self._goal[0]), float(self._goal[1]))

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
        """Return the input problem that forbids motion at ``now``, or None (lock held)."""
        cfg = self.config
        if self._odom is None:
            return Status('no_odom', 'no odometry received yet')
        age = now - self._odom_stamp
        if age > cfg.odom_timeout_s:
            return Status('stale_odom', f'odometry is {age:.2f} s old '
                          f'(limit {cfg.odom_timeout_s:g} s)')
        if age < -cfg.odom_timeout_s:
            return Status('stale_odom', f'odometry is stamped {-age:.2f} s in the future: '
                          'a clock mismatch (use_sim_time?)')
        if self._goal is None:
            return Status('no_goal', 'no goal received yet')
        distance = float(np.hypot(self._goal[0] - self._odom.x, self._goal[1] - self._odom.y))
        if self._reached or distance <= cfg.goal_tolerance:
            if not self._reached:
                self._reached = True
                self._stop(Status('reached', 'goal reached'))
            return Status('reached', f'goal reached ({distance:.2f} m away)')
        cloud_age = now - self._cloud_stamp
        if not math.isfinite(cloud_age):
            return Status('no_cloud', 'no point cloud received yet')
        if abs(cloud_age) > cfg.cloud_timeout_s:
            return Status('no_cloud', f'newest point cloud is {cloud_age:.2f} s old '
                          f'(limit {cfg.cloud_timeout_s:g} s)')
        return None

    def _stop(self, status: Status) -> None:
        """Drop the plan and the controller's state; commands are (0, 0) (lock held)."""
        self._reference = None
        self._pending = None
        self._warm = None
        self._epoch += 1
        self._controller = TrackingController(**self._tracking)
        self._plan_status = status

    # ------------------------------------------------------------------ control

    def command(self, now: float) -> tuple[float, float, Status]:
        """Return (v m/s, omega rad/s, status) for time ``now``; (0, 0) unless it is 'ok'."""
        with self._lock:
            gate = self._gate(now)
            if gate is not None:
                if self._reference is not None or self._pending is not None:
                    self._stop(Status('planning', f'waiting for a new plan after '
                                      f'{gate.reason}'))
                return 0.0, 0.0, gate
            if self._pending is not None and (self._reference is None
                                              or now >= self._pending.start_time):
                self._install(self._pending)
                self._pending = None
            if self._reference is None:
                return 0.0, 0.0, self._plan_status
            odom = self._odom
            v, omega = self._controller.command(now, odom.x, odom.y, odom.yaw)
            return v, omega, self._plan_status

    def _install(self, reference: _Reference) -> None:
        """Hand a plan to the controller (lock held)."""
        self._controller.set_trajectory(reference.t, reference.pos, reference.vel,
                                        reference.acc, reference.start_time)
        self._reference = reference

    # ------------------------------------------------------------------ planning

    def _start_state(self, now: float, odom: OdomLike,
                     reference: Optional[_Reference]) -> tuple[float, tuple, tuple, tuple]:
        """Return (start time, position, velocity, acceleration) of the next plan."""
        robot = np.array([odom.x, odom.y])
        if reference is not None:
            recent = list(self._latencies)[-_LEAD_WINDOW:]
            lead = max(self.config.replan_lead_s, float(np.median(recent)) if recent else 0.0)
            when = now + lead
            here, _, _ = reference.state_at(now)
            if np.hypot(*(here - robot)) <= self.config.max_tracking_error:
                pos, vel, acc = reference.state_at(when)
                return when, tuple(pos), tuple(vel), tuple(acc)
        return now, tuple(robot), (odom.vx, odom.vy), tuple(self._accel)

    def _fit(self, center: np.ndarray) -> tuple[FourierTerrain, float]:
        """Return the terrain patch around ``center`` and the fit's wall time (0 if re-used)."""
        cfg = self.config
        with self._lock:
            reuse = (self._terrain is not None and self._clouds_since_fit == 0
                     and np.hypot(*(center - self._fit_center)) <= cfg.refit_distance)
            if reuse:
                return self._terrain, 0.0
            points = self.map.points(center, cfg.patch_radius)
            self._clouds_since_fit = 0
        started = self._clock()
        # The planner facade's terrain model (a stand-in planner without one: the default).
        model = getattr(getattr(self.planner, 'config', None), 'terrain_model',
                        DEFAULT_TERRAIN_MODEL)
        terrain = fit_terrain(points, tuple(center), radius=cfg.patch_radius, model=model,
                              num_frequencies=cfg.num_frequencies)
        elapsed = self._clock() - started
        with self._lock:
            self._terrain, self._fit_center = terrain, center.copy()
        return terrain, elapsed

    def _horizon_checks(self, result: Any, whole: bool) -> tuple[float, float]:
        """Return the smallest margin (deg) and largest residual (m) ahead.

        Ahead is the first ``safety_horizon_s`` of the plan, or all of it when ``whole``.
        """
        times = np.asarray(result.times, dtype=float)
        ahead = np.ones(times.shape, dtype=bool)
        if not whole:
            ahead = times - times[0] <= self.config.safety_horizon_s
        theta = np.asarray(result.theta, dtype=float)[ahead]
        residual = np.asarray(result.poses.residual, dtype=float)[ahead]
        return float(np.degrees(theta.min())), float(residual.max())

    def _local_goal(self, start: np.ndarray, goal: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, coverage: CoverageGrid, terrain: FourierTerrain
                    ) -> tuple[Optional[np.ndarray], bool, Optional[Status]]:
        """Return (point, is_final, None), or (None, False, why) if there is nowhere to go.

        The goal itself when it lies in the box, on observed ground (``min_goal_coverage``
        of the ``goal_check_radius`` disc) no steeper than ``max_goal_slope_deg`` on the fit.
        Otherwise the coarse coverage cell nearest to the goal that meets the same three
        tests, provided it is ``min_progress`` closer to the goal than the start: a straight
        ray towards the goal would put the local goal on top of a hill or in a ditch whose far
        side the LiDAR cannot see.
        """
        cfg = self.config
        radius = cfg.goal_check_radius

        def slope_deg(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            _, dzdx, dzdy = height_and_gradient(terrain, x, y)
            return np.degrees(np.arctan(np.hypot(np.asarray(dzdx), np.asarray(dzdy))))

        if np.all(goal >= lower) and np.all(goal <= upper) \
                and coverage.fraction(goal, radius) >= cfg.min_goal_coverage:
            steep = float(slope_deg(goal[:1], goal[1:])[0])
            if steep <= cfg.max_goal_slope_deg:
                return goal, True, None
            return None, False, Status('unsafe', f'the goal is on a {steep:.0f} deg slope '
                                       f'(limit {cfg.max_goal_slope_deg:g} deg)')
        centres = coverage.centres()  # a fixed shape: the slope is compiled once
        usable = (np.all(centres >= lower, axis=-1) & np.all(centres <= upper, axis=-1)
                  & (coverage.fraction_map(radius) >= cfg.min_goal_coverage)
                  & (slope_deg(centres[..., 0], centres[..., 1]) <= cfg.max_goal_slope_deg))
        candidates = centres[usable]
        if candidates.size:
            left = np.hypot(candidates[:, 0] - goal[0], candidates[:, 1] - goal[1])
            best = int(np.argmin(left))
            if left[best] <= np.hypot(*(start - goal)) - cfg.min_progress:
                return candidates[best], False, None
        return None, False, Status('low_coverage', 'no observed, gentle ground closer to the '
                                   'goal inside the patch')

    def _snapshot(self, now: float) -> tuple[Optional[Status], dict]:
        """Gate the inputs, update the map and take what the cycle needs (lock taken)."""
        cfg = self.config
        with self._lock:
            gate = self._gate(now)
            if gate is not None:
                return gate, {'map_cells': len(self.map)}
            odom = self._odom
            robot = np.array([odom.x, odom.y])
            self.map.prune(robot)
            if cfg.footprint_points:
                self.map.add(footprint_points(odom, self.vehicle, cfg.map_cell_size),
                             self._odom_stamp)
            coverage = CoverageGrid(self.map.points(robot, cfg.patch_radius), robot,
                                    cfg.patch_radius, cfg.coverage_cell)
            return None, {
                'odom': odom, 'robot': robot, 'goal': self._goal.copy(),
                'reference': self._pending or self._reference, 'warm': self._warm,
                'epoch': self._epoch, 'coverage': coverage, 'map_cells': len(self.map)}

    def cycle(self, now: float) -> CycleReport:
        """Run one planning cycle at time ``now``; see the module docstring.

        While the robot stays within ``max_tracking_error`` of its plan, a plan to the goal is
        kept to its end and one to a local goal until ``replan_remaining_s`` of it remain.
        """
        cfg = self.config
        gate, snap = self._snapshot(now)
        if gate is not None:
            return self._report(CycleReport(now, gate, map_cells=snap['map_cells']))
        coverage, robot, reference = snap['coverage'], snap['robot'], snap['reference']
        base = {'map_cells': snap['map_cells'], 'coverage': coverage.patch_fraction}
        if reference is not None and np.hypot(*(reference.state_at(now)[0] - robot)) \
                <= cfg.max_tracking_error:
            remaining = reference.start_time + reference.t[-1] - now
            if reference.final or remaining > cfg.replan_remaining_s:
                target = 'the goal' if reference.final else 'a local goal'
                return self._report(CycleReport(now, Status(
                    'ok', f'following the plan to {target}'), **base))
        if coverage.patch_fraction < cfg.min_patch_coverage:
            return self._fail(now, snap['epoch'], Status(
                'low_coverage', f'only {100 * coverage.patch_fraction:.0f}% of the '
                f'{cfg.patch_radius:g} m patch observed (need '
                f'{100 * cfg.min_patch_coverage:.0f}%)'), base)
        started = self._clock()
        try:
            terrain, fit_time = self._fit(robot)
        except ValueError as error:
            return self._fail(now, snap['epoch'],
                              Status('low_coverage', f'terrain fit failed: {error}'), base)
        base.update(fit_time_s=fit_time, terrain=terrain)
        start_time, start_pos, start_vel, start_acc = self._start_state(
            now, snap['odom'], reference)
        lower, upper = patch_bounds(robot, cfg.patch_radius, cfg.patch_margin)
        local, is_final, problem_status = self._local_goal(
            np.asarray(start_pos), snap['goal'], lower, upper, coverage, terrain)
        if local is None:
            return self._fail(now, snap['epoch'], problem_status, base)
        base.update(local_goal=(float(local[0]), float(local[1])), is_final=is_final)
        try:
            problem = PlanningProblem(start_pos=start_pos, start_vel=start_vel,
                                      start_acc=start_acc, goal_pos=tuple(local),
                                      lower_xy=tuple(lower), upper_xy=tuple(upper))
            solve_start = self._clock()
            result = self.planner.plan(terrain, problem, warm=snap['warm'])
            solve_time = self._clock() - solve_start
        except (PlanningError, ProjectionError) as error:
            return self._fail(now, snap['epoch'], Status('infeasible', str(error)), base,
                              latency=self._clock() - started)
        except (ValueError, ArithmeticError, RuntimeError) as error:
            return self._fail(now, snap['epoch'],
                              Status('planner_error', f'{type(error).__name__}: {error}'),
                              base, latency=self._clock() - started)
        latency = self._clock() - started
        base.update(solve_time_s=solve_time, result=result, start_time=start_time)
        status = self._check(result, is_final, base)
        if status is not None:
            return self._fail(now, snap['epoch'], status, base, latency=latency)
        plan = _Reference(t=np.asarray(result.times, dtype=float),
                          pos=np.asarray(result.pos, dtype=float),
                          vel=np.asarray(result.vel, dtype=float),
                          acc=np.asarray(result.acc, dtype=float), start_time=start_time,
                          final=is_final)
        with self._lock:
            self._record(latency)
            if self._epoch != snap['epoch']:
                return self._report(CycleReport(now, self._plan_status, latency_s=latency,
                                                **base))
            self._pending = plan
            self._warm = result
            target = 'the goal' if is_final else f'local goal ({local[0]:.2f}, {local[1]:.2f})'
            self._plan_status = Status('ok', f'tracking a plan to {target}')
            return self._report(CycleReport(now, self._plan_status, planned=True,
                                            latency_s=latency, **base))

    def _check(self, result: Any, is_final: bool, base: dict) -> Optional[Status]:
        """Return why a plan is rejected, or None; adds the margins to ``base``."""
        cfg = self.config
        if not _finite_result(result):
            return Status('planner_error', 'the optimiser diverged (non-finite trajectory)')
        if not bool(result.ok):
            return Status('infeasible', 'the optimiser found no feasible trajectory')
        margin, residual = self._horizon_checks(result, whole=is_final)
        base.update(min_tipover_deg=margin, max_residual_m=residual)
        if margin < cfg.min_tipover_deg:
            return Status('unsafe', f'tip-over margin {margin:.1f} deg ahead (limit '
                          f'{cfg.min_tipover_deg:g} deg)')
        if residual > cfg.max_residual_m:
            return Status('unsafe', f'four-wheel contact residual {100 * residual:.1f} cm '
                          f'ahead (limit {100 * cfg.max_residual_m:g} cm)')
        return None

    def _fail(self, now: float, epoch: int, status: Status, base: dict,
              latency: Optional[float] = None) -> CycleReport:
        """Stop the robot for a planning failure and report it.

        A stop since the cycle began (``epoch``) already set its own status, which stays.
        """
        with self._lock:
            if latency is not None:
                self._record(latency)
            if self._epoch != epoch:
                return self._report(CycleReport(now, self._plan_status,
                                                latency_s=latency or 0.0, **base))
            self._stop(status)
            return self._report(CycleReport(now, status, latency_s=latency or 0.0, **base))

    def _record(self, latency: float) -> None:
        """Count a replan and keep its latency (lock held)."""
        self._replans += 1
        self._latencies.append(latency)

    def _report(self, report: CycleReport) -> CycleReport:
        """Remember and return a report."""
        self.last_report = report
        return report

    # ------------------------------------------------------------------ statistics

    def latency_ms(self) -> dict[str, Optional[float]]:
        """Return p50 / p95 / max of the recorded replan latencies in milliseconds."""
        with self._lock:
            return percentiles(1e3 * value for value in self._latencies)

    @property
    def replans(self) -> int:
        """Return the number of replans so far (the statistics cover the last 1000)."""
        with self._lock:
            return self._replans


def warm_up(planner: PlannerLike, vehicle: Vehicle = Vehicle(),
            config: RecedingHorizonConfig = RecedingHorizonConfig(),
            tracking: Optional[Mapping[str, float]] = None) -> CycleReport:
    """Compile every JAX function a planning cycle runs, for the shapes it runs them at.

    Drives a throwaway :class:`RecedingHorizonPlanner` on ``planner`` over gently rolling
    synthetic ground through the three kinds of replan a run makes: to a local goal from
    rest, from the plan's reference state warm-started from it, and to a goal inside the
    patch. Otherwise compilation (or loading from JAX's cache) falls on the first real
    replans, 0.2-1 s each. Returns the last cycle's report (its ``terrain`` is a fitted
    patch); raises RuntimeError if a cycle does not plan, since then neither would the robot.
    """
    rh = RecedingHorizonPlanner(planner, vehicle, config, tracking)

    def ground_height(x: Any, y: Any) -> Any:
        return 0.1 * np.sin(0.5 * x) * np.cos(0.4 * y)

    axis = np.arange(-config.map_keep_radius, config.map_keep_radius + 1e-9,
                     config.map_cell_size)
    gx, gy = (g.ravel() for g in np.meshgrid(axis, axis))
    ground = np.column_stack([gx, gy, ground_height(gx, gy)])

    def arrive(x: float, y: float, vx: float, vy: float, stamp: float) -> None:
        yaw = math.atan2(vy, vx) if math.hypot(vx, vy) > 1e-3 else 0.0
        z = float(ground_height(x, y)) + vehicle.base_link_height
        rh.on_odom(OdomState(x=x, y=y, z=z, roll=0.0, pitch=0.0, yaw=yaw, vx=vx, vy=vy,
                             yaw_rate=0.0, stamp=stamp), stamp)
        rh.on_cloud(ground, stamp)

    def planned(now: float) -> CycleReport:
        report = rh.cycle(now)
        if not report.planned:
            raise RuntimeError(f'warm-up: no plan on synthetic ground at t = {now:g} s: '
                               f'{report.status.message}')
        rh.command(now)  # installs the plan
        return report

    arrive(0.0, 0.0, 0.0, 0.0, 0.0)
    rh.set_goal((3.0 * config.patch_radius, 0.0), 0.0)
    first = planned(0.0)
    # Past the point where replan_remaining_s of the plan remain, on the plan.
    later = first.start_time + max(
        0.5, float(first.result.times[-1]) - config.replan_remaining_s + 0.5)
    tau = later - first.start_time
    pos = [float(np.interp(tau, first.result.times, first.result.pos[:, i])) for i in (0, 1)]
    vel = [float(np.interp(tau, first.result.times, first.result.vel[:, i])) for i in (0, 1)]
    arrive(pos[0], pos[1], vel[0], vel[1], later)
    planned(later)
    rh.set_goal((pos[0] + 2.0, pos[1]), later)
    return planned(later)
