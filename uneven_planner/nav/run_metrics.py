"""Figures of a closed-loop run from the simulator's ground-truth odometry (``sim`` report).

The executed tip-over margin uses the simulated base_link pose with contacts under the wheel
hubs (the vehicle's contact offsets) and the acceleration differentiated from the odometry
velocity, smoothed over ``accel_window_s``: the same force-angle measure the planner uses.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from uneven_planner.core.stability import tipover_angles
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.transforms import rotation_matrix


def planar_acceleration(t: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                        window_s: float = 0.5) -> np.ndarray:
    """(K, 3) world acceleration from velocity samples: a central difference over a window.

    Times are expected in order; where they are not (a restarted simulator's clock) the
    window's ends are still samples of the track, and a window that does not span forward in
    time gives zero.
    """
    t = np.asarray(t, dtype=float)
    acc = np.zeros((len(t), 3))
    if len(t) < 2:
        return acc
    half = window_s / 2.0
    lo = np.clip(np.searchsorted(t, t - half, side='left'), 0, len(t) - 1)
    hi = np.clip(np.searchsorted(t, t + half, side='right') - 1, 0, len(t) - 1)
    span = t[hi] - t[lo]
    ok = span > 1e-6
    acc[ok, 0] = (np.asarray(vx)[hi] - np.asarray(vx)[lo])[ok] / span[ok]
    acc[ok, 1] = (np.asarray(vy)[hi] - np.asarray(vy)[lo])[ok] / span[ok]
    return acc


def executed_tipover_deg(track: np.ndarray, vehicle: Optional[Vehicle] = None,
                         accel_window_s: float = 0.5) -> np.ndarray:
    """(K, 4) force-angle margins in degrees along an executed track.

    ``track`` is (K, 9): t, x, y, z, roll, pitch, yaw, vx, vy (world velocity).
    """
    vehicle = vehicle or Vehicle()
    track = np.asarray(track, dtype=float)
    if track.ndim != 2 or track.shape[1] != 9 or len(track) == 0:
        return np.zeros((0, 4))
    rot = np.stack([rotation_matrix(r, p, y) for r, p, y in track[:, 4:7]])
    origin = track[:, 1:4]
    contacts = origin[:, None, :] + np.einsum('kij,wj->kwi', rot, vehicle.contact_offsets())
    com = origin + rot @ np.asarray(vehicle.com)
    acc = planar_acceleration(track[:, 0], track[:, 7], track[:, 8], accel_window_s)
    theta = tipover_angles(contacts, com, acc, vehicle.mass)
    return np.degrees(np.asarray(theta))


def path_length(track: np.ndarray) -> float:
    """Planar length (m) of an executed track (K, 9+: t, x, y, ...)."""
    track = np.asarray(track, dtype=float)
    if track.ndim != 2 or len(track) < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(track[:, 1]), np.diff(track[:, 2]))))
