"""The robot's terrain patch: the terrain model fitted around a centre, and who may use it.

As on the robot, the model is fitted over the 7 m radius disc around a centre (the robot's
position) and trusted inside it only; a query outside the patch is a user error, not a guess.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from uneven_planner.core.terrain import FourierTerrain, PATCH_RADIUS
from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL, fit_terrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.errors import UserError


def footprint_reach(vehicle: Vehicle) -> float:
    """Distance from base_link to the farthest wheel edge (m): the patch margin a pose needs."""
    return float(np.hypot(vehicle.half_length + vehicle.wheel_radius, vehicle.half_width))


def fit_patch(grid: TerrainGrid, center: tuple[float, float], radius: float = PATCH_RADIUS,
              num_frequencies: Optional[int] = None,
              model: str = DEFAULT_TERRAIN_MODEL) -> FourierTerrain:
    """Fit the terrain model to the grid's points in the disc of ``radius`` around ``center``.

    ``num_frequencies`` None: the model's N (``terrain_fit.MODEL_FREQUENCIES``).
    """
    cx, cy = (float(c) for c in center)
    if not bool(grid.contains(cx, cy)):
        xmin, xmax, ymin, ymax = grid.extent
        raise UserError(f'patch centre ({cx:.2f}, {cy:.2f}) is off the terrain '
                        f'(x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f})')
    return fit_points(grid.points_in_disc((cx, cy), radius), (cx, cy), radius,
                      num_frequencies, model)


def fit_points(points: np.ndarray, center: tuple[float, float], radius: float = PATCH_RADIUS,
               num_frequencies: Optional[int] = None,
               model: str = DEFAULT_TERRAIN_MODEL) -> FourierTerrain:
    """Fit the terrain model ``model`` to (M, 3) points; a UserError if it cannot be fitted."""
    cx, cy = (float(c) for c in center)
    try:
        return fit_terrain(points, (cx, cy), radius=radius, model=model,
                           num_frequencies=num_frequencies)
    except ValueError as exc:
        raise UserError(
            f'cannot fit the terrain patch around ({cx:.2f}, {cy:.2f}): {exc}') from None


def require_in_patch(xy: np.ndarray, center: tuple[float, float], radius: float,
                     grid: TerrainGrid, what: str, reach: float = 0.0) -> None:
    """Raise UserError naming the first point of ``xy`` (M, 2) off the grid or the patch.

    ``reach`` is how far the vehicle extends around the point (its wheels must stand on the
    modelled terrain too).
    """
    pts = np.atleast_2d(np.asarray(xy, dtype=float))
    dist = np.hypot(pts[:, 0] - center[0], pts[:, 1] - center[1])
    on_grid = grid.contains(pts[:, 0], pts[:, 1], margin=reach)
    for i in range(len(pts)):
        x, y = pts[i]
        if not on_grid[i]:
            raise UserError(f'{what} {i + 1} at ({x:.2f}, {y:.2f}) is off the terrain '
                            f'(the vehicle needs {reach:.2f} m around it)')
        if dist[i] + reach > radius:
            raise UserError(f'{what} {i + 1} at ({x:.2f}, {y:.2f}) is {dist[i]:.2f} m from the '
                            f'patch centre ({center[0]:.2f}, {center[1]:.2f}); the terrain model '
                            f'covers {radius:g} m, the vehicle reaching {reach:.2f} m around it')
