"""2.5-D traversability costmap of the rolling height map, as a grid_map / Nav2 user sets it up.

The rolling map's cells (:class:`uneven_planner.nav.local_map.RollingMap`) inside a square
window around the robot are rasterised onto the map's own cell grid (unobserved cells NaN).
Per cell, as grid_map's traversability filters do:

- slope: the angle of a least-squares plane through the known cells of a window about the
  wheel base (``plane_window`` m);
- step: the largest height difference (max - min) in a window about a wheel's contact
  (``step_window`` m);
- roughness: the standard deviation of the plane fit's residuals.

A cell is lethal when any of the three reaches its threshold; below that its cost in [0, 1) is
the weighted mean of the three fractions of their thresholds. Lethal cells are inflated as by
Nav2's inflation layer: lethal within ``inscribed_radius`` of a lethal cell, then a cost
``exp(-cost_scaling * (d - inscribed_radius))`` out to ``inflation_radius``. A cell whose
windows hold too few known cells (``min_known_fraction``) is unknown: NaN cost.
Pure numpy / scipy, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np
from scipy import ndimage

LETHAL = 1.0  # cost of a lethal cell; traversable cells cost [0, 1)


@dataclass(frozen=True)
class CostmapConfig:
    """Thresholds, weights, windows and inflation of the traversability costmap."""

    max_slope_deg: float = 20.0
    max_step_m: float = 0.10
    max_roughness_m: float = 0.05
    weight_slope: float = 0.5
    weight_step: float = 0.3
    weight_roughness: float = 0.2
    plane_window: float = 0.5
    step_window: float = 0.3
    min_known_fraction: float = 0.5
    inscribed_radius: float = 0.35
    inflation_radius: float = 0.7
    cost_scaling: float = 3.0

    def __post_init__(self) -> None:
        """Reject thresholds, windows and radii that make no sense."""
        positive = ('max_slope_deg', 'max_step_m', 'max_roughness_m', 'plane_window',
                    'step_window', 'cost_scaling')
        for name in positive:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        weights = (self.weight_slope, self.weight_step, self.weight_roughness)
        if min(weights) < 0.0 or sum(weights) <= 0.0:
            raise ValueError('the cost weights must be >= 0 with a positive sum')
        if not 0.0 < self.min_known_fraction <= 1.0:
            raise ValueError('min_known_fraction must lie in (0, 1]')
        if not 0.0 <= self.inscribed_radius <= self.inflation_radius:
            raise ValueError('need 0 <= inscribed_radius <= inflation_radius')


@dataclass(frozen=True)
class Grid:
    """Heights on a square window of cells; NaN where nothing was observed.

    Attributes
    ----------
    heights
        (n, n) metres, rows along y, columns along x.
    origin
        (x, y) of cell [0, 0]'s centre in odom.
    cell
        edge of a cell, m.

    """

    heights: np.ndarray
    origin: tuple[float, float]
    cell: float

    def index(self, x: float, y: float) -> tuple[int, int]:
        """Return the (row, column) of the cell holding odom (x, y) (may lie outside)."""
        return (int(math.floor((y - self.origin[1]) / self.cell + 0.5)),
                int(math.floor((x - self.origin[0]) / self.cell + 0.5)))

    def centre(self, row: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the odom x, y of cell centres."""
        return (self.origin[0] + np.asarray(col) * self.cell,
                self.origin[1] + np.asarray(row) * self.cell)

    def inside(self, row: int, col: int) -> bool:
        """Tell whether (row, column) is a cell of the grid."""
        n_rows, n_cols = self.heights.shape
        return 0 <= row < n_rows and 0 <= col < n_cols


@dataclass(frozen=True)
class Costmap:
    """The traversability layers of a :class:`Grid` and the inflated cost."""

    grid: Grid
    slope_deg: np.ndarray
    step_m: np.ndarray
    roughness_m: np.ndarray
    lethal: np.ndarray  # raw lethal cells (before inflation)
    cost: np.ndarray  # [0, 1) traversable, LETHAL lethal or inscribed, NaN unknown

    @property
    def known(self) -> np.ndarray:
        """Mask of cells with a cost estimate."""
        return np.isfinite(self.cost)

    def cost_at(self, x: float, y: float) -> float:
        """Return the cost at odom (x, y); NaN unknown or outside the grid."""
        row, col = self.grid.index(x, y)
        return float(self.cost[row, col]) if self.grid.inside(row, col) else math.nan


