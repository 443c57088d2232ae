"""The body-clearance gate: the chassis' underside clears the ground along a motion.

The ground under the underside is the higher of the terrain model (the fit the pose was
predicted on) and the highest map point of each ``cell`` m cell there: the fit smooths a
boulder or a pothole's far lip away, the map keeps it. Where the map has no point the model
alone counts. ``core.clearance`` holds the geometry.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from uneven_planner.core.clearance import body_clearance
from uneven_planner.core.terrain import FourierTerrain, height
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.gates import Status
from uneven_planner.nav.occlusion import grid_index

_BLOCK = 2048  # model heights are looked up in blocks of this many points


class GroundTops:
    """The highest of the (M, 3) map points in each ``cell`` m cell of the odom grid."""

    def __init__(self, points: np.ndarray, cell: float = 0.1) -> None:
        """Bin the points; an empty cloud gives a grid that knows no ground."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        self.cell = float(cell)
        if len(points) == 0:
            self.origin, self.tops = np.zeros(2, np.int64), np.full((0, 0), np.nan)
            return
        lo = np.floor(points[:, :2].min(axis=0) / self.cell).astype(np.int64)
        hi = np.floor(points[:, :2].max(axis=0) / self.cell).astype(np.int64)
        size = int((hi - lo).max()) + 1
        self.origin = lo
        self.tops = np.full((size, size), -np.inf)
        ij, _ = grid_index(points, self.cell, lo, size)
        np.maximum.at(self.tops, (ij[:, 0], ij[:, 1]), points[:, 2])
        self.tops[np.isneginf(self.tops)] = np.nan

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Return the highest map point of each (M, 2+) point's cell (NaN: none there)."""
        xy = np.asarray(xy, dtype=float)
        out = np.full(len(xy), np.nan)
        if self.tops.size == 0:
            return out
        ij, inside = grid_index(xy, self.cell, self.origin, self.tops.shape[0])
        out[inside] = self.tops[ij[inside, 0], ij[inside, 1]]
        return out


def model_heights(terrain: FourierTerrain, xy: np.ndarray) -> np.ndarray:
    """Return the terrain model's height at (M, 2) points.

    In blocks of ``_BLOCK`` points (the last one padded): one shape, so one compile, which
    the node's warm-up makes, whatever the plan's length; a new shape would compile on the
    planning thread and stall it.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = np.empty(len(xy))
    for start in range(0, len(xy), _BLOCK):
        block = np.zeros((_BLOCK, 2))
        part = xy[start:start + _BLOCK]
        block[:len(part)] = part
        out[start:start + len(part)] = np.asarray(
            height(terrain, block[:, 0], block[:, 1]))[:len(part)]
    return out


def check_body_clearance(terrain: FourierTerrain, tops: GroundTops, pos: np.ndarray,
                         yaw: np.ndarray, poses: Any, mask: np.ndarray, limit_m: float,
                         vehicle: Vehicle, what: str) -> Optional[Status]:
    """Return 'unsafe' where the underside comes within ``limit_m`` of the ground, or None.

    ``poses`` holds the predicted z, roll and pitch of base_link at the (N, 2) positions
    ``pos`` and headings ``yaw``; only the samples of ``mask`` are checked.
    """
    mask = np.asarray(mask, dtype=bool)
    if limit_m <= 0.0 or not mask.any():
        return None
    pos = np.asarray(pos, dtype=float)[mask]

    def ground(xy: np.ndarray) -> np.ndarray:
        return np.fmax(model_heights(terrain, xy), tops.at(xy))

    gap = body_clearance(pos[:, 0], pos[:, 1], np.asarray(yaw, dtype=float)[mask],
                         *(np.asarray(getattr(poses, k), dtype=float)[mask]
                           for k in ('z', 'roll', 'pitch')), ground, vehicle)
    worst = int(np.argmin(gap))
    if gap[worst] >= limit_m:
        return None
    x, y = pos[worst]
    return Status('unsafe', f'the chassis would clear the ground by {100 * gap[worst]:.0f} cm '
                  f'at ({x:.2f}, {y:.2f}) {what} (limit {100 * limit_m:g} cm): it would '
                  'strike or high-centre')
