"""The way to the goal beyond the patch: cost-to-go over the rolling map, for the local goal.

The planner models 7 m of ground and bends its candidate plans at most ``detours`` m aside,
so a ridge, a trench or a step 8-16 m long across the way leaves no plan round it, and the
observed point nearest to the goal lies at the hazard's near edge. A route is what a global
planner hands a local one: over a square window of the rolling map, the traversability
costmap the baseline uses (``nav.baseline.costmap``, here with route thresholds and
coarsened), two Dijkstra fields: ``to_goal`` (the cheapest way from a cell to the goal) and
``from_start`` (from the robot to a cell). A step costs its length times 1 + ``weight`` x the
cost of the cell entered; unobserved cells count as ``unknown`` (optimistic: ways round are
often unseen), lethal ones as ``lethal`` (finite, so every cell has a way and a closed course
still ranks its points), and the goal beyond the window is reached from the window's edge in a
straight line; hidden drops found so far (``nav.occlusion``), which the heights do not show,
are lethal too. Cells lethal only by the inflation round a hazard cost as the worst
traversable ones within ``escape_radius`` of the robot: a robot parked in a hazard's margin
must still have a way out (never across the hazard itself).

``RouteField.direct`` tells which points the robot reaches in a straight line about as
cheaply as by the best route (the straight line's cost, sampled over the cells it crosses, at
most ``straightness`` x ``from_start`` + ``slack``): a point across a trench is not direct when
the way round is cheaper. The local goal (``nav.local_goal``) is the safe direct point with
the least ``to_goal``, and progress (``nav.progress``) is judged by ``to_goal``; the route only
ranks points, every plan still passes the same gates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from uneven_planner.nav.baseline.costmap import Costmap, CostmapConfig, Grid, LETHAL
from uneven_planner.nav.baseline.costmap import traversability

_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))  # each undirected 8-neighbour pair once
LINE_STEP = 0.1  # m between the samples of a straight line's cost


def _route_costmap() -> CostmapConfig:
    """Thresholds of the ground a route avoids, on its 0.2 m cells (windows of 3 x 3 cells).

    Slopes past 25 deg, steps of 0.3 m over 0.6 m (27 deg): the large hazards. Boulders and
    kerbs lower than that are the planner's own business (its clearance cost and gates).
    Lethal out to 1 m (the footprint's reach and the hidden-drop clearance), dearer out to 2 m:
    a way round keeps where the planner's gates let it drive.
    """
    return CostmapConfig(max_slope_deg=25.0, max_step_m=0.3, max_roughness_m=0.1,
                         plane_window=0.6, step_window=0.6, inscribed_radius=1.0,
                         inflation_radius=2.0, cost_scaling=2.0)


@dataclass(frozen=True)
class RouteConfig:
    """Window, cell and step costs of the route.

    Attributes:
        half_size: half edge of the square window around the robot, m.
        cell: edge of a route cell, m (the map's cells are binned into it, mean height).
        weight: extra cost of a traversable cell per unit of its costmap cost.
        unknown: step multiplier of an unobserved cell.
        lethal: step multiplier of a lethal (or inscribed) cell.
        escape_radius: inflated (not hazard) cells this close to the robot cost as
            traversable ones, m.
        straightness: a point is direct while its straight line costs at most this times the
            best route to it (plus ``slack``).
        slack: metres of cost added to that bound (the coarse grid's own error).
        costmap: thresholds of the traversability costmap.
    """

    half_size: float = 12.0
    cell: float = 0.2
    weight: float = 3.0
    unknown: float = 2.0
    lethal: float = 100.0
    escape_radius: float = 1.5
    straightness: float = 1.25
    slack: float = 1.0
    costmap: CostmapConfig = field(default_factory=_route_costmap)

    def __post_init__(self) -> None:
        """Reject settings that make no route."""
        if not (self.half_size > 0.0 and self.cell > 0.0 and self.weight >= 0.0
                and self.unknown >= 1.0 and self.lethal >= 1.0 + self.weight
                and self.escape_radius >= 0.0 and self.straightness >= 1.0
                and self.slack >= 0.0):
            raise ValueError('route: need half_size > 0, cell > 0, weight >= 0, '
                             'unknown >= 1, lethal >= 1 + weight, escape_radius >= 0, '
                             'straightness >= 1 and slack >= 0')


class RouteField:
    """Cost-to-go to the goal and cost-from-the-robot on a coarse grid (see the module)."""

    def __init__(self, origin: tuple[float, float], cell: float, multiplier: np.ndarray,
                 to_goal: np.ndarray, from_start: np.ndarray, start: np.ndarray,
                 goal: np.ndarray, config: RouteConfig) -> None:
        """Hold the fields (rows along y, columns along x; ``origin`` is cell [0, 0]'s centre)."""
        self.origin, self.cell = origin, float(cell)
        self.multiplier, self._to_goal, self._from_start = multiplier, to_goal, from_start
        self.start, self.goal, self.config = start, goal, config

    def _cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (rows, columns, inside) of the cells holding (M, 2) points (clipped)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        col = np.floor((points[:, 0] - self.origin[0]) / self.cell + 0.5).astype(int)
        row = np.floor((points[:, 1] - self.origin[1]) / self.cell + 0.5).astype(int)
        n_rows, n_cols = self.multiplier.shape
        inside = (row >= 0) & (row < n_rows) & (col >= 0) & (col < n_cols)
        return np.clip(row, 0, n_rows - 1), np.clip(col, 0, n_cols - 1), inside

    def to_goal(self, points: np.ndarray) -> np.ndarray:
        """Return the route's cost from each (M, 2) point to the goal (straight beyond it)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        row, col, inside = self._cells(points)
        straight = np.hypot(points[:, 0] - self.goal[0], points[:, 1] - self.goal[1])
        return np.where(inside, self._to_goal[row, col], straight)

    def from_start(self, points: np.ndarray) -> np.ndarray:
        """Return the route's cost from the robot to each (M, 2) point (inf beyond the grid)."""
        row, col, inside = self._cells(points)
        return np.where(inside, self._from_start[row, col], np.inf)

    def line_cost(self, points: np.ndarray) -> np.ndarray:
        """Return the cost of the straight line from the robot to each (M, 2) point."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        length = np.hypot(*(points - self.start).T)
        steps = max(1, int(math.ceil(float(length.max(initial=0.0)) / LINE_STEP)))
        fractions = (np.arange(steps) + 0.5) / steps
        samples = self.start + fractions[None, :, None] * (points - self.start)[:, None, :]
        row, col, inside = self._cells(samples.reshape(-1, 2))
        multiplier = np.where(inside, self.multiplier[row, col], self.config.unknown)
        return multiplier.reshape(len(points), steps).mean(axis=1) * length

    def path(self) -> np.ndarray:
        """Return the route from the robot as (K, 2) odom cell centres, steepest descent.

        It follows ``to_goal`` down from the robot's cell to the goal's cell, or to where
        it leaves the window towards a goal beyond it.
        """
        row, col, _ = self._cells(self.start[None])
        r, c = int(row[0]), int(col[0])
        n_rows, n_cols = self._to_goal.shape
        cells = [(r, c)]
        for _ in range(n_rows * n_cols):
            window = self._to_goal[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
            i, j = np.unravel_index(int(np.argmin(window)), window.shape)
            nr, nc = max(r - 1, 0) + int(i), max(c - 1, 0) + int(j)
            if window[i, j] >= self._to_goal[r, c]:
                break
            r, c = nr, nc
            cells.append((r, c))
        rc = np.asarray(cells, dtype=float)
        return np.column_stack([self.origin[0] + rc[:, 1] * self.cell,
                                self.origin[1] + rc[:, 0] * self.cell])

    def direct(self, points: np.ndarray) -> np.ndarray:
        """Tell which (M, 2) points the straight line reaches about as cheaply as the route."""
        cfg = self.config
        return self.line_cost(points) <= cfg.straightness * self.from_start(points) + cfg.slack


def _multipliers(costmap: Costmap, hazard: np.ndarray, near: np.ndarray,
                 config: RouteConfig, unseen: np.ndarray) -> np.ndarray:
    """Return each cell's step multiplier from its costmap cost (NaN: unknown).

    ``hazard`` marks further hazard cells (hidden drops), lethal with the costmap's inscribed
    margin round them; ``unseen`` cells are lethal without a margin. A cell lethal only by a
    margin costs as the worst traversable one where ``near`` (within ``escape_radius`` of the
    robot); a hazard's own cells never do.
    """
    cost = costmap.cost
    known = np.isfinite(cost)
    raw = costmap.lethal | hazard | unseen
    lethal = (known & (cost >= LETHAL)) | raw
    if hazard.any():
        margin = config.costmap.inscribed_radius / costmap.grid.cell
        lethal |= ndimage.distance_transform_edt(~hazard) <= margin
    multiplier = np.where(known, 1.0 + config.weight * np.where(known, cost, 0.0),
                          config.unknown)
    multiplier[lethal] = config.lethal
    multiplier[lethal & near & ~raw] = 1.0 + config.weight
    return multiplier


def _graph(multiplier: np.ndarray, cell: float) -> tuple[np.ndarray, ...]:
    """Return (sources, targets, weights) of the grid's directed 8-neighbour steps.

    A step costs its length times the multiplier of the cell it enters.
    """
    n_rows, n_cols = multiplier.shape
    index = np.arange(n_rows * n_cols).reshape(n_rows, n_cols)
    flat = multiplier.reshape(-1)
    sources, targets, weights = [], [], []
    for dr, dc in _NEIGHBOURS:  # dr >= 0: a = [r, c], b = [r + dr, c + dc]
        a = index[:n_rows - dr, max(0, -dc):n_cols - max(0, dc)].ravel()
        b = index[dr:, max(0, dc):n_cols - max(0, -dc)].ravel()
        length = cell * math.hypot(dr, dc)
        sources += [a, b]
        targets += [b, a]
        weights += [length * flat[b], length * flat[a]]
    return np.concatenate(sources), np.concatenate(targets), np.concatenate(weights)


def _bin(points: np.ndarray, center: np.ndarray, half_size: float, cell: float) -> Grid:
    """Return the mean height of (M, 3) points per cell of a square window (NaN: none)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n = 2 * int(math.ceil(half_size / cell)) + 1
    low = np.floor(center / cell + 0.5).astype(int) - n // 2
    col = np.floor(points[:, 0] / cell + 0.5).astype(np.int64) - low[0]
    row = np.floor(points[:, 1] / cell + 0.5).astype(np.int64) - low[1]
    keep = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    flat = row[keep] * n + col[keep]
    count = np.bincount(flat, minlength=n * n)
    total = np.bincount(flat, weights=points[keep, 2], minlength=n * n)
    heights = np.where(count > 0, total / np.maximum(count, 1), np.nan).reshape(n, n)
    return Grid(heights, (float(low[0] * cell), float(low[1] * cell)), float(cell))


def _mark(grid: Grid, points: Optional[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """Return the (rows, cols) mask of the grid's cells that hold one of the (P, 2) points."""
    mask = np.zeros(shape, dtype=bool)
    if points is not None and len(points):
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        col = np.floor((points[:, 0] - grid.origin[0]) / grid.cell + 0.5).astype(int)
        row = np.floor((points[:, 1] - grid.origin[1]) / grid.cell + 0.5).astype(int)
        inside = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
        mask[row[inside], col[inside]] = True
    return mask


def route_field(points: np.ndarray, start: Sequence[float], goal: Sequence[float],
                config: RouteConfig = RouteConfig(),
                hazards: Optional[np.ndarray] = None,
                unseen: Optional[np.ndarray] = None) -> RouteField:
    """Return the route from ``start`` to ``goal`` over (M, 3) map cell centres and heights.

    ``hazards``: (H, 2) odom points the route keeps off as it does lethal ground (the hidden
    drops found so far, which the map's heights do not show); ``unseen``: (U, 2) points of
    ground it must not cross but may pass close by (never seen, beside the start lane).
    """
    start = np.asarray(start, dtype=float)[:2]
    goal = np.asarray(goal, dtype=float)[:2]
    costmap = traversability(_bin(points, start, config.half_size, config.cell),
                             config.costmap)
    grid = costmap.grid
    n_rows, n_cols = costmap.cost.shape
    cols, rows = np.meshgrid(np.arange(n_cols), np.arange(n_rows))
    centres = grid.centre(rows, cols)
    near = np.hypot(centres[0] - start[0], centres[1] - start[1]) <= config.escape_radius
    multiplier = _multipliers(costmap, _mark(grid, hazards, (n_rows, n_cols)), near, config,
                              _mark(grid, unseen, (n_rows, n_cols)))
    sources, targets, weights = _graph(multiplier, grid.cell)
    cells = n_rows * n_cols
    goal_node = cells  # entering the goal: from its cell, or from the edge beyond the window
    g_row, g_col = grid.index(*goal)
    if grid.inside(g_row, g_col):
        ends = np.array([g_row * n_cols + g_col])
        to_end = np.zeros(1)
    else:
        edge = np.zeros((n_rows, n_cols), dtype=bool)
        edge[[0, -1], :] = edge[:, [0, -1]] = True
        ends = np.flatnonzero(edge)
        to_end = np.hypot(centres[0].reshape(-1)[ends] - goal[0],
                          centres[1].reshape(-1)[ends] - goal[1])
    graph = coo_matrix((np.concatenate([weights, to_end]),
                        (np.concatenate([sources, ends]),
                         np.concatenate([targets, np.full(ends.size, goal_node)]))),
                       shape=(cells + 1, cells + 1)).tocsr()
    to_goal = dijkstra(graph.T.tocsr(), indices=goal_node)[:cells].reshape(n_rows, n_cols)
    s_row, s_col = grid.index(*start)
    from_start = dijkstra(graph, indices=s_row * n_cols + s_col)[:cells]
    from_start = from_start.reshape(n_rows, n_cols)
    return RouteField(grid.origin, grid.cell, multiplier, to_goal, from_start, start, goal,
                      config)
