"""Body clearance: how far the chassis' underside stands above the ground at a pose.

The wheel-terrain model puts the four wheels on the ground and says nothing of the belly:
between the wheels a crest, a boulder or the far lip of a pothole can meet it first (the
Husky's floor is 0.136 m above level ground). The underside is the bottom face of the
chassis box (husky.urdf: 1.007 m x 0.571 m, 0.07 m past the wheels' leading edges at both
ends), sampled every ``UNDERSIDE_STEP`` m; its clearance at a pose is the least height of
those points above the ground beneath them. Pure NumPy.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from uneven_planner.core.vehicle import Vehicle

UNDERSIDE_STEP = 0.1  # m between the sampled points of the underside, along both axes


def underside_points(vehicle: Vehicle = Vehicle()) -> np.ndarray:
    """Return the (K, 3) sampled points of the chassis' bottom face, in base_link."""
    counts = [int(np.ceil(2.0 * half / UNDERSIDE_STEP)) + 1
              for half in (vehicle.chassis_half_length, vehicle.chassis_half_width)]
    u = np.linspace(-vehicle.chassis_half_length, vehicle.chassis_half_length, counts[0])
    v = np.linspace(-vehicle.chassis_half_width, vehicle.chassis_half_width, counts[1])
    uu, vv = np.meshgrid(u, v, indexing='ij')
    return np.column_stack([uu.ravel(), vv.ravel(), np.full(uu.size, -vehicle.chassis_floor)])


def underside_world(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, z: np.ndarray,
                    roll: np.ndarray, pitch: np.ndarray,
                    vehicle: Vehicle = Vehicle()) -> np.ndarray:
    """Return the (N, K, 3) world points of the underside at N base_link poses.

    The rotation is R = Rz(yaw) Ry(pitch) Rx(roll), as everywhere in the package.
    """
    yaw, roll, pitch = (np.asarray(a, dtype=float).reshape(-1) for a in (yaw, roll, pitch))
    cy, sy, cr, sr, cp, sp = (np.cos(yaw), np.sin(yaw), np.cos(roll), np.sin(roll),
                              np.cos(pitch), np.sin(pitch))
    rot = np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=-1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], axis=-1),
        np.stack([-sp, cp * sr, cp * cr], axis=-1)], axis=-2)  # (N, 3, 3)
    origin = np.column_stack([np.asarray(a, dtype=float).reshape(-1) for a in (x, y, z)])
    return origin[:, None, :] + np.einsum('nij,kj->nki', rot, underside_points(vehicle))


def body_clearance(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, z: np.ndarray,
                   roll: np.ndarray, pitch: np.ndarray,
                   ground: Callable[[np.ndarray], np.ndarray],
                   vehicle: Vehicle = Vehicle()) -> np.ndarray:
    """Return the (N,) least height of the underside above ``ground`` at each pose, m.

    ``ground`` maps (M, 2) world x, y to (M,) ground heights. Negative: the chassis would
    stand in the ground (the simulator reports such a pose as a chassis strike).
    """
    points = underside_world(x, y, yaw, z, roll, pitch, vehicle)
    n, k, _ = points.shape
    heights = np.asarray(ground(points[..., :2].reshape(-1, 2)), dtype=float).reshape(n, k)
    return (points[..., 2] - heights).min(axis=1)
