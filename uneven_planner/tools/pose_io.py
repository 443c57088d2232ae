"""``predict-pose``: planar poses from a CSV file in, predicted 6-DoF poses out (JSON-ready)."""

from __future__ import annotations

import csv
import math
from typing import Optional

import numpy as np

from uneven_planner.core import pose as pose_model
from uneven_planner.core.patch import fit_patch, footprint_reach, require_in_patch
from uneven_planner.core.terrain import PATCH_RADIUS
from uneven_planner.core.terrain_file import load_terrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.errors import UserError

COLUMNS = ('x', 'y', 'yaw')


def read_poses_csv(path: str) -> np.ndarray:
    """Read an (M, 3) array of x, y, yaw (m, m, rad) from a CSV file with header ``x,y,yaw``."""
    try:
        with open(path, newline='', encoding='utf-8') as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise UserError(f'poses file not found: {path}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f'cannot read poses file {path}: {exc}') from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if not rows:
        raise UserError(f'poses file {path} is empty; expected a header x,y,yaw')
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise UserError(f'poses file {path} lacks column(s) {",".join(missing)}; '
                        f'its header is {",".join(header)!r}, expected x,y,yaw')
    index = [header.index(c) for c in COLUMNS]
    values = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            value = [float(row[i]) for i in index]
        except (IndexError, ValueError):
            raise UserError(f'{path} line {line}: expected numbers in x,y,yaw, '
                            f'got {",".join(row)!r}') from None
        if not all(math.isfinite(v) for v in value):
            raise UserError(f'{path} line {line}: x, y, yaw must be finite, got {value}')
        values.append(value)
    if not values:
        raise UserError(f'poses file {path} has a header but no poses')
    return np.asarray(values, dtype=np.float64)


def predict_pose_file(terrain_path: str, poses_path: str,
                      center: Optional[tuple[float, float]] = None,
                      model: str = pose_model.DEFAULT_MODEL,
                      vehicle: Optional[Vehicle] = None) -> dict:
    """Predict z, roll, pitch, residual for every pose of the CSV, in input order."""
    vehicle = vehicle or Vehicle()
    grid = load_terrain(terrain_path)
    poses = read_poses_csv(poses_path)
    if center is None:
        center = (float(poses[:, 0].mean()), float(poses[:, 1].mean()))
    require_in_patch(poses[:, :2], center, PATCH_RADIUS, grid, 'pose',
                     reach=footprint_reach(vehicle))
    terrain = fit_patch(grid, center)
    result = pose_model.predict_poses(terrain, vehicle, poses[:, 0], poses[:, 1], poses[:, 2],
                                      model=model)
    z, roll, pitch, residual = (np.asarray(v, dtype=float) for v in (
        result.z, result.roll, result.pitch, result.residual))
    return {
        'terrain': str(terrain_path),
        'center': [float(center[0]), float(center[1])],
        'patch_radius_m': PATCH_RADIUS,
        'model': model,
        'poses': [
            {'x': float(p[0]), 'y': float(p[1]), 'yaw': float(p[2]), 'z': float(z[i]),
             'roll': float(roll[i]), 'pitch': float(pitch[i]), 'residual': float(residual[i])}
            for i, p in enumerate(poses)
        ],
    }
