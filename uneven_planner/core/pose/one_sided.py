"""'wheel3': one-sided contact, the rigid vehicle on three wheels, and the stance blend.

The rigid vehicle rests on three wheels, in one of the two stances that rock about the diagonal
the four-wheel fit leaves floating; the lower one, blended with the other over the band where
both are statically stable, so the pose is continuous where the stance flips (``_one_sided``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from uneven_planner.core.pose.elementwise import (
    _columns_aux, _cross, _rotate, _solve3, _trig, _vdot, _wsum)
from uneven_planner.core.pose.forms import _below_hubs, _disc, _hubs
from uneven_planner.core.pose.implicit import _stance

STANCE_ITERATIONS = 2  # Newton steps per 'wheel3' stance after the fit's linearisation


def _disc_step(u, q, theta, mask):
    """One Gauss-Newton step on the disc gaps with the contact points q held, and the new q.

    Held contacts make the Jacobian w.r.t. u a function of the hubs and the axle alone (no
    terrain curvature); it is exact for every wheel that touches (see ``_disc``), and the
    contacts converge with the pose. Returns the new u, the new q, the step's size and the
    gaps g and Jacobian columns at u (for ``_stances``).
    """
    def gaps(v):
        return _disc(_hubs(v, theta), theta, q)

    (g, contact), columns = _columns_aux(gaps, u)
    normal = tuple(tuple(_wsum(mask * columns[i] * columns[j]) for j in range(3))
                   for i in range(3))
    d = _solve3(normal, tuple(_wsum(mask * columns[i] * g) for i in range(3)))
    new = tuple(u[i] - d[i] for i in range(3))
    size = functools.reduce(jnp.maximum, [jnp.abs(di) for di in d])
    return new, contact[:2], size, g, columns


def _null_vector(columns):
    """The twist direction: n with n^T J = 0 for the 4 x 3 Jacobian J (signed 3 x 3 minors).

    The four-wheel least-squares residual is |n.g| / |n| to first order, and the stance
    lifting wheel j (three gaps zero) leaves wheel j at n.g / n_j: whatever the pose, n.g
    cannot change to first order.
    """
    rows = [tuple(columns[k][i] for k in range(3)) for i in range(4)]

    def det(a, b, c):
        return _vdot(a, _cross(b, c))

    return (det(rows[1], rows[2], rows[3]), -det(rows[0], rows[2], rows[3]),
            det(rows[0], rows[1], rows[3]), -det(rows[0], rows[1], rows[2]))


def _smoothstep(t):
    """C1 step from 0 (t <= -1) to 1 (t >= 1)."""
    x = jnp.clip(0.5 + 0.5 * t, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _one_sided(start, theta, live, iterations, tol, unrolled):
    """'wheel3': the rigid vehicle on the two three-wheel stances of its rocking diagonal.

    ``iterations`` Gauss-Newton steps of the four-wheel fit (contacts held, ``_disc_step``)
    give the linearisation g + J du whose twist n.g (``_null_vector``) names the floating
    diagonal: the stances lifting either of its wheels are the two in which the vehicle can
    rest. From the last linearisation each stance is a 3 x 3 solve; ``STANCE_ITERATIONS``
    Newton steps per stance, batched, make them exact.

    Which stance: rocking by phi from one stance to the other about the supporting diagonal
    moves the centre of mass, at height h above that axis, sideways by h phi. Where its
    heights in the two stances differ by more than h phi^2 / 2 (a horizontal distance from
    the axis beyond h phi / 2) only the lower stance is statically stable, and the vehicle
    rests there. Within that band both are (the centre of mass rises in between): which one
    the robot sits in depends on how it got there, and the rigid choice of the lower one
    would make the pose jump by phi where the heights cross. There the stances are blended,
    a C1 ``_smoothstep`` of the height difference over the band, so the pose is continuous,
    moving at most ~1.5 / h radians per metre of the centre of mass's travel.

    ``theta`` is held (no gradient), ``live`` carries the gradients (``_stance``). Returns the
    blended pose, the twist direction n / |n| at the fit (for the residual) and whether the
    stances converged.
    """
    geometry, yaw = live[1], live[4]
    dtype = geometry.radius.dtype
    ones = jnp.ones(4, dtype)
    q = _below_hubs(_hubs(start, theta), geometry.radius)

    def fit(_, carry):
        u, q = carry[1:3]
        new, q, _, g, columns = _disc_step(u, q, theta, ones)
        return u, new, q, g, tuple(columns)

    # Loops, not unrolled steps: each step's graph is traced and compiled once.
    zero = jnp.zeros_like(q[0])
    at, _, q, g, columns = jax.lax.fori_loop(0, iterations, fit,
                                             (start, start, q, zero, (zero,) * 3))
    n = jnp.stack(_null_vector(columns))
    n = n / jnp.sqrt(jnp.sum(n * n))
    twist = jnp.sum(n * g) * (n[0] - n[1] + n[2] - n[3])
    lifted = jnp.where(twist > 0, jnp.array([0, 2]), jnp.array([1, 3]))
    masks = 1.0 - jax.nn.one_hot(lifted, 4, dtype=dtype)

    def stance(mask):
        normal = tuple(tuple(_wsum(mask * columns[i] * columns[j]) for j in range(3))
                       for i in range(3))
        d = _solve3(normal, tuple(_wsum(mask * columns[i] * g) for i in range(3)))

        def newton(_, carry):
            return _disc_step(carry[0], carry[1], theta, mask)[:3]

        v, p, size = jax.lax.fori_loop(
            0, STANCE_ITERATIONS, newton,
            (tuple(at[i] - d[i] for i in range(3)), q, jnp.zeros_like(d[0])))
        v = jnp.stack(v)
        if not unrolled:
            v = _stance(jax.lax.stop_gradient(v), jax.lax.stop_gradient(p), live, mask)
        return v, size

    poses, sizes = jax.vmap(stance)(masks)
    trig = _trig(yaw, poses[:, 1], poses[:, 2])
    com_z = poses[:, 0] + _rotate(trig, tuple(geometry.com))[2]
    zero, one = jnp.zeros_like(com_z), jnp.ones_like(com_z)
    up = _rotate(trig, (zero, zero, one))
    tilt = _cross(tuple(a[0] for a in up), tuple(a[1] for a in up))  # |.| = rocking angle
    height = geometry.com[2] - geometry.contact[2, 0]  # of the centre of mass above the axis
    band = 0.5 * height * (_vdot(tilt, tilt) + jnp.asarray(1e-12, dtype))
    w = _smoothstep((com_z[1] - com_z[0]) / band)
    # A Newton step of size s leaves an error of about s^2 (the systems curve by < 1 / m).
    converged = jnp.all(sizes * sizes < tol)
    return w * poses[0] + (1.0 - w) * poses[1], jax.lax.stop_gradient(n), converged
