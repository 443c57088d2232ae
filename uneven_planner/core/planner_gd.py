"""The paper's outer loop: projected momentum gradient descent on the coefficients xi.

Each iteration is ONE jit-compiled function (compiled once per basis, cost options and terrain
shape): the value and the gradient of c_r + c_s at the feasible iterate xi_t, through the pose
NLS's implicit gradients, and the optimiser's update to xi_bar_(t+1); then the projection QP
(``projection.Projector``: OSQP set up once, only q / l / u change) gives the feasible
xi_(t+1). Choices, measured on the generated terrains (``sim.terrains``):

- Adam (optax) with b1 = ``momentum``, not plain momentum SGD: its steps are in metres of
  control-point motion whatever the scale of the gradient, so one learning rate works on flat
  and on steep terrain, and on c_s's hinge (whose gradient jumps where a margin crosses eps).
  The learning rate decays (cosine) to ``final_lr_fraction`` of itself over ``iterations``,
  which lets the step-size test stop the loop.
- The gradient is projected onto the null space of A_eq (the boundary conditions), so Adam's
  moments only see directions the constraints allow; OSQP then only has the bounds to enforce.
- The pose solve of step t starts from the poses of step t - 1 with ``warm_iterations``
  Gauss-Newton iterations (the iterates move by centimetres, so 2 reach the cold solution).
- Starts: the straight minimum-acceleration path is a local minimum on a symmetric hill or
  pit (a small lateral shift adds roll before it removes pitch), so candidates (that path
  bent sideways by ``detours`` metres, and the warm start) are ranked by a gradient-free
  evaluation each (the program of one xi that also evaluates the result, so one shape
  compiles), and the best ``starts`` of them descend side by side (one step program, called
  for each: vmapped over the starts, the step took 1.5x as long to trace and ~1.3x as long to
  run with the default one start, 2026-12-21). The default is one: on 36 start/goal pairs
  (hills, ditch, hazard, ridge; seeds 0-2) one start gave the same worst-case margin as two
  in 32, a 3.3 deg better one in 1 and 0.1-0.6 deg worse ones in 3, in 60% of the time.
- Stopping: for every start, the relative cost change below ``rtol`` and the largest
  coefficient step below ``xtol`` metres for ``patience`` consecutive iterations, or
  ``iterations``. The best feasible iterate of all starts (all iterates are feasible after
  the projection) is returned. The step test rarely holds before the schedule's end (the
  final step is ``final_lr_fraction`` x 0.4 = 0.02 m = ``xtol``), so a solve warm-started from
  the previous plan stops after ``replan_iterations`` (4) of the same schedule; the next
  re-plan goes on from its result. Over 32 warm re-plans along plans on rocks, hills, ledges
  and gully, the cost after 4 iterations was within 2.9 % of the cost after 20 at p90 (4.8 %
  at worst; 8 iterations: 2.1 %, 4.6 %), the worst margin the same at the median.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax
from uneven_planner.core import costs
from uneven_planner.core.planning_problem import PlanningProblem
from uneven_planner.core.pose import Terrain
from uneven_planner.core.program_cache import Program
from uneven_planner.core.projection import Projector
from uneven_planner.core.trajectory import (boundary_constraints, initial_guess,
                                            TrajectoryBasis)
from uneven_planner.core.vehicle import Vehicle


@dataclass(frozen=True)
class GDSettings:
    """Options of the projected gradient descent; hashable.

    Attributes:
        iterations: most outer iterations (the learning-rate schedule's length).
        replan_iterations: most outer iterations of a warm-started solve (a re-plan), on the
            same schedule: from a good start the first iterates hold the best one.
        learning_rate: Adam's initial step, metres of coefficient motion.
        momentum: Adam's b1 (first-moment decay).
        final_lr_fraction: the cosine schedule's final learning rate, as a fraction.
        rtol: relative cost change of the stopping rule.
        xtol: largest coefficient step (metres) of the stopping rule.
        patience: consecutive iterations both tests must hold.
        warm_iterations: Gauss-Newton iterations of the pose solve from the previous poses.
        detours: lateral offsets (metres, left positive) of the candidate starts besides the
            straight path; empty for the straight path only.
        starts: candidates that descend side by side (the best-ranked ones).
    """

    iterations: int = 20
    replan_iterations: int = 4
    learning_rate: float = 0.4
    momentum: float = 0.9
    final_lr_fraction: float = 0.05
    rtol: float = 1e-3
    xtol: float = 2e-2
    patience: int = 3
    warm_iterations: int = 2
    detours: tuple[float, ...] = (-3.0, -1.5, 1.5, 3.0)
    starts: int = 1

    def __post_init__(self) -> None:
        """Reject options the loop cannot use."""
        object.__setattr__(self, 'detours', tuple(float(d) for d in self.detours))
        if min(self.iterations, self.replan_iterations, self.patience, self.warm_iterations,
               self.starts) < 1:
            raise ValueError('iterations, replan_iterations, patience, warm_iterations and '
                             'starts must be at least 1')
        if self.starts > len(self.detours) + 2:
            raise ValueError(f'starts ({self.starts}) exceeds the {len(self.detours) + 2} '
                             f'candidates')
        for name in ('learning_rate', 'rtol', 'xtol'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a positive number, got {value!r}')
        if not 0.0 <= self.momentum < 1.0:
            raise ValueError(f'momentum must be in [0, 1), got {self.momentum!r}')
        if not 0.0 < self.final_lr_fraction <= 1.0:
            raise ValueError(
                f'final_lr_fraction must be in (0, 1], got {self.final_lr_fraction!r}')


@dataclass(frozen=True)
class GDSolution:
    """Result of one descent.

    Attributes:
        xi: (22,) best feasible coefficients found.
        evaluation: its ``costs.Evaluation`` with a cold pose solve (world frame), NumPy
            arrays.
        iterations: outer iterations run.
        converged: whether the stopping rule held for every start (False: ran out of
            iterations).
        history: lowest objective of the starts' iterates, per iteration.
    """

    xi: np.ndarray
    evaluation: costs.Evaluation
    iterations: int
    converged: bool
    history: tuple[float, ...]


def _boundary_values(basis: TrajectoryBasis,
                     problem_values: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(straight-path xi, b_eq) of a query packed as (start pos, vel, acc, goal), shape (4, 2)."""
    start_pos, start_vel, start_acc, goal = problem_values
    _, b_eq = boundary_constraints(basis, start_pos, start_vel, start_acc, goal)
    return initial_guess(basis, start_pos, start_vel, start_acc, goal), b_eq


boundary_values = Program(_boundary_values, 'boundary_values')


def timing(basis: TrajectoryBasis, problem: PlanningProblem) -> tuple[float, float]:
    """(time_scale T0 / T, start yaw or NaN) of a query on a basis of duration T0."""
    duration = basis.duration if problem.duration is None else problem.duration
    yaw = np.nan if problem.start_yaw is None else problem.start_yaw
    return basis.duration / duration, yaw


def packed(problem: PlanningProblem, time_scale: float = 1.0) -> np.ndarray:
    """(4, 2) start position, velocity, acceleration and goal of a query, for jitted code.

    Rates in the basis's time: a plan played ``time_scale`` times faster starts slower.
    """
    return np.array([problem.start_pos, np.divide(problem.start_vel, time_scale),
                     np.divide(problem.start_acc, time_scale ** 2), problem.goal_pos])


def null_space_projector(basis: TrajectoryBasis) -> np.ndarray:
    """(22, 22) orthogonal projector onto the null space of the boundary rows A_eq."""
    a_eq = np.asarray(PlanningProblem((0, 0), (0, 0), (0, 0), (0, 0), (-1, -1), (1, 1))
                      .boundary_constraints(basis)[0])
    _, singular, vt = np.linalg.svd(a_eq)
    null = vt[int(np.sum(singular > 1e-10 * singular[0])):].T
    return null @ null.T


def detour_directions(basis: TrajectoryBasis, problem: PlanningProblem) -> np.ndarray:
    """(22,) coefficient change that bends the path left of start->goal by 1 m at most.

    Moves the coefficients free of the boundary conditions (3 .. order - 3 of each axis)
    along the unit normal of the start-goal line, with a tapered profile.
    """
    n = basis.order + 1
    profile = np.zeros(n)
    profile[3:n - 3] = 1.0
    profile[3] = profile[n - 4] = 0.5
    lateral = np.asarray(basis.W) @ profile
    travel = np.subtract(problem.goal_pos, problem.start_pos)
    length = np.hypot(*travel)
    normal = np.array([-travel[1], travel[0]]) / length if length > 1e-9 else np.array([0., 1.])
    return np.concatenate([normal[0] * profile, normal[1] * profile]) / lateral.max()


class GradientPlanner:
    """Projected Adam descent on xi for one basis, vehicle and cost; compiles once per shape."""

    def __init__(self, basis: TrajectoryBasis, vehicle: Vehicle, cost: costs.CostConfig,
                 settings: GDSettings = GDSettings(),
                 projector: Optional[Projector] = None) -> None:
        """Set up the optimiser, the null-space projector and the jitted step."""
        self.basis = basis
        self.vehicle = vehicle
        self.cost = cost
        self.settings = settings
        self.projector = Projector(basis) if projector is None else projector
        # One OSQP instance per descending start, so each warm-starts from its own last
        # projection (alternating one instance between starts tripled OSQP's time).
        self._projectors = [self.projector] + [Projector(basis)
                                               for _ in range(settings.starts - 1)]
        schedule = optax.cosine_decay_schedule(
            settings.learning_rate, settings.iterations, alpha=settings.final_lr_fraction)
        self._optimizer = optax.adam(schedule, b1=settings.momentum)
        self._null = jnp.asarray(null_space_projector(basis))
        statics = (basis, vehicle, cost, settings)
        self._step = Program(self._step_impl, 'gd_step', statics)
        self._init = jax.jit(self._optimizer.init)
        self._rank = Program(self._rank_impl, 'gd_rank', statics)
        # A ranked candidate's (1, K) poses as a warm start (eager JAX ops cost ms a call).
        self._unbatch = jax.jit(lambda warm: tuple(a[0] for a in warm))

    def _step_impl(self, xi, opt_state, terrain, warm, frame, time_scale, start_yaw):
        """Value and gradient at xi (poses warm-started), then the optimiser's xi_bar."""
        (value, evaluation), grad = jax.value_and_grad(costs.cost_and_evaluation, has_aux=True)(
            xi, self.basis, terrain, self.vehicle, self.cost, warm,
            self.settings.warm_iterations, frame, time_scale, start_yaw)
        grad = self._null @ grad
        update, opt_state = self._optimizer.update(grad, opt_state, xi)
        return xi + update, opt_state, value, costs.warm_start(evaluation)

    def _rank_impl(self, candidates, terrain, frame, time_scale, start_yaw):
        """Objective (NaN as +inf) and cold-start evaluation of a batch of candidates."""
        evaluation = costs.evaluate_batch(candidates, self.basis, terrain, self.vehicle,
                                          self.cost, frame, time_scale, start_yaw)
        total = jnp.where(jnp.isnan(evaluation.total), jnp.inf, evaluation.total)
        return total, evaluation

    def compile_ahead(self, terrain: Terrain) -> None:
        """Start tracing and compiling the ranking and the step for ``terrain``'s shapes.

        On background threads (``Program.ahead``), with the argument types ``solve`` passes
        (a ``PlanningProblem`` holds Python floats): one program's tracing runs beside the
        other's compile, and the first solve waits for them.
        """
        xi = np.zeros((1, self.basis.num_coeffs))
        frame = np.zeros(3)
        zeros = jnp.zeros(self.basis.num_steps)  # (z, roll, pitch) warm starts, typed as solve's
        warm = (zeros, zeros, zeros)
        self._step.ahead(xi[0], self._init(xi[0]), terrain, warm, frame, 1.0,
                         math.nan)  # the longer first
        self._rank.ahead(xi, terrain, frame, 1.0, math.nan)

    def evaluate(self, xis: np.ndarray, terrain: Terrain, frame: np.ndarray, time_scale: float,
                 start_yaw: float) -> costs.Evaluation:
        """Cold evaluation of a batch (B, 22) in ``frame``: the ranking's program, shared."""
        return self._rank(xis, terrain, frame, time_scale, start_yaw)[1]

    def candidates(self, problem: PlanningProblem, b_eq: np.ndarray, straight: np.ndarray,
                   warm: Optional[np.ndarray] = None) -> np.ndarray:
        """Feasible candidate starts (M, 22): the straight path, its detours, the warm start.

        A detour that would leave the region is shortened to it (``Projector.along``).
        """
        lower, upper = problem.lower_xy, problem.upper_xy
        base = self.projector.project(straight, b_eq, lower, upper)
        bend = detour_directions(self.basis, problem)
        starts = [base] + [self.projector.along(base, d * bend, lower, upper)
                           for d in self.settings.detours]
        # A fixed count (the straight path again without a warm start): one compiled ranking.
        starts.append(base if warm is None else self.projector.project(
            np.asarray(warm, dtype=float), b_eq, lower, upper))
        return np.stack(starts)

    def solve(self, terrain: Terrain, problem: PlanningProblem,
              warm: Optional[np.ndarray] = None,
              frame: Optional[np.ndarray] = None) -> GDSolution:
        """Descend from the best candidates; ``warm`` (22,) is e.g. the previous plan's xi.

        The warm start is re-projected onto this problem's boundary conditions and bounds,
        so a plan from an earlier odometry state is a valid start. ``problem``, ``warm`` and
        the result are in the planning ``frame`` (x, y, yaw in the world; None: the world).
        """
        s = self.settings
        frame = np.zeros(3) if frame is None else np.asarray(frame, dtype=float)
        scale, yaw = timing(self.basis, problem)
        straight, b_eq = (np.asarray(a) for a in boundary_values(self.basis,
                                                                 packed(problem, scale)))
        lower, upper = problem.lower_xy, problem.upper_xy
        starts = self.candidates(problem, b_eq, straight, warm)
        # The ranking's program for a batch of one, per candidate: the final and the re-check
        # evaluations use it too, so no second batch shape compiles (~1 ms more than one
        # batched call on 2 cores).
        ranked = [self._rank(start[None], terrain, frame, scale, yaw) for start in starts]
        totals = np.array([np.asarray(total)[0] for total, _ in ranked])
        if warm is None:
            totals[-1] = np.inf  # the straight path's stand-in for the warm start
        chosen = np.argsort(totals, kind='stable')[:s.starts]
        xi = starts[chosen]
        pose_warm = [self._unbatch(costs.warm_start(ranked[i][1])) for i in chosen]
        opt_state = [self._init(x) for x in xi]
        best_xi, best = xi.copy(), np.full(len(chosen), np.inf)
        previous = np.full(len(chosen), np.inf)
        calm = np.zeros(len(chosen), dtype=int)
        history = []
        converged = False
        limit = s.iterations if warm is None else min(s.iterations, s.replan_iterations)
        for _ in range(limit):
            steps = [self._step(x, state, terrain, w, frame, scale, yaw)
                     for x, state, w in zip(xi, opt_state, pose_warm)]
            xi_bar, opt_state, value, pose_warm = (list(a) for a in zip(*steps))
            value = np.array([float(v) for v in value])
            history.append(float(np.min(value)))
            better = value < best
            best[better], best_xi[better] = value[better], xi[better]
            xi_bar = np.stack([np.asarray(x) for x in xi_bar])
            broken = ~(np.isfinite(value) & np.all(np.isfinite(xi_bar), axis=1))
            if np.all(broken):
                break
            # A start whose cost or step is not finite stops where it is.
            new = np.stack([x if bad else projector.project(xb, b_eq, lower, upper, start=x)
                            for x, xb, bad, projector in zip(xi, xi_bar, broken,
                                                             self._projectors)])
            step = np.max(np.abs(new - xi), axis=1)
            change = np.abs(value - previous) / np.maximum(np.abs(value), 1e-12)
            calm = np.where((change < s.rtol) & (step < s.xtol), calm + 1, 0)
            calm[broken] = s.patience
            xi, previous = new, value
            if np.all(calm >= s.patience):
                converged = True
                break
        best_xi = best_xi[int(np.argmin(best))]
        # The cold evaluation of the result: the ranking's program.
        _, evaluation = self._rank(best_xi[None], terrain, frame, scale, yaw)
        evaluation = jax.tree.map(lambda a: np.asarray(a)[0], evaluation)
        return GDSolution(xi=best_xi, evaluation=evaluation, iterations=len(history),
                          converged=converged, history=tuple(history))
