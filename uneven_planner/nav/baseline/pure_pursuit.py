"""Regulated pure pursuit (Nav2's RPP controller) on a planned path of x, y points.

Each call picks the carrot: the first path point at least the lookahead distance from the
robot (speed times ``lookahead_time``, clipped to [``min_lookahead``, ``max_lookahead``]),
searching on from the path point nearest to the robot. Then:

- rotate in place (``rotate_yaw_rate``) while the carrot is more than ``rotate_min_angle``
  off the heading (the path is behind or beside the robot);
- otherwise follow the arc through the carrot (curvature 2 y / L^2) at ``max_speed``,
  regulated down by the curvature (radius below ``regulated_min_radius``: speed times
  radius / min radius), by the highest cost on the path within the lookahead (speed times
  1 - ``cost_speed_gain`` cost) and, near the end of a path that ends at the goal, by the
  remaining length (``approach_distance``), never below ``min_regulated_speed`` (resp.
  ``min_approach_speed``) from the first two;
- the yaw rate v kappa is clipped to ``max_yaw_rate`` with v lowered to keep the arc, and both
  commands are rate limited (``max_accel``, ``max_yaw_accel``).

Pure numpy, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class PursuitConfig:
    """Speeds, limits, lookahead and regulation of the pure pursuit tracker."""

    max_speed: float = 1.0
    max_accel: float = 1.0
    max_yaw_rate: float = 1.0
    max_yaw_accel: float = 3.0
    lookahead_time: float = 1.5
    min_lookahead: float = 0.3
    max_lookahead: float = 0.9
    regulated_min_radius: float = 0.9
    min_regulated_speed: float = 0.25
    cost_speed_gain: float = 0.8
    rotate_min_angle: float = 0.785
    rotate_yaw_rate: float = 1.0
    approach_distance: float = 1.0
    min_approach_speed: float = 0.05
    max_dt: float = 0.5

    def __post_init__(self) -> None:
        """Reject non-positive limits and an inverted lookahead range."""
        for name in ('max_speed', 'max_accel', 'max_yaw_rate', 'max_yaw_accel',
                     'lookahead_time', 'min_lookahead', 'regulated_min_radius',
                     'rotate_min_angle', 'rotate_yaw_rate', 'approach_distance', 'max_dt'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        if self.max_lookahead < self.min_lookahead:
            raise ValueError('max_lookahead must be >= min_lookahead')
        if not 0.0 <= self.cost_speed_gain <= 1.0:
            raise ValueError('cost_speed_gain must lie in [0, 1]')


class PurePursuit:
    """Velocity commands that follow a path; keeps the last command for the rate limits."""

    def __init__(self, config: PursuitConfig = PursuitConfig()) -> None:
        """Start at rest."""
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget the last command (the robot was stopped)."""
        self.v = 0.0
        self.omega = 0.0
        self._last_t: Optional[float] = None
        self.mode = 'idle'  # 'track' or 'rotate' after a command

    def lookahead(self) -> float:
        """Return the lookahead distance at the last commanded speed."""
        cfg = self.config
        return min(max(abs(self.v) * cfg.lookahead_time, cfg.min_lookahead), cfg.max_lookahead)

    def command(self, now: float, x: float, y: float, yaw: float, path: np.ndarray,
                costs: Optional[np.ndarray] = None, final: bool = True) -> tuple[float, float]:
        """Return (v m/s, omega rad/s) at time ``now`` (s) for the (K, 2) path in odom.

        ``costs`` (K,) are the costmap values along the path (for the speed regulation);
        ``final`` says the path ends at the goal (the approach slows down).
        """
        cfg = self.config
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        if path.shape[0] == 0:
            raise ValueError('empty path')
        dt = 0.0 if self._last_t is None else min(max(now - self._last_t, 0.0), cfg.max_dt)
        self._last_t = now
        d = np.hypot(path[:, 0] - x, path[:, 1] - y)
        nearest = int(np.argmin(d))
        ahead = d[nearest:]
        reach = self.lookahead()
        beyond = np.flatnonzero(ahead >= reach)
        carrot_i = nearest + (int(beyond[0]) if beyond.size else ahead.size - 1)
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = path[carrot_i, 0] - x, path[carrot_i, 1] - y
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        angle = math.atan2(ly, lx)
        if abs(angle) > cfg.rotate_min_angle:
            self.mode = 'rotate'
            return self._limit(0.0, math.copysign(cfg.rotate_yaw_rate, angle), dt)
        self.mode = 'track'
        dist2 = lx * lx + ly * ly
        curvature = 2.0 * ly / dist2 if dist2 > 1e-9 else 0.0
        v = cfg.max_speed
        if abs(curvature) > 1e-9:
            v *= min(1.0, 1.0 / abs(curvature) / cfg.regulated_min_radius)
        if costs is not None:
            window = np.asarray(costs, dtype=float)[nearest:carrot_i + 1]
            window = window[np.isfinite(window)]
            if window.size:
                v *= 1.0 - cfg.cost_speed_gain * float(min(window.max(), 1.0))
        v = max(v, min(cfg.min_regulated_speed, cfg.max_speed))
        if final:
            seg = np.hypot(*np.diff(path[nearest:], axis=0).T).sum() if ahead.size > 1 else 0.0
            remaining = float(seg) + float(d[nearest])
            if remaining < cfg.approach_distance:
                v = min(v, max(v * remaining / cfg.approach_distance, cfg.min_approach_speed))
        omega = v * curvature
        if abs(omega) > cfg.max_yaw_rate:
            omega = math.copysign(cfg.max_yaw_rate, omega)
            v = abs(omega / curvature)
        return self._limit(v, omega, dt)

    def _limit(self, v: float, omega: float, dt: float) -> tuple[float, float]:
        """Rate-limit towards (v, omega) from the last command; remember and return it."""
        cfg = self.config
        self.v += float(np.clip(v - self.v, -cfg.max_accel * dt, cfg.max_accel * dt))
        self.omega += float(np.clip(omega - self.omega, -cfg.max_yaw_accel * dt,
                                    cfg.max_yaw_accel * dt))
        return self.v, self.omega
