"""Wheel odometry that drifts as on a real skid-steer base: a scale error and a yaw drift.

A real base integrates its wheels: a wheel-radius error makes every distance (and speed) read
a fixed fraction long or short, and skid-steer slip makes the heading wander by roughly a
fixed angle per metre driven. Position then integrates the scaled distance along the drifted
heading, so x and y drift too. ``OdometryDrift`` turns the simulator's exact pose, sampled at
the odometry rate, into such a belief. It starts equal to the truth; with both errors zero it
stays equal to it. The signs of both errors are drawn once per run from the seed.

The planar displacement is taken in the world (odom) plane, so on a slope the belief does not
also overestimate distance as a 2-D integration of the body-frame speed would.
"""

from __future__ import annotations

import math

import numpy as np


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class OdometryDrift:
    """Integrates the drifted planar pose (x, y, yaw) from successive exact poses."""

    def __init__(self, start: tuple[float, float, float], scale_error: float = 0.0,
                 yaw_drift_deg_per_m: float = 0.0, seed: int = 0) -> None:
        """Start the belief at ``start`` = (x, y, yaw), the exact pose; signs from ``seed``.

        ``scale_error`` is the fraction by which distances read long (+) or short (-);
        ``yaw_drift_deg_per_m`` the heading error gained per metre driven. Both are given as
        magnitudes; the sign of each is drawn per run.
        """
        if scale_error < 0.0 or yaw_drift_deg_per_m < 0.0:
            raise ValueError('odometry errors are magnitudes: give them >= 0')
        signs = np.random.default_rng([int(seed), 1]).choice([-1.0, 1.0], size=2)
        self.scale = 1.0 + float(signs[0]) * float(scale_error)
        self.yaw_drift_per_m = float(signs[1]) * math.radians(yaw_drift_deg_per_m)
        self._truth = tuple(float(v) for v in start)
        self._belief = self._truth
        self.distance = 0.0  # metres driven (true planar path length)

    @property
    def pose(self) -> tuple[float, float, float]:
        """The drifted (x, y, yaw) in the odom frame."""
        return self._belief

    @property
    def yaw_error(self) -> float:
        """Drifted minus exact yaw, radians (wrapped)."""
        return _wrap(self._belief[2] - self._truth[2])

    def update(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """Advance to the exact planar pose (x, y, yaw); return the drifted (x, y, yaw)."""
        tx, ty, tyaw = self._truth
        dx, dy = x - tx, y - ty
        step = math.hypot(dx, dy)
        error = self.yaw_error
        gained = self.yaw_drift_per_m * step
        # The step as the wheels saw it: scaled, and turned by the heading error mid-step.
        c, s = math.cos(error + 0.5 * gained), math.sin(error + 0.5 * gained)
        bx, by, byaw = self._belief
        self._belief = (bx + self.scale * (c * dx - s * dy),
                        by + self.scale * (s * dx + c * dy),
                        _wrap(byaw + _wrap(yaw - tyaw) + gained))
        self._truth = (float(x), float(y), float(yaw))
        self.distance += step
        return self._belief

    def twist(self, body_velocity: np.ndarray,
              body_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The body-frame (linear, angular) velocity as the odometry reports it."""
        velocity = np.asarray(body_velocity, dtype=float)
        angular = np.array(body_rate, dtype=float)
        angular[2] += self.yaw_drift_per_m * math.hypot(velocity[0], velocity[1])
        return self.scale * velocity, angular
