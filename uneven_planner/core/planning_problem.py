"""One planning query: the odometry state, the goal and the box the positions must stay in.

The paper bounds x_k and y_k by an axis-aligned box; the terrain model is only fitted over a
circular patch (7 m radius) around the robot, so ``patch_bounds`` gives the box inscribed in
that circle. ``PlanningProblem`` checks a query once, with one-line messages, before any
solver sees it: a goal outside the box would otherwise surface as an infeasible QP.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import jax
import numpy as np
from numpy.typing import ArrayLike
from uneven_planner.core import trajectory
from uneven_planner.core.terrain import PATCH_RADIUS
from uneven_planner.errors import UserError

Pair = tuple[float, float]


class PlanningError(UserError, ValueError):
    """A planning query that cannot be solved as posed; ``str()`` is a one-line message."""


def _pair(name: str, value: ArrayLike) -> Pair:
    """Two finite floats from ``value``, else PlanningError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PlanningError(f'{name} must be two numbers, got {value!r}') from None
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        raise PlanningError(f'{name} must be two finite numbers, got {array.tolist()!r}')
    return float(array[0]), float(array[1])


def _fmt(xy: Pair) -> str:
    """Format a point as '(x, y)' with centimetre resolution."""
    return f'({xy[0]:.2f}, {xy[1]:.2f})'


@dataclass(frozen=True)
class PlanningProblem:
    """Validated planning query in the odom frame; metres, m/s and m/s^2.

    Every field is stored as a tuple of two floats, so problems are immutable and hashable.
    Construction raises PlanningError unless all values are finite, the bounds are a
    non-empty box and both the start and the goal lie inside it (bounds inclusive).

    Attributes:
        start_pos: odometry position at t = 0, a start boundary condition.
        start_vel: odometry velocity at t = 0.
        start_acc: odometry acceleration at t = 0.
        goal_pos: where the trajectory ends, at rest.
        lower_xy: lower corner of the box bounding every sampled position.
        upper_xy: upper corner of that box (see ``patch_bounds``).
        duration: the plan's horizon T in seconds; None: the basis's own (the paper's
            19.8 s). Start velocity and acceleration are in seconds of this horizon.
        start_yaw: the body's heading at the start, radians; None: the direction the plan
            leaves in (a start from rest turns onto it). Given, a plan that starts backwards
            (``start_vel`` against it) drives backwards with that heading.
    """

    start_pos: Pair
    start_vel: Pair
    start_acc: Pair
    goal_pos: Pair
    lower_xy: Pair
    upper_xy: Pair
    duration: Optional[float] = None
    start_yaw: Optional[float] = None

    def __post_init__(self) -> None:
        """Normalise every field to two floats and reject unsolvable queries."""
        for name in ('duration', 'start_yaw'):
            value = getattr(self, name)
            if value is None:
                continue
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise PlanningError(f'{name} must be a number, got {value!r}') from None
            if not math.isfinite(value) or (name == 'duration' and value <= 0.0):
                raise PlanningError(f'{name} must be a finite{" positive" * (name == "duration")}'
                                    f' number, got {value!r}')
            object.__setattr__(self, name, value)
        for name in ('start_pos', 'start_vel', 'start_acc', 'goal_pos', 'lower_xy',
                     'upper_xy'):
            object.__setattr__(self, name, _pair(name, getattr(self, name)))
        lower, upper = self.lower_xy, self.upper_xy
        if not (lower[0] < upper[0] and lower[1] < upper[1]):
            raise PlanningError(
                f'empty planning bounds: lower {_fmt(lower)} must be below upper {_fmt(upper)}')
        for name, point in (('start', self.start_pos), ('goal', self.goal_pos)):
            if not all(lower[i] <= point[i] <= upper[i] for i in range(2)):
                raise PlanningError(
                    f'{name} {_fmt(point)} is outside the planning bounds x in '
                    f'[{lower[0]:.2f}, {upper[0]:.2f}], y in [{lower[1]:.2f}, {upper[1]:.2f}]')

    def boundary_constraints(
            self, basis: trajectory.TrajectoryBasis) -> tuple[jax.Array, jax.Array]:
        """Equalities A_eq xi = b_eq of this query (``trajectory.boundary_constraints``)."""
        return trajectory.boundary_constraints(
            basis, self.start_pos, self.start_vel, self.start_acc, self.goal_pos)

    def bound_constraints(
            self, basis: trajectory.TrajectoryBasis) -> tuple[jax.Array, jax.Array]:
        """Inequalities A xi <= b of this query (``trajectory.bound_constraints``)."""
        return trajectory.bound_constraints(basis, self.lower_xy, self.upper_xy)

    def initial_guess(self, basis: trajectory.TrajectoryBasis) -> jax.Array:
        """Minimum-acceleration xi meeting the boundary conditions (not yet the bounds)."""
        return trajectory.initial_guess(
            basis, self.start_pos, self.start_vel, self.start_acc, self.goal_pos)


def patch_bounds(center_xy: ArrayLike, radius: float = PATCH_RADIUS,
                 margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (lower_xy, upper_xy) inscribed in the circular terrain patch.

    ``margin`` is a clearance from the circle's edge (e.g. the vehicle's footprint radius):
    the box is inscribed in the circle of radius ``radius - margin``, half side
    (radius - margin) / sqrt(2), so a footprint of that radius around any position in the box
    stays on fitted terrain. 4.95 m for the paper's 7 m patch and no margin.
    """
    center = np.array(_pair('center_xy', center_xy))
    if not np.isfinite(radius) or radius <= 0.0:
        raise PlanningError(f'patch radius must be a positive number, got {radius!r}')
    if not np.isfinite(margin) or not 0.0 <= margin < radius:
        raise PlanningError(
            f'patch margin must be in [0, radius = {radius:g}) m, got {margin!r}')
    half = (radius - margin) / np.sqrt(2.0)
    return center - half, center + half
