"""Planner facade for the command line and the ROS node: configure, compile once, plan.

``Planner(config, vehicle)`` builds the Bernstein basis, the OSQP projector and the chosen
optimiser (``planner_gd.GradientPlanner`` or ``planner_cem.CEMPlanner``); ``warmup()``
compiles every jitted function for the fixed shapes (K samples, the 5 cm terrain grid of
``pose.terrain_grid``), so the first real plan runs at full speed. ``plan(terrain, problem)``
tabulates the fitted Fourier model on that grid (or takes a grid), optimises, re-evaluates
the chosen trajectory with a cold pose solve and returns a ``PlanResult`` of NumPy arrays.

Planning frame: the paper bounds x_k, y_k by an axis-aligned box. ``plan`` also takes the
query in a rotated and shifted frame (``goal_aligned_problem``: x axis from the start to the
goal), where the box inscribed in the 7 m patch less the vehicle's reach is a 6 m x 2 m
rectangle elongated towards the goal instead of the 4.5 m square; ``PlanningProblem`` keeps
its meaning (an axis-aligned box in the coordinates it is written in) and the trajectory
comes back in the world.

Horizon: the paper's fixed 19.8 s (K = 100 samples 0.2 s apart) is the basis's; a query's
``duration`` plays the same basis over another horizon (``trajectory`` module docstring), so
one compiled planner serves every duration. ``horizon_duration`` sizes it from the distance
and a nominal speed.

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
from uneven_planner.core.planner_gd import GDSettings, GradientPlanner, timing
from uneven_planner.core.planning_problem import PlanningError, PlanningProblem
from uneven_planner.core.program_cache import Program
from uneven_planner.core.projection import Projector
from uneven_planner.core.stability import com_world, tipover_angles
from uneven_planner.core.terrain import FourierTerrain, PATCH_RADIUS
from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL, empty_terrain, TERRAIN_MODELS
from uneven_planner.core.trajectory import make_basis
from uneven_planner.core.vehicle import Vehicle

METHODS = ('gd', 'cem')
# Poses per at-rest call (``Planner.at_rest``): the local goal's 2 x 32 x 3 (nav.local_goal)
# in one; a turn in place's 19 headings padded to it rather than a second program.
AT_REST_BATCH = 192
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
        replan_iterations: GD's outer iterations (at most) of a warm-started solve.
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
        max_speed: the base's top speed, m/s (``costs.CostConfig``; also the speed the
            horizon of ``horizon_duration`` is sized for).
        max_accel: the largest planned change of speed, m/s^2.
        max_yaw_rate: the largest planned yaw rate, rad/s.
        w_limits: weight of the limit cost (0: the paper's objective, no limits).
        w_clearance: weight of the body-clearance cost c_b (0: the paper's objective).
        clearance_margin: height (m) of the underside above the ground below which c_b acts.
        terrain_model: the patch's terrain model, one of ``terrain_fit.TERRAIN_MODELS``
            ('residual': Fourier plus a 0.1 m residual spline; 'fourier': the paper's).
    """

    method: str = 'gd'
    iterations: int = 20
    replan_iterations: int = 4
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
    max_speed: float = 1.0
    max_accel: float = 1.0
    max_yaw_rate: float = 1.0
    w_limits: float = 100.0
    w_clearance: float = 200.0
    clearance_margin: float = 0.08
    terrain_model: str = DEFAULT_TERRAIN_MODEL

    def __post_init__(self) -> None:
        """Validate the method here; the parts validate their own options when built."""
        if self.method not in METHODS:
            raise ValueError(f'unknown planner method {self.method!r}; choose gd or cem')
        if self.terrain_model not in TERRAIN_MODELS:
            raise ValueError(f'unknown terrain model {self.terrain_model!r}; choose one of '
                             f'{", ".join(TERRAIN_MODELS)}')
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
            pose_model=self.pose_model, max_speed=self.max_speed, max_accel=self.max_accel,
            max_yaw_rate=self.max_yaw_rate, w_limits=self.w_limits,
            w_clearance=self.w_clearance, clearance_margin=self.clearance_margin)

    def gd_settings(self) -> GDSettings:
        """The gradient descent's options."""
        return GDSettings(iterations=self.iterations,
                          replan_iterations=self.replan_iterations,
                          learning_rate=self.learning_rate,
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
        times: (K,) seconds from the start state (over the query's ``duration``).
        pos, vel, acc: (K, 2) planar positions (m), velocities (m/s), accelerations (m/s^2).
        yaw: (K,) heading, radians.
        poses: predicted ``pose.Pose`` along the plan (z, roll, pitch (K,), contacts (K, 4, 3),
            residual (K,), gaps (K, 4), converged (K,)), from a cold pose solve.
        theta: (K, 4) tip-over margins, radians (edges left, rear, right, front).
        min_tipover_angle_deg: worst-case margin min theta, degrees.
        kinematic_cost: c_r of the plan.
        stability_cost: w_stability c_s of the plan (evaluated even when not optimised).
        limit_cost: w_limits c_l of the plan (speed, acceleration, yaw-rate excesses).
        clearance_cost: w_clearance c_b of the plan (the underside within the margin).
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
    limit_cost: float
    clearance_cost: float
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
        self._at_rest = Program(self._at_rest_impl, 'at_rest', (vehicle, config.pose_model))
        self._prepared: Optional[tuple[FourierTerrain, pose_model.TerrainGrid]] = None

    def _at_rest_impl(self, terrain, x, y, yaw):
        """Smallest margin (rad) and the poses at rest at (x, y, yaw)."""
        poses = pose_model.predict_poses(terrain, self.vehicle, x, y, yaw,
                                         model=self.config.pose_model)
        com = com_world(poses.z, poses.roll, poses.pitch, yaw, x, y, self.vehicle)
        theta = tipover_angles(poses.contacts, com, jnp.zeros_like(com), self.vehicle.mass)
        return jnp.min(theta, axis=-1), poses

    def at_rest(self, terrain: pose_model.Terrain, x: np.ndarray, y: np.ndarray,
                yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray, pose_model.Pose]:
        """(smallest tip-over margin in degrees, four-wheel residual in m, poses) at rest.

        Whether a goal is safe to stop at, judged as the planner judges its plans (its pose
        model, the force-angle measure with nu = m g), not by a slope; the poses (z, roll,
        pitch) for the chassis' clearance. The arrays broadcast; they are judged in chunks of
        ``AT_REST_BATCH`` poses (the last one padded), so one program serves every count.
        """
        grid = self.prepare(terrain)
        x, y, yaw = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, yaw)))
        shape, count = x.shape, x.size
        padded = -(-max(count, 1) // AT_REST_BATCH) * AT_REST_BATCH
        planar = np.zeros((3, padded))
        planar[:, :count] = x.ravel(), y.ravel(), yaw.ravel()
        planar[:, count:] = planar[:, :1]  # a real pose: no NaN from the padding
        parts = [self._at_rest(grid, *planar[:, i:i + AT_REST_BATCH])
                 for i in range(0, padded, AT_REST_BATCH)]
        theta, poses = jax.tree.map(
            lambda *a: np.concatenate([np.asarray(v) for v in a])[:count].reshape(
                shape + np.shape(a[0])[1:]), *parts)
        return np.degrees(theta), poses.residual, poses

    def compile_ahead(self, terrain: Optional[FourierTerrain] = None,
                      at_rest: bool = True) -> None:
        """Start compiling the planner's programs on background threads (``Program.ahead``).

        The GD ranking and step, and with ``at_rest`` the at-rest judge, for the shapes of
        ``terrain`` (None: the terrain model's ``empty_terrain``): on a cold start one
        program's tracing, which holds the GIL, runs beside another's compile, and beside the
        caller's work (the node's first terrain fit). The first call of each waits for it.
        """
        if terrain is None:
            terrain = empty_terrain(None, self.config.terrain_model)
        grid = self.prepare(terrain)
        if isinstance(self._optimizer, GradientPlanner):  # the longest first
            self._optimizer.compile_ahead(grid)
        if at_rest:
            self._at_rest.ahead(grid, *np.zeros((3, AT_REST_BATCH)))

    def evaluate(self, terrain: pose_model.Terrain, result: 'PlanResult') -> costs.Evaluation:
        """The plan ``result`` (its coefficients, frame and timing) on another terrain.

        A kept plan is re-checked this way against each new terrain fit: its margins and
        residuals where the newest cloud says the ground is. NumPy arrays.
        """
        scale, yaw = timing(self.basis, result.problem)
        xis = np.asarray(result.xi, dtype=float)[None]
        evaluation = self._optimizer.evaluate(xis, self.prepare(terrain),
                                              np.asarray(result.frame), scale, yaw)
        return jax.tree.map(lambda a: np.asarray(a)[0], evaluation)

    def prepare(self, terrain: pose_model.Terrain) -> pose_model.TerrainGrid:
        """The terrain as the bicubic grid the pose solver uses (``pose.terrain_grid``).

        5 cm nodes for the Fourier series alone, the residual spline's 0.1 m knots with it.
        With ``config.float32_grid`` the table is built in float32 and then interpolated in
        float64: 4x faster to build, heights within 1e-6 m and slopes within 5e-5 of the
        float64 table. The last terrain's table is kept: re-checks and plans of one cycle
        on one fit tabulate it once.
        """
        if isinstance(terrain, pose_model.TerrainGrid):
            return terrain
        if not isinstance(terrain, FourierTerrain):
            raise TypeError(f'terrain must be a FourierTerrain or a pose.TerrainGrid, '
                            f'got {type(terrain).__name__}')
        if self._prepared is not None and self._prepared[0] is terrain:
            return self._prepared[1]  # a cycle's checks and plan share one tabulation
        if self.config.float32_grid:
            grid = _float32_grid(terrain)
        else:
            grid = pose_model.terrain_grid(terrain)
        self._prepared = (terrain, grid)
        return grid

    def warmup(self, num_frequencies: Optional[int] = None) -> float:
        """Compile for the fixed shapes with a flat terrain; returns (and keeps) the seconds.

        ``num_frequencies`` is N of the terrains to come (the grid build compiles per N;
        None: the terrain model's, ``terrain_fit.MODEL_FREQUENCIES``).
        """
        started = time.perf_counter()
        flat = empty_terrain(num_frequencies, self.config.terrain_model)
        self.compile_ahead(flat, at_rest=False)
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
        duration = self.basis.duration if problem.duration is None else problem.duration
        return PlanResult(
            times=np.asarray(self.basis.times) * (duration / self.basis.duration), pos=pos,
            vel=np.asarray(evaluation.vel),
            acc=np.asarray(evaluation.acc), yaw=np.asarray(evaluation.yaw),
            poses=jax.tree.map(np.asarray, evaluation.pose), theta=np.asarray(evaluation.theta),
            min_tipover_angle_deg=float(evaluation.min_tipover_angle_deg),
            kinematic_cost=kinematic, stability_cost=stability,
            limit_cost=float(evaluation.limits),
            clearance_cost=float(evaluation.clearance), total_cost=float(evaluation.total),
            iterations=solution.iterations, solve_time_s=solve_time,
            compile_time_s=self.compile_time_s, method=self.config.method, batch=batch,
            use_stability=self.config.use_stability, converged=solution.converged,
            ok=_feasible(pos, evaluation, problem, frame), xi=np.asarray(solution.xi),
            history=solution.history, problem=problem, frame=frame)


def _float32_grid(terrain: FourierTerrain) -> pose_model.TerrainGrid:
    """``pose.terrain_grid`` built in float32, returned in float64."""
    return pose_model.terrain_grid(terrain, table_dtype=jnp.float32)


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
                         margin: float = 0.0, half_width: float = 2.0,
                         duration: Optional[float] = None,
                         start_yaw: Optional[float] = None) -> tuple[PlanningProblem, Frame]:
    """A query in the frame at ``center`` whose x axis points from the start to the goal.

    The paper bounds x_k, y_k by a box; in this frame the box is a rectangle inscribed in the
    patch disc less ``margin`` (radius r = radius - margin), elongated towards the goal: half
    sizes (L, W) with L^2 + W^2 = r^2 and W = ``half_width`` (6.08 m x 2 m for a 7 m patch
    less 0.6 m; the axis-aligned square is 4.5 m x 4.5 m), narrowed where a goal lies beyond
    L and widened where the start-goal line passes farther than W from the centre, so any
    goal up to ~r from the centre, in any direction, can be planned to.

    Returns:
        (problem, frame): pass both to ``Planner.plan``; PlanningError for a start or goal
        the disc cannot hold with the line between them.
    """
    reach = radius - margin
    if not (math.isfinite(reach) and reach > 0.0 and margin >= 0.0):
        raise PlanningError(f'the patch radius ({radius!r}) must exceed the margin ({margin!r})')
    if not (math.isfinite(half_width) and half_width > 0.0):
        raise PlanningError(f'half_width must be a positive number, got {half_width!r}')
    travel = np.subtract(goal_pos, start_pos)
    yaw = float(np.arctan2(travel[1], travel[0])) if np.hypot(*travel) > 1e-9 else 0.0
    frame = (float(center[0]), float(center[1]), yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    to_local = np.array([[c, -s], [s, c]])  # row vectors: v_local = v_world @ R

    def local(point, origin=(0.0, 0.0)):
        return tuple(float(v) for v in (np.subtract(point, origin) @ to_local))

    start, goal = local(start_pos, center), local(goal_pos, center)
    along = max(abs(start[0]), abs(goal[0])) + 0.02
    lateral = abs(start[1]) + 0.02  # start and goal share it: the x axis is along them
    widest = math.sqrt(max(reach ** 2 - along ** 2, 0.0))
    width = min(max(half_width, lateral), widest)
    if width < lateral:
        raise PlanningError(
            f'goal ({goal_pos[0]:.2f}, {goal_pos[1]:.2f}) is beyond the planning region: the '
            f'patch of radius {radius:g} m around ({center[0]:.2f}, {center[1]:.2f}) less '
            f'{margin:.2f} m')
    half = np.array([math.sqrt(reach ** 2 - width ** 2), width])
    problem = PlanningProblem(start, local(start_vel), local(start_acc), goal, -half, half,
                              duration=duration, start_yaw=start_yaw)
    return problem, frame


def horizon_duration(distance: float, start_speed: float, speed: float, accel: float,
                     longest: float, shortest: float = 2.0) -> float:
    """The horizon T of a plan over ``distance`` m at a nominal ``speed``, from ``start_speed``.

    A trapezoidal profile's time: from the start speed to ``speed`` and down to rest at
    ``accel`` with a cruise between (a triangle when the distance is short), clipped to
    [``shortest``, ``longest``]. Re-planned every cycle from the current state, such a
    horizon keeps the plans at the nominal speed, where a fixed one lets them linger near
    their start (each new plan saves its speed for a horizon that never comes).
    """
    values = (distance, start_speed, speed, accel, longest, shortest)
    if not all(math.isfinite(v) for v in values) or min(speed, accel, longest, shortest) <= 0:
        raise PlanningError(f'horizon_duration needs finite, positive values, got {values!r}')
    start_speed = min(abs(start_speed), speed)
    up = (speed - start_speed) / accel
    down = speed / accel
    ramps = 0.5 * (start_speed + speed) * up + 0.5 * speed * down
    if ramps <= distance:
        total = up + down + (distance - ramps) / speed
    else:  # a triangle: the peak v solves (v^2 - v0^2) / 2a + v^2 / 2a = distance
        peak = math.sqrt(max(accel * distance + 0.5 * start_speed ** 2, 0.0))
        total = (peak - start_speed) / accel + peak / accel
    return float(min(max(total, shortest), longest))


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
        'duration_s': float(result.times[-1]),
        'max_speed_mps': float(np.max(np.hypot(result.vel[:, 0], result.vel[:, 1]))),
        'costs': {'kinematic': float(result.kinematic_cost),
                  'stability': float(result.stability_cost),
                  'limits': float(result.limit_cost),
                  'clearance': float(result.clearance_cost),
                  'total': float(result.total_cost)},
    }
