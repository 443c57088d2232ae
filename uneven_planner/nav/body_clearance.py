"""The body-clearance gate: the chassis' underside clears the ground along a motion.

The ground under the underside is the terrain model, the fit the pose was predicted on, as
the planner tabulated it for the pose solver (``Planner.prepare``).
Not also the map's highest point per cell: a gate that took it stopped the robot on the
campaign's rocks and gully courses (2026-12-20, c7405d1: predicted clearances of -5 to 5 cm
where a85a853 had driven through with no chassis contact); the map's cells carry the LiDAR's
2 cm of range noise, and under the belly lie ~80 of them. What the fit smooths away (a
boulder, a pothole's far lip) the misfit check stops. ``core.clearance`` holds the geometry.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from uneven_planner.core.clearance import body_clearance
from uneven_planner.core.pose import surface_height, Terrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.gates import Status

_BLOCK = 2048  # model heights are looked up in blocks of this many points


def model_heights(terrain: Terrain, xy: np.ndarray) -> np.ndarray:
    """Return the terrain model's height at (M, 2) points.

    ``terrain`` is best the planner's tabulation of the fit (``Planner.prepare``): the grid
    the poses were predicted on, and a lookup ~28x faster than the series. In blocks of
    ``_BLOCK`` points (the last one padded): one shape, so one compile, which the node's
    warm-up makes, whatever the plan's length; a new shape would compile on the planning
    thread and stall it.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = np.empty(len(xy))
    for start in range(0, len(xy), _BLOCK):
        block = np.zeros((_BLOCK, 2))
        part = xy[start:start + _BLOCK]
        block[:len(part)] = part
        out[start:start + len(part)] = np.asarray(
            surface_height(terrain, block[:, 0], block[:, 1]))[:len(part)]
    return out


def check_body_clearance(terrain: Terrain, pos: np.ndarray, yaw: np.ndarray,
                         poses: Any, mask: np.ndarray, limit_m: float, vehicle: Vehicle,
                         what: str) -> Optional[Status]:
    """Return 'unsafe' where the underside comes within ``limit_m`` of the ground, or None.

    ``poses`` holds the predicted z, roll and pitch of base_link at the (N, 2) positions
    ``pos`` and headings ``yaw``; only the samples of ``mask`` are checked.
    """
    mask = np.asarray(mask, dtype=bool)
    if limit_m <= 0.0 or not mask.any():
        return None
    pos = np.asarray(pos, dtype=float)[mask]
    gap = body_clearance(pos[:, 0], pos[:, 1], np.asarray(yaw, dtype=float)[mask],
                         *(np.asarray(getattr(poses, k), dtype=float)[mask]
                           for k in ('z', 'roll', 'pitch')),
                         lambda xy: model_heights(terrain, xy), vehicle)
    worst = int(np.argmin(gap))
    if gap[worst] >= limit_m:
        return None
    x, y = pos[worst]
    return Status('unsafe', f'the chassis would clear the ground by {100 * gap[worst]:.0f} cm '
                  f'at ({x:.2f}, {y:.2f}) {what} (limit {100 * limit_m:g} cm): it would '
                  'strike or high-centre')
