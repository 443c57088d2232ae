"""Planner facade for the command line and the ROS node: configure, compile once, plan.

``Planner(config, vehicle)`` builds the Bernstein basis, the OSQP projector and the chosen
optimiser (``planner_gd.GradientPlanner`` or ``planner_cem.CEMPlanner``); ``warmup()``
compiles every jitted function for the fixed shapes (K samples, the 5 cm terrain grid of
``pose.terrain_grid``), so the first real plan runs at full speed. ``plan(terrain, problem)``
tabulates the fitted Fourier model on that grid (or takes a grid), optimises, re-evaluates
the chosen trajectory with a cold pose solve and returns a ``PlanResult`` of NumPy arrays.

Planning frame: the paper bounds x_k, y_k by an axis-aligned box. ``plan`` also takes the
query in a rotated and shifted frame (``goal_aligned_problem``: x axis from the start to the
goal), where the box inscribed in the 7 m patch can be a 6 m x 3.6 m rectangle elongated
towards the goal instead of the 4.95 m square; ``PlanningProblem`` keeps its meaning (an
axis-aligned box in the coordinates it is written in) and the trajectory comes back in the
world.

Defaults, measured on the generated terrains (start (-3.5, 0), goal (3.5, 0)): the pose
model ``'wheel3'`` (one-sided contact: the rigid Husky on three wheels, as PyBullet's rests on
most uneven ground; continuous where its stance flips), w_stability 20,
epsilon 36 deg, w_theta 0.2 (the paper's larger value). On 15 terrains (five kinds, three
seeds) the mean worst-case margin was 34.6 deg for GD, 34.2 for CEM-100, 31.9 for CEM-20 and
30.5 without c_s (37.8 / 37.6 / 28.3 / 24.7 on the ``hazard`` kind), with two descending GD
starts (one, the default since, gave the same margins on 32 of 36 pairs); a GD plan takes
~40 ms and CEM-100 ~0.47 s on a quiet 2-core CPU (``uneven-planner bench``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
import time
from typing import Any, Mapping, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np
from uneven_planner.core import costs
from uneven_planner.core import pose as pose_model
from uneven_planner.core.planner_cem import CEMPlanner, CEMSettings
from uneven_planner.core.planner_gd import GDSettings, GradientPlanner
from uneven_planner.core.planning_problem import PlanningError, PlanningProblem
from uneven_planner.core.projection import Projector
from uneven_planner.core.terrain import FourierTerrain, PATCH_RADIUS
from uneven_planner.core.terrain_fit import DEFAULT_FREQUENCIES
from uneven_planner.core.trajectory import make_basis
from uneven_planner.core.vehicle import Vehicle

METHODS = ('gd', 'cem')
Frame = tuple[float, float, float]
WORLD: Frame = (0.0, 0.0, 0.0)
# Tolerances of PlanResult.ok: boundary positions (m) and the box (m).
ENDPOINT_TOLERANCE = 0.01
BOUND_TOLERANCE = 1e-3


@dataclass(frozen=True)
class PlannerConfig:
    """Everything that configures a planner; hashable, from YAML via ``from_mapping``.

    Attributes:
        method: 'gd' (projected gradient descent, the paper's) or 'cem' (the baseline).
        iterations: GD's outer iterations (at most).
        learning_rate: GD's initial Adam step, metres of control-point motion.
        momentum: GD's Adam b1.
        batch: CEM samples per iteration (paper: 100 and 20).
        elite_fraction: CEM elite share.
        cem_iterations: CEM's iterations.
        cem_init_std: CEM's initial sigma, metres.
        seed: CEM's PRNG seed (a plan is deterministic given the seed).
        w_theta: paper's w_theta (paper: 0.05 and 0.2).
        epsilon: paper's epsilon, radians (36 deg; see ``costs.CostConfig``).
        w_stability: weight of c_s against c_r.
        w_acc: weight of the acceleration term of c_r.
        w_curv: weight of the squared-curvature term of c_r.
        use_stability: False: kinematic cost only (the ``--no-stability`` plan).
        pose_model: one of ``pose.MODELS``.
        warm_iterations: GD's Gauss-Newton iterations from the previous iterate's poses.
        detours: GD's lateral offsets (m) of the candidate starts besides the straight path.
        starts: GD's candidates that descend side by side.
        num_steps: trajectory samples K (paper: 100).
        dt: seconds between samples (paper: 0.2).
        order: polynomial degree per axis (paper: 10).
        rtol: GD's relative cost change of the stopping rule.
        xtol: GD's coefficient step (m) of the stopping rule.
        float32_grid: tabulate a FourierTerrain in float32 (see ``Planner.prepare``).
    """

    method: str = 'gd'
    iterations: int = 20
    learning_rate: float = 0.4
    momentum: float = 0.9
    batch: int = 100
    elite_fraction: float = 0.1
    cem_iterations: int = 30
    cem_init_std: float = 2.0
    seed: int = 0
    w_theta: float = 0.2
    epsilon: float = math.radians(36.0)
    w_stability: float = 20.0
    w_acc: float = 1.0
    w_curv: float = 1.0
    use_stability: bool = True
    pose_model: str = 'wheel3'
    warm_iterations: int = 2
    detours: tuple[float, ...] = (-3.0, -1.5, 1.5, 3.0)
    starts: int = 1
    num_steps: int = 100
    dt: float = 0.2
    order: int = 10
    rtol: float = 1e-3
    xtol: float = 2e-2
    float32_grid: bool = True

    def __post_init__(self) -> None:
        """Validate the method here; the parts validate their own options when built."""
        if self.method not in METHODS:
            raise ValueError(f'unknown planner method {self.method!r}; choose gd or cem')
        object.__setattr__(self, 'detours', tuple(float(d) for d in self.detours))
        self.cost_config()
        self.gd_settings()
        self.cem_settings()

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'PlannerConfig':
        """Build from a mapping (YAML / ROS parameters); unknown keys are a ValueError.

        Lists become tuples and numbers are cast to the field's type (YAML's 7 for 7.0).
        """
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f'unknown planner parameter(s): {", ".join(unknown)}')
        kwargs = {}
        for name, value in values.items():
            default = known[name].default
            if isinstance(default, bool):
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f'planner parameter {name} must be true or false, '
                                     f'got {value!r}')
                value = bool(value)
            elif isinstance(default, (int, float)):
                try:
                    cast = type(default)(value)
                except (TypeError, ValueError):
                    raise ValueError(f'planner parameter {name} must be a number, '
                                     f'got {value!r}') from None
                if isinstance(default, int) and cast != value:
                    raise ValueError(f'planner parameter {name} must be an integer, '
                                     f'got {value!r}')
                value = cast
            elif isinstance(default, tuple):
                value = tuple(value)
            kwargs[name] = value
        return cls(**kwargs)

    def cost_config(self) -> costs.CostConfig:
        """The objective's options."""
        return costs.CostConfig(
            w_acc=self.w_acc, w_curv=self.w_curv, w_stability=self.w_stability,
            w_theta=self.w_theta, epsilon=self.epsilon, use_stability=self.use_stability,
            pose_model=self.pose_model)

    def gd_settings(self) -> GDSettings:
        """The gradient descent's options."""
        return GDSettings(iterations=self.iterations, learning_rate=self.learning_rate,
                          momentum=self.momentum, rtol=self.rtol, xtol=self.xtol,
                          warm_iterations=self.warm_iterations, detours=self.detours,
                          starts=self.starts)

    def cem_settings(self) -> CEMSettings:
        """The CEM's options."""
        return CEMSettings(batch=self.batch, elite_fraction=self.elite_fraction,
                           iterations=self.cem_iterations, init_std=self.cem_init_std)


