"""Ground the LiDAR should have seen but never did, and where that hides a drop.

A mast-mounted 16-channel LiDAR sees the ground only between its blind disc (~2.4 m on level
ground) and the widening gaps between its rings. Where the ground falls away faster than a
ray, beyond a rim or a crest, it is never hit: the near wall of a pit is occluded by the rim,
then lies inside the blind disc, and the terrain fit bridges it with a gentle slope.

:class:`ViewHistory` keeps, on a grid of ``cell`` m in the odom frame that follows the robot,
the smallest and largest robot-relative range at which each cell lay in the annulus
[``min_range``, ``max_range``]. A cell whose range there varied by ``sweep`` or more has been
crossed by the rings (on level ground every 1 m of range within 4.5 m holds a ring); if the
map still has no return in it, it is *hidden*. Hidden alone is not a hazard: the far side of
a smooth crest is hidden too, and there the fit is good. A connected set of hidden cells is
a *hidden drop* when observed points within ``evidence_radius`` of it lie more than
``drop_m`` below the terrain model (the fit smooths over the drop it cannot see), or when the
lowest observed ground within that radius beyond a hidden cell (farther from the robot) lies
more than ``drop_m`` below the lowest before it: a step whose shadow is wide enough for the
fit to bridge it with a gentle slope, both sides seen, is as deep as its two sides say (the
ground behind a boulder, level with the ground in front of it, is not). Cells never
in view (the blind disc at the start, the rings' gaps at range, ground the robot passed at a
constant range) get the benefit of the doubt, except those of the blind disc round the point
the view began from (:attr:`HiddenCells.never`): no view ever reached them, and
``nav.start_lane`` keeps the robot on the lane it was put down facing until it has left them.

Drops are latched: :meth:`ViewHistory.latch` keeps the cells of every drop found, with its
depth, in the odom grid until the ground there is hit, so a drop whose evidence is lost in
one cycle (a subsample, a pruned map, a changed view) still refuses plans in the next.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

_RECENTRE = 0.25  # fraction of the half size the robot may move before the grid follows it


def grid_index(xy: np.ndarray, cell: float, origin: np.ndarray,
               size: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the (M, 2) grid indices of (M, 2+) odom points and whether each lies in the grid.

    The grid is square, ``size`` cells of ``cell`` m, and its cell [0, 0] has index ``origin``.
    """
    xy = np.asarray(xy, dtype=float)
    i = np.floor(xy[:, 0] / cell).astype(np.int64) - origin[0]
    j = np.floor(xy[:, 1] / cell).astype(np.int64) - origin[1]
    return np.column_stack([i, j]), (i >= 0) & (i < size) & (j >= 0) & (j < size)


