"""Rolling 2.5-D height map of LiDAR points in the odom frame, what the terrain fitter reads.

Points are binned into square cells (``cell_size`` m). A scan sets, for every cell it hits, the
cell's height to the mean (or, with ``reduce='max'``, the maximum) z of that scan's points in
the cell, together with the scan's stamp: the latest observation of a cell replaces older data,
so the map follows a moving robot whose odometry drifts, and a scan stamped earlier than what a
cell holds does not overwrite it. The mean is the default because the 0.1 m cells are smaller
than a wheel and the Fourier fit smooths anyway; the max is the conservative choice where
vegetation or small obstacles should lift the surface.

Cells live in flat arrays sorted by an integer cell key, so inserting 100k points is a sort
plus a merge: no Python loop over points or cells.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

_OFFSET = 1 << 30  # ix + _OFFSET stays in [0, 2**31): the shifted key fits a signed int64
_MASK = (1 << 32) - 1
_LIMIT = 1 << 29  # |cell index| bound; points beyond it are skipped


class RollingMap:
    """Height per observed cell, in the odom frame, forgetting cells far from the robot."""

    def __init__(self, cell_size: float = 0.1, keep_radius: float = 12.0,
                 max_cells: int = 200_000, reduce: str = 'mean') -> None:
        """Cell edge and forgetting radius in metres, a cell cap, and the height reduction."""
        if not np.isfinite(cell_size) or cell_size <= 0.0:
            raise ValueError(f'cell_size must be positive, got {cell_size!r}')
        if not np.isfinite(keep_radius) or keep_radius <= 0.0:
            raise ValueError(f'keep_radius must be positive, got {keep_radius!r}')
        if max_cells < 1:
            raise ValueError(f'max_cells must be at least 1, got {max_cells!r}')
        if reduce not in ('mean', 'max'):
            raise ValueError(f"reduce must be 'mean' or 'max', got {reduce!r}")
        self.cell_size = float(cell_size)
        self.keep_radius = float(keep_radius)
        self.max_cells = int(max_cells)
        self.reduce = reduce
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

        Non-finite points (and absurd ones, beyond 2**29 cells) are skipped. When more than
        ``max_cells`` cells would be held, the ones farthest from the last :meth:`prune`
        centre (the oldest, before any prune) go.
        """
        points = np.asarray(points_odom, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f'points must have shape (M, 3), got {points.shape}')
        if not np.isfinite(stamp):
            raise ValueError(f'stamp must be finite, got {stamp!r}')
        bound = _LIMIT * self.cell_size  # the comparison is also False for NaN
        usable = ((np.abs(points[:, 0]) < bound) & (np.abs(points[:, 1]) < bound)
                  & np.isfinite(points[:, 2]))
        if not usable.all():
            points = points[usable]
        if points.shape[0] == 0:
            return 0
        # Offset before truncating: the sum is positive, so the cast floors, in one pass.
        cells = (points[:, :2] * (1.0 / self.cell_size) + _OFFSET).astype(np.int64)
        keys = (cells[:, 0] << 32) | cells[:, 1]
        order = np.argsort(keys)
        keys = keys[order]
        z = points[order, 2]
        starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        new_keys = keys[starts]
        if self.reduce == 'mean':
            new_heights = np.add.reduceat(z, starts) / np.diff(np.r_[starts, keys.size])
        else:
            new_heights = np.maximum.reduceat(z, starts)
        self._merge(new_keys, new_heights, float(stamp))
        if self._keys.size > self.max_cells:
            self._cap()
        return int(new_keys.size)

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
            badness = np.sum((self._centres() - self._center) ** 2, axis=1)
        keep = np.sort(np.argpartition(badness, self.max_cells - 1)[:self.max_cells])
        self._select(keep)

    def _select(self, index: np.ndarray) -> None:
        """Keep only the cells at ``index`` (a sorted index array or a boolean mask)."""
        self._keys = self._keys[index]
        self._heights = self._heights[index]
        self._stamps = self._stamps[index]

    def _centres(self) -> np.ndarray:
        """Return the (N, 2) odom x, y of every held cell's centre."""
        ix = (self._keys >> 32) - _OFFSET
        iy = (self._keys & _MASK) - _OFFSET
        return (np.stack([ix, iy], axis=1) + 0.5) * self.cell_size

    def _in_disc(self, center: Sequence[float], radius: float) -> np.ndarray:
        """Boolean mask of the held cells whose centre lies within ``radius`` of ``center``."""
        offset = self._centres() - np.asarray(center, dtype=float)[:2]
        return np.einsum('ij,ij->i', offset, offset) <= radius * radius

    def prune(self, center: Sequence[float]) -> int:
        """Forget cells farther than ``keep_radius`` from ``center`` (the robot's x, y).

        Returns the number of cells removed; the centre is also kept for the memory cap.
        """
        self._center = np.asarray(center, dtype=float)[:2].copy()
        keep = self._in_disc(self._center, self.keep_radius)
        removed = int(keep.size - np.count_nonzero(keep))
        if removed:
            self._select(keep)
        return removed

    def points(self, center: Sequence[float], radius: float) -> np.ndarray:
        """Return (M, 3) cell centres (x, y) with their heights inside the disc, in odom."""
        inside = self._in_disc(center, radius)
        out = np.empty((int(np.count_nonzero(inside)), 3))
        out[:, :2] = self._centres()[inside]
        out[:, 2] = self._heights[inside]
        return out

    def coverage(self, center: Sequence[float], radius: float) -> float:
        """Fraction (0..1) of the grid cells with centre inside the disc that are observed."""
        cx, cy = (float(c) for c in np.asarray(center, dtype=float)[:2])
        lo_x = int(np.floor((cx - radius) / self.cell_size))
        lo_y = int(np.floor((cy - radius) / self.cell_size))
        hi_x = int(np.floor((cx + radius) / self.cell_size))
        hi_y = int(np.floor((cy + radius) / self.cell_size))
        gx = (np.arange(lo_x, hi_x + 1) + 0.5) * self.cell_size - cx
        gy = (np.arange(lo_y, hi_y + 1) + 0.5) * self.cell_size - cy
        total = int(np.count_nonzero(gx[None, :] ** 2 + gy[:, None] ** 2 <= radius * radius))
        if total == 0:
            return 0.0
        return min(1.0, np.count_nonzero(self._in_disc((cx, cy), radius)) / total)

    def age(self, now: float) -> float:
        """Seconds since the newest stamp held; infinity for an empty map."""
        if self._stamps.size == 0:
            return float('inf')
        return float(now - self._stamps.max())
