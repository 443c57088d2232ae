"""An installed plan as the controller's reference: planar samples on one clock."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from uneven_planner.nav.tracking import hermite_sample


@dataclass(frozen=True)
class Reference:
    """A plan's planar samples; sample k applies at ``start_time + t[k]``.

    Attributes:
        t: (K,) seconds from the plan's start.
        pos, vel, acc: (K, 2) odom positions, velocities, accelerations.
        yaw: (K,) the body's heading (a plan that backs up keeps it).
        start_time: when sample 0 applies.
        final: whether the plan ends at the goal itself.
        result: the planner's PlanResult (re-checked against new terrain fits).
        backing: whether it is a recovery's back-off (into the LiDAR's blind disc).
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    start_time: float
    final: bool = False
    result: Any = None
    backing: bool = False

    @classmethod
    def from_result(cls, result: Any, start_time: float, final: bool,
                    backing: bool = False) -> 'Reference':
        """Return the reference of a PlanResult whose sample 0 applies at ``start_time``."""
        return cls(t=np.asarray(result.times, dtype=float),
                   pos=np.asarray(result.pos, dtype=float),
                   vel=np.asarray(result.vel, dtype=float),
                   acc=np.asarray(result.acc, dtype=float),
                   yaw=np.unwrap(np.asarray(result.yaw, dtype=float)),
                   start_time=float(start_time), final=final, result=result,
                   backing=backing)

    @property
    def end_time(self) -> float:
        """Return when the plan ends (at rest at its last sample)."""
        return self.start_time + float(self.t[-1])

    def state_at(self, when: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return position, velocity and acceleration at ``when`` (at rest after the end)."""
        tau = when - self.start_time
        if tau >= self.t[-1]:
            return self.pos[-1].copy(), np.zeros(2), np.zeros(2)
        pos, vel, acc, _, _ = hermite_sample(self.t, self.pos, self.vel, self.acc, tau)
        return pos, vel, acc

    def yaw_at(self, when: float) -> float:
        """Return the body's heading at ``when`` (linear between samples)."""
        return float(np.interp(when - self.start_time, self.t, self.yaw))

    def ahead(self, since: float, horizon: float) -> np.ndarray:
        """Return the mask of samples from ``since`` to ``horizon`` seconds after it."""
        tau = self.t + self.start_time - since
        keep = (tau >= -1e-9) & (tau <= horizon)
        if not keep.any():
            keep[-1] = True  # past its end the plan stands at its last sample
        return keep
