"""Implicit gradients of the pose solutions: the solver's iterations are not differentiated.

``_implicit`` attaches the implicit function theorem's derivative of the optimality condition
grad_u 1/2 ||g||^2 = 0 to a least-squares solution, ``_stance`` that of the three touching gaps
g_M = 0 to a one-sided stance (both are ``custom_jvp``, so forward and reverse mode work),
w.r.t. x, y, yaw, the terrain and the vehicle geometry. The residual's gradient is its partial
derivative at the optimum (envelope theorem).
"""

from __future__ import annotations

import functools

import jax
from jax.custom_derivatives import SymbolicZero
import jax.numpy as jnp

from uneven_planner.core.pose.elementwise import _solve3, _split, _unit_tangents, _wsum
from uneven_planner.core.pose.forms import _disc, _GAPS, _hubs, _paper_residuals


def _optimality(model, u, theta, mask):
    """grad_u 1/2 ||g||^2 = J^T g, the condition the implicit gradients differentiate.

    J comes from forward mode with the three tangents batched: differentiating that again
    (forward over forward) gives a graph that XLA compiles several times faster than one
    over a VJP or over three separate JVPs.
    """
    if model == 'paper':
        g, pullback = jax.vjp(lambda v: _paper_residuals(v, theta), u)
        return pullback(g)[0]

    def gaps(v):
        return _GAPS[model]((v[0], v[1], v[2]), theta) * mask

    g, jvp = jax.linearize(gaps, u)
    jac = jax.vmap(jvp, out_axes=1)(jnp.eye(3, dtype=u.dtype))
    return jnp.sum(jac * g[:, None], axis=0)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit(model, u, theta, mask):
    """Identity on a converged solution u; its derivative is the implicit function theorem's.

    With F(u, theta) = J^T g = 0 at the optimum, du = -(dF/du)^-1 (dF/dtheta) dtheta, where
    dF/du is the full Hessian of 1/2 ||g||^2 (second-order terms included, since the residual
    need not vanish). Only the inputs with non-zero tangents are differentiated.
    """
    return u


def _implicit_jvp(model, primals, tangents):
    """Forward-mode rule of ``_implicit``; reverse mode transposes it."""
    u, theta, mask = primals
    leaves, treedef = jax.tree.flatten(theta)
    dleaves = treedef.flatten_up_to(tangents[1])
    active = [i for i, d in enumerate(dleaves) if not isinstance(d, SymbolicZero)]
    if not active:
        return u, jnp.zeros_like(u)

    def condition(values):
        full = list(leaves)
        for i, value in zip(active, values):
            full[i] = value
        return _optimality(model, u, treedef.unflatten(full), mask)

    hessian = jax.jacfwd(lambda v: _optimality(model, v, theta, mask))(u)
    _, dcond = jax.jvp(condition, ([leaves[i] for i in active],),
                       ([dleaves[i] for i in active],))
    if model == 'paper':
        return u, -jnp.linalg.solve(hessian, dcond)
    return u, -jnp.stack(_solve3(hessian, dcond))


_implicit.defjvp(_implicit_jvp, symbolic_zeros=True)


@jax.custom_jvp
def _stance(u, q, theta, mask):
    """Identity on a converged stance u (three gaps zero); its derivative is the implicit one.

    With the three touching gaps g_M(u, theta) = 0, du = -J_M^-1 (dg_M / dtheta) dtheta; at the
    held exact contacts q both J_M and dg_M / dtheta are partial derivatives (see ``_disc``),
    so no terrain curvature enters.
    """
    return u


def _stance_jvp(primals, tangents):
    """Forward-mode rule of ``_stance``; reverse mode transposes it."""
    u, q, theta, mask = primals
    dtheta = tangents[2]
    leaves, treedef = jax.tree.flatten(theta)
    dleaves = treedef.flatten_up_to(dtheta)
    active = [i for i, d in enumerate(dleaves) if not isinstance(d, SymbolicZero)]
    if not active:
        return u, jnp.zeros_like(u)
    v = (u[0], u[1], u[2])

    def gaps(w, values):
        full = list(leaves)
        for i, value in zip(active, values):
            full[i] = value
        full = treedef.unflatten(full)
        return _disc(_hubs(w, full), full, q)[0]

    # One linearisation for both J_M and dg_M / dtheta: the gaps' graph is traced once.
    values = [leaves[i] for i in active]
    _, linear = jax.linearize(gaps, v, values)
    still = [jnp.zeros_like(value) for value in values]
    columns = _split(jax.vmap(linear, in_axes=(0, None))(_unit_tangents(v), still))
    dg = linear(tuple(jnp.zeros_like(w) for w in v), [dleaves[i] for i in active])
    normal = tuple(tuple(_wsum(mask * columns[i] * columns[j]) for j in range(3))
                   for i in range(3))
    du = _solve3(normal, tuple(_wsum(mask * columns[i] * dg) for i in range(3)))
    return u, -jnp.stack(du)


_stance.defjvp(_stance_jvp, symbolic_zeros=True)
