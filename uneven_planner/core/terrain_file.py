"""Gridded terrain (a digital elevation model) and its ``.npz`` file format.

The format (DESIGN.md): ``heights`` a 2-D float array in metres, rows along y and columns
along x; ``resolution`` metres per cell; optional ``origin`` = (x, y) of cell [0, 0]'s centre,
by default so that the grid is centred on (0, 0). Pure NumPy, so the core, the simulator and
the command line share one reader with one set of user-facing error messages.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from typing import Union
import zipfile

import numpy as np
from uneven_planner.errors import UserError

PathLike = Union[str, os.PathLike]


class TerrainFileError(UserError, ValueError):
    """A terrain file or grid that cannot be used; ``str()`` is a one-line user message."""


@dataclass(frozen=True)
class TerrainGrid:
    """Regular height grid: ``heights[iy, ix]`` is the height at (xs[ix], ys[iy]).

    Attributes
    ----------
    heights
        (ny, nx) float64 heights in metres, rows along y, columns along x.
    resolution
        cell size in metres (the same along x and y).
    origin
        world (x, y) of cell [0, 0]'s centre.

    """

    heights: np.ndarray
    resolution: float
    origin: tuple[float, float]

    def __post_init__(self) -> None:
        """Normalise types and reject grids that cannot describe a terrain."""
        heights = np.array(self.heights, dtype=np.float64)
        if heights.ndim != 2:
            raise TerrainFileError(
                f'terrain heights must be a 2-D array, got {heights.ndim} dimension(s)')
        if heights.shape[0] < 2 or heights.shape[1] < 2:
            raise TerrainFileError(
                f'terrain heights must be at least 2x2 cells, got {heights.shape}')
        if not np.all(np.isfinite(heights)):
            raise TerrainFileError('terrain heights contain NaN or infinite values')
        try:
            resolution = float(self.resolution)
        except (TypeError, ValueError):
            raise TerrainFileError(
                f'terrain resolution must be a number, got {self.resolution!r}') from None
        if not np.isfinite(resolution) or resolution <= 0.0:
            raise TerrainFileError(
                f'terrain resolution must be a positive number, got {resolution!r}')
        try:
            origin = np.asarray(self.origin, dtype=np.float64)
        except (TypeError, ValueError):
            raise TerrainFileError(
                f'terrain origin must be two numbers (x, y), got {self.origin!r}') from None
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise TerrainFileError(
                f'terrain origin must be two finite numbers (x, y), got {origin.tolist()!r}')
        heights.setflags(write=False)
        object.__setattr__(self, 'heights', heights)
        object.__setattr__(self, 'resolution', resolution)
        object.__setattr__(self, 'origin', (float(origin[0]), float(origin[1])))

    @classmethod
    def centered(cls, heights: np.ndarray, resolution: float) -> 'TerrainGrid':
        """Grid whose cell centres span a box centred on (0, 0)."""
        shape = np.shape(heights)
        if len(shape) != 2:
            raise TerrainFileError(
                f'terrain heights must be a 2-D array, got {len(shape)} dimension(s)')
        ny, nx = shape
        try:
            res = float(resolution)
        except (TypeError, ValueError):
            raise TerrainFileError(
                f'terrain resolution must be a number, got {resolution!r}') from None
        return cls(heights, res, (-0.5 * (nx - 1) * res, -0.5 * (ny - 1) * res))

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx), the number of rows (along y) and columns (along x)."""
        return self.heights.shape

    @property
    def xs(self) -> np.ndarray:
        """Cell-centre x coordinates, shape (nx,)."""
        return self.origin[0] + self.resolution * np.arange(self.heights.shape[1])

    @property
    def ys(self) -> np.ndarray:
        """Cell-centre y coordinates, shape (ny,)."""
        return self.origin[1] + self.resolution * np.arange(self.heights.shape[0])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the cell centres: the region heights are defined on."""
        ny, nx = self.heights.shape
        x0, y0 = self.origin
        return (x0, x0 + (nx - 1) * self.resolution, y0, y0 + (ny - 1) * self.resolution)

    def contains(self, x, y, margin: float = 0.0) -> np.ndarray:
        """Whether each (x, y) lies at least ``margin`` metres inside the extent."""
        xmin, xmax, ymin, ymax = self.extent
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return ((x >= xmin + margin) & (x <= xmax - margin)
                & (y >= ymin + margin) & (y <= ymax - margin))

    def height_at(self, x, y) -> np.ndarray:
        """Bilinearly interpolated height at world (x, y); broadcasts like NumPy.

        Raises
        ------
        TerrainFileError
            if any point lies off the grid.

        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                   np.asarray(y, dtype=np.float64))
        inside = self.contains(x, y)
        if not np.all(inside):
            bad = np.flatnonzero(~inside.ravel())[0]
            xmin, xmax, ymin, ymax = self.extent
            raise TerrainFileError(
                f'point ({x.ravel()[bad]:.3f}, {y.ravel()[bad]:.3f}) lies off the terrain '
                f'(x {xmin:.3f}..{xmax:.3f}, y {ymin:.3f}..{ymax:.3f})')
        ny, nx = self.heights.shape
        u = (x - self.origin[0]) / self.resolution
        v = (y - self.origin[1]) / self.resolution
        ix = np.clip(np.floor(u).astype(np.int64), 0, nx - 2)
        iy = np.clip(np.floor(v).astype(np.int64), 0, ny - 2)
        fx = u - ix
        fy = v - iy
        h = self.heights
        return ((1 - fx) * (1 - fy) * h[iy, ix] + fx * (1 - fy) * h[iy, ix + 1]
                + (1 - fx) * fy * h[iy + 1, ix] + fx * fy * h[iy + 1, ix + 1])

    def points(self) -> np.ndarray:
        """Every grid point as (x, y, z) rows, shape (ny * nx, 3)."""
        gx, gy = np.meshgrid(self.xs, self.ys)
        return np.column_stack([gx.ravel(), gy.ravel(), self.heights.ravel()])

    def points_in_disc(self, center_xy, radius: float) -> np.ndarray:
        """Grid points (x, y, z) within ``radius`` of ``center_xy``: what a terrain fitter gets."""
        cx, cy = (float(c) for c in center_xy)
        xs, ys = self.xs, self.ys
        ix = np.flatnonzero(np.abs(xs - cx) <= radius)
        iy = np.flatnonzero(np.abs(ys - cy) <= radius)
        if ix.size == 0 or iy.size == 0:
            return np.zeros((0, 3))
        gx, gy = np.meshgrid(xs[ix], ys[iy])
        gz = self.heights[np.ix_(iy, ix)]
        keep = (gx - cx) ** 2 + (gy - cy) ** 2 <= radius ** 2
        return np.column_stack([gx[keep], gy[keep], gz[keep]])


