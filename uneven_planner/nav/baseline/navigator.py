"""The baseline's loop without rclpy: rolling map -> costmap -> A* -> pure pursuit, and outcomes.

The map is the planner's: the same :class:`RollingMap` fed with the same odom-frame clouds, and,
every replan, pruned around the robot and given the ground under the wheels
(``footprint_points``), as ``RecedingHorizonPlanner`` does. Each :meth:`replan` builds the
costmap of a square window around the robot, checks the goal and searches a path; between
replans :meth:`command` runs pure pursuit on the latest path.

Statuses (``Status.reason``): the planner's input gate ('no_odom', 'stale_odom', 'no_goal',
'no_cloud'), 'planning' (a goal, no path yet or none this cycle), 'following', 'reached'
(within ``goal_tolerance``) and the terminal ones of ``nav.gates.TERMINAL``, which end the goal
with the robot stopped until a new goal: 'goal_unsafe' (the goal's cell, once observed, is
lethal in ``goal_unsafe_cycles`` replans in a row while within ``goal_check_range``, where
the scans are dense: farther, noise and drift make single cells look lethal), 'unreachable'
(no path for ``unreachable_time_s``), 'stuck' (the robot has not moved ``stuck_progress_m``
from where it was ``stuck_time_s`` ago: Nav2's SimpleProgressChecker, which lets a path detour
away from the goal, unlike the planner's distance-to-goal monitor).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
from typing import Callable, Optional, Sequence

import numpy as np

from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.baseline.astar import search
from uneven_planner.nav.baseline.costmap import Costmap, CostmapConfig, downsample, LETHAL
from uneven_planner.nav.baseline.costmap import rasterize, traversability
from uneven_planner.nav.baseline.pure_pursuit import PurePursuit, PursuitConfig
from uneven_planner.nav.gates import input_gate, Status
from uneven_planner.nav.local_map import RollingMap
from uneven_planner.nav.pose_history import footprint_points, OdomLike, PoseHistory

GROUND_RADIUS_M = 0.4  # the Husky's footprint, about its wheel base
GROUND_MIN_CELLS = 5  # observed 0.1 m cells needed for a ground height


@dataclass(frozen=True)
class NavigatorConfig:
    """Map, window, search and outcome settings of the baseline."""

    map_cell_size: float = 0.1
    map_keep_radius: float = 12.0
    map_reduce: str = 'mean'
    footprint_points: bool = True
    window_half_size: float = 7.0
    plan_downsample: int = 2
    cost_weight: float = 3.0
    escape_radius: float = 0.6
    allow_unknown: bool = False
    unknown_cost: float = 0.5
    goal_tolerance: float = 0.3
    goal_unsafe_cycles: int = 2
    goal_check_range: float = 3.0
    unreachable_time_s: float = 10.0
    stuck_time_s: float = 20.0
    stuck_progress_m: float = 0.3
    odom_timeout_s: float = 0.5
    cloud_timeout_s: float = 2.0
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    pursuit: PursuitConfig = field(default_factory=PursuitConfig)

    def __post_init__(self) -> None:
        """Reject settings the loop cannot run with."""
        for name in ('map_cell_size', 'map_keep_radius', 'window_half_size', 'goal_tolerance',
                     'escape_radius', 'goal_check_range',
                     'unreachable_time_s', 'stuck_time_s', 'stuck_progress_m',
                     'odom_timeout_s', 'cloud_timeout_s'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        if self.plan_downsample < 1 or self.goal_unsafe_cycles < 1:
            raise ValueError('plan_downsample and goal_unsafe_cycles must be at least 1')
        if self.cost_weight < 0.0 or not 0.0 <= self.unknown_cost < 1.0:
            raise ValueError('need cost_weight >= 0 and unknown_cost in [0, 1)')


@dataclass(frozen=True)
class ReplanReport:
    """What one replan did: the status, its latency and the path (if any)."""

    stamp: float
    status: Status
    latency_s: float = 0.0  # map -> costmap -> A*; 0 when the inputs forbade a replan
    path: Optional[np.ndarray] = None  # (K, 3) x, y, z in odom
    costmap: Optional[Costmap] = None
    final: bool = False  # the path ends at the goal


class BaselineNavigator:
    """Rolling map, costmap, path and tracker of one robot (one thread)."""

    def __init__(self, config: NavigatorConfig = NavigatorConfig(),
                 vehicle: Vehicle = Vehicle(),
                 clock: Callable[[], float] = time.perf_counter) -> None:
        """Configure; ``clock`` measures the replan latency (wall time by default)."""
        self.config = config
        self.vehicle = vehicle
        self._clock = clock
        self.map = RollingMap(cell_size=config.map_cell_size,
                              keep_radius=config.map_keep_radius, reduce=config.map_reduce)
        self.history = PoseHistory()
        self.pursuit = PurePursuit(config.pursuit)
        self._odom: Optional[OdomLike] = None
        self._odom_stamp = -math.inf
        self._planar = False
        self._cloud_stamp = -math.inf
        self.replans = 0
        self.latencies_ms: list[float] = []
        self.last_search: dict[str, float] = {}  # timings and costs of the last search
        self.clear_goal()

    # ------------------------------------------------------------------ inputs

    def on_cloud(self, points_odom: np.ndarray, stamp: float) -> int:
        """Add a scan already in the odom frame; return the map cells it hit."""
        hit = self.map.add(points_odom, stamp)
        self._cloud_stamp = max(self._cloud_stamp, float(stamp))
        return hit

    def on_odom(self, state: OdomLike, stamp: float, planar: bool = False) -> None:
        """Take the latest odometry (and keep it for clouds in the robot's frames).

        ``planar``: 2-D odometry, whose z is :meth:`ground_z`'s and not measured, so the
        ground under the wheels goes into the map only where no scan has seen it (writing it
        over scanned cells would hold the height the robot started at, whatever it climbs).
        """
        self._planar = planar
        self._odom = state
        self._odom_stamp = float(stamp)
        self.history.add(state, stamp)

    def ground_z(self, x: float, y: float) -> Optional[float]:
        """Return the map's median height under the footprint at (x, y), None if unseen.

        2-D odometry carries no z; this is what the baseline stands on instead (the planner
        takes its z from the pose model on its fitted patch). The cells under the robot were
        seen from earlier poses, so the height follows the ground as the robot climbs.
        """
        cells = self.map.points((x, y), GROUND_RADIUS_M)
        if len(cells) < GROUND_MIN_CELLS:
            return None
        return float(np.median(cells[:, 2]))

    def _unseen(self, points: np.ndarray) -> np.ndarray:
        """Return the points whose map cells hold no height yet."""
        size = self.map.cell_size
        reach = float(np.max(np.hypot(*(points[:, :2] - points[:, :2].mean(axis=0)).T)))
        seen = self.map.points(points[:, :2].mean(axis=0), reach + size)
        known = set(map(tuple, np.floor(seen[:, :2] / size).astype(np.int64).tolist()))
        cells = np.floor(points[:, :2] / size).astype(np.int64).tolist()
        return points[[tuple(c) not in known for c in cells]]

    def set_goal(self, xy: Sequence[float], stamp: float) -> bool:
        """Set the goal (odom x, y); False for the current goal sent again (kept as is)."""
        goal = np.asarray(xy, dtype=float).reshape(-1)[:2]
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            raise ValueError(f'goal must be two finite numbers, got {xy!r}')
        if self.goal is not None and self._terminal is None and not self._reached \
                and np.hypot(*(goal - self.goal)) < 1e-6:
            return False
        self.clear_goal()
        self.goal = goal
        self._goal_stamp = float(stamp)
        self._status = Status('planning', 'waiting for the first path')
        return True

    def clear_goal(self, message: str = 'no goal received yet') -> None:
        """Drop the goal and the path; the robot stops."""
        self.goal: Optional[np.ndarray] = None
        self._no_goal_message = message
        self._terminal: Optional[Status] = None
        self._reached = False
        self._path: Optional[np.ndarray] = None
        self._path_costs: Optional[np.ndarray] = None
        self._final = False
        self._last_path_t = -math.inf
        self._goal_stamp = -math.inf
        self._unsafe_count = 0
        self._checkpoint: Optional[tuple[float, np.ndarray]] = None  # (time, x y)
        self.pursuit.reset()
        self._status = Status('no_goal', message)

    def reset(self, message: str) -> None:
        """Forget the map and every stamp (a clock jump); the goal waits for new data."""
        self.map.clear()
        self.history = PoseHistory()
        self._odom, self._odom_stamp, self._cloud_stamp = None, -math.inf, -math.inf
        self._path = None
        self.pursuit.reset()
        self._status = Status('planning', message)

    @property
    def path(self) -> Optional[np.ndarray]:
        """The path followed, (K, 3) x, y, z in odom, or None."""
        return self._path

    def pose_at(self, stamp: Optional[float], max_gap: float) -> Optional[OdomLike]:
        """Odometry nearest to ``stamp`` within ``max_gap`` (None: the latest)."""
        if stamp is None:
            return self.history.latest()
        return self.history.nearest(stamp, max_gap)

    # ------------------------------------------------------------------ gate

    def _gate(self, now: float) -> Optional[Status]:
        """Return why the robot may not move at ``now``, or None."""
        cfg = self.config
        gate = input_gate(now, self._odom, self._odom_stamp, self.goal, self._cloud_stamp,
                          cfg.odom_timeout_s, math.inf, self._no_goal_message)
        if gate is not None:
            return gate
        distance = float(np.hypot(self.goal[0] - self._odom.x, self.goal[1] - self._odom.y))
        if self._reached or distance <= cfg.goal_tolerance:
            if not self._reached:
                self._reached = True
                self._path = None
                self.pursuit.reset()
            return Status('reached', f'goal reached ({distance:.2f} m away)')
        if self._terminal is not None:
            return self._terminal
        return input_gate(now, self._odom, self._odom_stamp, self.goal, self._cloud_stamp,
                          cfg.odom_timeout_s, cfg.cloud_timeout_s, self._no_goal_message)

    def _give_up(self, status: Status) -> Status:
        """End the goal with a terminal status: the robot stays stopped."""
        self._terminal = status
        self._path = None
        self.pursuit.reset()
        self._status = status
        return status

    # ------------------------------------------------------------------ cycles

    def command(self, now: float) -> tuple[float, float, Status]:
        """Return (v m/s, omega rad/s, status) at ``now``; (0, 0) unless following a path."""
        gate = self._gate(now)
        if gate is not None:
            self.pursuit.reset()
            return 0.0, 0.0, gate
        if self._path is None:
            self.pursuit.reset()
            return 0.0, 0.0, self._status
        odom = self._odom
        v, omega = self.pursuit.command(now, odom.x, odom.y, odom.yaw, self._path[:, :2],
                                        self._path_costs, self._final)
        return v, omega, self._status

    def replan(self, now: float) -> ReplanReport:
        """Build the costmap around the robot, check the goal, search and keep a path."""
        gate = self._gate(now)
        if gate is not None:
            return ReplanReport(now, gate)
        cfg = self.config
        odom = self._odom
        robot = np.array([odom.x, odom.y])
        distance = float(np.hypot(*(self.goal - robot)))
        started = self._clock()
        self.map.prune(robot)
        if cfg.footprint_points:
            footprint = footprint_points(odom, self.vehicle, cfg.map_cell_size)
            if self._planar:
                footprint = self._unseen(footprint)
            self.map.add(footprint, self._odom_stamp)
        half = cfg.window_half_size
        points = self.map.points(robot, half * math.sqrt(2.0))
        costmap = traversability(rasterize(points, robot, half, cfg.map_cell_size),
                                 cfg.costmap)
        goal_cost = costmap.cost_at(*self.goal)
        judged = goal_cost >= LETHAL and distance <= cfg.goal_check_range
        self._unsafe_count = self._unsafe_count + 1 if judged else 0
        coarse_cost, coarse = downsample(costmap, cfg.plan_downsample)
        start = coarse.index(*robot)
        goal_rc = ((self.goal[1] - coarse.origin[1]) / coarse.cell,
                   (self.goal[0] - coarse.origin[0]) / coarse.cell)
        costmap_s = self._clock() - started
        found = search(coarse_cost, start, goal_rc, cfg.cost_weight, cfg.allow_unknown,
                       cfg.unknown_cost, cfg.escape_radius / coarse.cell)
        latency = self._clock() - started
        self.last_search = {'costmap_ms': 1e3 * costmap_s,
                            'astar_ms': 1e3 * (latency - costmap_s),
                            'astar_expanded': found.expanded,
                            'start_cost': costmap.cost_at(*robot), 'goal_cost': goal_cost}
        self.replans += 1
        self.latencies_ms.append(1e3 * latency)
        if self._unsafe_count >= cfg.goal_unsafe_cycles:
            status = self._give_up(Status('goal_unsafe', f'the goal lies on lethal ground '
                                          f'(cost {goal_cost:.2f}, {distance:.2f} m away)'))
            return ReplanReport(now, status, latency, costmap=costmap)
        if self._stuck(now, robot):
            status = self._give_up(Status(
                'stuck', f'moved less than {cfg.stuck_progress_m:g} m in {cfg.stuck_time_s:g} s '
                f'({distance:.2f} m from the goal)'))
            return ReplanReport(now, status, latency, costmap=costmap)
        if found.cells is None:
            since = max(self._last_path_t, self._goal_stamp)
            if now - since >= cfg.unreachable_time_s:
                status = self._give_up(Status(
                    'unreachable', f'no path towards the goal ({distance:.2f} m away) for '
                    f'{cfg.unreachable_time_s:g} s ({found.reason})'))
            else:
                self._path = None
                self.pursuit.reset()
                status = self._status = Status(
                    'planning', f'no path ({found.reason}; {found.expanded} cells searched, '
                    f'cost under the robot {self.last_search["start_cost"]:.2f})')
            return ReplanReport(now, status, latency, costmap=costmap)
        xs, ys = coarse.centre(found.cells[:, 0], found.cells[:, 1])
        xy = np.column_stack([xs, ys])
        xy[0] = robot
        if found.reaches_goal_cell:
            xy = np.vstack([xy, self.goal]) if len(xy) == 1 else xy
            xy[-1] = self.goal
        path = np.column_stack([xy, self._heights(costmap, xy, odom)])
        self._path = path
        self._path_costs = np.array([costmap.cost_at(x, y) for x, y in xy])
        self._final = found.reaches_goal_cell
        self._last_path_t = now
        target = 'the goal' if self._final else 'the nearest reachable cell towards the goal'
        self._status = Status('following', f'following a {len(xy)}-point path to {target}')
        return ReplanReport(now, self._status, latency, path, costmap, self._final)

    def _stuck(self, now: float, robot: np.ndarray) -> bool:
        """Tell whether the robot stayed within stuck_progress_m for stuck_time_s (Nav2's)."""
        cfg = self.config
        if self._checkpoint is None or (np.hypot(*(robot - self._checkpoint[1]))
                                        >= cfg.stuck_progress_m):
            self._checkpoint = (now, robot.copy())
            return False
        return now - self._checkpoint[0] > cfg.stuck_time_s

    def _heights(self, costmap: Costmap, xy: np.ndarray, odom: OdomLike) -> np.ndarray:
        """Return the ground height of the map under each path point (held over gaps)."""
        grid = costmap.grid
        z = np.empty(len(xy))
        last = float(odom.z) - self.vehicle.base_link_height
        for i, (x, y) in enumerate(xy):
            row, col = grid.index(x, y)
            value = grid.heights[row, col] if grid.inside(row, col) else math.nan
            last = float(value) if math.isfinite(value) else last
            z[i] = last
        return z

    def latency_ms(self) -> dict[str, Optional[float]]:
        """Return p50, p95 and max replan latency (ms) so far; None before any."""
        if not self.latencies_ms:
            return dict.fromkeys(('p50', 'p95', 'max'))
        values = np.asarray(self.latencies_ms[-1000:])
        return {'p50': float(np.percentile(values, 50)),
                'p95': float(np.percentile(values, 95)), 'max': float(values.max())}
