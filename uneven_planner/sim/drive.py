"""Skid-steer base driver: (v, omega) commands to wheel speeds, as a real Husky base does.

Open-loop skid steer turns at only 0.2-0.4 of the commanded rate (the wheels scrub
sideways), so the yaw rate is closed by a PI loop on the measured rate (the gyro: the body-z
component of the angular velocity), on top of the kinematic feed-forward. Wheel speeds are
limited in magnitude and acceleration, and a command older than the timeout (sim time) makes
the driver ramp to a stop and hold the brakes, like a base driver whose ``cmd_vel`` went quiet.
"""

from __future__ import annotations

import numpy as np

from uneven_planner.nav.transforms import rotation_matrix
from uneven_planner.sim.world import HuskyWorld


class SkidSteerDriver:
    """Turns (v, omega) commands into wheel velocity targets of a :class:`HuskyWorld`."""

    def __init__(self, world: HuskyWorld, max_wheel_speed: float = 1.0,
                 max_acceleration: float = 1.5, timeout: float = 0.5, kp: float = 2.0,
                 ki: float = 2.0, max_correction: float = 3.0) -> None:
        """Attach to ``world``.

        Parameters
        ----------
        world
            the simulated Husky.
        max_wheel_speed
            wheel rim speed limit, m/s (the Husky's top speed is ~1 m/s).
        max_acceleration
            wheel rim acceleration limit, m/s^2.
        timeout
            sim seconds after the last command at which the driver stops the robot.
        kp, ki
            PI gains on the yaw-rate error (rad/s of extra turn command per rad/s,
            and per rad).
        max_correction
            bound of the PI output, rad/s (anti-windup).

        """
        if max_wheel_speed <= 0 or max_acceleration <= 0 or timeout <= 0:
            raise ValueError('wheel speed, acceleration and timeout limits must be positive')
        self.world = world
        self.max_wheel_speed = float(max_wheel_speed)
        self.max_acceleration = float(max_acceleration)
        self.timeout = float(timeout)
        self.kp = float(kp)
        self.ki = float(ki)
        self.max_correction = float(max_correction)
        centers = world.wheel_centers
        # Track width between the left and right wheel centres.
        self.track = float(np.mean(centers[:2, 1]) - np.mean(centers[2:, 1]))
        self.wheel_radius = world.wheel_radius
        self._command = (0.0, 0.0)
        self._command_time = -np.inf
        self._integral = 0.0
        self._rim = np.zeros(2)  # current left / right rim speed targets, m/s
        self._last_update = world.time

    def command(self, v: float, omega: float) -> None:
        """Set the command: forward speed v (m/s) and yaw rate omega (rad/s), from now on."""
        self._command = (float(v), float(omega))
        self._command_time = self.world.time

    @property
    def timed_out(self) -> bool:
        """Whether the last command is older than the timeout (or none came yet)."""
        return self.world.time - self._command_time > self.timeout

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """Return the current (left, right) rim speed targets, m/s."""
        return float(self._rim[0]), float(self._rim[1])

    def measured_yaw_rate(self) -> float:
        """Yaw rate as a gyro on base_link reads it: the body-z component of omega, rad/s."""
        _, angular = self.world.base_velocity()
        _, _, _, roll, pitch, yaw = self.world.base_link_pose()
        return float(rotation_matrix(roll, pitch, yaw)[:, 2] @ angular)

    def update(self) -> None:
        """Recompute and apply the wheel targets; call once per control period (or step)."""
        now = self.world.time
        dt = max(now - self._last_update, 0.0)
        self._last_update = now
        if self.timed_out:
            v, omega = 0.0, 0.0
            self._integral = 0.0
        else:
            v, omega = self._command
            error = omega - self.measured_yaw_rate()
            bound = self.max_correction / self.ki if self.ki > 0 else 0.0
            self._integral = float(np.clip(self._integral + error * dt, -bound, bound))
            omega = omega + float(np.clip(self.kp * error + self.ki * self._integral,
                                          -self.max_correction, self.max_correction))
        half = 0.5 * self.track * omega
        target = np.array([v - half, v + half])
        peak = np.abs(target).max()
        if peak > self.max_wheel_speed:
            target *= self.max_wheel_speed / peak
        step = self.max_acceleration * dt
        self._rim = self._rim + np.clip(target - self._rim, -step, step)
        left, right = self._rim / self.wheel_radius
        self.world.set_wheel_velocities(left, right)

    def step(self, n: int = 1) -> None:
        """Run ``n`` physics steps, updating the wheel targets before each."""
        for _ in range(int(n)):
            self.update()
            self.world.step()
