"""Polynomial trajectory of the paper (x_k, y_k) = (W c_x, W c_y), in a Bernstein basis.

Each axis is a polynomial of degree ``order`` (10 in the paper, 11 coefficients), sampled at
``num_steps`` instants t_k = k dt, k = 0 .. num_steps - 1 (100 steps of 0.2 s by default).
The horizon is T = (num_steps - 1) dt (19.8 s by default): sample 0 is the start state and the
last sample is the goal, so the boundary conditions sit exactly on samples.

The basis is the Bernstein polynomials B_i(s) = C(n, i) s^i (1 - s)^(n - i) of the normalised
time s = t / T in [0, 1]: the sampled matrix W has condition number ~5.5e2 where raw monomials
t^i have ~1e14, and the coefficients are control points in metres (the curve stays in their
convex hull). Derivative matrices are in real time units (chain rule 1 / T per derivative).

Horizon duration: the basis is built for one duration T0 (the paper's 19.8 s), but a plan may
last any T: time t = (T / T0) t0 maps the basis's time t0 onto the plan's, so positions are
the same control points, velocities scale by ``time_scale`` s = T0 / T and accelerations by
s^2. The sampled matrices, the projection QP and its factorisation stay those of T0; only the
boundary values change (a start velocity v is v / s in the basis's time). The functions that
return rates take ``time_scale``.

The parameter vector xi = [c_x, c_y] stacks the two axes, shape (2 (order + 1),) = (22,).
Every function takes jax or numpy arrays, is jit-compatible and accepts leading batch axes
on xi where it says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import comb


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TrajectoryBasis:
    """Sampled Bernstein basis and its time derivatives; a JAX pytree with static sizes.

    Attributes:
        W: (num_steps, order + 1) positions, p_k = W c.
        Wd: (num_steps, order + 1) velocities in m/s, v_k = Wd c.
        Wdd: (num_steps, order + 1) accelerations in m/s^2, a_k = Wdd c.
        times: (num_steps,) sample times t_k = k dt in seconds, from 0 to ``duration``.
        num_steps: number of samples K (static).
        dt: sampling time in seconds (static).
        order: polynomial degree n per axis (static).
    """

    W: jax.Array
    Wd: jax.Array
    Wdd: jax.Array
    times: jax.Array
    num_steps: int = field(metadata={'static': True})
    dt: float = field(metadata={'static': True})
    order: int = field(metadata={'static': True})

    @property
    def duration(self) -> float:
        """Horizon T = (num_steps - 1) dt in seconds, the time of the last sample."""
        return (self.num_steps - 1) * self.dt

    @property
    def num_coeffs(self) -> int:
        """Length of xi: order + 1 coefficients per axis, two axes."""
        return 2 * (self.order + 1)


def _bernstein(s: np.ndarray, order: int) -> np.ndarray:
    """Bernstein polynomials of degree ``order`` at s, shape (len(s), order + 1)."""
    i = np.arange(order + 1)
    return comb(order, i) * s[:, None] ** i * (1.0 - s[:, None]) ** (order - i)


def _difference(order: int) -> np.ndarray:
    """Map degree-``order`` Bernstein coefficients to those of the s-derivative."""
    d = np.zeros((order, order + 1))
    d[np.arange(order), np.arange(order)] = -order
    d[np.arange(order), np.arange(order) + 1] = order
    return d


def make_basis(num_steps: int = 100, dt: float = 0.2, order: int = 10) -> TrajectoryBasis:
    """Sample the degree-``order`` Bernstein basis at t_k = k dt, k < num_steps."""
    if order < 5:
        raise ValueError(f'order must be at least 5 for 6 boundary conditions, got {order}')
    if num_steps <= order:
        raise ValueError(f'num_steps must exceed order ({order}), got {num_steps}')
    if not np.isfinite(dt) or dt <= 0.0:
        raise ValueError(f'dt must be a positive number, got {dt!r}')
    s = np.linspace(0.0, 1.0, num_steps)
    duration = (num_steps - 1) * dt
    d1 = _difference(order)
    d2 = _difference(order - 1) @ d1
    return TrajectoryBasis(
        W=jnp.asarray(_bernstein(s, order)),
        Wd=jnp.asarray(_bernstein(s, order - 1) @ d1 / duration),
        Wdd=jnp.asarray(_bernstein(s, order - 2) @ d2 / duration**2),
        times=jnp.asarray(dt * np.arange(num_steps)),
        num_steps=int(num_steps), dt=float(dt), order=int(order))


def _axes(basis: TrajectoryBasis, xi: jax.Array) -> jax.Array:
    """Reshape (..., 2 (n + 1)) coefficients to (..., 2, n + 1)."""
    xi = jnp.asarray(xi)
    return xi.reshape(*xi.shape[:-1], 2, basis.order + 1)


def _apply(matrix: jax.Array, coeffs: jax.Array) -> jax.Array:
    """Sample one basis matrix for (..., 2, n + 1) coefficients, giving (..., K, 2)."""
    return jnp.einsum('kj,...aj->...ka', matrix, coeffs)


def evaluate(basis: TrajectoryBasis, xi: jax.Array,
             time_scale: jax.Array = 1.0) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Positions, velocities and accelerations, each (..., K, 2), of xi of shape (..., 22).

    ``time_scale`` s = T0 / T plays the basis (duration T0) over a horizon T.
    """
    c = _axes(basis, xi)
    return (_apply(basis.W, c), time_scale * _apply(basis.Wd, c),
            time_scale ** 2 * _apply(basis.Wdd, c))


