"""Force-angle tip-over stability measure (Papadopoulos & Rey) and the paper's stability cost.

For contact points p_1..p_4 and the centre of mass p_og, edge i of the support polygon is the
tip-over axis e_i = p_{i+1} - p_i (cyclic), pi_i = (I - e_i e_i^T)(p_{i+1} - p_og) is the axis
normal through the COM, nu_i = (I - e_i e_i^T) nu the part of the total force nu = m (g - a) that
can tip the vehicle about it, and theta_i the signed angle from nu_i to pi_i: positive while the
force's line through the COM passes inside the edge, zero at the tip-over point, negative beyond.

Sign convention. The paper's wheel order (1 front-left, 2 rear-left, 3 rear-right, 4 front-right)
walks the support polygon counter-clockwise seen from above. With that order its literal rule
(sigma_i = +1 when (pi_i x nu_i) . e_i < 0) gives theta_i < 0 for every edge of a vehicle at rest
on flat ground: the rule belongs to Papadopoulos & Rey's clockwise numbering. Here
sigma_i = +1 when (pi_i x nu_i) . e_i > 0, so the physical meaning (theta_i > 0 is stable)
holds in the paper's order. Edges in that order: 1 left side, 2 rear axle, 3 right side,
4 front axle.

theta_i = sigma_i arccos(nu_i . pi_i / (|nu_i| |pi_i|)) is evaluated as
atan2(e_i . (pi_i x nu_i), pi_i . nu_i) (pi_i and nu_i are both normal to e_i, so the two are
equal). Unlike a clipped arccos it keeps an exact, finite gradient at theta_i = 0, the tip-over
boundary the planner's gradient must see; it is singular only when pi_i or nu_i vanishes (the
COM on the axis, or the force along it).
"""

from __future__ import annotations

from typing import Any, Union

import jax
import jax.numpy as jnp
import numpy as np

from uneven_planner.core.vehicle import Vehicle

GRAVITY = 9.81
# Tip-over axes in the order of tipover_angles' output.
TIPOVER_AXES = ('left', 'rear', 'right', 'front')


def tipover_angles(contacts: jax.Array, com: jax.Array, accel: jax.Array, mass: float,
                   gravity: float = GRAVITY) -> jax.Array:
    """Force-angle margins theta_i (radians, > 0 stable) about the four support edges.

    Args:
        contacts: (..., 4, 3) world contact points in wheel order (FL, RL, RR, FR).
        com: (..., 3) world centre of mass.
        accel: (..., 3) world acceleration of the COM (the trajectory's, z = 0 allowed).
        mass: vehicle mass in kg (theta does not depend on it; nu = m (g - a) does).
        gravity: magnitude of g, which points along -z.

    Returns:
        (..., 4) angles for the edges left (1->2), rear (2->3), right (3->4), front (4->1).
        Leading dimensions broadcast, and the function also vmaps over a trajectory.
    """
    contacts = jnp.asarray(contacts)
    nxt = jnp.roll(contacts, -1, axis=-2)
    edge = nxt - contacts
    e_hat = edge / jnp.linalg.norm(edge, axis=-1, keepdims=True)
    g = jnp.array([0.0, 0.0, -gravity], dtype=contacts.dtype)
    nu = mass * (g - jnp.asarray(accel))[..., None, :]
    arm = nxt - jnp.asarray(com)[..., None, :]
    pi = arm - jnp.sum(arm * e_hat, axis=-1, keepdims=True) * e_hat
    nu_i = nu - jnp.sum(nu * e_hat, axis=-1, keepdims=True) * e_hat
    sine = jnp.sum(jnp.cross(pi, nu_i) * e_hat, axis=-1)
    cosine = jnp.sum(pi * nu_i, axis=-1)
    return jnp.arctan2(sine, cosine)


def rotation_matrix(roll: jax.Array, pitch: jax.Array, yaw: jax.Array,
                    xp: Any = jnp) -> jax.Array:
    """R = Rz(yaw) Ry(pitch) Rx(roll), shape (..., 3, 3) for broadcastable angles.

    ``xp`` is the array module: ``jax.numpy`` inside programs, ``numpy`` for checks run
    outside them (eager ``jax.numpy`` compiles each operation anew for every new shape).
    """
    cr, sr = xp.cos(roll), xp.sin(roll)
    cp, sp = xp.cos(pitch), xp.sin(pitch)
    cy, sy = xp.cos(yaw), xp.sin(yaw)
    rows = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]
    rows = [xp.broadcast_arrays(*row) for row in rows]
    return xp.stack([xp.stack(row, axis=-1) for row in rows], axis=-2)


def com_world(z: jax.Array, roll: jax.Array, pitch: jax.Array, yaw: jax.Array, x: jax.Array,
              y: jax.Array, vehicle: Vehicle, xp: Any = jnp) -> jax.Array:
    """World centre of mass (..., 3) of the vehicle whose base_link is at (x, y, z, rpy).

    ``xp`` is the array module, as for :func:`rotation_matrix`.
    """
    rot = rotation_matrix(roll, pitch, yaw, xp=xp)
    origin = xp.stack(xp.broadcast_arrays(x, y, z), axis=-1)
    return origin + rot @ xp.asarray(vehicle.com, dtype=rot.dtype)


def stability_cost(theta: jax.Array, epsilon: float, w_theta: float) -> jax.Array:
    """Paper's c_s = sum_k sum_i [max(0, eps - theta_ik) + w_theta (theta_ik - theta_(i+1)k)^2].

    Args:
        theta: (K, 4) (or (4,)) tip-over angles in radians, edges cyclic along the last axis.
        epsilon: margin below which an edge is penalised, radians.
        w_theta: weight of the term that evens out the four margins.
    """
    theta = jnp.asarray(theta)
    hinge = jnp.maximum(0.0, epsilon - theta)
    spread = (theta - jnp.roll(theta, -1, axis=-1)) ** 2
    return jnp.sum(hinge + w_theta * spread)


def static_tip_angle(vehicle: Vehicle, axis: Union[int, str]) -> float:
    """Ground tilt (radians) about an edge at which the COM of the vehicle at rest is over it.

    atan2(d, h): d the horizontal distance from the COM to the edge on flat ground (the COM's
    x offset shortens the rear margin and lengthens the front one; a y offset likewise for the
    sides), h the COM height above the contact plane. Equals tipover_angles at rest on flat
    ground, for point contacts under the hubs.

    Args:
        vehicle: the vehicle geometry.
        axis: index into tipover_angles' output (0..3) or a name in ``TIPOVER_AXES``.
    """
    index = TIPOVER_AXES.index(axis) if axis in TIPOVER_AXES else axis
    if not isinstance(index, (int, np.integer)) or not 0 <= index < 4:
        raise ValueError(f'axis must be 0..3 or one of {TIPOVER_AXES}, got {axis!r}')
    cx, cy, cz = vehicle.com
    distance = (vehicle.half_width - cy, vehicle.half_length + cx,
                vehicle.half_width + cy, vehicle.half_length - cx)[index]
    return float(np.arctan2(distance, cz + vehicle.leg_length))