def load_terrain(path: PathLike) -> TerrainGrid:
    """Read a terrain ``.npz`` file.

    Raises
    ------
    TerrainFileError
        with a one-line message naming the file, for any unusable file.

    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TerrainFileError(f'terrain file {name!r} does not exist')
    if not os.path.isfile(name):
        raise TerrainFileError(f'terrain file {name!r} is not a regular file')
    if not zipfile.is_zipfile(name):
        raise TerrainFileError(f'terrain file {name!r} is not an .npz (zip) archive')
    try:
        data = np.load(name, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise TerrainFileError(
                f'terrain file {name!r} is not an .npz archive (a single .npy array?)')
        with data:
            missing = [k for k in ('heights', 'resolution') if k not in data.files]
            if missing:
                raise TerrainFileError(
                    f'terrain file {name!r} lacks the key(s) {", ".join(missing)} '
                    f'(has: {", ".join(data.files) or "nothing"})')
            heights = np.asarray(data['heights'])
            resolution = np.asarray(data['resolution'])
            origin = np.asarray(data['origin']) if 'origin' in data.files else None
    except TerrainFileError:
        raise
    except Exception as exc:  # noqa: B902 - whatever breaks in parsing, the file is to blame
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TerrainFileError(f'terrain file {name!r} is not a readable .npz: {reason}') from None
    try:
        if not np.issubdtype(heights.dtype, np.number) or np.iscomplexobj(heights):
            raise TerrainFileError(f'heights must be real numbers, got dtype {heights.dtype}')
        if resolution.size != 1 or not np.issubdtype(resolution.dtype, np.number) \
                or np.iscomplexobj(resolution):
            raise TerrainFileError(
                f'resolution must be one real number, got {resolution.size} value(s) '
                f'of dtype {resolution.dtype}')
        if origin is None:
            return TerrainGrid.centered(heights, float(resolution.reshape(())))
        if not np.issubdtype(origin.dtype, np.number) or np.iscomplexobj(origin):
            raise TerrainFileError(f'origin must be two real numbers, got dtype {origin.dtype}')
        if origin.shape != (2,):
            raise TerrainFileError(
                f'origin must be two numbers (x, y), got shape {origin.shape}')
        return TerrainGrid(heights, float(resolution.reshape(())), tuple(origin.tolist()))
    except TerrainFileError as exc:
        raise TerrainFileError(f'terrain file {name!r}: {exc}') from None


def save_terrain(path: PathLike, grid: TerrainGrid, dtype=np.float64) -> None:
    """Write ``grid`` as a compressed terrain ``.npz`` (heights stored as ``dtype``)."""
    with open(path, 'wb') as stream:  # a file object: numpy would append '.npz' to a name
        np.savez_compressed(
            stream,
            heights=np.asarray(grid.heights, dtype=dtype),
            resolution=np.float64(grid.resolution),
            origin=np.asarray(grid.origin, dtype=np.float64),
        )