def heading(vel: jax.Array) -> jax.Array:
    """Heading alpha_k = atan2(vy_k, vx_k) in (-pi, pi], shape (..., K), from (..., K, 2).

    Ill-defined where the speed is ~0: at a start or goal at rest the velocity is solver noise
    (~1e-7 m/s after the projection) and its direction, and gradient, are arbitrary. Use
    ``robust_heading`` for anything fed to the pose predictor.
    """
    return jnp.arctan2(vel[..., 1], vel[..., 0])


def robust_heading(vel: jax.Array, min_speed: float = 1e-2,
                   fallback: float = 0.0) -> jax.Array:
    """Heading with at-rest samples carrying the nearest moving sample's heading, (K,).

    Samples slower than ``min_speed`` (m/s) take the heading of the nearest sample that is
    at least that fast, so the yaw at a start or goal at rest is the direction the path
    leaves or arrives in (the limit direction), not noise, and its gradient is bounded by
    1 / min_speed. A trajectory with no sample that fast (it moves a few cm in all) gets
    ``fallback`` everywhere, e.g. the odometry yaw.
    Takes one trajectory's (K, 2) velocities; vmap for batches.
    """
    num_steps = vel.shape[0]
    speed = jnp.linalg.norm(vel, axis=-1)
    moving = speed >= min_speed
    safe = jnp.where(moving[:, None], vel, jnp.array([1.0, 0.0]))
    raw = jnp.arctan2(safe[:, 1], safe[:, 0])
    idx = jnp.arange(num_steps)
    prev = jax.lax.cummax(jnp.where(moving, idx, -1))
    nxt = jax.lax.cummin(jnp.where(moving, idx, num_steps), reverse=True)
    use_next = (prev < 0) | ((nxt < num_steps) & (nxt - idx < idx - prev))
    source = jnp.clip(jnp.where(use_next, nxt, prev), 0, num_steps - 1)
    return jnp.where(moving.any(), raw[source], fallback)


def body_heading(vel: jax.Array, min_speed: float = 1e-2, fallback: float = 0.0,
                 start_yaw: jax.Array = jnp.nan) -> jax.Array:
    """Heading of the body along a trajectory that may drive backwards, (K,).

    ``robust_heading`` is the direction of travel; a skid-steer body that backs up keeps
    its heading, and one that stops and reverses (a cusp) does not turn by pi. So the body
    heading follows the direction of travel modulo pi (each step's change wrapped into
    [-pi/2, pi/2)), starting from the travel direction or its reverse, whichever is nearer
    ``start_yaw``. A NaN ``start_yaw`` (the default) starts forward: at a start from rest
    the robot turns onto the direction it leaves in, as before.
    """
    travel = robust_heading(vel, min_speed, fallback)
    steps = jnp.mod(jnp.diff(travel) + 0.5 * jnp.pi, jnp.pi) - 0.5 * jnp.pi
    flip = jnp.round((start_yaw - travel[0]) / jnp.pi) * jnp.pi
    first = travel[0] + jnp.where(jnp.isnan(start_yaw), 0.0, flip)
    return jnp.concatenate([first[None], first + jnp.cumsum(steps)])


