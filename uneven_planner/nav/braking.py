"""Ordinary stops brake at a bounded rate, and the gates check the margin under that braking.

An instant (0, 0) from 1 m/s asks the base for whatever deceleration its drivers can give
(~3 m/s^2 on a Husky), and on a descent that tilts the total force nu = m (g - a) towards
the front edge by ~17 deg. :class:`Brake` ramps the last command down at ``decel`` m/s^2
instead, keeping its curvature (so the robot stays on the arc it was driving, for at most
v^2 / (2 decel) metres), and :func:`braking_margins` gives the force-angle margins a plan
would have if braking at ``decel`` began at any of its samples, which the gates hold to the
same ``min_tipover_deg`` as the plan itself. Hard stops (``~/stop``, the emergency stop)
skip the ramp: the base's own deceleration applies, a cost the README quantifies.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uneven_planner.core.stability import com_world, tipover_angles
from uneven_planner.core.vehicle import Vehicle

_MOVING = 0.05  # m/s: below this the command is a turn in place (no curvature to keep)
_MAX_DT = 0.5  # s: the longest step one braking command covers


class Brake:
    """The last command sent and its ramp to rest at ``decel`` (m/s^2), ``alpha`` (rad/s^2)."""

    def __init__(self, decel: float, alpha: float) -> None:
        """Brake at ``decel`` m/s^2 (speed) and ``alpha`` rad/s^2 (turns in place)."""
        if not (decel > 0.0 and alpha > 0.0):
            raise ValueError(f'decel and alpha must be positive, got {decel!r}, {alpha!r}')
        self.decel, self.alpha = float(decel), float(alpha)
        self.halt()

    def halt(self) -> None:
        """Forget the motion: the next command is (0, 0) (a hard stop)."""
        self.v = self.omega = 0.0
        self._time: float | None = None

    def track(self, now: float, v: float, omega: float) -> None:
        """Remember a command sent at ``now`` (the controller's)."""
        self.v, self.omega, self._time = float(v), float(omega), float(now)

    @property
    def at_rest(self) -> bool:
        """Tell whether the last command was (0, 0)."""
        return self.v == 0.0 and self.omega == 0.0

    def command(self, now: float) -> tuple[float, float]:
        """Return the next braking command at ``now``: slower by ``decel * dt``, same arc."""
        if self.at_rest:
            return 0.0, 0.0
        dt = _MAX_DT if self._time is None else min(max(now - self._time, 0.0), _MAX_DT)
        if abs(self.v) >= _MOVING:
            curvature = self.omega / self.v
            v = math.copysign(max(abs(self.v) - self.decel * dt, 0.0), self.v)
            omega = curvature * v if abs(v) >= _MOVING else 0.0
            v = v if abs(v) >= _MOVING else 0.0
        else:
            v = 0.0
            omega = math.copysign(max(abs(self.omega) - self.alpha * dt, 0.0), self.omega)
        self.track(now, v, omega)
        return v, omega


@jax.jit
def _margins(contacts: jax.Array, com: jax.Array, accel: jax.Array) -> jax.Array:
    """Force-angle margins (K, 4) for accelerations (K, 3); the mass does not enter theta."""
    return tipover_angles(contacts, com, accel, 1.0)


def braking_margins(poses: Any, pos: np.ndarray, yaw: np.ndarray, vel: np.ndarray,
                    acc: np.ndarray, decel: float, vehicle: Vehicle) -> np.ndarray:
    """Return (K,) smallest margins, deg, if braking at ``decel`` began at each sample.

    The braking acceleration replaces the along-track part of the plan's planar acceleration
    (-decel along the velocity, where the plan moves); the centripetal part stays, as the
    brake keeps the arc. Poses (z, roll, pitch, contacts) are the plan's: the robot is where
    the plan puts it when it starts to brake. The vertical acceleration is left out.
    """
    vel, acc = np.asarray(vel, dtype=float), np.asarray(acc, dtype=float)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = speed >= _MOVING
    along = np.where(moving[:, None], vel / np.maximum(speed, _MOVING)[:, None], 0.0)
    normal = acc - np.sum(acc * along, axis=1, keepdims=True) * along
    planar = normal - decel * along
    accel = np.column_stack([planar, np.zeros(len(planar))])
    pos, yaw = np.asarray(pos, dtype=float), np.asarray(yaw, dtype=float)
    com = com_world(np.asarray(poses.z, dtype=float), np.asarray(poses.roll, dtype=float),
                    np.asarray(poses.pitch, dtype=float), yaw, pos[:, 0], pos[:, 1], vehicle,
                    xp=np)  # NumPy: eager jax.numpy would compile anew for each pose count
    theta = _margins(jnp.asarray(poses.contacts, dtype=float), com, jnp.asarray(accel))
    return np.degrees(np.asarray(theta)).min(axis=1)
