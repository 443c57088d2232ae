"""The NLS forms: residuals g(u, theta) of the vehicle resting on the terrain, per model.

theta = (terrain, geometry, x, y, yaw); u = (z, roll, pitch) (15 unknowns for ``'paper'``).

- ``'paper'`` (``_paper_residuals``): the paper's 16 equations, 12 loop closure p_og + R
  [delta_i h, r_i w, -l] - p_oc,i and 4 terrain z_ci - f(x_ci, y_ci).
- ``'reduced'`` (``_reduced_gaps``): loop closure substituted, 4 residuals z_ci - f(x_ci, y_ci)
  at the body contact points.
- ``'wheel'`` (``_wheel_gaps``): each wheel a disc of radius r in the body x-z plane around its
  hub, its signed distance to the terrain's tangent plane at the contact point (``_disc``,
  ``_wheel_contact``). ``'wheel3'`` uses the same discs, one-sided (``one_sided``).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uneven_planner.core.pose.elementwise import _rotate, _trig, _vdot
from uneven_planner.core.pose.grid import surface
from uneven_planner.core.vehicle import Vehicle

WHEEL_REFINEMENTS = 1  # contact-point refinements of the 'wheel' models (see _wheel_contact)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _Geometry:
    """Vehicle geometry as arrays, so a new vehicle does not recompile the solver."""

    contact: jax.Array  # (3, 4) paper's [delta_i h, r_i w, -l] in base_link, per component
    wheel: jax.Array  # (3, 4) wheel centres in base_link
    radius: jax.Array
    com: jax.Array  # (3,)


@functools.lru_cache(maxsize=32)
def _geometry(vehicle: Vehicle, dtype: Any) -> _Geometry:
    """Vehicle geometry in ``dtype``, cached per vehicle.

    NumPy arrays, so that a cache entry made while tracing holds no tracer and the call is
    safe inside any outer jit.
    """
    dtype = np.dtype(dtype)
    return _Geometry(contact=np.asarray(vehicle.contact_offsets().T, dtype),
                     wheel=np.asarray(vehicle.wheel_centers().T, dtype),
                     radius=np.asarray(vehicle.wheel_radius, dtype),
                     com=np.asarray(vehicle.com, dtype))


def _world(u, theta, points):
    """World positions of body points (components of shape (4,)) at pose u, and the trig."""
    _, _, x, y, yaw = theta
    trig = _trig(yaw, u[1], u[2])
    wx, wy, wz = _rotate(trig, tuple(points))
    return (x + wx, y + wy, u[0] + wz), trig


def _reduced_gaps(u, theta):
    """Vertical gap z_ci - f(x_ci, y_ci) of the body contact points."""
    terrain, geometry = theta[:2]
    c, _ = _world(u, theta, geometry.contact)
    return c[2] - surface(terrain, c[0], c[1])[0]


def _hubs(u, theta):
    """World wheel centres (components of shape (4,)), the axle and the body z axis at u."""
    c, trig = _world(u, theta, theta[1].wheel)
    zero, one = jnp.zeros_like(u[0]), jnp.ones_like(u[0])
    return c, _rotate(trig, (zero, one, zero)), _rotate(trig, (zero, zero, one))


def _below_hubs(hubs, radius):
    """Horizontal position of each disc's point straight below its hub in the body frame."""
    c, _, up = hubs
    return c[0] - radius * up[0], c[1] - radius * up[1]


def _disc(hubs, theta, q):
    """Signed distance of each wheel disc to the terrain's tangent plane at q, and its contact.

    A disc with centre c, radius r and axle a touches a plane with unit normal n at
    c - r m / |m|, m = n - (n.a) a (the normal projected onto the wheel plane), and its signed
    distance to the plane through Q = (q, f(q)) is n.(c - Q) - r |m|. Returns that distance
    and the touching point c - r m / |m|, whose horizontal part is the next q: the exact
    contact is the fixed point q*, where the distance is stationary in q for a touching wheel
    (d gap / dq = gap d(log n_z) / dq), so a wheel's gap and its derivatives at fixed q* are
    those of the exact contact.
    """
    terrain, geometry = theta[:2]
    c, axle, _ = hubs
    radius = geometry.radius
    zq, dzdx, dzdy = surface(terrain, q[0], q[1])
    scale = jax.lax.rsqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    normal = (-dzdx * scale, -dzdy * scale, scale)
    along = _vdot(normal, axle)
    side = jnp.sqrt(1.0 - along * along)
    direction = tuple((normal[k] - along * axle[k]) / side for k in range(3))
    gap = _vdot(normal, (c[0] - q[0], c[1] - q[1], c[2] - zq)) - radius * side
    return gap, tuple(c[k] - radius * direction[k] for k in range(3))


def _wheel_contact(u, theta, refinements=WHEEL_REFINEMENTS):
    """Signed distance of each wheel disc to the terrain, and the disc's contact point.

    The tangent point starts below the hub (``_below_hubs``) and is refined ``refinements``
    times through ``_disc``; the gap is measured to the tangent plane at the last point. That
    distance is stationary in the tangent point, so its error is second order in the
    remaining contact-point error.
    """
    hubs = _hubs(u, theta)
    q = _below_hubs(hubs, theta[1].radius)
    for _ in range(refinements + 1):
        gap, contact = _disc(hubs, theta, q)
        q = contact[:2]
    return gap, contact


def _wheel_gaps(u, theta):
    """Signed distance of each wheel disc to the terrain."""
    return _wheel_contact(u, theta)[0]


def _paper_residuals(u, theta):
    """The paper's 16 equations for u = (z, roll, pitch, x_c (4), y_c (4), z_c (4))."""
    terrain, geometry = theta[:2]
    body, _ = _world((u[0], u[1], u[2]), theta, geometry.contact)
    contacts = u[3:].reshape(3, 4)
    ground = contacts[2] - surface(terrain, contacts[0], contacts[1])[0]
    return jnp.concatenate([body[k] - contacts[k] for k in range(3)] + [ground])


_GAPS = {'reduced': _reduced_gaps, 'wheel': _wheel_gaps}


def _residual_vector(model, u, theta, mask):
    """Residual vector of ``model`` at the array u, the wheel residuals weighted by ``mask``."""
    if model == 'paper':
        return _paper_residuals(u, theta)
    return _GAPS[model]((u[0], u[1], u[2]), theta) * mask
