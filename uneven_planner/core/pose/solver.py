"""The pose solver: a small value (``Solver``) and Gauss-Newton on the least-squares forms.

A ``Solver`` says how a pose is solved (which model, how many steps, whether the steps or the
optimality condition are differentiated); it is hashable, so jit treats it as static, as
optimistix treats its solvers. Its implicit differentiation is ``implicit``, beside it.

From the flat start (z from the height under the centre, roll / pitch from the terrain normal
there) Gauss-Newton reaches 1e-10 in 4 iterations on smooth hills; the defaults
(``DEFAULT_ITERATIONS``) leave margin, and a warm start from a neighbouring pose needs
2-3. Unless the ``Solver`` is ``unrolled`` the iterations are not differentiated:
``implicit`` attaches the derivative of the solution.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp

from uneven_planner.core.pose.elementwise import _columns, _solve3, _vdot, _wsum
from uneven_planner.core.pose.forms import _world
from uneven_planner.core.pose.grid import surface

MODELS = ('paper', 'reduced', 'wheel', 'wheel3')
# The best match to the PyBullet Husky in validate-pose (one-sided three-wheel contact).
DEFAULT_MODEL = 'wheel3'
DEFAULT_ITERATIONS = {'paper': 4, 'reduced': 4, 'wheel': 4, 'wheel3': 2}


@dataclass(frozen=True)
class Solver:
    """How one pose is solved; hashable, so a static argument of the jitted predictors.

    Attributes:
        model: the pose model, one of ``MODELS`` (``forms``; ``'wheel3'`` is ``one_sided``).
        iterations: solver steps from the start (at least 1).
        unrolled: differentiate the iterations instead of the optimality condition
            (``implicit``): slower, a reference for the implicit gradients.
    """

    model: str
    iterations: int
    unrolled: bool = False


def make_solver(model: str, iterations: Optional[int], unrolled: bool = False) -> Solver:
    """Return the ``Solver`` of validated options; ``iterations`` None is the model's default.

    Raises:
        ValueError: for an unknown model or fewer than one iteration.
    """
    if model not in MODELS:
        raise ValueError(f'unknown pose model {model!r}; choose one of {", ".join(MODELS)}')
    iterations = DEFAULT_ITERATIONS[model] if iterations is None else int(iterations)
    if iterations < 1:
        raise ValueError(f'iterations must be at least 1, got {iterations}')
    return Solver(model, iterations, bool(unrolled))


def _gn_step(gaps, u, theta, mask):
    """One Gauss-Newton step of a 3-unknown model: (J^T J) d = J^T g in closed form."""
    g, jac = _columns(lambda v: gaps(v, theta) * mask, u)
    normal = tuple(tuple(_wsum(jac[i] * jac[j]) for j in range(3)) for i in range(3))
    d = _solve3(normal, tuple(_wsum(jac[i] * g) for i in range(3)))
    return tuple(u[i] - d[i] for i in range(3))


def _paper_step(state, theta):
    """The exact Gauss-Newton step of the 15-unknown paper form.

    The contact unknowns enter the normal equations block-diagonally (D_i = I + t_i t_i^T with
    t_i = (-f_x, -f_y, 1)), so they are eliminated in closed form: with P_i = d(body_i)/d(z,
    beta, gamma), q_i = P_i^T t_i and s_i = 1 + |t_i|^2, the pose step solves
    (sum q q^T / s) dv = -sum q (t.L + T) / s and each contact step follows from dv.
    """
    terrain, geometry = theta[:2]
    v, contacts = state[:3], state[3:]
    body, p = _columns(lambda w: _world(w, theta, geometry.contact)[0], v)
    f, dzdx, dzdy = surface(terrain, contacts[0], contacts[1])
    loop = tuple(body[k] - contacts[k] for k in range(3))
    ground = contacts[2] - f
    t = (-dzdx, -dzdy, jnp.ones_like(f))
    s = 1.0 + _vdot(t, t)
    q = [_vdot(p[i], t) for i in range(3)]
    normal = tuple(tuple(_wsum(q[i] * q[j] / s) for j in range(3)) for i in range(3))
    weight = (_vdot(t, loop) + ground) / s
    dv = _solve3(normal, tuple(-_wsum(q[i] * weight) for i in range(3)))
    e = tuple(loop[k] - t[k] * ground + sum(p[i][k] * dv[i] for i in range(3))
              for k in range(3))
    te = _vdot(t, e) / s
    return (tuple(v[i] + dv[i] for i in range(3))
            + tuple(contacts[k] + e[k] - t[k] * te for k in range(3)))


def _tolerance(dtype: Any) -> float:
    """Step size below which the solver counts as converged (metres / radians)."""
    return 1e-6 if jnp.finfo(dtype).bits == 64 else 1e-5


def _flat_start(theta):
    """Initial guess: the body on the tangent plane under its centre."""
    terrain, geometry, x, y, yaw = theta
    f, dzdx, dzdy = surface(terrain, x, y)
    ca, sa = jnp.cos(yaw), jnp.sin(yaw)
    forward = -(ca * dzdx + sa * dzdy)  # unnormalised normal (forward, left, 1)
    left = sa * dzdx - ca * dzdy
    scale = jnp.sqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    roll = jnp.arctan2(-left, jnp.sqrt(forward * forward + 1.0))
    pitch = jnp.arctan2(forward, 1.0)
    return f - geometry.contact[2, 0] * scale, roll, pitch


def _iterate(step, u, iterations):
    """Run ``iterations`` solver steps on the tuple u; returns u and the last step's size.

    A loop rather than unrolled steps keeps the compile time short (the unrolled graph took
    10x longer to compile) at ~a microsecond per iteration.
    """
    def body(_, carry):
        v, _ = carry
        new = step(v)
        last = functools.reduce(jnp.maximum, [jnp.max(jnp.abs(a - b)) for a, b in zip(new, v)])
        return new, last

    return jax.lax.fori_loop(0, iterations, body, (u, jnp.full((), jnp.inf, u[0].dtype)),
                             unroll=True)