def _within(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Return the cells within ``radius_cells`` of a set cell of a non-empty mask."""
    return ndimage.distance_transform_edt(~mask) <= radius_cells


class CellSet:
    """The set cells of a grid mask, and which points come within a distance of one.

    The distance is from the point itself to the cell's square, never less than the true
    one: a point is near where its distance to a set cell's centre is under ``within`` plus
    the half diagonal (so at most 0.21 cell more than asked, along an axis). Measuring from
    the point, not from the centre of the cell it falls in, keeps a clearance a clearance
    whatever the grid: cell centre to cell centre it could shrink by a whole diagonal.
    """

    def __init__(self, mask: np.ndarray, origin: np.ndarray, cell: float) -> None:
        """Keep the (S, S) ``mask`` of a grid of ``cell`` m whose cell [0, 0] has ``origin``."""
        self.mask = mask
        self.origin = origin
        self.cell = cell
        self._tree: Optional[cKDTree] = None

    def near(self, xy: np.ndarray, within: float = 0.0) -> np.ndarray:
        """Tell, for each of the (M, 2+) odom points, whether it is within ``within`` m of a cell.

        ``within`` 0: whether it lies in a set cell.
        """
        xy = np.asarray(xy, dtype=float).reshape(len(xy), -1)[:, :2]
        out = np.zeros(len(xy), dtype=bool)
        if len(xy) == 0 or not self.mask.any():
            return out
        if within <= 0.0:
            ij, inside = grid_index(xy, self.cell, self.origin, self.mask.shape[0])
            out[inside] = self.mask[ij[inside, 0], ij[inside, 1]]
            return out
        if self._tree is None:
            self._tree = cKDTree((np.argwhere(self.mask) + self.origin + 0.5) * self.cell)
        reach = within + self.cell * math.sqrt(0.5)
        distance, _ = self._tree.query(xy, k=1, distance_upper_bound=reach)
        return distance < reach


class HiddenDrops:
    """The cells of the hidden drops, how deep their evidence is, and a footprint's reach."""

    def __init__(self, drop: np.ndarray, origin: np.ndarray, cell: float, depth_m: float,
                 footprint: float) -> None:
        """Keep the (S, S) mask of the drops' cells (grid ``origin``, ``cell`` m)."""
        self.drop = drop
        self.origin = origin
        self.cell = cell
        self.cells = int(np.count_nonzero(drop))
        self.depth_m = depth_m
        self.footprint = footprint
        self._cells = CellSet(drop, origin, cell)

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Tell, for each of the (M, 2+) odom points, whether a footprint there meets a drop."""
        return self._cells.near(xy, self.footprint)


class HiddenCells:
    """Hidden cells on a square grid of ``cell`` m whose cell [0, 0] has index ``origin``.

    ``mask`` holds the hidden cells, ``empty`` every cell of the patch with no return
    (hidden or never in view), ``open`` the hidden cells of shadows that run into ground
    never in view or off the patch (no observed ground closes them: how deep they go is not
    bounded by anything seen), ``latched`` the depth (m, 0: none) of drops found earlier
    whose cells are still empty, ``never`` the empty cells of the blind disc round the first
    viewpoint that were never in view.
    """

    def __init__(self, mask: np.ndarray, empty: np.ndarray, origin: np.ndarray,
                 cell: float, latched: Optional[np.ndarray] = None,
                 open_: Optional[np.ndarray] = None,
                 never: Optional[np.ndarray] = None) -> None:
        """Keep the (S, S) masks, the grid's index origin and its cell edge."""
        self.mask = mask
        self.empty = empty
        self.origin = origin
        self.cell = cell
        self.latched = np.zeros(mask.shape) if latched is None else latched
        self.open = np.zeros(mask.shape, dtype=bool) if open_ is None else open_
        self.never = np.zeros(mask.shape, dtype=bool) if never is None else never
        self._sets: dict[bool, CellSet] = {}
        self._never: Optional[CellSet] = None

    def index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the grid indices of (M, 2+) points and whether each lies in the grid."""
        return grid_index(xy, self.cell, self.origin, self.mask.shape[0])

    def at(self, xy: np.ndarray, within: float = 0.0, open_only: bool = False) -> np.ndarray:
        """Tell, for each of the (M, 2+) odom points, whether it is near a hidden cell.

        Near: within ``within`` m of one's square, measured from the point (0: on one);
        ``open_only``: of an open shadow's.
        """
        if open_only not in self._sets:
            self._sets[open_only] = CellSet(self.open if open_only else self.mask,
                                            self.origin, self.cell)
        return self._sets[open_only].near(xy, within)

    def never_at(self, xy: np.ndarray) -> np.ndarray:
        """Tell, for each of the (M, 2+) odom points, whether it lies on a ``never`` cell."""
        if self._never is None:
            self._never = CellSet(self.never, self.origin, self.cell)
        return self._never.near(xy)

    def steps(self, points: np.ndarray, viewpoint: np.ndarray, radius: float) -> np.ndarray:
        """Return, per grid cell, how far the ground beyond a hidden cell lies below it (m).

        For each hidden cell, the lowest of the (K, 3) observed ``points`` within ``radius``
        that lie nearer to ``viewpoint`` (odom x, y) than the cell, less the lowest of those
        farther; 0 where either side holds none, and off the hidden cells.
        """
        depth = np.zeros(self.mask.shape)
        cells = np.argwhere(self.mask)
        points = np.asarray(points, dtype=float).reshape(len(points), -1)
        if cells.size == 0 or len(points) == 0 or points.shape[1] < 3:
            return depth
        centres = (cells + self.origin + 0.5) * self.cell
        pairs = cKDTree(centres).sparse_distance_matrix(
            cKDTree(points[:, :2]), radius, output_type='ndarray')
        i, j = pairs['i'], pairs['j']
        nearer = (np.hypot(*(points[j, :2] - viewpoint).T)
                  < np.hypot(*(centres[i] - viewpoint).T))
        before, beyond = np.full(len(cells), np.inf), np.full(len(cells), np.inf)
        np.minimum.at(before, i[nearer], points[j[nearer], 2])
        np.minimum.at(beyond, i[~nearer], points[j[~nearer], 2])
        both = np.isfinite(before) & np.isfinite(beyond)
        depth[cells[both, 0], cells[both, 1]] = np.maximum(before[both] - beyond[both], 0.0)
        return depth

    def drops(self, points: np.ndarray, residual: np.ndarray, drop_m: float,
              evidence_radius: float, footprint: float,
              viewpoint: Optional[np.ndarray] = None) -> HiddenDrops:
        """Return the hidden drops, dilated by ``footprint`` (m).

        ``residual`` is z minus the terrain model at the (K, 3) observed ``points``
        (negative: the ground lies below the model). A connected set of hidden cells is a
        drop where such a point more than ``drop_m`` below the model lies within
        ``evidence_radius`` of it, or where, seen from ``viewpoint`` (the robot's odom x, y),
        the ground beyond one of its cells lies more than ``drop_m`` below the ground before
        it (:meth:`steps`). The drop then takes in the empty cells within
        ``evidence_radius`` of it that connect to it, hidden or not: beside a pit's hidden
        near wall, its side walls never in view are as suspect. Latched cells are part of
        the drop whatever the evidence of this cycle.
        """
        below = np.zeros(self.mask.shape)
        ij, inside = self.index(points)
        np.minimum.at(below, (ij[inside, 0], ij[inside, 1]),
                      np.asarray(residual, dtype=float)[inside])
        evidence = below < -drop_m
        steps = (np.zeros(self.mask.shape) if viewpoint is None else
                 self.steps(points, np.asarray(viewpoint, dtype=float)[:2], evidence_radius))
        stepped = steps > drop_m
        depth = 0.0
        drop = np.zeros(self.mask.shape, dtype=bool)
        if self.mask.any() and (evidence.any() or stepped.any()):
            reach = evidence_radius / self.cell
            labels, _ = ndimage.label(self.mask, structure=np.ones((3, 3), dtype=bool))
            near = stepped | (_within(evidence, reach) if evidence.any() else stepped)
            ids = np.unique(labels[self.mask & near])
            if ids.size:
                drop = np.isin(labels, ids)
                grown, _ = ndimage.label(drop | (self.empty & _within(drop, reach)),
                                         structure=np.ones((3, 3), dtype=bool))
                drop = np.isin(grown, np.unique(grown[drop]))
                close = evidence & _within(drop, reach)
                depth = max(float(-below[close].min()) if close.any() else 0.0,
                            float(steps[drop].max(initial=0.0)))
        held = self.latched > 0.0
        if held.any():
            drop |= held
            depth = max(depth, float(self.latched[held].max()))
        return HiddenDrops(drop, self.origin, self.cell, depth, footprint)


class ViewHistory:
    """Per odom cell, the range span over which it lay in the LiDAR's view; see the module."""

    def __init__(self, cell: float = 0.2, half_size: float = 8.0, min_range: float = 2.6,
                 max_range: float = 4.5, sweep: float = 1.0) -> None:
        """Grid cell and half size, the view annulus and the sweep that makes a cell seen, m."""
        if not cell > 0.0 or not half_size > cell:
            raise ValueError(f'need 0 < cell < half_size, got {cell!r}, {half_size!r}')
        if not 0.0 <= min_range < max_range or not sweep > 0.0:
            raise ValueError(f'need 0 <= min_range < max_range and sweep > 0, got '
                             f'{min_range!r}, {max_range!r}, {sweep!r}')
        self.cell = float(cell)
        self.min_range = float(min_range)
        self.max_range = float(max_range)
        self.sweep = float(sweep)
        self._n = int(math.ceil(half_size / cell))
        self.clear()

    def clear(self) -> None:
        """Forget every view (e.g. when the map is cleared)."""
        self._origin: Optional[np.ndarray] = None
        self.start: Optional[np.ndarray] = None  # (x, y, heading) of the first view
        size = 2 * self._n
        self._near = np.full((size, size), np.inf)
        self._far = np.full((size, size), -np.inf)
        self._drop = np.zeros((size, size))

    def _follow(self, robot: np.ndarray) -> None:
        """Re-centre the grid on the robot once it has moved far enough, keeping the overlap."""
        index = np.floor(robot / self.cell).astype(np.int64) - self._n
        if self._origin is not None and np.all(np.abs(index - self._origin)
                                               <= _RECENTRE * self._n):
            return
        size = 2 * self._n
        near = np.full((size, size), np.inf)
        far = np.full((size, size), -np.inf)
        drop = np.zeros((size, size))
        if self._origin is not None:
            shift = index - self._origin
            lo = np.maximum(shift, 0)
            hi = np.minimum(shift + size, size)
            if np.all(hi > lo):
                src = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
                dst = (slice(lo[0] - shift[0], hi[0] - shift[0]),
                       slice(lo[1] - shift[1], hi[1] - shift[1]))
                near[dst], far[dst] = self._near[src], self._far[src]
                drop[dst] = self._drop[src]
        self._origin, self._near, self._far, self._drop = index, near, far, drop

    def _centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the odom x and y of every cell's centre, (S, 1) and (1, S)."""
        offsets = np.arange(2 * self._n)
        gx = (self._origin[0] + offsets + 0.5) * self.cell
        gy = (self._origin[1] + offsets + 0.5) * self.cell
        return gx[:, None], gy[None, :]

    def observe(self, robot_xy: np.ndarray, heading: float = 0.0) -> None:
        """Record that the LiDAR looked from ``robot_xy`` (odom x, y of the sensor).

        The first view since :meth:`clear` keeps its point and the robot's ``heading`` as
        :attr:`start`.
        """
        robot = np.asarray(robot_xy, dtype=float).reshape(-1)[:2]
        if not np.all(np.isfinite(robot)) or not math.isfinite(heading):
            raise ValueError(f'robot position and heading must be finite, got {robot_xy!r}, '
                             f'{heading!r}')
        if self.start is None:
            self.start = np.array([robot[0], robot[1], float(heading)])
        self._follow(robot)
        gx, gy = self._centres()
        reach = np.hypot(gx - robot[0], gy - robot[1])
        view = (reach >= self.min_range) & (reach <= self.max_range)
        self._near[view] = np.minimum(self._near[view], reach[view])
        self._far[view] = np.maximum(self._far[view], reach[view])

    def hidden(self, points: np.ndarray, center: np.ndarray, radius: float) -> HiddenCells:
        """Return the cells swept by the view that hold none of the (M, 2+) points.

        Only cells inside the disc of ``radius`` around ``center`` (that the points cover,
        the terrain patch) can be hidden, or ``never``: within ``min_range`` of
        :attr:`start`, never in view, no return.
        """
        if self._origin is None:
            none = np.zeros((0, 0), dtype=bool)
            return HiddenCells(none, none, np.zeros(2, np.int64), self.cell)
        gx, gy = self._centres()
        center = np.asarray(center, dtype=float).reshape(-1)[:2]
        in_disc = np.hypot(gx - center[0], gy - center[1]) <= radius - self.cell
        cells = HiddenCells(np.zeros(self._near.shape, dtype=bool), in_disc.copy(),
                            self._origin.copy(), self.cell)
        ij, inside = cells.index(points)
        cells.empty[ij[inside, 0], ij[inside, 1]] = False
        cells.mask = (self._far - self._near >= self.sweep) & cells.empty
        start_disc = np.hypot(gx - self.start[0], gy - self.start[1]) <= self.min_range
        cells.never = cells.empty & np.isinf(self._near) & start_disc
        if cells.mask.any():
            labels, _ = ndimage.label(cells.mask, structure=np.ones((3, 3), dtype=bool))
            unswept = (cells.empty & ~cells.mask) | ~in_disc
            touching = ndimage.binary_dilation(unswept, structure=np.ones((3, 3), dtype=bool))
            cells.open = np.isin(labels, np.unique(labels[touching & cells.mask]))
        self._drop[in_disc & ~cells.empty] = 0.0  # a latched drop ends where ground is hit
        cells.latched = np.where(cells.empty, self._drop, 0.0)
        return cells

    def latched(self) -> np.ndarray:
        """Return the (H, 2) odom centres of the drop cells latched so far (``latch``)."""
        if self._origin is None:
            return np.zeros((0, 2))
        cells = np.argwhere(self._drop > 0.0)
        return (cells + self._origin + 0.5) * self.cell

    def latch(self, drops: HiddenDrops) -> None:
        """Keep the cells of ``drops`` (from :meth:`hidden`'s grid) until ground is hit there."""
        if self._origin is None or drops.drop.shape != self._drop.shape \
                or not np.array_equal(drops.origin, self._origin):
            return
        self._drop[drops.drop] = np.maximum(self._drop[drops.drop], drops.depth_m)
