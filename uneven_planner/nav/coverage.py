"""Which parts of the terrain patch the LiDAR has observed, on coarse cells.

A 16-channel LiDAR leaves rings of returns, so the rolling map's 0.1 m cells are mostly empty
even where the ground is well observed; coverage is therefore measured on coarse cells
(``coverage_cell``, 0.5 m): the patch must be ``min_patch_coverage`` covered, the disc of
``goal_check_radius`` around a local goal ``min_goal_coverage``.

The same cells hold the terrain model's misfit (``add_misfit``): the largest distance between
an observed point and the surface the planner plans on (``nav.terrain_patch.measure_fit``).
Where a fit cannot follow a steep wall or a step, its margins and residuals are those of a
gentler slope; where the misfit is large the model is not to be trusted, whatever it says.
``model_residual`` is the height above the Fourier series alone, the hidden drops' evidence.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from scipy import ndimage

from uneven_planner.core.terrain import FourierTerrain, series_height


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
        self._misfit = np.zeros((size, size))
        self.patch_fraction = self.fraction(self.center, radius)

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the cell indices of (M, 2+) points and whether each lies in the grid."""
        ij = np.floor((np.asarray(xy)[:, :2] - self.center) / self.cell).astype(np.int64)
        ij += self._n
        return ij, np.all((ij >= 0) & (ij < self._occupied.shape[0]), axis=1)

    def observed_at(self, xy: np.ndarray) -> np.ndarray:
        """Tell, for each of the (M, 2+) points, whether its cell holds map points."""
        ij, inside = self._cells(xy)
        out = np.zeros(len(ij), dtype=bool)
        out[inside] = self._occupied[ij[inside, 0], ij[inside, 1]]
        return out

    def add_misfit(self, points: np.ndarray, misfit: np.ndarray) -> None:
        """Keep, per cell, the largest misfit (m) of the (M, 2+) points in it."""
        ij, inside = self._cells(points)
        np.maximum.at(self._misfit, (ij[inside, 0], ij[inside, 1]),
                      np.asarray(misfit, dtype=float)[inside])

    def misfit_map(self, radius: float) -> np.ndarray:
        """Return, for every cell, the largest misfit of the cells within ``radius``."""
        span = int(math.ceil(radius / self.cell))
        offsets = np.arange(-span, span + 1)
        disc = offsets[:, None] ** 2 + offsets[None, :] ** 2 <= (radius / self.cell) ** 2
        return ndimage.maximum_filter(self._misfit, footprint=disc, mode='constant', cval=0.0)

    def misfit_at(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Return the largest misfit within ``radius`` of each of the (M, 2) points (m)."""
        ij, inside = self._cells(xy)
        out = np.zeros(len(ij))
        out[inside] = self.misfit_map(radius)[ij[inside, 0], ij[inside, 1]]
        return out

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


def model_residual(terrain: FourierTerrain, points: np.ndarray) -> np.ndarray:
    """Return z - f(x, y) of (M, 3) points against a fitted FourierTerrain's series.

    Negative where the observed ground lies below the model. Jitted (``series_height``): one
    compile per M, so callers pass a fixed count.
    """
    points = np.asarray(points, dtype=float)
    series = dataclasses.replace(terrain, residual=None)
    return points[:, 2] - np.asarray(series_height(series, points[:, 0], points[:, 1]))
