"""Odometry by stamp, sensor points into odom, and the ground under the robot's footprint."""

from __future__ import annotations

from collections import deque
from typing import Any, Optional, Protocol

import numpy as np

from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.transforms import Extrinsics

HISTORY = 400  # odometry states kept for sensor-to-odom transforms (8 s at 50 Hz)


class OdomLike(Protocol):
    """What ``on_odom`` reads: the base pose in odom and its planar velocity (OdomState)."""

    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float
    vx: float
    vy: float


class PoseHistory:
    """Recent odometry states by stamp, for the base pose at a cloud's stamp."""

    def __init__(self, size: int = HISTORY) -> None:
        """Keep the last ``size`` states."""
        self._stamps: deque[float] = deque(maxlen=size)
        self._states: deque[Any] = deque(maxlen=size)

    def add(self, state: OdomLike, stamp: float) -> None:
        """Record a state; one stamped before the newest clears the history (a clock reset)."""
        if self._stamps and stamp < self._stamps[-1]:
            self._stamps.clear()
            self._states.clear()
        self._stamps.append(float(stamp))
        self._states.append(state)

    def latest(self) -> Optional[OdomLike]:
        """Return the newest state, or None."""
        return self._states[-1] if self._states else None

    def nearest(self, stamp: float, max_gap: float) -> Optional[OdomLike]:
        """Return the state nearest in time to ``stamp`` if within ``max_gap`` s, else None."""
        if not self._stamps:
            return None
        stamps = np.fromiter(self._stamps, dtype=float, count=len(self._stamps))
        index = int(np.argmin(np.abs(stamps - stamp)))
        if abs(stamps[index] - stamp) > max_gap:
            return None
        return self._states[index]


def base_extrinsics(state: OdomLike) -> Extrinsics:
    """Return the pose of ``base_link`` in odom of an odometry state as Extrinsics."""
    return Extrinsics((state.x, state.y, state.z), (state.roll, state.pitch, state.yaw))


def sensor_to_odom(points: np.ndarray, sensor_in_base: Extrinsics,
                   base: OdomLike) -> np.ndarray:
    """Map (M, 3) sensor-frame points into odom through the base pose ``base``."""
    return sensor_in_base.then(base_extrinsics(base)).apply(points)


def footprint_points(state: OdomLike, vehicle: Vehicle, spacing: float) -> np.ndarray:
    """Return (M, 3) odom points of the ground under the vehicle's footprint.

    The footprint is the rectangle through the wheels' outer edges, in the plane
    ``base_link_height`` below base_link along the body z axis (the contact plane at rest).
    """
    half_x = vehicle.half_length + vehicle.wheel_radius
    half_y = vehicle.half_width
    u = np.arange(-half_x, half_x + 1e-9, spacing)
    v = np.arange(-half_y, half_y + 1e-9, spacing)
    uu, vv = np.meshgrid(u, v)
    body = np.column_stack([uu.ravel(), vv.ravel(),
                            np.full(uu.size, -vehicle.base_link_height)])
    return base_extrinsics(state).apply(body)
