"""The simulated IMU at base_link: body rates, specific force and attitude of the Husky.

The specific force is what an accelerometer reads, R^T (a + g e_z): the base_link origin's
acceleration (the mean over the last sampling period, from two velocity samples) less
gravity, in the body frame; the rates are the body-frame angular velocity. The husky sim node
publishes these readings as sensor_msgs/Imu, and the IMU-attitude experiment feeds them to
the planner's attitude estimator directly.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from uneven_planner.nav.transforms import rotation_matrix
from uneven_planner.sim.world import GRAVITY, HuskyWorld


class ImuModel:
    """Turns a :class:`HuskyWorld`'s state into IMU readings, one per sampling instant."""

    def __init__(self) -> None:
        """Start without a previous velocity sample (the first reading sees no acceleration)."""
        self._previous: Optional[tuple[float, np.ndarray]] = None

    def read(self, world: HuskyWorld) -> tuple[tuple[float, float, float], np.ndarray,
                                               np.ndarray]:
        """Return ((roll, pitch, yaw), body rates rad/s, specific force m/s^2) now."""
        now = world.time
        _, _, _, roll, pitch, yaw = world.base_link_pose()
        linear, angular = world.base_velocity()
        accel = np.zeros(3)
        if self._previous is not None and now > self._previous[0]:
            accel = (linear - self._previous[1]) / (now - self._previous[0])
        self._previous = (now, linear)
        rotation_t = rotation_matrix(roll, pitch, yaw).T
        return ((roll, pitch, yaw), rotation_t @ angular,
                rotation_t @ (accel + np.array([0.0, 0.0, GRAVITY])))