def rasterize(points: np.ndarray, center: Sequence[float], half_size: float,
              cell: float) -> Grid:
    """Put (M, 3) map cell centres with heights into a square window around ``center``.

    The grid's cells are the rolling map's cells (``cell`` is its ``cell_size``), so each map
    cell lands in exactly one grid cell.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n = 2 * int(math.ceil(half_size / cell)) + 1
    c_ix = math.floor(float(center[0]) / cell)
    c_iy = math.floor(float(center[1]) / cell)
    low_x, low_y = c_ix - n // 2, c_iy - n // 2
    heights = np.full((n, n), np.nan)
    col = np.floor(points[:, 0] / cell).astype(np.int64) - low_x
    row = np.floor(points[:, 1] / cell).astype(np.int64) - low_y
    keep = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    heights[row[keep], col[keep]] = points[keep, 2]
    return Grid(heights, ((low_x + 0.5) * cell, (low_y + 0.5) * cell), float(cell))


def _odd_cells(window: float, cell: float) -> int:
    """Return the odd number of cells closest to a window width (at least 3)."""
    k = int(round(window / cell))
    return max(3, k + 1 - k % 2)


def _plane_fit(heights: np.ndarray, cell: float, k: int, min_fraction: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return (slope rad, residual std m) of a plane through each k x k window's known cells.

    The window sums of the normal equations (w, w dx, w dy, ...: separable kernels) come from
    1-D correlations, and each cell's 3 x 3 system is solved in closed form (Cramer), so
    there is no loop over cells. Windows with less than ``min_fraction`` of their cells on
    the grid known, or whose known cells lie on a line, give NaN.
    """
    known = np.isfinite(heights)
    w = known.astype(float)
    z = np.where(known, heights - (np.nanmean(heights) if known.any() else 0.0), 0.0)
    half = k // 2
    ones = np.ones(k)
    offsets = np.arange(-half, half + 1, dtype=float)

    def window_sum(values: np.ndarray, along_y: np.ndarray, along_x: np.ndarray) -> np.ndarray:
        rows = ndimage.correlate1d(values, along_y, axis=0, mode='constant', cval=0.0)
        return ndimage.correlate1d(rows, along_x, axis=1, mode='constant', cval=0.0)

    n = window_sum(w, ones, ones)
    sx, sy = window_sum(w, ones, offsets), window_sum(w, offsets, ones)
    sxx, syy = window_sum(w, ones, offsets ** 2), window_sum(w, offsets ** 2, ones)
    sxy = window_sum(w, offsets, offsets)
    b0, bx, by = window_sum(z, ones, ones), window_sum(z, ones, offsets), \
        window_sum(z, offsets, ones)
    szz = window_sum(z * z, ones, ones)
    c00, c01, c02 = sxx * syy - sxy * sxy, sxy * sy - sx * syy, sx * sxy - sxx * sy
    c11, c12, c22 = n * syy - sy * sy, sx * sy - n * sxy, n * sxx - sx * sx
    det = n * c00 + sx * c01 + sy * c02
    on_grid = window_sum(np.ones_like(w), ones, ones)
    valid = (n >= min_fraction * on_grid - 1e-6) & (det > 1e-6 * np.maximum(n, 1.0) ** 3)
    det = np.where(valid, det, 1.0)
    a = (c00 * b0 + c01 * bx + c02 * by) / det
    gx = (c01 * b0 + c11 * bx + c12 * by) / det
    gy = (c02 * b0 + c12 * bx + c22 * by) / det
    slope = np.arctan(np.hypot(gx, gy) / cell)  # gx, gy: rise per cell
    sse = np.maximum(szz - (a * b0 + gx * bx + gy * by), 0.0)
    rough = np.sqrt(sse / np.maximum(n, 1.0))
    return np.where(valid, slope, np.nan), np.where(valid, rough, np.nan)


