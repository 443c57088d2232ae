"""Rolling 2.5-D height map of LiDAR points in the odom frame, what the terrain fitter reads.

Points are binned into square cells (``cell_size`` m). A scan sets, for every cell it hits, the
cell's height to the mean (or, with ``reduce='max'``, the maximum) z of that scan's points in
the cell, together with the scan's stamp: the latest observation of a cell replaces older data,
so the map follows a moving robot whose odometry drifts, and a scan stamped earlier than what a
cell holds does not overwrite it. The mean is the default because the 0.1 m cells are smaller
than a wheel and the Fourier fit smooths anyway; the max is the conservative choice where
vegetation or small obstacles should lift the surface.

Cells live in flat arrays sorted by an integer cell key, so inserting 100k points is a
``bincount`` (or a sort) plus a linear merge: no Python loop over points or cells.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

_OFFSET = 1 << 30  # ix + _OFFSET stays in [0, 2**31): the shifted key fits a signed int64
_MASK = (1 << 32) - 1
_LIMIT = 1 << 29  # |cell index| bound; points beyond it are skipped
_DENSE_CELLS = 1 << 20  # largest bounding box (cells) binned by bincount instead of a sort


def _xy(center: Sequence[float]) -> np.ndarray:
    """Return the x, y of a centre (extra components ignored) as a checked float array."""
    xy = np.asarray(center, dtype=float).reshape(-1)[:2]
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f'centre must have finite x and y, got {center!r}')
    return xy


class RollingMap:
    """Height per observed cell, in the odom frame, forgetting cells far from the robot."""

    def __init__(self, cell_size: float = 0.1, keep_radius: float = 12.0,
                 max_cells: int = 200_000, reduce: str = 'mean',
                 crop_margin: float = 2.0) -> None:
        """Cell edge, forgetting radius and crop margin in metres, a cell cap, the reduction.

        ``crop_margin`` is how far the robot may move between two :meth:`prune` calls without
        :meth:`add` having skipped points it should have kept.
        """
        if not np.isfinite(cell_size) or cell_size <= 0.0:
            raise ValueError(f'cell_size must be positive, got {cell_size!r}')
        if not np.isfinite(keep_radius) or keep_radius <= 0.0:
            raise ValueError(f'keep_radius must be positive, got {keep_radius!r}')
        if not np.isfinite(crop_margin) or crop_margin < 0.0:
            raise ValueError(f'crop_margin must be >= 0, got {crop_margin!r}')
        if max_cells < 1:
            raise ValueError(f'max_cells must be at least 1, got {max_cells!r}')
        if reduce not in ('mean', 'max'):
            raise ValueError(f"reduce must be 'mean' or 'max', got {reduce!r}")
        self.cell_size = float(cell_size)
        self.keep_radius = float(keep_radius)
        self.max_cells = int(max_cells)
        self.reduce = reduce
        self.crop_margin = float(crop_margin)
        self.clear()

    def __len__(self) -> int:
        """Return the number of cells held."""
        return int(self._keys.size)

    def clear(self) -> None:
        """Forget every cell and the last centre (e.g. when odometry is reset)."""
        self._keys = np.empty(0, dtype=np.int64)
        self._heights = np.empty(0)
        self._stamps = np.empty(0)
        self._center: np.ndarray | None = None

    def add(self, points_odom: np.ndarray, stamp: float) -> int:
        """Insert a scan already in the odom frame; return the number of cells it hit.

        Non-finite points (and absurd ones, beyond 2**29 cells) are skipped, and so, once
        :meth:`prune` has given a centre, are points farther than ``keep_radius +
        crop_margin`` from it: the next prune would drop them. When more than ``max_cells``
        cells would be held, the ones farthest from the last centre (the oldest, before any
        prune) go.
        """
        points = np.asarray(points_odom, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f'points must have shape (M, 3), got {points.shape}')
        if not np.isfinite(stamp):
            raise ValueError(f'stamp must be finite, got {stamp!r}')
        # Column by column: numpy's reductions and masks over an axis of length 2 or 3 are
        # several times slower than over whole columns.
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        if self._center is None:
            bound = _LIMIT * self.cell_size  # the comparisons are also False for NaN
            usable = (np.abs(x) < bound) & (np.abs(y) < bound)
        else:
            reach = self.keep_radius + self.crop_margin
            usable = (x - self._center[0]) ** 2 + (y - self._center[1]) ** 2 <= reach * reach
        usable &= np.isfinite(z)
        if not usable.all():
            x, y, z = x[usable], y[usable], z[usable]
        if z.size == 0:
            return 0
        # Offset before truncating: the sum is positive, so the cast floors, in one pass.
        inverse = 1.0 / self.cell_size
        ix = (x * inverse + _OFFSET).astype(np.int64)
        iy = (y * inverse + _OFFSET).astype(np.int64)
        keys, heights = self._bin(ix, iy, z)
        self._merge(keys, heights, float(stamp))
        if self._keys.size > self.max_cells:
            self._cap()
        return int(keys.size)

    def _bin(self, ix: np.ndarray, iy: np.ndarray,
             z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the sorted keys of the cells hit and each one's reduced height.

        Within a bounding box of at most ``_DENSE_CELLS`` cells (any cropped scan) the points
        are counted with ``bincount`` on the box's row-major index, whose order is the key
        order; a wider scan is sorted by key instead.
        """
        low_x, low_y = int(ix.min()), int(iy.min())
        span_x, span_y = int(ix.max()) - low_x + 1, int(iy.max()) - low_y + 1
        if span_x * span_y <= _DENSE_CELLS:
            flat = (ix - low_x) * span_y + (iy - low_y)
            size = span_x * span_y
            counts = np.bincount(flat, minlength=size)
            hit = np.flatnonzero(counts)
            if self.reduce == 'mean':
                heights = np.bincount(flat, weights=z, minlength=size)[hit] / counts[hit]
            else:
                dense = np.full(size, -np.inf)
                np.maximum.at(dense, flat, z)
                heights = dense[hit]
            keys = ((hit // span_y + low_x) << 32) | (hit % span_y + low_y)
            return keys, heights
        keys = (ix << 32) | iy
        order = np.argsort(keys)
        keys = keys[order]
        z = z[order]
        starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        if self.reduce == 'mean':
            heights = np.add.reduceat(z, starts) / np.diff(np.r_[starts, keys.size])
        else:
            heights = np.maximum.reduceat(z, starts)
        return keys[starts], heights

    def _merge(self, keys: np.ndarray, heights: np.ndarray, stamp: float) -> None:
        """Overwrite known cells that are not newer than ``stamp``; insert unknown ones."""
        at = np.searchsorted(self._keys, keys)
        known = at < self._keys.size
        known[known] = self._keys[at[known]] == keys[known]
        hit = at[known]
        fresh = self._stamps[hit] <= stamp
        self._heights[hit[fresh]] = heights[known][fresh]
        self._stamps[hit[fresh]] = stamp
        unknown = ~known
        count = int(np.count_nonzero(unknown))
        if count:
            # Both key lists are sorted, so each new cell lands at its search position shifted
            # by the new cells before it: a linear merge, no re-sort.
            slots = at[unknown] + np.arange(count)
            old = np.ones(self._keys.size + count, dtype=bool)
            old[slots] = False
            merged = []
            for held, new in ((self._keys, keys[unknown]), (self._heights, heights[unknown]),
                              (self._stamps, stamp)):
                out = np.empty(old.size, dtype=held.dtype)
                out[old] = held
                out[slots] = new
                merged.append(out)
            self._keys, self._heights, self._stamps = merged

    def _cap(self) -> None:
        """Keep the ``max_cells`` nearest (or, with no centre yet, newest) cells."""
        if self._center is None:
            badness = -self._stamps
        else:
            cx, cy = self._centres()
            badness = (cx - self._center[0]) ** 2 + (cy - self._center[1]) ** 2
        keep = np.sort(np.argpartition(badness, self.max_cells - 1)[:self.max_cells])
        self._select(keep)

    def _select(self, index: np.ndarray) -> None:
        """Keep only the cells at ``index`` (a sorted index array or a boolean mask)."""
        self._keys = self._keys[index]
        self._heights = self._heights[index]
        self._stamps = self._stamps[index]

    def _centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the odom x and y of every held cell's centre."""
        ix = (self._keys >> 32) - _OFFSET
        iy = (self._keys & _MASK) - _OFFSET
        return (ix + 0.5) * self.cell_size, (iy + 0.5) * self.cell_size

    def _in_disc(self, cx: np.ndarray, cy: np.ndarray, center: np.ndarray,
                 radius: float) -> np.ndarray:
        """Return the mask of cell centres (cx, cy) within ``radius`` of ``center``."""
        return (cx - center[0]) ** 2 + (cy - center[1]) ** 2 <= radius * radius

    def prune(self, center: Sequence[float]) -> int:
        """Forget cells farther than ``keep_radius`` from ``center`` (the robot's x, y).

        Returns the number of cells removed. The centre is kept: :meth:`add` crops scans
        around it and the memory cap keeps the cells nearest to it.
        """
        self._center = _xy(center)
        keep = self._in_disc(*self._centres(), self._center, self.keep_radius)
        removed = int(keep.size - np.count_nonzero(keep))
        if removed:
            self._select(keep)
        return removed

    def points(self, center: Sequence[float], radius: float) -> np.ndarray:
        """Return (M, 3) cell centres (x, y) with their heights inside the disc, in odom."""
        cx, cy = self._centres()
        inside = self._in_disc(cx, cy, _xy(center), radius)
        out = np.empty((int(np.count_nonzero(inside)), 3))
        out[:, 0] = cx[inside]
        out[:, 1] = cy[inside]
        out[:, 2] = self._heights[inside]
        return out

    def coverage(self, center: Sequence[float], radius: float) -> float:
        """Fraction (0..1) of the grid cells with centre inside the disc that are observed."""
        center = _xy(center)
        cx, cy = float(center[0]), float(center[1])
        lo_x = int(np.floor((cx - radius) / self.cell_size))
        lo_y = int(np.floor((cy - radius) / self.cell_size))
        hi_x = int(np.floor((cx + radius) / self.cell_size))
        hi_y = int(np.floor((cy + radius) / self.cell_size))
        gx = (np.arange(lo_x, hi_x + 1) + 0.5) * self.cell_size - cx
        gy = (np.arange(lo_y, hi_y + 1) + 0.5) * self.cell_size - cy
        total = int(np.count_nonzero(gx[None, :] ** 2 + gy[:, None] ** 2 <= radius * radius))
        if total == 0:
            return 0.0
        observed = np.count_nonzero(self._in_disc(*self._centres(), center, radius))
        return min(1.0, observed / total)

    def age(self, now: float) -> float:
        """Seconds since the newest stamp held; infinity for an empty map."""
        if self._stamps.size == 0:
            return float('inf')
        return float(now - self._stamps.max())