@dataclass(frozen=True)
class PlanResult:
    """One plan; NumPy arrays, K samples.

    Attributes:
        times: (K,) seconds from the start state.
        pos, vel, acc: (K, 2) planar positions (m), velocities (m/s), accelerations (m/s^2).
        yaw: (K,) heading, radians.
        poses: predicted ``pose.Pose`` along the plan (z, roll, pitch (K,), contacts (K, 4, 3),
            residual (K,), gaps (K, 4), converged (K,)), from a cold pose solve.
        theta: (K, 4) tip-over margins, radians (edges left, rear, right, front).
        min_tipover_angle_deg: worst-case margin min theta, degrees.
        kinematic_cost: c_r of the plan.
        stability_cost: w_stability c_s of the plan (evaluated even when not optimised).
        total_cost: the objective the optimiser minimised (c_r alone without stability).
        iterations: outer iterations run.
        solve_time_s: wall time of ``plan`` (terrain tabulation, optimisation, evaluation).
        compile_time_s: the planner's one-off compile time (``warmup``), NaN if not warmed.
        method: 'gd' or 'cem'.
        batch: CEM's batch size (0 for GD).
        use_stability: whether c_s was optimised.
        converged: the optimiser's stopping rule held (GD) / the distribution collapsed (CEM).
        ok: finite, starts and ends within 1 cm of the start and goal, inside the bounds.
        xi: (22,) the plan's coefficients (warm-start the next plan with the result).
        history: objective per iteration (GD) / best sample per iteration (CEM).
        problem: the query (start state, goal, bounds), in ``frame``.
        frame: (x, y, yaw) in the world of the planning frame of ``problem`` and ``xi``;
            (0, 0, 0) for a query in the world. The arrays above are in the world.
    """

    times: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    poses: pose_model.Pose
    theta: np.ndarray
    min_tipover_angle_deg: float
    kinematic_cost: float
    stability_cost: float
    total_cost: float
    iterations: int
    solve_time_s: float
    compile_time_s: float
    method: str
    batch: int
    use_stability: bool
    converged: bool
    ok: bool
    xi: np.ndarray
    history: tuple[float, ...]
    problem: PlanningProblem
    frame: Frame