def traversability(grid: Grid, config: CostmapConfig = CostmapConfig()) -> Costmap:
    """Return slope, step, roughness, lethal cells and the inflated cost of a height grid."""
    cell = grid.cell
    heights = grid.heights
    known = np.isfinite(heights)
    k_plane = _odd_cells(config.plane_window, cell)
    slope, rough = _plane_fit(heights, cell, k_plane, config.min_known_fraction)
    k_step = _odd_cells(config.step_window, cell)
    high = ndimage.maximum_filter(np.where(known, heights, -np.inf), size=k_step,
                                  mode='constant', cval=-np.inf)
    low = ndimage.minimum_filter(np.where(known, heights, np.inf), size=k_step,
                                 mode='constant', cval=np.inf)
    count = ndimage.uniform_filter(known.astype(float), size=k_step, mode='constant')
    on_grid = ndimage.uniform_filter(np.ones(known.shape), size=k_step, mode='constant')
    step = np.where(count >= config.min_known_fraction * on_grid - 1e-6, high - low, np.nan)
    slope_deg = np.degrees(slope)
    fractions = (slope_deg / config.max_slope_deg, step / config.max_step_m,
                 rough / config.max_roughness_m)
    weights = (config.weight_slope, config.weight_step, config.weight_roughness)
    estimated = np.isfinite(slope_deg) & np.isfinite(step)
    filled = [np.where(estimated, f, 0.0) for f in fractions]
    lethal = estimated & ((filled[0] >= 1.0) | (filled[1] >= 1.0) | (filled[2] >= 1.0))
    cost = sum(w * np.minimum(f, 1.0) for w, f in zip(weights, filled)) / sum(weights)
    cost = np.minimum(cost, np.nextafter(LETHAL, 0.0))
    cost = np.where(estimated, cost, np.nan)
    cost[lethal] = LETHAL
    cost = _inflate(cost, lethal, cell, config)
    return Costmap(grid, slope_deg, step, rough, lethal, cost)


def _inflate(cost: np.ndarray, lethal: np.ndarray, cell: float,
             config: CostmapConfig) -> np.ndarray:
    """Raise the cost around lethal cells as Nav2's inflation layer does (unknown stays)."""
    if not lethal.any():
        return cost
    distance = ndimage.distance_transform_edt(~lethal, sampling=cell)
    inflated = np.where(distance <= config.inflation_radius,
                        np.exp(-config.cost_scaling
                               * np.maximum(distance - config.inscribed_radius, 0.0)), 0.0)
    inflated = np.minimum(inflated, np.nextafter(LETHAL, 0.0))
    out = np.where(np.isfinite(cost), np.maximum(cost, inflated), cost)
    out[distance <= config.inscribed_radius] = LETHAL
    return out


def downsample(costmap: Costmap, factor: int) -> tuple[np.ndarray, Grid]:
    """Return the cost on blocks of ``factor`` x ``factor`` cells and the coarse grid.

    A block costs its worst known cell (any lethal cell makes it lethal), NaN with none; the
    coarse grid's heights are the blocks' mean known heights.
    """
    if factor == 1:
        return costmap.cost, costmap.grid
    n_rows, n_cols = costmap.cost.shape
    rows, cols = n_rows // factor, n_cols // factor
    blocks = costmap.cost[:rows * factor, :cols * factor].reshape(rows, factor, cols, factor)
    known = np.isfinite(blocks).any(axis=(1, 3))
    worst = np.max(np.where(np.isfinite(blocks), blocks, -np.inf), axis=(1, 3))
    cost = np.where(known, worst, np.nan)
    g = costmap.grid
    heights = g.heights[:rows * factor, :cols * factor].reshape(rows, factor, cols, factor)
    count = np.isfinite(heights).sum(axis=(1, 3))
    total = np.where(np.isfinite(heights), heights, 0.0).sum(axis=(1, 3))
    mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    shift = 0.5 * (factor - 1) * g.cell
    return cost, Grid(mean, (g.origin[0] + shift, g.origin[1] + shift), g.cell * factor)