def boundary_constraints(basis: TrajectoryBasis, start_pos: jax.Array, start_vel: jax.Array,
                         start_acc: jax.Array,
                         goal_pos: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Equalities A_eq xi = b_eq, (12, 22) and (12,): start state, goal at rest.

    Rows 0-5 constrain x, rows 6-11 y, each in the order start position, velocity,
    acceleration (the odometry state at t = 0), goal position, velocity = 0,
    acceleration = 0 (at t = T).
    """
    rows = jnp.stack([basis.W[0], basis.Wd[0], basis.Wdd[0],
                      basis.W[-1], basis.Wd[-1], basis.Wdd[-1]])
    zeros = jnp.zeros_like(rows)
    a_eq = jnp.block([[rows, zeros], [zeros, rows]])
    values = jnp.stack([jnp.asarray(start_pos, float), jnp.asarray(start_vel, float),
                        jnp.asarray(start_acc, float), jnp.asarray(goal_pos, float),
                        jnp.zeros(2), jnp.zeros(2)])
    return a_eq, values.T.reshape(-1)


def bound_constraints(basis: TrajectoryBasis, lower_xy: jax.Array,
                      upper_xy: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Inequalities A xi <= b, (4K, 22) and (4K,): lower <= x_k, y_k <= upper at every sample.

    Row blocks of K: x_k <= upper_x, -x_k <= -lower_x, y_k <= upper_y, -y_k <= -lower_y.
    """
    w = basis.W
    zeros = jnp.zeros_like(w)
    a = jnp.block([[w, zeros], [-w, zeros], [zeros, w], [zeros, -w]])
    lower = jnp.asarray(lower_xy, float)
    upper = jnp.asarray(upper_xy, float)
    ones = jnp.ones(basis.num_steps)
    b = jnp.concatenate([upper[0] * ones, -lower[0] * ones, upper[1] * ones, -lower[1] * ones])
    return a, b


def initial_guess(basis: TrajectoryBasis, start_pos: jax.Array, start_vel: jax.Array,
                  start_acc: jax.Array, goal_pos: jax.Array) -> jax.Array:
    """Minimum-acceleration xi (22,) meeting the boundary conditions; a straight line from rest.

    Minimises sum_k |a_k|^2 subject to ``boundary_constraints`` in closed form (the KKT system
    of the equality-constrained least squares, per axis). The position bounds are not imposed:
    project the result. Both axes share one profile, so a start at rest gives a straight line.
    """
    duration = basis.duration
    # Solve in normalised time (d/ds) with unit-scaled rows: the same minimiser, and a KKT
    # matrix of condition ~5e3 instead of ~1e11 in seconds.
    wdd = basis.Wdd * duration**2
    rows = jnp.stack([basis.W[0], basis.Wd[0] * duration, wdd[0],
                      basis.W[-1], basis.Wd[-1] * duration, wdd[-1]])
    scale = jnp.array([1.0, duration, duration**2])[:, None]
    values = jnp.concatenate([
        jnp.stack([jnp.asarray(start_pos, float), jnp.asarray(start_vel, float),
                   jnp.asarray(start_acc, float)]) * scale,
        jnp.stack([jnp.asarray(goal_pos, float), jnp.zeros(2), jnp.zeros(2)])])
    row_norm = jnp.abs(rows).max(axis=1, keepdims=True)
    hessian = wdd.T @ wdd
    n = basis.order + 1
    kkt = jnp.block([[hessian / jnp.abs(hessian).max(), (rows / row_norm).T],
                     [rows / row_norm, jnp.zeros((6, 6))]])
    rhs = jnp.concatenate([jnp.zeros((n, 2)), values / row_norm])
    coeffs = jnp.linalg.solve(kkt, rhs)[:n]
    return coeffs.T.reshape(-1)


def kinematic_cost(basis: TrajectoryBasis, xi: jax.Array, eps: float = 1e-3,
                   w_acc: float = 1.0, w_curv: float = 1.0,
                   time_scale: jax.Array = 1.0) -> jax.Array:
    """Paper's c_r = sum_k w_acc (ax^2 + ay^2) + w_curv kappa_k^2, for xi of shape (..., 22).

    kappa = (vx ay - vy ax) / (vx^2 + vy^2 + eps)^(3/2) is the curvature (1/m), regularised
    by eps (m^2/s^2) where the vehicle is at rest; squared as in DESIGN.md (the paper prints
    it unsquared, which would reward turning one way). Rates are in the plan's time
    (``time_scale``).
    """
    _, vel, acc = evaluate(basis, xi, time_scale)
    cross = vel[..., 0] * acc[..., 1] - vel[..., 1] * acc[..., 0]
    kappa = cross / (jnp.sum(vel**2, axis=-1) + eps) ** 1.5
    return jnp.sum(w_acc * jnp.sum(acc**2, axis=-1) + w_curv * kappa**2, axis=-1)


def controls(basis: TrajectoryBasis, xi: jax.Array, eps: float = 1e-6,
             time_scale: jax.Array = 1.0) -> tuple[jax.Array, jax.Array]:
    """Flat outputs to controls: speed |v| (m/s) and yaw rate (rad/s), each (..., K).

    yaw_rate = (vx ay - vy ax) / (vx^2 + vy^2 + eps): exact to 1% above 10 sqrt(eps) m/s
    (1 cm/s by default) and going smoothly to 0 at rest instead of dividing noise by noise.
    """
    _, vel, acc = evaluate(basis, xi, time_scale)
    speed_sq = jnp.sum(vel**2, axis=-1)
    cross = vel[..., 0] * acc[..., 1] - vel[..., 1] * acc[..., 0]
    return jnp.sqrt(speed_sq), cross / (speed_sq + eps)