Warm = Union[PlanResult, np.ndarray, None]


class Planner:
    """Configured planner: compile once (``warmup``), then ``plan`` any number of queries."""

    def __init__(self, config: PlannerConfig = PlannerConfig(),
                 vehicle: Vehicle = Vehicle()) -> None:
        """Build the basis, the projector and the optimiser; compiles nothing yet."""
        self.config = config
        self.vehicle = vehicle
        self.basis = make_basis(config.num_steps, config.dt, config.order)
        self.projector = Projector(self.basis)
        cost = config.cost_config()
        if config.method == 'gd':
            self._optimizer: Union[GradientPlanner, CEMPlanner] = GradientPlanner(
                self.basis, vehicle, cost, config.gd_settings(), self.projector)
        else:
            self._optimizer = CEMPlanner(self.basis, vehicle, cost, config.cem_settings(),
                                         self.projector)
        self.compile_time_s = math.nan

    def prepare(self, terrain: pose_model.Terrain) -> pose_model.TerrainGrid:
        """The terrain as the 5 cm bicubic grid the pose solver uses (``pose.terrain_grid``).

        With ``config.float32_grid`` the table is built in float32 and then interpolated in
        float64: 4x faster to build, heights within 1e-6 m and slopes within 5e-5 of the
        float64 table.
        """
        if isinstance(terrain, pose_model.TerrainGrid):
            return terrain
        if not isinstance(terrain, FourierTerrain):
            raise TypeError(f'terrain must be a FourierTerrain or a pose.TerrainGrid, '
                            f'got {type(terrain).__name__}')
        if self.config.float32_grid:
            return _float32_grid(terrain)
        return pose_model.terrain_grid(terrain)

    def warmup(self, num_frequencies: int = DEFAULT_FREQUENCIES) -> float:
        """Compile for the fixed shapes with a flat terrain; returns (and keeps) the seconds.

        ``num_frequencies`` is N of the terrains to come (the grid build compiles per N).
        """
        started = time.perf_counter()
        zeros = jnp.zeros(num_frequencies)
        flat = FourierTerrain(
            cos_freqs=jnp.zeros((num_frequencies, 2)), a=zeros,
            sin_freqs=jnp.zeros((num_frequencies, 2)), b=zeros, center=jnp.zeros(2),
            radius=jnp.asarray(7.0))
        problem = PlanningProblem((-1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (1.0, 0.0),
                                  (-3.0, -3.0), (3.0, 3.0))
        self.plan(flat, problem)
        self.compile_time_s = time.perf_counter() - started
        return self.compile_time_s

    def plan(self, terrain: pose_model.Terrain, problem: PlanningProblem, warm: Warm = None,
             frame: Optional[Frame] = None) -> PlanResult:
        """Optimise one query on a fitted terrain (``FourierTerrain`` or its grid).

        Args:
            terrain: the fitted patch (world frame).
            problem: the query, in ``frame``.
            warm: a previous ``PlanResult`` (moved into ``frame`` if it was planned in
                another) or a bare xi in ``frame``: GD adds it to its candidate starts, CEM
                centres its first batch on it; it is re-projected onto this problem.
            frame: (x, y, yaw) in the world of the frame ``problem`` is written in, e.g. from
                ``goal_aligned_problem``; None: the world. The box bounds the positions along
                that frame's axes; the result's trajectory is in the world either way.
        """
        started = time.perf_counter()
        frame = WORLD if frame is None else tuple(float(v) for v in frame)
        grid = self.prepare(terrain)
        if isinstance(warm, PlanResult):
            warm = transform_xi(warm.xi, warm.frame, frame)
        if isinstance(self._optimizer, GradientPlanner):
            solution = self._optimizer.solve(grid, problem, warm, np.asarray(frame))
            batch = 0
        else:
            key = jax.random.PRNGKey(self.config.seed)
            solution = self._optimizer.solve(grid, problem, key, warm, np.asarray(frame))
            batch = self.config.batch
        evaluation = solution.evaluation
        solve_time = time.perf_counter() - started
        kinematic = float(evaluation.kinematic)
        stability = float(evaluation.stability)
        pos = np.asarray(evaluation.pos)
        return PlanResult(
            times=np.asarray(self.basis.times), pos=pos, vel=np.asarray(evaluation.vel),
            acc=np.asarray(evaluation.acc), yaw=np.asarray(evaluation.yaw),
            poses=jax.tree.map(np.asarray, evaluation.pose), theta=np.asarray(evaluation.theta),
            min_tipover_angle_deg=float(evaluation.min_tipover_angle_deg),
            kinematic_cost=kinematic, stability_cost=stability,
            total_cost=float(evaluation.total),
            iterations=solution.iterations, solve_time_s=solve_time,
            compile_time_s=self.compile_time_s, method=self.config.method, batch=batch,
            use_stability=self.config.use_stability, converged=solution.converged,
            ok=_feasible(pos, evaluation, problem, frame), xi=np.asarray(solution.xi),
            history=solution.history, problem=problem, frame=frame)


@jax.jit
def _float32_grid(terrain: FourierTerrain) -> pose_model.TerrainGrid:
    """``pose.terrain_grid`` built in float32, returned in float64."""
    grid = pose_model.terrain_grid(jax.tree.map(lambda a: a.astype(jnp.float32), terrain))
    return pose_model.TerrainGrid(
        table=grid.table.astype(jnp.float64),
        origin=terrain.center.astype(jnp.float64) - pose_model.GRID_HALF_SIZE,
        resolution=jnp.asarray(pose_model.GRID_RESOLUTION, jnp.float64))


def transform_xi(xi: np.ndarray, from_frame: Frame, to_frame: Frame) -> np.ndarray:
    """Coefficients xi (22,) of a trajectory re-expressed from one planning frame in another.

    Exact: Bernstein coefficients are control points, and the curve of rigidly moved control
    points is the rigidly moved curve.
    """
    points = np.asarray(xi, dtype=float).reshape(2, -1).T
    world = points @ _rotation(from_frame[2]).T + np.asarray(from_frame[:2])
    local = (world - np.asarray(to_frame[:2])) @ _rotation(to_frame[2])
    return local.T.reshape(-1)


def _rotation(yaw: float) -> np.ndarray:
    """The 2-D rotation matrix by ``yaw`` (NumPy: no JAX dispatch on the replan path)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def goal_aligned_problem(center: tuple[float, float], start_pos: tuple[float, float],
                         start_vel: tuple[float, float], start_acc: tuple[float, float],
                         goal_pos: tuple[float, float], radius: float = PATCH_RADIUS,
                         margin: float = 0.0,
                         width_fraction: float = 0.514) -> tuple[PlanningProblem, Frame]:
    """A query in the frame at ``center`` whose x axis points from the start to the goal.

    The paper bounds x_k, y_k by a box; in this frame the box inscribed in the patch circle
    (radius - margin) can be a rectangle elongated towards the goal: half sizes (L, W) with
    L^2 + W^2 = (radius - margin)^2 and W = ``width_fraction`` (radius - margin), 6.0 m x
    3.6 m for the full 7 m patch (the axis-aligned square: 4.95 m x 4.95 m). Goals up to L
    from the centre in any direction are then reachable, at the price of lateral room.

    Returns:
        (problem, frame): pass both to ``Planner.plan``; PlanningError as for any query
        (e.g. a goal beyond L).
    """
    if not 0.0 < width_fraction < 1.0:
        raise PlanningError(f'width_fraction must be in (0, 1), got {width_fraction!r}')
    reach = radius - margin
    if not (math.isfinite(reach) and reach > 0.0 and margin >= 0.0):
        raise PlanningError(f'the patch radius ({radius!r}) must exceed the margin ({margin!r})')
    travel = np.subtract(goal_pos, start_pos)
    yaw = float(np.arctan2(travel[1], travel[0])) if np.hypot(*travel) > 1e-9 else 0.0
    frame = (float(center[0]), float(center[1]), yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    to_local = np.array([[c, -s], [s, c]])  # row vectors: v_local = v_world @ R

    def local(point, origin=(0.0, 0.0)):
        return tuple(float(v) for v in (np.subtract(point, origin) @ to_local))

    half = np.array([math.sqrt(1.0 - width_fraction ** 2), width_fraction]) * reach
    problem = PlanningProblem(local(start_pos, center), local(start_vel), local(start_acc),
                              local(goal_pos, center), -half, half)
    return problem, frame


def _feasible(pos: np.ndarray, evaluation: costs.Evaluation, problem: PlanningProblem,
              frame: Frame) -> bool:
    """Finite, on the start and the goal to 1 cm, inside the bounds to 1 mm (in ``frame``)."""
    arrays = [pos, evaluation.yaw, evaluation.theta, evaluation.pose.z, evaluation.pose.roll,
              evaluation.pose.pitch]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        return False
    pos = (pos - np.asarray(frame[:2])) @ _rotation(frame[2])
    ends = (np.hypot(*(pos[0] - problem.start_pos)) < ENDPOINT_TOLERANCE
            and np.hypot(*(pos[-1] - problem.goal_pos)) < ENDPOINT_TOLERANCE)
    inside = (np.all(pos >= np.asarray(problem.lower_xy) - BOUND_TOLERANCE)
              and np.all(pos <= np.asarray(problem.upper_xy) + BOUND_TOLERANCE))
    return bool(ends and inside)


def plan_result_to_json(result: PlanResult) -> dict[str, Any]:
    """DESIGN.md's ``plan`` JSON: trajectory rows, worst-case margin, timings, costs."""
    theta_deg = np.degrees(result.theta)
    poses = result.poses
    rows = [{'t': float(result.times[k]), 'x': float(result.pos[k, 0]),
             'y': float(result.pos[k, 1]), 'z': float(poses.z[k]), 'yaw': float(result.yaw[k]),
             'roll': float(poses.roll[k]), 'pitch': float(poses.pitch[k]),
             'tipover_deg': [float(a) for a in theta_deg[k]]}
            for k in range(len(result.times))]

    def number(value: float) -> Optional[float]:
        return float(value) if math.isfinite(value) else None

    return {
        'trajectory': rows,
        'min_tipover_angle_deg': float(result.min_tipover_angle_deg),
        'max_abs_roll_deg': float(np.degrees(np.max(np.abs(poses.roll)))),
        'max_abs_pitch_deg': float(np.degrees(np.max(np.abs(poses.pitch)))),
        'max_residual_m': float(np.max(poses.residual)),
        'solve_time_s': float(result.solve_time_s),
        'compile_time_s': number(result.compile_time_s),
        'iterations': int(result.iterations),
        'method': result.method,
        'batch': int(result.batch),
        'use_stability': bool(result.use_stability),
        'converged': bool(result.converged),
        'ok': bool(result.ok),
        'frame': [float(v) for v in result.frame],
        'costs': {'kinematic': float(result.kinematic_cost),
                  'stability': float(result.stability_cost),
                  'total': float(result.total_cost)},
    }
