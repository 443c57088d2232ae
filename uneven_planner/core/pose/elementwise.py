"""Elementwise algebra on component tuples, the pieces the pose solver's kernels are made of.

The solver works per pose on tuples of component arrays (a 3-vector is (x, y, z), each of shape
(4,) across the wheels, or scalars), so that every operation is elementwise: XLA then fuses an
iteration into a few kernels, where stacked 3x3 matrices and batched tiny matrix products cost
a kernel and a memory round trip each.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _barrier(values):
    """Materialise values that several kernels consume, once (a tuple of same-shape arrays).

    XLA's CPU fusion otherwise recomputes cheap-looking producers (sines, the Hermite
    polynomials, the gather indices) inside every consumer kernel and for every element the
    consumer reads: that made an iteration ~5x slower. A reduction is not fused into its
    consumers, so the values go through one (sum of the value and a zero): ``optimization_
    barrier`` does not survive XLA's CPU pipeline.
    """
    values = tuple(jnp.broadcast_arrays(*values))
    stacked = jnp.stack(values + tuple(jnp.zeros_like(v) for v in values), axis=-1)
    summed = jnp.sum(stacked.reshape(stacked.shape[:-1] + (2, len(values))), axis=-2)
    return tuple(summed[..., i] for i in range(len(values)))


def _trig(yaw, roll, pitch):
    """(cos, sin) of yaw, roll and pitch, computed once (see ``_barrier``)."""
    ca, sa, cb, sb, cg, sg = _barrier(
        [jnp.cos(yaw), jnp.sin(yaw), jnp.cos(roll), jnp.sin(roll), jnp.cos(pitch),
         jnp.sin(pitch)])
    return (ca, sa), (cb, sb), (cg, sg)


def _rotate(trig, o):
    """R o with R = Rz(yaw) Ry(pitch) Rx(roll), for a body vector o = (ox, oy, oz)."""
    (ca, sa), (cb, sb), (cg, sg) = trig
    ox, oy, oz = o
    v1y = cb * oy - sb * oz
    v1z = sb * oy + cb * oz
    v2x = cg * ox + sg * v1z
    return ca * v2x - sa * v1y, sa * v2x + ca * v1y, cg * v1z - sg * ox


def rotation(yaw: jax.Array, roll: jax.Array, pitch: jax.Array) -> jax.Array:
    """R = Rz(yaw) Ry(pitch) Rx(roll), shape (..., 3, 3): base_link to world."""
    trig = _trig(yaw, roll, pitch)
    one, zero = jnp.ones_like(yaw), jnp.zeros_like(yaw)
    columns = [_rotate(trig, e) for e in ((one, zero, zero), (zero, one, zero),
                                          (zero, zero, one))]
    return jnp.stack([jnp.stack(c, axis=-1) for c in columns], axis=-1)


def _vdot(a, b):
    """Inner product of component tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _wsum(a):
    """Sum over the four wheels by explicit additions (they fuse; a reduction would not)."""
    return a[..., 0] + a[..., 1] + a[..., 2] + a[..., 3]


def _solve3(a, b):
    """Solve a 3x3 system (nested tuples of rows, or an array) by Cramer's rule."""
    c0 = _cross(a[1], a[2])
    c1 = _cross(a[2], a[0])
    c2 = _cross(a[0], a[1])
    det = _vdot(a[0], c0)
    return tuple((b[0] * c0[k] + b[1] * c1[k] + b[2] * c2[k]) / det for k in range(3))


def _cross(a, b):
    """Cross product of component tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit_tangents(u):
    """The three unit tangents of u (a tuple of three same-shape arrays), stacked on axis 0."""
    return tuple(jnp.stack([jnp.full_like(u[i], float(i == k)) for k in range(3)])
                 for i in range(3))


def _split(columns):
    """The three columns of a batch of tangents (a pytree with a leading axis of 3)."""
    return [jax.tree.map(lambda c, i=i: c[i], columns) for i in range(3)]


def _columns(fun, u):
    """fun(u) and its three partial derivatives, by one linearisation and batched tangents.

    One linearisation rather than a JVP per column: the graph holds fun's primal once (and a
    terrain lookup's derivative once), a third of the size to trace and compile.
    """
    value, linear = jax.linearize(fun, u)
    return value, _split(jax.vmap(linear)(_unit_tangents(u)))


def _columns_aux(fun, u):
    """fun(u) = (value, aux) and the value's three partial derivatives (as ``_columns``)."""
    value, linear, aux = jax.linearize(fun, u, has_aux=True)
    return (value, aux), _split(jax.vmap(linear)(_unit_tangents(u)))
